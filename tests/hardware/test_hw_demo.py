"""`make demo` in miniature: a tiny Blender scene, the oracle segmenter, the whole figure-12 loop on the
simulated rig, and the report (JSON + PNG)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest


@pytest.mark.slow
@pytest.mark.blender
def test_demo_end_to_end_tiny(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    cmd = [sys.executable, "-m", "hardware.demo", "--out", str(out), "--seed", "3", "--resolution", "320", "240",
           "--samples", "4", "--fragments", "3", "4", "-q"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=240, cwd=Path(__file__).resolve().parents[2])
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "segmenter: ORACLE" in r.stdout and "retrieval: Top-1" in r.stdout  # the one-screen summary
    report = json.loads((out / "report.json").read_text())
    assert (out / "report.png").stat().st_size > 1000 and (out / "scene" / "meta" / "000000.json").is_file()
    assert report["seed"] == 3 and report["segmenter"]["kind"] == "oracle" and "ORACLE" in report["segmenter"]["note"]
    # The loop completed: every step of figure 12 is in the run log and the summary step was written.
    keys = {json.loads(p.read_text())["key"].split("/")[0] for p in (out / "rig" / "steps").glob("*.json")}
    assert {"observe", "detect", "grasp", "sample", "reconstruct", "classify", "database", "plan", "execute",
            "summary"} <= keys
    s = report["loop_summary"]
    assert s["fragments"] >= 2 and s["refused_commands"] == 0
    assert report["detection"]["mean_iou_per_fragment"] == pytest.approx(1.0)  # oracle masks
    assert report["retrieval"]["n"] == s["fragments"] and report["retrieval"]["top3"] is not None
    assert report["placement"]["placed"] == s["placed"]
    # Execution follows the plan to about a millimetre, whatever the plan's quality.
    if report["execution"]["n"]:
        assert report["execution"]["median_rms_mm"] < 3.0
    assert {"observe", "sample", "plan"} <= set(report["step_times"])
    assert report["phase_seconds"]["total"] > 0 and "generate_scene" in report["phase_seconds"]


def test_execution_follows_the_plan(toy_dataset: Path, tmp_path: Path) -> None:
    """A known image-frame placement (30 deg + 15/5 mm) is carried out on the table to < 1 mm RMS
    (the TCP used to be mapped with parallax and 5 mm beside its target)."""
    import numpy as np

    from hardware.config import load_rig_config
    from hardware.rig import build_rig
    from hardware.runtime import detect, execute_placements, mm_per_px_on_table, observe, plan_sampling
    from hardware.sim.oracle import OracleSegmenter
    from hardware.sim.report import execution_metrics

    rig = build_rig(load_rig_config([f"rig.sim.dataset={toy_dataset}", f"run.out_dir={tmp_path / 'run'}"]))
    rig.gripper.initialise()
    frame, cam = observe(rig)
    mmpp = mm_per_px_on_table(frame.K, cam, frame.K[:2, 2])
    seg = OracleSegmenter.from_dataset(toy_dataset, rig.world.scene.stem)
    d = detect(seg, frame.rgb, 8)[0]
    pose, width = plan_sampling(d, frame.K, cam, rig)
    th, c = np.radians(30.0), np.asarray(d.centroid_px) * mmpp
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    P = np.eye(3)
    P[:2, :2], P[:2, 2] = R, c - R @ c + [15.0, 5.0]
    ys, xs = np.nonzero(d.mask)
    k = np.bincount(seg.instances[ys, xs]).argmax()
    gid = next(f for f, v in rig.world.scene.fragments.items() if v.instance_id == k)
    before = {gid: rig.world.scene.fragments[gid].pose.copy()}
    plan = {"assemblies": [{"anchor": "other", "placements": [{"id": d.id, "order": 1, "transform": P.tolist()}]}]}
    done = execute_placements(rig, plan, {d.id: {"pose": pose, "width": width}}, frame.K, cam, mmpp)
    assert done[0]["grip_state"] == "CAUGHT"
    steps = {"observe": {"result": {"K": frame.K.tolist(), "cam_in_base": cam.tolist()}}, "plan": {"result": plan},
             "execute": {"result": done}}
    assert execution_metrics(steps, {d.id: gid}, rig.world.scene, before)["median_rms_mm"] < 1.0
