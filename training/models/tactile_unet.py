"""Contact-segmentation U-Net for GelSight Mini frames (paper IV.B, fig. 10).

Encoder: four blocks of two 3x3 conv (+BN, ReLU) each followed by 2x2 max-pooling, channels 64, 128,
256, 512; a bottleneck block; a mirrored decoder of 2x2 transposed convolutions and skip connections;
one logit map. ``width_mult`` scales every width (0.25 for CPU smoke runs and tests).

Input: the tactile frame (3 channels), optionally followed by frame minus background (3 more): a real
sensor always gives a no-contact reference, and the difference removes the per-unit illumination
pattern that would otherwise have to be learned. Any H, W works: the input is padded to a multiple of
16 (edge replication, like the gel continuing) and the logits cropped back.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from training.models import register_model

PAPER_CHANNELS = (64, 128, 256, 512)


class DoubleConv(nn.Sequential):
    """Two 3x3 conv + BN + ReLU; bias-free because BN adds its own shift."""

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__(
            nn.Conv2d(c_in, c_out, 3, padding=1, bias=False),
            nn.BatchNorm2d(c_out),
            nn.ReLU(inplace=True),
            nn.Conv2d(c_out, c_out, 3, padding=1, bias=False),
            nn.BatchNorm2d(c_out),
            nn.ReLU(inplace=True),
        )


class TactileUNet(nn.Module):
    def __init__(self, in_channels: int, channels: Sequence[int] = PAPER_CHANNELS, bottleneck: bool = True) -> None:
        super().__init__()
        chans = [int(c) for c in channels]
        if not chans or min(chans) < 1:
            raise ValueError(f"tactile_unet: channels must be positive, got {list(channels)}")
        self.in_channels, self.channels = int(in_channels), chans
        self.stride = 2 ** len(chans)
        self.encoder = nn.ModuleList()
        prev = self.in_channels
        for c in chans:
            self.encoder.append(DoubleConv(prev, c))
            prev = c
        self.pool = nn.MaxPool2d(2)
        self.bottleneck: nn.Module = DoubleConv(prev, 2 * prev) if bottleneck else nn.Identity()
        prev = 2 * prev if bottleneck else prev
        self.up = nn.ModuleList()
        self.decoder = nn.ModuleList()
        for c in reversed(chans):
            self.up.append(nn.ConvTranspose2d(prev, c, 2, stride=2))
            self.decoder.append(DoubleConv(2 * c, c))
            prev = c
        self.head = nn.Conv2d(prev, 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        ph, pw = (-h) % self.stride, (-w) % self.stride
        if ph or pw:
            x = F.pad(x, (0, pw, 0, ph), mode="replicate")
        skips = []
        for block in self.encoder:
            x = block(x)
            skips.append(x)
            x = self.pool(x)
        x = self.bottleneck(x)
        for up, block, skip in zip(self.up, self.decoder, reversed(skips), strict=True):
            x = block(torch.cat([up(x), skip], dim=1))
        return self.head(x)[..., :h, :w]


def input_channels(use_difference: bool) -> int:
    """Frame RGB, plus frame - background RGB when ``use_difference``."""
    return 6 if use_difference else 3


@register_model("tactile_unet")
def tactile_unet(
    use_difference: bool = True,
    channels: Sequence[int] = PAPER_CHANNELS,
    width_mult: float = 1.0,
    bottleneck: bool = True,
    weights: str | None = None,
) -> TactileUNet:
    """The paper's U-Net; ``weights`` is an optional local safetensors state dict (null = random init)."""
    if width_mult <= 0:
        raise ValueError(f"tactile_unet: width_mult must be > 0, got {width_mult}")
    chans = [max(1, int(round(c * width_mult))) for c in channels]
    net = TactileUNet(input_channels(bool(use_difference)), chans, bool(bottleneck))
    if weights:
        from safetensors.torch import load_file

        path = Path(weights).expanduser()
        if not path.is_file():
            raise ValueError(f"model.weights={path}: no such file")
        net.load_state_dict(load_file(str(path)))
    return net
