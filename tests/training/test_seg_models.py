from __future__ import annotations

import pytest
import torch

from training.models import build_model, list_models
from training.models.blocks import DeformConv

SWINS = ["swin_tiny_patch4_window7_224", "swin_small_patch4_window7_224", "swin_base_patch4_window7_224"]


@pytest.mark.parametrize("backbone", SWINS)
def test_transfragnet_shapes_each_swin_size(backbone: str) -> None:
    torch.manual_seed(0)
    net = build_model({"name": "transfragnet", "backbone": backbone, "img_size": 64, "fpn_dim": 32,
                       "decoder_dims": [16, 8]}).eval()
    with torch.no_grad():
        y = net(torch.randn(2, 3, 64, 64))
    assert y.shape == (2, 1, 64, 64)
    assert torch.isfinite(y).all()


@pytest.mark.parametrize("img_size", [64, 96])
def test_swin_resolution_is_configurable(img_size: int) -> None:
    net = build_model({"name": "transfragnet", "img_size": img_size, "fpn_dim": 16, "decoder_dims": [8, 8],
                       "backbone_kwargs": {"embed_dim": 16, "depths": [1, 1, 1, 1], "num_heads": [1, 1, 1, 1]}})
    with torch.no_grad():
        assert net.eval()(torch.randn(1, 3, img_size, img_size)).shape == (1, 1, img_size, img_size)


@pytest.mark.parametrize(
    "cfg",
    [
        {"name": "reference_fpn", "img_size": 64, "fpn_dim": 32},
        {"name": "plain_seg", "backbone": "efficientnet_b0", "img_size": 64},
        {"name": "plain_seg", "backbone": "mobilenetv3_large_100", "img_size": 64},
    ],
    ids=["reference_fpn", "efficientnet", "mobilenet"],
)
def test_baseline_shapes(cfg: dict) -> None:
    with torch.no_grad():
        assert build_model(cfg).eval()(torch.randn(2, 3, 64, 64)).shape == (2, 1, 64, 64)


def test_registry_rejects_unknown_name() -> None:
    assert {"transfragnet", "reference_fpn", "plain_seg"} <= set(list_models())
    with pytest.raises(ValueError, match="model.name='nope'"):
        build_model({"name": "nope"})


def test_grid_sample_deform_matches_torchvision() -> None:
    torch.manual_seed(0)
    layer = DeformConv(5, 7)
    torch.nn.init.normal_(layer.offset.weight, std=0.5)  # non-trivial offsets, some out of the image
    x = torch.randn(2, 5, 9, 11)
    ref = layer(x)
    layer.impl = "grid_sample"
    assert torch.allclose(ref, layer(x), atol=1e-5)


def test_backbone_weights_from_local_file(tmp_path) -> None:
    timm = pytest.importorskip("timm")
    from safetensors.torch import save_file

    kw = {"embed_dim": 16, "depths": [1, 1, 1, 1], "num_heads": [1, 1, 1, 1]}
    src = timm.create_model("swin_tiny_patch4_window7_224", img_size=64, **kw)
    path = tmp_path / "swin.safetensors"
    save_file({k: v.contiguous() for k, v in src.state_dict().items()}, str(path))
    net = build_model({"name": "transfragnet", "img_size": 64, "weights": str(path), "fpn_dim": 16,
                       "decoder_dims": [8, 8], "backbone_kwargs": kw})
    loaded = dict(net.encoder.body.named_parameters())["patch_embed.proj.weight"]
    assert torch.equal(loaded, src.patch_embed.proj.weight)


def test_missing_weights_file_names_the_field(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match="model.weights"):
        build_model({"name": "transfragnet", "img_size": 64, "weights": str(tmp_path / "none.safetensors")})
