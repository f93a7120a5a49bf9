"""Side-press touch points in the runtime: posed from the rig, fused into the plan's contours."""
from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from hardware.detection import Detection
from hardware.planners import plan
from hardware.runtime import touches_from_log
from hardware.table import table_contour_mm
from reassembly.side_press import SidePress


def _down_camera() -> tuple[np.ndarray, np.ndarray]:
    """A camera 0.5 m above the table looking straight down: 1 mm per pixel, x = u - 320, y = 240 - v."""
    K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
    cam = np.eye(4)
    cam[:3, :3] = np.diag([1.0, -1.0, -1.0])
    cam[:3, 3] = [0.0, 0.0, 0.5]
    return K, cam


def _rect(r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
    m = np.zeros((480, 640), bool)
    m[r0:r1, c0:c1] = True
    return m


def _touch_on_edge(x_mm: float, y0: float, y1: float, spacing: float = 0.0634) -> dict:
    y = np.arange(y0, y1, spacing)
    n = len(y)
    pts = np.column_stack([np.full(n, x_mm), y])
    return SidePress(pts, np.full(n, 0.3), np.zeros((n, 2)), np.arange(n), np.full(n, 2.0),
                     np.array([-1.0, 0.0])).to_json()


@pytest.fixture
def two_pieces() -> tuple[list[Detection], np.ndarray, np.ndarray]:
    K, cam = _down_camera()
    dets = [Detection("a", _rect(200, 260, 100, 160), np.zeros((2, 2)), (130.0, 230.0), 3600),
            Detection("b", _rect(200, 260, 400, 470), np.zeros((2, 2)), (435.0, 230.0), 4200)]
    return dets, K, cam


def test_plan_fuses_touch_points_and_keeps_vision_without_touch(two_pieces, caplog):
    dets, K, cam = two_pieces
    vision_a = table_contour_mm(dets[0].mask, K, cam)
    edge_x = float(vision_a[:, 0].max())  # piece a's +x edge (table mm)
    touch = _touch_on_edge(edge_x + 0.3, -15.0, 5.0)  # the true edge 0.3 mm outside the silhouette
    with caplog.at_level(logging.INFO, logger="hardware.planners"):
        out = plan(dets, K, cam, {}, 9.3, touches={"a": [touch], "b": []}, register=False)
    json.dumps(out)  # the plan step must stay JSON
    ca, cb = out["contours"]["a"], out["contours"]["b"]
    fa, ta = np.asarray(ca["fused_mm"]), np.asarray(ca["touch"], bool)
    assert ta.sum() > 100 and out["fusion"]["a"]["touch_points"] == ta.sum()
    np.testing.assert_allclose(fa[ta, 0], edge_x + 0.3, atol=1e-6)  # register=False: exactly as posed
    # The vision points on the touched arc are gone; the rest of the outline is vision.
    on_arc = (np.abs(fa[:, 0] - edge_x) < 0.6) & (fa[:, 1] > -14.5) & (fa[:, 1] < 4.5)
    assert ta[on_arc].all() and (~ta).sum() > 100
    # b had no touch: vision only, and the log says so.
    assert not np.asarray(cb["touch"]).any() and out["fusion"]["b"]["touch_points"] == 0
    np.testing.assert_allclose(cb["fused_mm"], cb["vision_mm"])
    assert any("b has no accepted touch points" in r.getMessage() for r in caplog.records)
    assert out["selection"] == "outline"


def test_plan_bounds_the_touch_correction(two_pieces):
    dets, K, cam = two_pieces
    edge_x = float(table_contour_mm(dets[0].mask, K, cam)[:, 0].max())
    out = plan(dets, K, cam, {}, 9.3, touches={"a": [_touch_on_edge(edge_x + 1.5, -15.0, 5.0)]})
    fa, ta = np.asarray(out["contours"]["a"]["fused_mm"]), np.asarray(out["contours"]["a"]["touch"], bool)
    shift = edge_x + 1.5 - np.median(fa[ta, 0])
    assert 0.2 < shift <= 0.5 + 1e-3  # pulled towards the silhouette, but by no more than the rig's 0.5 mm
    assert out["fusion"]["a"]["presses"][0]["correction_mm"] <= 0.5 + 1e-3


def test_plan_anchor_vision_moves_the_outline_onto_the_touch(two_pieces):
    dets, K, cam = two_pieces
    vision = table_contour_mm(dets[0].mask, K, cam)
    lo, hi = float(vision[:, 0].min()), float(vision[:, 0].max())
    # Both pads pressed, the piece really lies 1.2 mm further +x than the silhouette says.
    touches = {"a": [_touch_on_edge(hi + 1.2, -15.0, 5.0), _touch_on_edge(lo + 1.2, -15.0, 5.0)]}
    out = plan(dets, K, cam, {}, 9.3, touches=touches, anchor_vision=True)
    sx, sy = out["fusion"]["a"]["vision_shift_mm"]
    assert sx == pytest.approx(1.2, abs=0.05) and abs(sy) < 0.05
    fa, ta = np.asarray(out["contours"]["a"]["fused_mm"]), np.asarray(out["contours"]["a"]["touch"], bool)
    assert fa[~ta, 0].max() == pytest.approx(hi + 1.2, abs=0.05)


def test_plan_rejects_an_unknown_selection(two_pieces):
    dets, K, cam = two_pieces
    with pytest.raises(ValueError, match="plan.selection"):
        plan(dets, K, cam, {}, 9.3, selection="edges")


def test_touches_from_log_skips_sides_without_contact_or_points():
    rec = {"left": {"ok": False, "reason": "contact_mask: empty"},
           "right": {"ok": True, "touch": _touch_on_edge(0.0, 0.0, 1.0)}}
    assert len(touches_from_log(rec)) == 1
    rec["right"]["touch"]["points_mm"] = []
    assert touches_from_log(rec) == []
    assert touches_from_log({"left": {"ok": True, "touch_reason": "no sensor pose logged"}}) == []


def test_sim_loop_logs_posed_touch_points_on_the_true_edge(toy_dataset, toy_segmenter, tmp_path):
    """The whole loop on the toy plate: the sensor pose the runtime computes is the simulator's, and
    the touch points it derives lie on the true footprint outline of the pressed fragment."""
    from scipy.spatial import cKDTree

    from hardware.config import load_rig_config
    from hardware.perception.onnx_models import OnnxSegmenter
    from hardware.rig import build_rig
    from hardware.runtime import run, sensor_pose_now
    from hardware.sim.report import load_steps, true_outline_mm

    out = tmp_path / "run"
    rig = build_rig(load_rig_config([f"rig.sim.dataset={toy_dataset}", f"run.out_dir={out}"]))
    run(rig, OnnxSegmenter(toy_segmenter), execute=False)
    for side in ("left", "right"):
        np.testing.assert_allclose(sensor_pose_now(rig, side),
                                   rig.world.sensor_pose(side, rig.tactile[side].sensor_to_finger), atol=1e-12)
    steps = load_steps(out)
    n_checked = 0
    for key, rec in steps.items():
        if not key.startswith("reconstruct/"):
            continue
        did = key.split("/")[1]
        truth = steps[f"sample/{did}"]["result"]["sim_truth"]
        outline = true_outline_mm(rig.world.scene.fragments[truth["fragment"]], np.asarray(truth["pose"]))
        tree = cKDTree(outline)
        for t in touches_from_log(rec["result"]):
            d = tree.query(np.asarray(t["points_mm"]))[0]
            assert np.median(d) < 0.2, (did, float(np.median(d)))
            n_checked += 1
    assert n_checked >= 1
    p = steps["plan"]["result"]
    assert set(p["contours"]) == set(p["fusion"]) and sum(f["touch_points"] for f in p["fusion"].values()) > 0
