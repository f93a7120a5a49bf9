"""Tiny random-init models, exported to ONNX in a tmp dir, and raw frames for the parity tests.

The legacy (TorchScript) exporter keeps each export to seconds; the contract does not depend on the
exporter, and tests/training and tests/tactile_unet cover the dynamo path.
"""
from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import cv2
import numpy as np
import pytest

SEG_MEAN, SEG_STD = (0.30, 0.40, 0.50), (0.20, 0.25, 0.30)  # not ImageNet's: the rig must read them
VIS_MEAN, VIS_STD = (0.45, 0.40, 0.35), (0.25, 0.20, 0.22)
TAC_MEAN, TAC_STD = (0.55, 0.50, 0.45), (0.40, 0.45, 0.50)
CROP_MARGIN = 0.25
FRAME_HW = (72, 96)  # camera frame: not square, not the network's size
TACTILE_HW = (48, 64)


def _spread_head(net: Any, x: np.ndarray) -> None:
    """Rescale the head so a random net's logits on ``x`` have median 0 and spread 4: masks that are
    neither empty nor full, with few pixels near the threshold (parity on all-0.5 maps proves little)."""
    import torch

    net.eval()
    with torch.no_grad():
        z = net(torch.from_numpy(x))
        gain = 4.0 / float(z.std().clamp(min=1e-8))
        net.head.weight.mul_(gain)
        net.head.bias.mul_(gain).sub_(float(z.median()) * gain)


def save_ckpt(module: Any, path: Path) -> Path:
    import torch

    torch.save({"state_dict": module.state_dict(), "hyper_parameters": dict(module.hparams)}, path)
    return path


@pytest.fixture(scope="session")
def consts() -> SimpleNamespace:
    """The fixtures' contract values (tests cannot import a conftest under --import-mode=importlib)."""
    return SimpleNamespace(seg_mean=SEG_MEAN, seg_std=SEG_STD, vis_mean=VIS_MEAN, vis_std=VIS_STD,
                           tac_mean=TAC_MEAN, tac_std=TAC_STD, crop_margin=CROP_MARGIN, frame_hw=FRAME_HW,
                           tactile_hw=TACTILE_HW)


@pytest.fixture(scope="session")
def frame() -> np.ndarray:
    """A raw RGB camera frame: smooth shading plus noise, and a bright fragment."""
    rng = np.random.default_rng(14)
    h, w = FRAME_HW
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.stack([60 + 80 * xx / w, 50 + 90 * yy / h, 70 + 40 * (xx + yy) / (h + w)], -1)
    img = img + rng.normal(0, 12, img.shape)
    img[20:50, 30:75] += 80
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.fixture(scope="session")
def fragment_mask() -> np.ndarray:
    m = np.zeros(FRAME_HW, np.uint8)
    cv2.fillPoly(m, [np.array([[30, 22], [74, 20], [70, 49], [36, 47]], np.int32)], 1)
    return m.astype(bool)


@pytest.fixture(scope="session")
def tactile_pair() -> tuple[np.ndarray, np.ndarray]:
    """(GelSight frame with a press, its no-contact background)."""
    rng = np.random.default_rng(15)
    h, w = TACTILE_HW
    bg = np.clip(150 + rng.normal(0, 6, (h, w, 3)), 0, 255).astype(np.uint8)
    yy, xx = np.mgrid[0:h, 0:w]
    press = 60.0 * np.exp(-(((xx - 36) / 9.0) ** 2 + ((yy - 22) / 7.0) ** 2))
    fr = np.clip(bg.astype(np.float64) + press[..., None] * np.array([1.0, 0.6, -0.4]), 0, 255).astype(np.uint8)
    return fr, bg


@pytest.fixture(scope="session")
def seg_export(tmp_path_factory: pytest.TempPathFactory, frame: np.ndarray) -> tuple[Path, Path]:
    """(checkpoint, model.onnx) of a random-init 3-channel U-Net trained as a segmenter would be."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("onnxruntime")
    from training.export import export
    from training.lit.segmentation import SegmentationModule

    torch.manual_seed(0)
    d = tmp_path_factory.mktemp("seg")
    mod = SegmentationModule({"name": "tactile_unet", "width_mult": 0.0625, "use_difference": False,
                              "weights": None}, {"name": "tversky"}, {"name": "adam", "lr": 1e-4},
                             postprocess={"threshold": 0.5, "min_fragment_area": 10},
                             data_meta={"img_size": 32, "mean": list(SEG_MEAN), "std": list(SEG_STD)}, seed=1)
    from core.contracts import SegmenterContract

    _spread_head(mod.net, SegmenterContract((32, 32), SEG_MEAN, SEG_STD).preprocess(frame))
    ckpt = save_ckpt(mod, d / "seg.ckpt")
    meta = export(ckpt, d / "exp", opset=17, exporter="legacy")
    assert meta["parity"]["passed"], meta["parity"]
    return ckpt, d / "exp" / "model.onnx"


@pytest.fixture(scope="session")
def material_export(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(checkpoint, model.onnx) of a random-init fused material classifier with a 0.25 crop margin."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("onnxruntime")
    from training.export_material import export_material
    from training.lit.material import MaterialModule

    torch.manual_seed(0)
    d = tmp_path_factory.mktemp("mat")
    mod = MaterialModule({"name": "material_fusion", "variant": "fused"}, {"name": "adam"},
                         data_meta={"visual_size": 32, "tactile_size": 24, "crop_margin": CROP_MARGIN,
                                    "mask_background": False, "visual_mean": list(VIS_MEAN),
                                    "visual_std": list(VIS_STD), "tactile_mean": list(TAC_MEAN),
                                    "tactile_std": list(TAC_STD)}, seed=2)
    ckpt = save_ckpt(mod, d / "mat.ckpt")
    meta = export_material(ckpt, d / "exp", exporter="legacy")
    assert meta["parity"]["passed"], meta["parity"]
    return ckpt, d / "exp" / "model.onnx"


@pytest.fixture(scope="session")
def contact_export(tmp_path_factory: pytest.TempPathFactory,
                   tactile_pair: tuple[np.ndarray, np.ndarray]) -> tuple[Path, Path]:
    """(checkpoint, model.onnx) of a random-init contact U-Net (frame + difference, 6 channels)."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("onnxruntime")
    from core.contracts.contact import INPUT_SCALE, default_mean_std
    from training.export import export
    from training.lit.tactile import TactileSegmentationModule

    torch.manual_seed(0)
    d = tmp_path_factory.mktemp("contact")
    mean, std = default_mean_std(True)
    dm = {"format": "transfrag-tactile-contact/1", "input_size_hw": [24, 32], "frame_size_hw": list(TACTILE_HW),
          "in_channels": 6, "use_difference": True, "mean": list(mean), "std": list(std), "channel_order": "RGB",
          "export_meta": {"frame_size_hw": list(TACTILE_HW), "use_difference": True, "in_channels": 6,
                          "input_scale": INPUT_SCALE}}
    mod = TactileSegmentationModule({"name": "tactile_unet", "width_mult": 0.0625, "use_difference": True,
                                     "weights": None}, {"name": "bce_dice"}, {"name": "adam", "lr": 1e-3},
                                    threshold=0.4, postprocess={"threshold": 0.4}, data_meta=dm, seed=3)
    from core.contracts import ContactContract

    _spread_head(mod.net, ContactContract((24, 32), True, mean, std).preprocess(*tactile_pair))
    ckpt = save_ckpt(mod, d / "contact.ckpt")
    meta = export(ckpt, d / "exp", opset=17, exporter="legacy")
    assert meta["parity"]["passed"], meta["parity"]
    return ckpt, d / "exp" / "model.onnx"
