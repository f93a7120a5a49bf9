"""timm feature backbones returning NCHW maps at strides 4, 8, 16, 32."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import timm
import torch
from torch import nn


def _is_swin(name: str) -> bool:
    return "swin" in name


class Backbone(nn.Module):
    """Wrap ``timm.create_model(features_only=True)``.

    Why a wrapper: timm's Swin returns NHWC maps (1x56x56x96 at 224^2) and wants its input size fixed at
    construction, while the CNN baselines return NCHW at any size. Callers see NCHW at strides 4..32.
    Weights come from ``weights`` (a local file path, since nothing can be downloaded) or stay random.
    """

    def __init__(
        self,
        name: str,
        img_size: int = 224,
        weights: str | None = None,
        kwargs: dict[str, Any] | None = None,
    ) -> None:
        super().__init__()
        extra: dict[str, Any] = dict(kwargs or {})
        if _is_swin(name):
            extra["img_size"] = img_size
            out_indices: tuple[int, ...] = (0, 1, 2, 3)
        else:
            out_indices = (1, 2, 3, 4)
        pretrained = False
        if weights:
            path = Path(weights).expanduser()
            if not path.is_file():
                raise FileNotFoundError(f"model.weights: no such file {path}")
            # timm reads a local file via the pretrained_cfg 'file' entry (safetensors or torch pickle).
            extra["pretrained_cfg_overlay"] = {"file": str(path)}
            pretrained = True
        self.name = name
        self.img_size = img_size
        self.body = timm.create_model(
            name, pretrained=pretrained, features_only=True, out_indices=out_indices, **extra
        )
        self.channels: list[int] = list(self.body.feature_info.channels())
        self.reductions: list[int] = list(self.body.feature_info.reduction())
        fmt = getattr(self.body, "output_fmt", "NCHW")
        self.nhwc = str(getattr(fmt, "value", fmt)) == "NHWC"

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        feats = self.body(x)
        if self.nhwc:
            feats = [f.permute(0, 3, 1, 2).contiguous() for f in feats]
        return feats
