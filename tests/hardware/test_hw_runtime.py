"""The figure-12 loop on the simulated rig with a tiny threshold ONNX model; logging and resume."""
from __future__ import annotations

import json

import pytest

from hardware.config import load_rig_config
from hardware.perception.onnx_models import OnnxSegmenter
from hardware.rig import build_rig
from hardware.runtime import run


def _cfg(ds, out, *extra):
    return load_rig_config([f"rig.sim.dataset={ds}", f"run.out_dir={out}", *extra])


def test_toy_model_metadata(toy_segmenter, toy_dataset):
    import cv2

    seg = OnnxSegmenter(toy_segmenter)
    assert seg.hw == (240, 320) and seg.postprocess_params["threshold"] == 0.5
    rgb = cv2.cvtColor(cv2.imread(str(toy_dataset / "images" / "000000.png")), cv2.COLOR_BGR2RGB)
    mask, frags = seg(rgb)
    truth = cv2.imread(str(toy_dataset / "masks" / "000000.png"), 0) > 0
    iou = (mask & truth).sum() / (mask | truth).sum()
    assert len(frags) == 2 and iou > 0.9


def test_loop_runs_logs_and_resumes(toy_dataset, toy_segmenter, tmp_path):
    out = tmp_path / "run"
    rig = build_rig(_cfg(toy_dataset, out))
    summary = run(rig, OnnxSegmenter(toy_segmenter))
    assert summary["fragments"] == 2 and summary["refused_commands"] == 0
    steps = sorted(p.name for p in (out / "steps").glob("*.json"))
    keys = [json.loads((out / "steps" / s).read_text())["key"] for s in steps]
    for k in ("observe", "detect", "grasp/frag_00", "sample/frag_00", "reconstruct/frag_01", "database/frag_01",
              "plan", "execute", "summary"):
        assert k in keys
    sample = json.loads(next((out / "steps").glob("*_sample_frag_00.json")).read_text())["result"]
    assert sample["grip_state"] == "CAUGHT" and (out / sample["frames"]["left"]).is_file()
    recon = json.loads(next((out / "steps").glob("*_reconstruct_frag_00.json")).read_text())["result"]
    assert any(recon[s]["ok"] for s in ("left", "right"))
    assert (out / "images" / "observe_rgb.png").is_file()
    # A fresh run refuses to overwrite; a resumed one reuses every finished step and moves nothing new.
    with pytest.raises(FileExistsError, match="run.resume"):
        run(build_rig(_cfg(toy_dataset, out)), OnnxSegmenter(toy_segmenter))
    rig2 = build_rig(_cfg(toy_dataset, out, "run.resume=true"))
    again = run(rig2, OnnxSegmenter(toy_segmenter))
    assert again == summary
    assert len(list((out / "steps").glob("*.json"))) == len(steps)
    assert [e["cmd"] for e in rig2.commands.entries if e["cmd"] == "move_l"] == []


def test_dry_run_moves_nothing(toy_dataset, toy_segmenter, tmp_path):
    rig = build_rig(_cfg(toy_dataset, tmp_path / "dry", "run.dry_run=true"))
    q0 = rig.world.q.copy()
    run(rig, OnnxSegmenter(toy_segmenter), execute=False)
    assert (rig.world.q == q0).all() and rig.world.log == []
    assert {e["status"] for e in rig.commands.entries if e["cmd"].startswith(("move", "gripper.move"))} == {"dry_run"}


def test_classifier_plumbing(tmp_path):
    import numpy as np

    from hardware.perception.onnx_models import OnnxClassifier
    from hardware.perception.toy_models import constant_classifier

    clf = OnnxClassifier(constant_classifier(tmp_path / "clf.onnx", label_index=1))
    label, p = clf(np.zeros((30, 50, 3), np.uint8))
    assert label == "acrylic" and p.argmax() == 1
