"""The authors' released reference network: Swin backbone + plain FPN decoder (trained with BCE)."""
from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from training.models import register_model
from training.models.backbone import Backbone
from training.models.blocks import FPN, conv_bn_act


class ReferenceFPN(nn.Module):
    """FPN at stride 4, a conv, a 1x1 classifier and bilinear x4 upsampling of the logits."""

    def __init__(
        self,
        backbone: str = "swin_tiny_patch4_window7_224",
        img_size: int = 224,
        weights: str | None = None,
        fpn_dim: int = 128,
        backbone_kwargs: dict[str, Any] | None = None,
    ) -> None:
        super().__init__()
        self.img_size = img_size
        self.encoder = Backbone(backbone, img_size=img_size, weights=weights, kwargs=backbone_kwargs)
        self.fpn = FPN(self.encoder.channels, fpn_dim)
        self.head = nn.Sequential(conv_bn_act(fpn_dim, fpn_dim // 2), nn.Conv2d(fpn_dim // 2, 1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        logits = self.head(self.fpn(self.encoder(x)))
        return F.interpolate(logits, size=x.shape[-2:], mode="bilinear", align_corners=False)


@register_model("reference_fpn")
def reference_fpn(**kwargs: Any) -> ReferenceFPN:
    return ReferenceFPN(**kwargs)
