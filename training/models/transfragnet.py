"""TransFragNet (paper section IV.A): Swin encoder, FPN fusion, dual-path decoder, edge attention."""
from __future__ import annotations

from typing import Any

import torch
from torch import nn

from training.models import register_model
from training.models.backbone import Backbone
from training.models.blocks import FPN, DualPathUp, EdgeAttention, ReductionHead


class TransFragNet(nn.Module):
    """Returns logits at input resolution, shape (N, 1, H, W); apply a sigmoid at inference.

    The decoder keeps the paper's parts (FPN fusion, a deformable and an anti-aliased path per x2 stage,
    their learned per-pixel gate, edge attention, progressive reduction head). Its defaults make it cost
    what a refinement should: the deformable conv runs before each x2 step (``deform_at="coarse"``),
    the stages carry 32 and 16 channels, and the deformable sampling is the grid_sample form (the same
    maths as torchvision's kernel, whose CPU backward dominated the step). ``deform_at="fine"``,
    ``decoder_dims=(64, 32)``, ``deform_impl="torchvision"`` is the first, literal decoder
    (conf/model/transfragnet_full.yaml); docs/training.md has both measured side by side.
    """

    def __init__(
        self,
        backbone: str = "swin_tiny_patch4_window7_224",
        img_size: int = 224,
        weights: str | None = None,
        fpn_dim: int = 128,
        decoder_dims: tuple[int, int] = (32, 16),
        deform_impl: str = "grid_sample",
        deform_at: str = "coarse",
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
        self.up1 = DualPathUp(fpn_dim, d1, deform_impl, deform_at)
        self.up2 = DualPathUp(d1, d2, deform_impl, deform_at)
        self.edge = EdgeAttention(d2)
        self.head = ReductionHead(d2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f = self.fpn(self.encoder(x))
        return self.head(self.edge(self.up2(self.up1(f))))


@register_model("transfragnet")
def transfragnet(**kwargs: Any) -> TransFragNet:
    return TransFragNet(**kwargs)
