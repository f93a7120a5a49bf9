"""Segmentation losses on logits. All take (N,1,H,W) logits and {0,1} targets of the same shape."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn


def tversky_from_probs(
    p: torch.Tensor, target: torch.Tensor, alpha: float = 0.7, beta: float = 0.3, smooth: float = 1.0
) -> torch.Tensor:
    """Paper eq.: L = 1 - TP / (TP + alpha*FN + beta*FP), per sample then averaged.

    ``smooth`` is added to numerator and denominator so an empty mask predicted empty costs 0
    instead of 0/0.
    """
    p, t = p.flatten(1), target.float().flatten(1)
    tp = (p * t).sum(1)
    fn = ((1 - p) * t).sum(1)
    fp = (p * (1 - t)).sum(1)
    return (1 - (tp + smooth) / (tp + alpha * fn + beta * fp + smooth)).mean()


class TverskyLoss(nn.Module):
    """Tversky loss; alpha weights false negatives, beta false positives (paper: 0.7 / 0.3)."""

    def __init__(self, alpha: float = 0.7, beta: float = 0.3, smooth: float = 1.0) -> None:
        super().__init__()
        self.alpha, self.beta, self.smooth = alpha, beta, smooth

    def forward(self, logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return tversky_from_probs(torch.sigmoid(logits), target, self.alpha, self.beta, self.smooth)


class DiceLoss(nn.Module):
    """Soft Dice, i.e. Tversky with alpha = beta = 0.5."""

    def __init__(self, smooth: float = 1.0) -> None:
        super().__init__()
        self.smooth = smooth

    def forward(self, logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return tversky_from_probs(torch.sigmoid(logits), target, 0.5, 0.5, self.smooth)


class BCELoss(nn.Module):
    """Binary cross-entropy on logits (numerically stable form)."""

    def __init__(self, pos_weight: float | None = None) -> None:
        super().__init__()
        self.pos_weight = pos_weight

    def forward(self, logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        pw = None if self.pos_weight is None else torch.tensor(self.pos_weight, device=logits.device)
        return F.binary_cross_entropy_with_logits(logits, target.float(), pos_weight=pw)


class BCEDiceLoss(nn.Module):
    """``bce_weight * BCE + dice_weight * Dice`` (also used by the tactile U-Net)."""

    def __init__(self, bce_weight: float = 1.0, dice_weight: float = 1.0, smooth: float = 1.0) -> None:
        super().__init__()
        self.bce, self.dice = BCELoss(), DiceLoss(smooth)
        self.wb, self.wd = bce_weight, dice_weight

    def forward(self, logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return self.wb * self.bce(logits, target) + self.wd * self.dice(logits, target)


_LOSSES: dict[str, type[nn.Module]] = {
    "tversky": TverskyLoss,
    "bce": BCELoss,
    "dice": DiceLoss,
    "bce_dice": BCEDiceLoss,
}


def build_loss(cfg: Mapping[str, Any]) -> nn.Module:
    """Build a loss from ``{"name": n, n: {kwargs}, other_loss: {...}}`` (or flat ``{"name", **kwargs}``)."""
    cfg = dict(cfg)
    name = cfg.get("name")
    if name not in _LOSSES:
        raise ValueError(f"loss.name={name!r} is not one of {sorted(_LOSSES)}")
    if any(k in _LOSSES for k in cfg):
        kwargs = dict(cfg.get(name) or {})
    else:
        kwargs = {k: v for k, v in cfg.items() if k != "name"}
    return _LOSSES[name](**kwargs)
