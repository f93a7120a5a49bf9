"""Decoder building blocks shared by the architectures."""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.ops import deform_conv2d


def conv_bn_act(cin: int, cout: int, k: int = 3) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, k, padding=k // 2, bias=False), nn.BatchNorm2d(cout), nn.ReLU(True))


class FPN(nn.Module):
    """Top-down feature pyramid; all levels are summed at the finest stride (4) into one map."""

    def __init__(self, in_channels: list[int], dim: int) -> None:
        super().__init__()
        self.lateral = nn.ModuleList(nn.Conv2d(c, dim, 1) for c in in_channels)
        self.smooth = nn.ModuleList(conv_bn_act(dim, dim) for _ in in_channels)
        self.merge = conv_bn_act(dim, dim)

    def forward(self, feats: list[torch.Tensor]) -> torch.Tensor:
        lat = [l(f) for l, f in zip(self.lateral, feats, strict=True)]
        for i in range(len(lat) - 2, -1, -1):
            lat[i] = lat[i] + F.interpolate(lat[i + 1], size=lat[i].shape[-2:], mode="nearest")
        outs = [s(x) for s, x in zip(self.smooth, lat, strict=True)]
        size = outs[0].shape[-2:]
        fused = sum(F.interpolate(o, size=size, mode="bilinear", align_corners=False) for o in outs[1:])
        return self.merge(outs[0] + fused)


class Blur(nn.Module):
    """Fixed depthwise binomial [1 2 1]^2/16 low-pass (anti-aliasing, Zhang 2019 style)."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        k = torch.tensor([1.0, 2.0, 1.0])
        k2 = (k[:, None] * k[None, :]) / 16.0
        self.register_buffer("kernel", k2.expand(channels, 1, 3, 3).clone(), persistent=False)
        self.channels = channels

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.conv2d(F.pad(x, (1, 1, 1, 1), mode="replicate"), self.kernel, groups=self.channels)


def deform_conv2d_grid_sample(
    x: torch.Tensor,
    offset: torch.Tensor,
    weight: torch.Tensor,
    bias: torch.Tensor | None,
    mask: torch.Tensor | None,
) -> torch.Tensor:
    """3x3/stride 1/pad k//2 deformable conv written with grid_sample.

    Same maths as torchvision's deform_conv2d (offset layout [dy0, dx0, dy1, dx1, ...], bilinear
    sampling, zeros outside), for runtimes without an ONNX DeformConv kernel.
    """
    n, c, h, w = x.shape
    cout, _, kh, kw = weight.shape
    kk = kh * kw
    ys = torch.arange(h, dtype=x.dtype, device=x.device)
    xs = torch.arange(w, dtype=x.dtype, device=x.device)
    ky = torch.arange(kh, dtype=x.dtype, device=x.device) - (kh // 2)
    kx = torch.arange(kw, dtype=x.dtype, device=x.device) - (kw // 2)
    base_y = (ky[:, None].expand(kh, kw).reshape(kk, 1, 1) + ys[None, :, None]).expand(kk, h, w)
    base_x = (kx[None, :].expand(kh, kw).reshape(kk, 1, 1) + xs[None, None, :]).expand(kk, h, w)
    off = offset.view(n, kk, 2, h, w)
    py = base_y[None] + off[:, :, 0]
    px = base_x[None] + off[:, :, 1]
    # align_corners=True maps index i to exactly -1 + 2i/(size-1); zeros padding matches torchvision.
    gy = 2.0 * py / max(h - 1, 1) - 1.0
    gx = 2.0 * px / max(w - 1, 1) - 1.0
    grid = torch.stack((gx, gy), dim=-1).reshape(n, kk * h, w, 2)
    sampled = F.grid_sample(x, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
    sampled = sampled.view(n, c, kk, h, w)
    if mask is not None:
        sampled = sampled * mask.view(n, 1, kk, h, w)
    out = F.conv2d(sampled.reshape(n, c * kk, h, w), weight.reshape(cout, c * kk, 1, 1), bias)
    return out


class DeformConv(nn.Module):
    """Modulated 3x3 deformable conv whose offsets and mask are predicted from its input.

    ``impl='torchvision'`` uses torchvision.ops.deform_conv2d (exports to ONNX DeformConv, opset 19);
    ``impl='grid_sample'`` is the numerically equivalent fallback for runtimes without DeformConv.
    """

    def __init__(self, cin: int, cout: int, impl: str = "torchvision") -> None:
        super().__init__()
        if impl not in ("torchvision", "grid_sample"):
            raise ValueError(f"model.deform_impl={impl!r} must be 'torchvision' or 'grid_sample'")
        self.impl = impl
        self.weight = nn.Parameter(torch.empty(cout, cin, 3, 3))
        self.bias = nn.Parameter(torch.zeros(cout))
        nn.init.kaiming_uniform_(self.weight, a=1.0)
        self.offset = nn.Conv2d(cin, 3 * 9, 3, padding=1)
        # Zero init: the layer starts as a plain conv and learns to bend its grid only where it helps.
        nn.init.zeros_(self.offset.weight)
        nn.init.zeros_(self.offset.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        om = self.offset(x)
        offset, mask = om[:, :18], torch.sigmoid(om[:, 18:])
        if self.impl == "grid_sample":
            return deform_conv2d_grid_sample(x, offset, self.weight, self.bias, mask)
        return deform_conv2d(x, offset, self.weight, self.bias, padding=(1, 1), mask=mask)


DEFORM_AT = ("fine", "coarse")  # where DualPathUp's deformable conv runs: after or before its x2 step


class DualPathUp(nn.Module):
    """One x2 decoder stage: deformable transposed-conv path + anti-aliased path, learned fusion.

    The fusion is a per-pixel softmax over the two paths, so the net can prefer the geometry-adaptive
    path on jagged contours and the smooth path on thin straight edges.
    """

    def __init__(self, cin: int, cout: int, deform_impl: str = "torchvision", deform_at: str = "fine") -> None:
        super().__init__()
        if deform_at not in DEFORM_AT:
            raise ValueError(f"model.deform_at={deform_at!r} must be one of {list(DEFORM_AT)}")
        self.deform_at = deform_at
        # Channels are reduced at the coarse resolution first: every op after it runs at 4x the pixels.
        self.reduce = nn.Conv2d(cin, cout, 1)
        self.tconv = nn.ConvTranspose2d(cout, cout, 2, stride=2)
        self.deform = DeformConv(cout, cout, impl=deform_impl)
        self.blur_in = Blur(cout)
        self.aa_conv = nn.Conv2d(cout, cout, 3, padding=1)
        self.blur_out = Blur(cout)
        self.gate = nn.Conv2d(2 * cout, 2, 1)
        self.norm = nn.BatchNorm2d(cout)
        self.act = nn.ReLU(True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.reduce(x)
        # "coarse": the grid bends before the x2 step, on a quarter of the pixels; the transposed conv then
        # carries the adapted features up. On CPU the deformable sampling (and above all its backward)
        # dominates the step, and it costs per output pixel.
        d = self.tconv(self.deform(x)) if self.deform_at == "coarse" else self.deform(self.tconv(x))
        a = F.interpolate(self.blur_in(x), scale_factor=2.0, mode="bilinear", align_corners=False)
        a = self.blur_out(self.aa_conv(a))
        w = torch.softmax(self.gate(torch.cat((d, a), dim=1)), dim=1)
        return self.act(self.norm(w[:, :1] * d + w[:, 1:] * a))


class EdgeAttention(nn.Module):
    """Attention-based edge sharpening.

    A fixed Sobel magnitude of the channel-mean feature gives an edge cue; it and the features produce
    a spatial attention map, and an SE-style channel attention reweights channels. The residual form
    ``x + x * attn`` sharpens boundaries without suppressing the interior.
    """

    def __init__(self, channels: int, reduction: int = 4) -> None:
        super().__init__()
        sx = torch.tensor([[-1.0, 0.0, 1.0], [-2.0, 0.0, 2.0], [-1.0, 0.0, 1.0]])
        self.register_buffer("sobel", torch.stack((sx, sx.t()))[:, None], persistent=False)
        self.spatial = nn.Sequential(
            nn.Conv2d(channels + 1, channels // 2, 3, padding=1), nn.ReLU(True), nn.Conv2d(channels // 2, 1, 1)
        )
        hidden = max(channels // reduction, 4)
        self.channel = nn.Sequential(
            nn.AdaptiveAvgPool2d(1), nn.Conv2d(channels, hidden, 1), nn.ReLU(True), nn.Conv2d(hidden, channels, 1)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        g = F.conv2d(F.pad(x.mean(1, keepdim=True), (1, 1, 1, 1), mode="replicate"), self.sobel)
        edge = torch.sqrt(g.pow(2).sum(1, keepdim=True) + 1e-6)
        attn = torch.sigmoid(self.spatial(torch.cat((x, edge), dim=1))) * torch.sigmoid(self.channel(x))
        return x + x * attn


class ReductionHead(nn.Module):
    """Progressive channel reduction (c -> c/2 -> c/4) to a single logit map."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        c2, c4 = max(channels // 2, 4), max(channels // 4, 4)
        self.body = nn.Sequential(conv_bn_act(channels, c2), conv_bn_act(c2, c4), nn.Conv2d(c4, 1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.body(x)


class PlainDecoder(nn.Module):
    """U-Net-like plain decoder (bilinear up + conv) used by the CNN baselines."""

    def __init__(self, in_channels: list[int], dim: int) -> None:
        super().__init__()
        self.proj = nn.ModuleList(nn.Conv2d(c, dim, 1) for c in in_channels)
        self.fuse = nn.ModuleList(conv_bn_act(dim, dim) for _ in in_channels[:-1])

    def forward(self, feats: list[torch.Tensor]) -> torch.Tensor:
        x = self.proj[-1](feats[-1])
        for i in range(len(feats) - 2, -1, -1):
            skip = self.proj[i](feats[i])
            x = self.fuse[i](skip + F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False))
        return x
