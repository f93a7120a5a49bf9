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


TINY_SWIN = {"embed_dim": 16, "depths": [1, 1, 1, 1], "num_heads": [1, 1, 1, 1]}


@pytest.mark.parametrize("deform_at", ["coarse", "fine"])
def test_lean_and_literal_decoders_keep_the_papers_parts(deform_at: str) -> None:
    from training.models.blocks import Blur, DualPathUp, EdgeAttention, ReductionHead

    net = build_model({"name": "transfragnet", "img_size": 64, "fpn_dim": 16, "decoder_dims": [8, 8],
                       "deform_at": deform_at, "backbone_kwargs": TINY_SWIN}).eval()
    kinds = {type(m) for m in net.modules()}
    assert {DeformConv, Blur, DualPathUp, EdgeAttention, ReductionHead} <= kinds
    ups = [m for m in net.modules() if isinstance(m, DualPathUp)]
    assert len(ups) == 2 and all(u.deform_at == deform_at and u.gate.out_channels == 2 for u in ups)
    # The deformable conv runs before the x2 step ("coarse") or after it ("fine"): its input size says which.
    seen: list[int] = []
    hook = ups[0].deform.register_forward_hook(lambda m, i, o: seen.append(i[0].shape[-1]))
    with torch.no_grad():
        assert net(torch.randn(1, 3, 64, 64)).shape == (1, 1, 64, 64)
    hook.remove()
    assert seen == [16 if deform_at == "coarse" else 32]  # stride 4 of 64 px is 16; one x2 step is 32


def test_transfragnet_defaults_are_the_lean_decoder() -> None:
    net = build_model({"name": "transfragnet", "img_size": 64, "backbone_kwargs": TINY_SWIN})
    ups = [m for m in net.modules() if type(m).__name__ == "DualPathUp"]
    assert [u.deform_at for u in ups] == ["coarse", "coarse"]
    assert [u.reduce.out_channels for u in ups] == [32, 16]
    assert all(u.deform.impl == "grid_sample" for u in ups)


def test_bad_deform_at_names_the_field() -> None:
    with pytest.raises(ValueError, match="model.deform_at='middle'"):
        build_model({"name": "transfragnet", "img_size": 64, "deform_at": "middle", "backbone_kwargs": TINY_SWIN})
