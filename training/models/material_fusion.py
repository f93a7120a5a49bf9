"""Dual-branch late-fusion material classifier (paper IV.C, figure 11).

* visual branch: ResNet-18 whose final FC is replaced by a linear projection to 512;
* tactile branch: three blocks (3x3 conv, ReLU, 2x2 max-pool, batch-norm), 3->16->32->64 channels,
  global average pooling, linear to 128;
* late fusion: concatenation (640) and FC 640->256->128->C with ReLU and dropout 0.5 / 0.3.

``variant`` picks the ablation from the same code: ``fused`` (both branches, 640 in), ``visual``
(512 in) or ``tactile`` (128 in); the classifier keeps its 256 -> 128 -> C shape in all three.

``tactile_norm`` (default ``none``, the paper): ``frame`` standardises every tactile frame per channel inside the
graph before the first conv. A GelSight frame is mostly no-contact background whose level, tint and vignetting
change with each sensor draw (LED gain, optics) and swamp the few-DN contact signal; removing each frame's own
mean and scale keeps the 3x128x128 input and the ONNX contract (inference code is unchanged) and lets the small
CNN spend its capacity on the imprint. Measured in docs/training.md ("Material classifier: can it fit?").

Missing tactile (the paper has ~300 visual vs ~100 tactile samples): the fused model takes a per-sample
``has_tactile`` flag and zeroes F_t where it is 0, so one graph (and one ONNX file) serves both cases.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import timm
import torch
from torch import nn

from training.models import register_model

VARIANTS = ("fused", "visual", "tactile")


def has_branch(variant: str, part: str) -> bool:
    """Whether the ``variant`` model has the ``part`` ("visual" or "tactile") branch."""
    return variant in VARIANTS and variant != ("tactile" if part == "visual" else "visual")


class VisualBranch(nn.Module):
    """timm ResNet-18 up to global pooling (512), then the paper's linear projection to ``out_dim``."""

    def __init__(self, backbone: str = "resnet18", weights: str | None = None, out_dim: int = 512) -> None:
        super().__init__()
        kwargs: dict = {}
        pretrained = False
        if weights:
            path = Path(weights).expanduser()
            if not path.is_file():
                raise FileNotFoundError(f"model.weights: no such file {path}")
            # Nothing can be downloaded: timm reads the local file (torchvision and timm ResNet keys agree);
            # num_classes=0 makes timm drop the checkpoint's 1000-class fc.
            kwargs["pretrained_cfg_overlay"] = {"file": str(path)}
            pretrained = True
        self.body = timm.create_model(backbone, pretrained=pretrained, num_classes=0, **kwargs)
        self.proj = nn.Linear(int(self.body.num_features), out_dim)
        self.out_dim = out_dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.proj(self.body(x))


TACTILE_NORMS = ("none", "frame")


class FrameStandardize(nn.Module):
    """(x - mean) / std over each sample's own H x W, per channel; an all-constant frame (the fused model's
    missing-tactile placeholder) maps to zeros. ``eps`` floors the variance of a nearly flat frame."""

    def __init__(self, eps: float = 1e-4) -> None:
        super().__init__()
        self.eps = float(eps)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        mean = x.mean(dim=(2, 3), keepdim=True)
        centred = x - mean
        return centred / torch.sqrt(centred.pow(2).mean(dim=(2, 3), keepdim=True) + self.eps)


class TactileBranch(nn.Module):
    """The paper's lightweight CNN; the block order (conv, ReLU, max-pool, BN) is as written there.

    ``norm="frame"`` prepends :class:`FrameStandardize` (an option, not the paper; see the module docstring)."""

    def __init__(self, channels: Sequence[int] = (16, 32, 64), out_dim: int = 128, in_channels: int = 3,
                 norm: str = "none") -> None:
        super().__init__()
        if norm not in TACTILE_NORMS:
            raise ValueError(f"model.tactile_norm={norm!r} must be one of {list(TACTILE_NORMS)}")
        self.input_norm = FrameStandardize() if norm == "frame" else nn.Identity()
        layers: list[nn.Module] = []
        c_in = in_channels
        for c in channels:
            layers += [nn.Conv2d(c_in, c, 3, padding=1), nn.ReLU(inplace=True), nn.MaxPool2d(2), nn.BatchNorm2d(c)]
            c_in = c
        self.features = nn.Sequential(*layers)
        self.pool = nn.AdaptiveAvgPool2d(1)
        self.proj = nn.Linear(c_in, out_dim)
        self.out_dim = out_dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.proj(self.pool(self.features(self.input_norm(x))).flatten(1))


def classifier_head(in_dim: int, hidden: Sequence[int], dropout: Sequence[float], num_classes: int) -> nn.Sequential:
    if len(hidden) != len(dropout):
        raise ValueError(f"model.hidden {list(hidden)} and model.dropout {list(dropout)} must have the same length")
    layers: list[nn.Module] = []
    d = in_dim
    for h, p in zip(hidden, dropout, strict=True):
        layers += [nn.Linear(d, h), nn.ReLU(inplace=True), nn.Dropout(p)]
        d = h
    layers.append(nn.Linear(d, num_classes))
    return nn.Sequential(*layers)


class MaterialFusionNet(nn.Module):
    def __init__(
        self,
        variant: str = "fused",
        num_classes: int = 5,
        backbone: str = "resnet18",
        weights: str | None = None,
        visual_dim: int = 512,
        tactile_dim: int = 128,
        tactile_channels: Sequence[int] = (16, 32, 64),
        hidden: Sequence[int] = (256, 128),
        dropout: Sequence[float] = (0.5, 0.3),
        tactile_norm: str = "none",
        visual_init: Mapping[str, torch.Tensor] | None = None,
        tactile_init: Mapping[str, torch.Tensor] | None = None,
        freeze_init: bool = False,
    ) -> None:
        super().__init__()
        if variant not in VARIANTS:
            raise ValueError(f"model.variant={variant!r} must be one of {list(VARIANTS)}")
        self.variant = variant
        self.visual = VisualBranch(backbone, weights, visual_dim) if has_branch(variant, "visual") else None
        self.tactile = (TactileBranch(tactile_channels, tactile_dim, norm=tactile_norm)
                        if has_branch(variant, "tactile") else None)
        in_dim = (visual_dim if self.visual else 0) + (tactile_dim if self.tactile else 0)
        self.head = classifier_head(in_dim, hidden, dropout, num_classes)
        self.in_dim = in_dim
        self.frozen: list[str] = []
        for part, weights in (("visual", visual_init), ("tactile", tactile_init)):
            if weights:  # None or an empty value: random init, as before
                self._init_branch(part, weights, freeze_init)

    def _init_branch(self, part: str, weights: Mapping[str, torch.Tensor], freeze: bool) -> None:
        """Start one branch from trained weights (staged fusion); ``freeze`` trains the head only.

        Late fusion of two randomly initialised branches lets the branch that learns slower (the visual
        one without ImageNet weights) add noise to the head; starting from the single-modality runs and
        training only the head makes the fused model a learned combination of them. The weights are the
        branch's own state dict: :func:`training.checkpoint_io.load_branch_inits` reads them from the
        checkpoints that ``model.visual_init`` / ``model.tactile_init`` name, so this constructor never
        reads a file.
        """
        branch = getattr(self, part)
        if branch is None:
            raise ValueError(f"model.{part}_init: the {self.variant} variant has no {part} branch")
        if not isinstance(weights, Mapping):
            raise TypeError(f"model.{part}_init: expected the branch's state dict, got {type(weights).__name__} "
                            "(a checkpoint path is read by training.checkpoint_io.load_branch_inits)")
        branch.load_state_dict(dict(weights))
        if freeze:
            branch.requires_grad_(False)
            self.frozen.append(part)

    def train(self, mode: bool = True) -> MaterialFusionNet:
        super().train(mode)
        for part in self.frozen:  # a frozen branch keeps its batch-norm statistics too
            getattr(self, part).eval()
        return self

    def tactile_features(self, tactile: torch.Tensor, has_tactile: torch.Tensor | None) -> torch.Tensor:
        assert self.tactile is not None
        if has_tactile is None:
            return self.tactile(tactile)
        keep = has_tactile.reshape(-1, 1).to(tactile.dtype)
        if self.training:
            # Run the CNN on real frames only so placeholder frames do not bias batch-norm statistics;
            # in eval mode BN is per-sample, so computing all rows and masking gives the same numbers
            # and stays a static graph for ONNX.
            idx = torch.nonzero(keep[:, 0] > 0.5).flatten()
            out = tactile.new_zeros(tactile.shape[0], self.tactile.out_dim)
            if idx.numel() > 0:
                out = out.index_copy(0, idx, self.tactile(tactile.index_select(0, idx)))
            return out
        return self.tactile(tactile) * keep

    def forward(
        self,
        visual: torch.Tensor | None = None,
        tactile: torch.Tensor | None = None,
        has_tactile: torch.Tensor | None = None,
    ) -> torch.Tensor:
        feats: list[torch.Tensor] = []
        if self.visual is not None:
            if visual is None:
                raise ValueError(f"{self.variant} material model needs the visual input")
            feats.append(self.visual(visual))
        if self.tactile is not None:
            if tactile is None:
                raise ValueError(f"{self.variant} material model needs the tactile input")
            # Only the fused model can do without tactile; a tactile-only model always has it.
            feats.append(self.tactile_features(tactile, has_tactile if self.visual is not None else None))
        return self.head(torch.cat(feats, dim=1) if len(feats) > 1 else feats[0])


@register_model("material_fusion")
def material_fusion(**kwargs: object) -> MaterialFusionNet:
    return MaterialFusionNet(**kwargs)  # type: ignore[arg-type]
