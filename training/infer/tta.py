"""Test-time augmentation: flips, zoom scales and small rotations, averaged in probability space.

Swin has a fixed input size, so scales are zooms about the image centre (the input is warped, the
prediction warped back). Pixels a warp leaves without a prediction get zero weight in the average.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import torch
import torch.nn.functional as F


def _affine(n: int, scale: float, deg: float, device: torch.device) -> torch.Tensor:
    # affine_grid maps output coords to input coords; this theta zooms by `scale` and rotates by `deg`.
    a = math.radians(deg)
    c, s = math.cos(a) / scale, math.sin(a) / scale
    theta = torch.tensor([[c, -s, 0.0], [s, c, 0.0]], dtype=torch.float32, device=device)
    return theta.expand(n, 2, 3)


def _inverse(theta: torch.Tensor) -> torch.Tensor:
    full = torch.cat((theta, torch.tensor([[[0.0, 0.0, 1.0]]], device=theta.device).expand(len(theta), 1, 3)), 1)
    return torch.linalg.inv(full)[:, :2]


def _warp(x: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
    grid = F.affine_grid(theta, list(x.shape), align_corners=False)
    return F.grid_sample(x, grid, mode="bilinear", padding_mode="zeros", align_corners=False)


@torch.no_grad()
def tta_predict(
    predict_logits: Callable[[torch.Tensor], torch.Tensor],
    x: torch.Tensor,
    flips: Sequence[str] = ("h", "v"),
    scales: Sequence[float] = (0.85, 1.15),
    rotations: Sequence[float] = (-10.0, 10.0),
) -> torch.Tensor:
    """Mean probability (N,1,H,W) over identity, each flip, each scale and each rotation."""
    n = x.shape[0]
    probs = [torch.sigmoid(predict_logits(x))]
    weights = [torch.ones_like(probs[0])]
    for f in flips:
        dims = {"h": [-1], "v": [-2]}[f]
        probs.append(torch.sigmoid(predict_logits(torch.flip(x, dims))).flip(dims))
        weights.append(torch.ones_like(probs[0]))
    for scale, deg in [(s, 0.0) for s in scales] + [(1.0, d) for d in rotations]:
        theta = _affine(n, scale, deg, x.device)
        p = torch.sigmoid(predict_logits(_warp(x, theta)))
        inv = _inverse(theta)
        probs.append(_warp(p, inv))
        weights.append(_warp(torch.ones_like(p), inv))
    num = torch.stack([p * w for p, w in zip(probs, weights, strict=True)]).sum(0)
    den = torch.stack(weights).sum(0).clamp(min=1e-6)
    return num / den
