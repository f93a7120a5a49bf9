"""Training from the real Hydra configs, export parity, and the ONNX fallback used by the fragment database."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from reassembly.types import MATERIALS
from tests.material.conftest import SMOKE, compose_material
from training.errors import TransFragInputError
from training.export_material import export_material
from training.export_material import main as export_main
from training.infer.material_onnx import MaterialClassifier, classify_material
from training.lit.material import MaterialModule, classification_report, confusion_matrix
from training.train_material import run

pytestmark = pytest.mark.train
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def trained(pairs_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two smoke epochs of the fused model from the real configs, exported (dynamo) after fit."""
    out = tmp_path_factory.mktemp("fused_run")
    cfg = compose_material([*SMOKE, f"data.root={pairs_root}", "export.after_fit=true"], out)
    metrics = run(cfg)
    assert metrics["export/parity_passed"] == 1.0
    return out


@pytest.fixture(scope="module")
def visual_export(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained visual-only export (legacy exporter: a few seconds) for the dedicated fallback path."""
    d = tmp_path_factory.mktemp("visual")
    torch.manual_seed(0)
    mod = MaterialModule({"name": "material_fusion", "variant": "visual"}, {"name": "adam"},
                         data_meta={"visual_size": 32, "tactile_size": 32}, seed=9)
    ckpt = d / "visual.ckpt"
    torch.save({"state_dict": mod.state_dict(), "hyper_parameters": dict(mod.hparams)}, ckpt)
    meta = export_material(ckpt, d / "export", exporter="legacy")
    assert meta["parity"]["passed"] and meta["input_names"] == ["visual"]
    return d / "export" / "model.onnx"


@pytest.mark.parametrize("variant", ["fused", "visual", "tactile"])
def test_fast_dev_run_from_real_configs(pairs_root: Path, tmp_path: Path, variant: str) -> None:
    cfg = compose_material([*SMOKE, f"data.root={pairs_root}", f"model.variant={variant}",
                            "trainer.fast_dev_run=true"], tmp_path)
    assert cfg.optim.lr == 1e-4 and cfg.optim.weight_decay == 1e-4 and cfg.optim.plateau.factor == 0.5
    assert cfg.data.variant == variant and cfg.callbacks.model_checkpoint.monitor == "val/acc"
    metrics = run(cfg)
    assert np.isfinite(metrics["train/loss"])
    meta = json.loads((tmp_path / "run_meta.json").read_text())
    assert meta["seed"] == 1234 and meta["data"]["split_seed"] == 1234 and meta["data"]["variant"] == variant


def test_smoke_run_writes_report_and_export(trained: Path) -> None:
    report = json.loads((trained / "test_report.json").read_text())
    assert report["class_names"] == list(MATERIALS) and np.asarray(report["confusion"]).shape == (5, 5)
    assert report["seed"] == 1234
    meta = json.loads((trained / "export" / "model.json").read_text())
    assert meta["class_names"] == list(MATERIALS) and meta["variant"] == "fused"
    assert meta["input_names"] == ["visual", "tactile", "has_tactile"] and meta["seed"] == 1234
    assert meta["parity"]["passed"] and meta["parity"]["max_abs_prob_diff"] < 1e-4
    from safetensors import safe_open

    with safe_open(str(trained / "export" / "model.safetensors"), framework="pt") as f:
        hp = json.loads(f.metadata()["hyper_parameters"])
    assert hp["class_names"] == list(MATERIALS) and hp["seed"] == 1234


def test_onnx_fallback_without_tactile(trained: Path, visual_export: Path) -> None:
    rng = np.random.default_rng(0)
    crop = rng.integers(0, 255, (50, 40, 3), dtype=np.uint8)
    frames = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(2)]
    clf = MaterialClassifier(trained / "export" / "model.onnx")
    with_t = clf.classify(crop, frames)
    assert with_t.used_tactile and with_t.n_tactile_frames == 2 and with_t.label in MATERIALS
    assert abs(float(with_t.probs.sum()) - 1.0) < 1e-5
    without = clf.classify(crop, [])
    assert not without.used_tactile and "no tactile frame" in without.note
    label, probs, used = classify_material(crop, None, trained / "export" / "model.onnx")
    assert (label, used) == (without.label, False) and np.allclose(probs, without.probs)
    # The ONNX missing-tactile path equals PyTorch's fused model with has_tactile = 0.
    from training.checkpoint_io import model_from_checkpoint

    net, _ = model_from_checkpoint(trained / "export" / "model.safetensors")
    v = torch.from_numpy(clf.model.visual_input(crop))[None]
    with torch.no_grad():
        ref = torch.softmax(net(v, torch.randn(1, 3, 32, 32), torch.zeros(1)), 1)[0].numpy()
    assert np.allclose(ref, without.probs, atol=1e-5)
    dedicated = MaterialClassifier(trained / "export" / "model.onnx", visual_onnx=visual_export)
    res = dedicated.classify(crop, None)
    assert not res.used_tactile and "visual-only model" in res.note


def test_onnx_inference_needs_no_torch(trained: Path) -> None:
    onnx_path = str(trained / "export" / "model.onnx")
    code = ("import sys; sys.modules['torch'] = None; import numpy as np; "
            "from training.infer.material_onnx import classify_material; "
            f"print(classify_material(np.zeros((20, 20, 3), np.uint8), [], {onnx_path!r}))")
    res = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr[-500:]
    assert "False" in res.stdout


def test_bad_inference_inputs_one_line(trained: Path, visual_export: Path, tmp_path: Path) -> None:
    clf = MaterialClassifier(trained / "export" / "model.onnx")
    ok = np.zeros((20, 20, 3), np.uint8)
    cases = [
        (lambda: clf.classify(ok.astype(np.float32), []), r"rgb_crop: expected uint8 \(H, W, 3\)"),
        (lambda: clf.classify(ok[..., 0], []), r"rgb_crop: expected uint8"),
        (lambda: clf.classify(ok[:2], []), "smaller than"),
        (lambda: clf.classify(ok, [ok, "frame.png"]), r"tactile_frames\[1\]: expected a numpy"),
        (lambda: clf.classify(None, [ok]), "needs the fragment's RGB crop"),
        (lambda: MaterialClassifier(tmp_path / "none.onnx"), "no such file"),
        (lambda: MaterialClassifier(trained / "export" / "model.onnx", visual_onnx=trained / "export" / "model.onnx"),
         "is a 'fused' model"),
    ]
    for fn, msg in cases:
        with pytest.raises(TransFragInputError, match=msg) as e:
            fn()
        assert "\n" not in str(e.value)


def test_bad_run_inputs_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = compose_material([*SMOKE, f"data.root={tmp_path / 'missing'}"], tmp_path / "run")
    with pytest.raises(TransFragInputError, match="directory does not exist"):
        run(cfg)
    with pytest.raises(SystemExit) as e:
        export_main(["--checkpoint", str(tmp_path / "none.ckpt"), f"hydra.run.dir={tmp_path / 'hydra_run'}"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: checkpoint=") and "\n" not in err


def test_classification_report() -> None:
    cm = confusion_matrix([0, 0, 1, 2, 2, 2], [0, 1, 1, 2, 2, 0], 5)
    rep = classification_report(cm, MATERIALS)
    assert rep["accuracy"] == pytest.approx(4 / 6) and rep["n"] == 6
    assert rep["per_class"]["glass"] == {"precision": 0.5, "recall": 0.5, "support": 2}
    assert rep["per_class"]["plastic"] == {"precision": None, "recall": None, "support": 0}
