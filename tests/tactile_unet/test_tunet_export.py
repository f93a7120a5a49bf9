from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.tactile_unet.conftest import FRAME_HW
from training.checkpoint_io import model_from_checkpoint
from training.datamodules.tactile import TactileDataModule, discover_tactile, load_tactile
from training.lit.tactile import TactileSegmentationModule

onnx = pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")


@pytest.fixture(scope="module")
def exported(sim_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Export of an untrained tiny U-Net checkpoint (parity does not need training)."""
    torch.manual_seed(0)
    dm = TactileDataModule(str(sim_root), input_size=(48, 64), frame_size=FRAME_HW, num_workers=0)
    dm.setup()
    mod = TactileSegmentationModule({"name": "tactile_unet", "width_mult": 0.0625, "use_difference": True,
                                     "weights": None}, {"name": "bce_dice"}, {"name": "adam", "lr": 1e-3},
                                    threshold=0.4, postprocess={"threshold": 0.4}, data_meta=dm.data_meta(), seed=9)
    ckpt = tmp_path_factory.mktemp("tck") / "tiny.ckpt"
    torch.save({"state_dict": mod.state_dict(), "hyper_parameters": dict(mod.hparams)}, ckpt)
    from training.export import export

    meta = export(ckpt, ckpt.parent / "exp")
    assert meta["parity"]["passed"], meta["parity"]
    return ckpt.parent / "exp"


def test_export_parity_and_metadata(exported: Path) -> None:
    side = json.loads((exported / "model.json").read_text())
    assert side["format"] == "transfrag-tactile-contact/1" and side["parity"]["batch"] == 2
    assert side["input_shape"] == ["batch", 6, 48, 64] and side["input_size_hw"] == [48, 64]
    assert side["frame_size_hw"] == list(FRAME_HW) and side["use_difference"] is True
    assert side["threshold"] == 0.4 and side["seed"] == 9 and len(side["mean"]) == len(side["std"]) == 6
    props = {p.key: p.value for p in onnx.load(str(exported / "model.onnx")).metadata_props}
    assert json.loads(props["input_size_hw"]) == [48, 64] and json.loads(props["use_difference"]) is True
    net, hp = model_from_checkpoint(exported / "model.safetensors")  # safetensors rebuilds the same net
    assert hp["seed"] == 9 and net(torch.zeros(1, 6, 48, 64)).shape == (1, 1, 48, 64)


def test_onnx_segmenter_without_torch(exported: Path, sim_root: Path) -> None:
    item = discover_tactile(sim_root)[0]
    code = (
        "import sys; sys.modules['torch'] = None; sys.modules['lightning'] = None\n"
        "import numpy as np, cv2\n"
        "from reassembly.tactile.learned_mask import OnnxContactSegmenter\n"
        f"seg = OnnxContactSegmenter({str(exported / 'model.onnx')!r})\n"
        f"f = cv2.imread({str(sim_root / 'frames' / (item.frame_id + '.png'))!r})[..., ::-1].copy()\n"
        f"b = cv2.imread({str(sim_root / 'background' / (item.frame_id + '.png'))!r})[..., ::-1].copy()\n"
        "m = seg.predict(f, b); p = seg.probability(f, b)\n"
        "assert m.dtype == bool and m.shape == f.shape[:2] and p.shape == m.shape\n"
        "assert ((p >= seg.threshold) == m).all() and 0 <= p.min() <= p.max() <= 1\n"
        "print('ok', m.mean())\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=Path(__file__).parents[2])
    assert out.returncode == 0 and out.stdout.startswith("ok"), out.stderr[-1500:]


def test_onnx_segmenter_matches_torch_and_plugs_into_reconstruct(exported: Path, sim_root: Path) -> None:
    from reassembly.tactile import Calibration, TactileInputError, default_calibration, reconstruct
    from reassembly.tactile.learned_mask import OnnxContactSegmenter

    seg = OnnxContactSegmenter(exported / "model.onnx")
    rgb, bg, _mask = load_tactile(discover_tactile(sim_root)[0])
    dm = TactileDataModule(str(sim_root), input_size=(48, 64), frame_size=FRAME_HW, num_workers=0, split=(1, 0, 0))
    dm.setup()
    x = dm._dataset("train", False)[0]["image"]  # the training pipeline's input for the same frame
    net, _ = model_from_checkpoint(exported / "model.safetensors")
    with torch.no_grad():
        ref = torch.sigmoid(net(x[None]))[0, 0].numpy()
    import cv2

    got = cv2.resize(ref, (FRAME_HW[1], FRAME_HW[0]), interpolation=cv2.INTER_LINEAR)
    assert np.abs(seg.probability(rgb, bg) - got).max() < 1e-4  # same preprocessing in training and on the rig
    # The plug: the learned mask goes straight into the reconstruction (small frames: scale the calibration).
    base = default_calibration()
    cal = Calibration(base.light_matrix, base.mm_per_px * 320 / FRAME_HW[1], image_size=None)
    mask = seg.predict(rgb, bg)
    mask[20:40, 30:50] = True  # an untrained net may predict nothing; reconstruct refuses an empty mask
    prof = reconstruct(rgb, bg, calibration=cal, contact_mask=mask)
    assert prof.height_mm.shape == FRAME_HW and prof.meta["mask_source"] == "given"
    with pytest.raises(TactileInputError, match=r"frame: frame is 40x30, the model expects 80x60") as e:
        seg.predict(rgb[:30, :40], bg[:30, :40])
    assert "\n" not in str(e.value)
    with pytest.raises(TactileInputError, match="expected uint8"):
        seg.predict(rgb.astype(np.float32), bg)
    with pytest.raises(TactileInputError, match="no such ONNX model"):
        OnnxContactSegmenter(exported / "missing.onnx")


def test_contact_benchmark_scores_learned_and_threshold(exported: Path, sim_root: Path, tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """benchmarks/bench_contact_unet.py: per-frame IoU of the rig's ONNX path and of the threshold mask."""
    import importlib

    monkeypatch.setenv("TRANSFRAG_BENCH_RESULTS", str(tmp_path))
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import common

    importlib.reload(common)  # RESULTS is read at import
    bench = importlib.reload(importlib.import_module("bench_contact_unet"))
    a = np.zeros((4, 4), bool)
    b = a.copy()
    b[:2] = True
    assert bench.iou(a, a) == 1.0 and bench.iou(b, b) == 1.0 and bench.iou(b, ~b) == 0.0
    assert bench.iou(b, np.ones_like(b)) == 0.5
    ci = bench.fragment_bootstrap({"f1": [0.9, 0.9], "f2": [0.5]}, np.random.default_rng(0), 200)
    assert ci["frames"] == 3 and ci["fragments"] == 2 and abs(ci["mean"] - 2.3 / 3) < 1e-9
    assert 0.5 <= ci["ci95"][0] <= ci["mean"] <= ci["ci95"][1] <= 0.9
    assert bench.main(["--model", str(exported / "model.onnx"), "--data", f"toy={sim_root}", "--boot", "50"]) == 0
    doc = json.loads((tmp_path / "contact_unet.json").read_text())
    toy = doc["figures"]["sets"]["toy"]
    n = len(discover_tactile(sim_root))
    assert toy["iou_learned"]["frames"] == toy["iou_threshold"]["frames"] == n
    assert 0.0 <= toy["iou_learned"]["mean"] <= 1.0 and 0.0 <= toy["iou_threshold"]["mean"] <= 1.0
    assert (tmp_path / "contact_unet_toy.png").is_file()
    with pytest.raises(SystemExit, match="expected NAME=ROOT"):
        bench.main(["--model", str(exported / "model.onnx"), "--data", str(sim_root)])
