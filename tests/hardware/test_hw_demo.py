"""`make demo` in miniature: a tiny Blender scene, the oracle segmenter, the whole figure-12 loop on the
simulated rig, and the report (JSON + PNG)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest


@pytest.mark.slow
@pytest.mark.blender
def test_demo_end_to_end_tiny(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    # --oracle: the assertions below are the oracle's, whether or not `make models` filled models/
    cmd = [sys.executable, "-m", "hardware.demo", "--out", str(out), "--oracle", "--seed", "3", "--resolution", "320",
           "240", "--samples", "4", "--fragments", "3", "4", "-q"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=Path(__file__).resolve().parents[2])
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
    # The paper's four stages: indexed with edge sampling, then found, identified and planned on the stored data.
    assert report["planner"]["kind"] == "stored" and report["index"]["grasps"] > 0
    assert len(report["index"]["fragments"]) == s["fragments"]  # oracle masks: every true piece is found
    assert set(report["stages"]) == {"1_index", "2_scatter", "3_find_identify", "4_reassemble_place"}


def _toy_rig_with_detection(toy_dataset: Path, tmp_path: Path):
    from hardware.config import load_rig_config
    from hardware.rig import build_rig
    from hardware.runtime import detect, observe, plan_sampling
    from hardware.sim.oracle import OracleSegmenter

    rig = build_rig(load_rig_config([f"rig.sim.dataset={toy_dataset}", f"run.out_dir={tmp_path / 'run'}"]))
    rig.gripper.initialise()
    frame, cam = observe(rig)
    seg = OracleSegmenter.from_dataset(toy_dataset, rig.world.scene.stem)
    d = detect(seg, frame.rgb, 8)[0]
    pose, width = plan_sampling(d, frame.K, cam, rig)
    ys, xs = np.nonzero(d.mask)
    k = np.bincount(seg.instances[ys, xs]).argmax()
    gid = next(f for f, v in rig.world.scene.fragments.items() if v.instance_id == k)
    return rig, frame, cam, d, pose, width, gid


def _yaw_plan(did: str, centre_mm: np.ndarray, deg: float, shift_mm: tuple[float, float], turn: bool) -> dict:
    th = np.radians(deg)
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    P = np.eye(3)
    P[:2, :2], P[:2, 2] = R, centre_mm - R @ centre_mm + np.asarray(shift_mm)
    return {"assemblies": [{"anchor": "other", "placements": [{"id": did, "order": 1, "transform": P.tolist()}]}],
            "turn_over": {did: turn}, "centring_shift_mm": {did: [0.0, 0.0]}}


@pytest.mark.parametrize("turn", [False, True])
def test_execution_follows_the_plan(toy_dataset: Path, tmp_path: Path, turn: bool) -> None:
    """A known table-mm placement (30 deg CCW about the fragment + 15/5 mm along base x/y), with and
    without a turn-over, is carried out on the table to < 0.5 mm RMS, and the yaw has the plan's
    sign (a mirrored image frame used to hide a CW/CCW flip behind the pixel mapping)."""
    from hardware.runtime import execute_placements
    from hardware.sim.report import execution_metrics
    from hardware.transforms import invert

    rig, frame, cam, d, pose, width, gid = _toy_rig_with_detection(toy_dataset, tmp_path)
    frag = rig.world.scene.fragments[gid]
    before = {gid: frag.pose.copy()}
    c = frag.vertices_base()[:, :2].mean(axis=0) * 1000.0
    plan = _yaw_plan(d.id, c, 30.0, (15.0, 5.0), turn)
    done = execute_placements(rig, plan, {d.id: {"pose": pose, "width": width}})
    assert done[0]["grip_state"] == "CAUGHT" and done[0]["turn_over"] is turn
    steps = {"plan": {"result": plan}, "execute": {"result": done}, f"grasp/{d.id}": {"result": {"pose": pose}}}
    assert execution_metrics(steps, {d.id: gid}, rig.world.scene, before)["median_rms_mm"] < 0.5
    D = invert(before[gid]) @ frag.pose  # fragment-frame motion: turned over <=> its z axis points down
    assert bool(D[2, 2] < 0) is turn
    if not turn:
        yaw = np.degrees(np.arctan2(frag.pose[1, 0], frag.pose[0, 0]) - np.arctan2(before[gid][1, 0],
                                                                                     before[gid][0, 0]))
        assert (yaw + 180) % 360 - 180 == pytest.approx(30.0, abs=0.5)


def test_turn_over_reflects_the_footprint_about_the_grasp_line(toy_dataset: Path, tmp_path: Path) -> None:
    """The sim's kinematic turn-over leaves the footprint the runtime predicts (reflect_about_grasp)."""
    from hardware.table import reflect_about_grasp

    rig, frame, cam, d, pose, width, gid = _toy_rig_with_detection(toy_dataset, tmp_path)
    frag = rig.world.scene.fragments[gid]
    m = rig.config.motion
    rig.gripper.move_to(1.0)
    rig.arm.move_l(pose, 0.1, 0.3)
    assert rig.gripper.move_to(0.0).name == "CAUGHT"
    v0 = frag.vertices_base()[:, :2] * 1000.0
    with pytest.raises(Exception, match="lift"):
        rig.gripper.turn_over()  # at the table: refused by the sim
    up = pose.copy()
    up[2, 3] += m.approach_height
    rig.arm.move_l(up, 0.1, 0.3)
    rig.gripper.turn_over()
    rig.arm.move_l(pose, 0.1, 0.3)
    rig.gripper.move_to(1.0)
    v1 = frag.vertices_base()
    assert v1[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    expected = reflect_about_grasp(v0, pose, keep_order=True)
    assert np.abs(v1[:, :2] * 1000.0 - expected).max() < 0.05


def test_table_contour_is_metric_and_not_mirrored(toy_dataset: Path, tmp_path: Path) -> None:
    """The planner's frame is table mm: the detection's contour lies on the true footprint (< 1 px),
    and its orientation in (x, y) is that of the true mesh's (the camera image is mirrored)."""
    import cv2

    from hardware.table import mm_per_px_on_table, pixel_to_table, table_contour_mm
    from reassembly.geometry import mask_to_contour, signed_area

    rig, frame, cam, d, pose, width, gid = _toy_rig_with_detection(toy_dataset, tmp_path)
    c = table_contour_mm(d.mask, frame.K, cam)
    top = rig.world.scene.fragments[gid].vertices_base()
    top = top[top[:, 2] > top[:, 2].max() - 1e-6][:, :2] * 1000.0
    hull = cv2.convexHull(top.astype(np.float32))  # the toy wedges are convex prisms
    gap = [abs(cv2.pointPolygonTest(hull, (float(x), float(y)), True)) for x, y in c]
    # within ~2 px: the top outline of the 4 mm thick wedge projects onto z = 0 with up to ~1 mm parallax
    assert max(gap) < 3.0 * mm_per_px_on_table(frame.K, cam, frame.K[:2, 2])
    assert signed_area(c) > 0
    # CCW in the camera's (column, row) is CW on the table: the image is a mirror of the table frame
    px = mask_to_contour(d.mask)
    mapped = np.array([pixel_to_table(p, frame.K, cam)[:2] for p in px])
    assert signed_area(mapped) < 0  # CCW in (column, row) is CW on the table: a mirror


def test_turn_over_refused_without_the_capability(spy_gripper) -> None:
    """A gripper without turn_over (the AG-95 driver) gets a refusal that reaches no driver."""
    from hardware.drivers.ag95 import AG95Gripper
    from hardware.errors import SafetyViolation
    from hardware.safety import SafeGripper, SafetyLimits

    assert not hasattr(AG95Gripper, "turn_over")
    spy = spy_gripper
    g = SafeGripper(spy, SafetyLimits())
    assert not g.supports_turn_over
    with pytest.raises(SafetyViolation, match="turn_over"):
        g.turn_over()
    assert spy.calls == []


def test_placement_order_moves_a_parked_piece_s_tcp_pose() -> None:
    """The rig's grasps through reassembly.planning.placement_order (tests/reassembly/test_reasm_planning.py):
    a parked piece is picked again at its TCP pose moved by the park, width kept; the others keep theirs."""
    from hardware.runtime import placement_order
    from hardware.table import placement_target

    def sq(x0: float) -> list[list[float]]:
        return (np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 20.0], [0.0, 20.0]]) + [x0, 0.0]).tolist()

    def move(dx: float) -> list[list[float]]:
        return [[1.0, 0.0, dx], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]

    plan = {"assemblies": [{"placements": [{"id": "anchor", "order": 0, "transform": move(0)},
                                           {"id": "a", "order": 1, "transform": move(-50.0)},  # onto b
                                           {"id": "b", "order": 2, "transform": move(50.0)}]}],  # onto a
            "turn_over": {}, "footprints_mm": {"anchor": sq(0), "a": sq(100), "b": sq(50)}}
    pose = np.eye(4)
    pose[:3, 3] = [0.11, 0.01, 0.05]
    grasps = {"a": {"pose": pose, "width": 0.02}, "b": {"pose": pose, "width": 0.02}}
    order, warnings, after = placement_order(plan, grasps, area_mm=(np.array([-400.0, -400.0]),
                                                                   np.array([400.0, 400.0])))
    assert [(p["id"], bool(p.get("park"))) for p in order] == [("a", True), ("b", False), ("a", False)]
    assert warnings == [] and order[0]["grasp"] is grasps["a"] and order[2]["grasp"] is after["a"]
    np.testing.assert_allclose(after["a"]["pose"], placement_target(pose, np.asarray(order[0]["transform"])))
    assert after["a"]["width"] == 0.02 and after["b"] is grasps["b"]
