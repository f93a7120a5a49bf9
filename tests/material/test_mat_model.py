"""Shapes and structure of the branches and the fused head (paper IV.C), and the missing-tactile path."""
from __future__ import annotations

from pathlib import Path

import pytest
import torch
from torch import nn

from training.checkpoint_io import load_branch_inits
from training.models import build_model
from training.models.material_fusion import MaterialFusionNet, TactileBranch, VisualBranch


@pytest.fixture(scope="module")
def fused() -> MaterialFusionNet:
    torch.manual_seed(0)
    return build_model({"name": "material_fusion", "variant": "fused"})


def test_visual_branch_is_resnet18_with_512_projection() -> None:
    vb = VisualBranch()
    assert type(vb.body).__name__ == "ResNet" and vb.body.num_features == 512
    assert isinstance(vb.proj, nn.Linear) and (vb.proj.in_features, vb.proj.out_features) == (512, 512)
    assert vb(torch.randn(2, 3, 224, 224)).shape == (2, 512)


def test_tactile_branch_blocks_and_shape() -> None:
    tb = TactileBranch()
    kinds = [type(m).__name__ for m in tb.features]
    assert kinds == ["Conv2d", "ReLU", "MaxPool2d", "BatchNorm2d"] * 3
    convs = [m for m in tb.features if isinstance(m, nn.Conv2d)]
    assert [(c.in_channels, c.out_channels, c.kernel_size) for c in convs] == [
        (3, 16, (3, 3)), (16, 32, (3, 3)), (32, 64, (3, 3))]
    assert isinstance(tb.pool, nn.AdaptiveAvgPool2d) and (tb.proj.in_features, tb.proj.out_features) == (64, 128)
    assert tb(torch.randn(2, 3, 128, 128)).shape == (2, 128)


def test_fused_head_640_256_128_5(fused: MaterialFusionNet) -> None:
    lin = [m for m in fused.head if isinstance(m, nn.Linear)]
    assert [(m.in_features, m.out_features) for m in lin] == [(640, 256), (256, 128), (128, 5)]
    assert [m.p for m in fused.head if isinstance(m, nn.Dropout)] == [0.5, 0.3]
    assert sum(isinstance(m, nn.ReLU) for m in fused.head) == 2
    out = fused(torch.randn(3, 3, 224, 224), torch.randn(3, 3, 128, 128), torch.ones(3))
    assert out.shape == (3, 5)


@pytest.mark.parametrize(("variant", "in_dim"), [("visual", 512), ("tactile", 128)])
def test_ablation_variants_share_the_head(variant: str, in_dim: int) -> None:
    net = build_model({"name": "material_fusion", "variant": variant})
    assert net.in_dim == in_dim
    assert (net.visual is None) == (variant == "tactile") and (net.tactile is None) == (variant == "visual")
    assert net(torch.randn(2, 3, 64, 64), torch.randn(2, 3, 32, 32)).shape == (2, 5)


def test_missing_tactile_is_ignored_in_eval(fused: MaterialFusionNet) -> None:
    fused.eval()
    v = torch.randn(4, 3, 64, 64)
    has = torch.tensor([1.0, 0.0, 1.0, 0.0])
    with torch.no_grad():
        a = fused(v, torch.randn(4, 3, 32, 32), has)
        b = fused(v, torch.randn(4, 3, 32, 32), has)
    assert torch.allclose(a[1::2], b[1::2]) and not torch.allclose(a[0::2], b[0::2])


def test_missing_tactile_keeps_batchnorm_stats_in_training() -> None:
    torch.manual_seed(1)
    net = MaterialFusionNet("fused").train()
    bn = net.tactile.features[3]
    before = bn.running_mean.clone()
    net(torch.randn(2, 3, 64, 64), torch.randn(2, 3, 32, 32), torch.zeros(2))  # no real frame in the batch
    assert torch.equal(before, bn.running_mean)
    net(torch.randn(2, 3, 64, 64), torch.randn(2, 3, 32, 32), torch.tensor([1.0, 0.0]))
    assert not torch.equal(before, bn.running_mean)


def test_bad_model_config_one_line(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"model.variant='both' must be one of") as e:
        build_model({"name": "material_fusion", "variant": "both"})
    assert "\n" not in str(e.value)
    with pytest.raises(FileNotFoundError, match="model.weights: no such file"):
        build_model({"name": "material_fusion", "weights": str(tmp_path / "nope.pth")})
    with pytest.raises(ValueError, match="same length"):
        build_model({"name": "material_fusion", "hidden": [256], "dropout": [0.5, 0.3]})
    with pytest.raises(ValueError, match="needs the tactile input"):
        build_model({"name": "material_fusion"})(torch.randn(2, 3, 32, 32))


def test_weights_from_a_user_path(tmp_path: Path) -> None:
    """A local ImageNet file (torchvision/timm keys, 1000-class fc included) loads into the visual branch."""
    import timm
    from safetensors.torch import save_file

    torch.manual_seed(2)
    src = timm.create_model("resnet18", num_classes=1000)
    path = tmp_path / "resnet18.safetensors"
    save_file(src.state_dict(), str(path))
    net = build_model({"name": "material_fusion", "variant": "visual", "weights": str(path)})
    assert torch.equal(net.visual.body.conv1.weight, src.conv1.weight)
    assert torch.equal(net.visual.body.layer4[1].bn2.running_var, src.layer4[1].bn2.running_var)


def test_staged_fusion_loads_and_freezes_branches(tmp_path: Path) -> None:
    torch.manual_seed(0)
    tac = MaterialFusionNet(variant="tactile")
    path = tmp_path / "tactile.ckpt"
    torch.save({"state_dict": {f"net.{k}": v for k, v in tac.state_dict().items()}, "hyper_parameters": {}}, path)
    fused = build_model(load_branch_inits({"name": "material_fusion", "variant": "fused", "tactile_init": str(path),
                                           "freeze_init": True}))
    for k, v in tac.tactile.state_dict().items():
        assert torch.equal(fused.tactile.state_dict()[k], v)
    assert not any(p.requires_grad for p in fused.tactile.parameters())
    assert all(p.requires_grad for p in fused.head.parameters())
    fused.train()
    assert not fused.tactile.training and fused.head.training  # frozen BN statistics stay fixed
    with pytest.raises(ValueError, match="visual_init: the tactile variant has no visual branch"):
        build_model(load_branch_inits({"name": "material_fusion", "variant": "tactile", "visual_init": str(path)}))
    with pytest.raises(ValueError, match="no visual branch weights"):
        load_branch_inits({"name": "material_fusion", "variant": "fused", "visual_init": str(path)})
    with pytest.raises(TypeError, match="load_branch_inits"):  # the constructor itself reads no file
        MaterialFusionNet(variant="fused", tactile_init=str(path))
