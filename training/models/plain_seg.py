"""CNN baselines of table I: a timm EfficientNet or MobileNet encoder with a plain decoder."""
from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from training.models import register_model
from training.models.backbone import Backbone
from training.models.blocks import PlainDecoder, conv_bn_act


class PlainSegNet(nn.Module):
    """Encoder features (strides 4..32) -> plain top-down decoder -> logits upsampled to input size."""

    def __init__(
        self,
        backbone: str = "efficientnet_b0",
        img_size: int = 224,
        weights: str | None = None,
        decoder_dim: int = 64,
        backbone_kwargs: dict[str, Any] | None = None,
    ) -> None:
        super().__init__()
        self.img_size = img_size
        self.encoder = Backbone(backbone, img_size=img_size, weights=weights, kwargs=backbone_kwargs)
        self.decoder = PlainDecoder(self.encoder.channels, decoder_dim)
        self.head = nn.Sequential(conv_bn_act(decoder_dim, decoder_dim // 2), nn.Conv2d(decoder_dim // 2, 1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        logits = self.head(self.decoder(self.encoder(x)))
        return F.interpolate(logits, size=x.shape[-2:], mode="bilinear", align_corners=False)


@register_model("plain_seg")
def plain_seg(**kwargs: Any) -> PlainSegNet:
    return PlainSegNet(**kwargs)
