from __future__ import annotations

import pytest
import torch

from training.losses import BCEDiceLoss, build_loss
from training.models import build_model, list_models
from training.models.tactile_unet import TactileUNet


def test_registered_with_paper_topology() -> None:
    assert "tactile_unet" in list_models()
    net = build_model({"name": "tactile_unet"})
    assert isinstance(net, TactileUNet) and net.in_channels == 6
    assert net.channels == [64, 128, 256, 512]
    convs = [m for m in net.encoder.modules() if isinstance(m, torch.nn.Conv2d)]
    assert len(convs) == 8 and all(c.kernel_size == (3, 3) for c in convs)  # four blocks of two 3x3 convs
    assert net.bottleneck[0].out_channels == 1024
    ups = [m for m in net.up if isinstance(m, torch.nn.ConvTranspose2d)]
    assert [u.out_channels for u in ups] == [512, 256, 128, 64]  # mirrored decoder
    assert net.head.out_channels == 1
    assert 30e6 < sum(p.numel() for p in net.parameters()) < 32e6  # the classic ~31M-parameter U-Net


@pytest.mark.parametrize(("use_diff", "hw"), [(True, (240, 320)), (False, (50, 70))])
def test_shapes_any_size(use_diff: bool, hw: tuple[int, int]) -> None:
    net = build_model({"name": "tactile_unet", "use_difference": use_diff, "width_mult": 0.0625}).eval()
    c = 6 if use_diff else 3
    with torch.no_grad():
        out = net(torch.randn(2, c, *hw))
    assert out.shape == (2, 1, *hw)  # padded to a multiple of 16 inside, cropped back
    with pytest.raises(RuntimeError):
        net(torch.randn(1, 9 - c, *hw))  # the wrong channel count is not silently accepted


def test_width_multiplier_and_loss() -> None:
    assert build_model({"name": "tactile_unet", "width_mult": 0.25}).channels == [16, 32, 64, 128]
    with pytest.raises(ValueError, match="width_mult"):
        build_model({"name": "tactile_unet", "width_mult": 0})
    loss = build_loss({"name": "bce_dice", "bce_dice": {"bce_weight": 1.0, "dice_weight": 1.0}})
    assert isinstance(loss, BCEDiceLoss)
    y = torch.zeros(1, 1, 8, 8)
    y[..., 2:6, 2:6] = 1
    assert float(loss(torch.where(y > 0, 20.0, -20.0), y)) < 1e-3
