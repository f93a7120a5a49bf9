"""TransFragNet (paper section IV.A): Swin encoder, FPN fusion, dual-path decoder, edge attention."""
from __future__ import annotations

from typing import Any

import torch
from torch import nn

from training.models import register_model
from training.models.backbone import Backbone
from training.models.blocks import FPN, DualPathUp, EdgeAttention, ReductionHead


class TransFragNet(nn.Module):
    """Returns logits at input resolution, shape (N, 1, H, W); apply a sigmoid at inference."""

    def __init__(
        self,
        backbone: str = "swin_tiny_patch4_window7_224",
        img_size: int = 224,
        weights: str | None = None,
        fpn_dim: int = 128,
        decoder_dims: tuple[int, int] = (64, 32),
        deform_impl: str = "torchvision",
        backbone_kwargs: dict[str, Any] | None = None,
    ) -> None:
        super().__init__()
        self.img_size = img_size
        self.encoder = Backbone(backbone, img_size=img_size, weights=weights, kwargs=backbone_kwargs)
        if self.encoder.reductions[0] != 4:
            raise ValueError(f"model.backbone={backbone!r}: finest feature stride must be 4")
        self.fpn = FPN(self.encoder.channels, fpn_dim)
        d1, d2 = decoder_dims
        # Two x2 stages take stride 4 back to full resolution.
        self.up1 = DualPathUp(fpn_dim, d1, deform_impl)
        self.up2 = DualPathUp(d1, d2, deform_impl)
        self.edge = EdgeAttention(d2)
        self.head = ReductionHead(d2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f = self.fpn(self.encoder(x))
        return self.head(self.edge(self.up2(self.up1(f))))


@register_model("transfragnet")
def transfragnet(**kwargs: Any) -> TransFragNet:
    return TransFragNet(**kwargs)
