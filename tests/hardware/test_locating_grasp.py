"""The locating grasp (hardware.locating): where it closes, how its touches join the sampling grasp's in the
touch alignment (a shared slide along the sampling grasp's closing axis), and the demo with it on."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hardware.locating import plan_locating_grasp
from hardware.table import grasp_line, sampling_pose
from hardware.touch_alignment import TouchAlignConfig, _rigid, refine_with_touches
from reassembly.geometry import apply_transform


def _rectangle(w: float, h: float, centre: tuple[float, float] = (100.0, -400.0), n: int = 400) -> np.ndarray:
    t = np.linspace(0.0, 4.0, n, endpoint=False)
    side = t.astype(int)
    f = t - side
    x = np.select([side == 0, side == 1, side == 2, side == 3], [f * w, w + 0 * f, w - f * w, 0 * f])
    y = np.select([side == 0, side == 1, side == 2, side == 3], [0 * f, f * h, h + 0 * f, h - f * h])
    return np.c_[x - w / 2, y - h / 2] + centre


def _pose_along(direction: tuple[float, float], at_mm: np.ndarray) -> np.ndarray:
    d = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    p1, p2 = (at_mm - 10 * d) / 1000.0, (at_mm + 10 * d) / 1000.0
    return sampling_pose(np.r_[p1, 0.0], np.r_[p2, 0.0], 0.012)


def test_the_locating_grasp_closes_across_the_sampling_grasp() -> None:
    """A 60 x 30 mm piece sampled along its long side: the locating grasp closes at 90 deg to it, across
    the 30 mm, with its TCP at the middle of that extent (so its centring moves the piece by ~0) and at
    the sampling grasp's height."""
    rect = _rectangle(60.0, 30.0)
    first = _pose_along((1.0, 0.0), np.array([100.0, -400.0]))
    pose, width, angle = plan_locating_grasp(rect, first, stroke_mm=95.0)
    foot, d = grasp_line(pose)
    assert angle == 90.0 and abs(abs(d[1]) - 1.0) < 1e-9
    assert width == pytest.approx(0.030, abs=2e-4)
    assert np.allclose(foot, [100.0, -400.0], atol=0.2) and pose[2, 3] == pytest.approx(0.012)


def test_a_piece_too_wide_at_90_deg_gets_the_next_angle_or_none() -> None:
    """The 60 x 30 piece sampled at 45 deg: at 90 deg from that the pads span ~60 mm, more than a 45 mm
    stroke takes, so the next angle that fits (60 deg: nearly across the short side) is taken; with a
    20 mm stroke none fits."""
    rect = _rectangle(60.0, 30.0)
    first = _pose_along((1.0, 1.0), np.array([100.0, -400.0]))
    assert plan_locating_grasp(rect, first, stroke_mm=95.0)[2] == 90.0
    got = plan_locating_grasp(rect, first, stroke_mm=45.0)
    assert got is not None and got[2] == 60.0 and got[1] <= 0.9 * 0.045
    assert plan_locating_grasp(rect, first, stroke_mm=20.0) is None
    with pytest.raises(ValueError, match="contour_mm"):
        plan_locating_grasp(rect[:4], first, stroke_mm=95.0)
    with pytest.raises(ValueError, match="stroke_mm"):
        plan_locating_grasp(rect, first, stroke_mm=0.0)


def _polygon(vertices: list[tuple[float, float]], spacing: float = 0.1) -> np.ndarray:
    v = np.asarray(vertices, dtype=float)
    out = []
    for a, b in zip(v, np.roll(v, -1, axis=0), strict=True):
        n = int(np.ceil(np.linalg.norm(b - a) / spacing))
        out.append(a + np.linspace(0.0, 1.0, n, endpoint=False)[:, None] * (b - a))
    return np.vstack(out) + [100.0, -400.0]


def _near(points: np.ndarray, at: tuple[float, float], r: float = 5.0) -> np.ndarray:
    return points[np.linalg.norm(points - (np.asarray(at) + [100.0, -400.0]), axis=1) < r]


def test_locating_touches_fix_the_direction_the_sampling_grasp_leaves_free() -> None:
    """A trapezoid whose camera fit is 0.5 mm off along y and 0.5 deg. The sampling grasp (closing along x)
    touches its two upright sides, which leave y free; the locating grasp touches the slanted top and the
    flat bottom, before a centring whose predicted amount along x was 0.4 mm short. Flagged as sliding, the
    locating touches put the fit on the truth and find the 0.4 mm; without them the y error stays; not
    flagged, the slide's error leaks into the fit."""
    outline = _polygon([(-30.0, -20.0), (30.0, -20.0), (30.0, 5.0), (-30.0, 25.0)])
    truth = _rigid(0.1, 0.5, np.radians(0.5), outline.mean(axis=0))
    lying = apply_transform(truth, outline)
    sampling = [_near(lying, (30.5, 0.0)), _near(lying, (-30.5, 0.0))]
    slide_error = np.array([0.4, 0.0])  # the predicted centring along x was 0.4 mm short
    locating = [_near(lying, (0.0, 15.0)) - slide_error, _near(lying, (0.0, -20.0)) - slide_error]
    cfg = TouchAlignConfig(grasp_sigma_mm=0.05, record_sigma_mm=0.05)
    c = outline.mean(axis=0)[None]

    def err(res: object) -> float:
        return float(np.linalg.norm(apply_transform(res.correction, c) - apply_transform(truth, c)))

    alone = refine_with_touches(outline, sampling, cfg, camera_sigma_mm=0.5)
    both = refine_with_touches(outline, sampling + locating, cfg, camera_sigma_mm=0.5,
                               slide_axis=np.array([1.0, 0.0]), sliding=[False, False, True, True])
    unflagged = refine_with_touches(outline, sampling + locating, cfg, camera_sigma_mm=0.5)
    assert both.applied and both.presses_used == 4
    assert err(alone) > 0.35 and err(both) < 0.05 and err(unflagged) > 2 * err(both)
    assert both.meta["slide_mm"] == pytest.approx(0.4, abs=0.15) and "slide_mm" in both.to_json()
    with pytest.raises(ValueError, match="sliding"):
        refine_with_touches(outline, sampling, cfg, sliding=[True])
    with pytest.raises(ValueError, match="slide_axis"):
        refine_with_touches(outline, sampling, cfg, sliding=[True, False])


@pytest.fixture(scope="module")
def asym_toy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from hardware.sim.scene_builder import write_toy_dataset

    return write_toy_dataset(tmp_path_factory.mktemp("asym_locate"), np.random.default_rng(7), n_fragments=3,
                             apex=(0.009, -0.006))


@pytest.mark.slow
def test_demo_with_the_locating_grasp(asym_toy: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """`--locating-grasp` on the toy scene: every piece gets a caught locating grasp at another angle before
    its sampling grasp, its touches land on the piece's true outline, the alignment fits four presses per
    piece, the report counts the grasps and their rig time, and the placements stay within a few mm."""
    from scipy.spatial import cKDTree

    from hardware.config import load_rig_config
    from hardware.demo import main
    from hardware.sim.report import load_steps, true_outline_mm
    from hardware.sim.scene import SimScene
    from hardware.transforms import vector_to_pose

    out = tmp_path / "demo"
    assert main(["--dataset", str(asym_toy), "--out", str(out), "--seed", "0", "--oracle", "-q",
                 "--locating-grasp"]) == 0
    assert "stage 3 grasps: 3 sampling + 3 locating" in capsys.readouterr().out
    r = json.loads((out / "report.json").read_text())
    steps = load_steps(out / "rig")
    locs = [v["result"] for k, v in steps.items() if k.startswith("locate/")]
    assert len(locs) == 3 and all(x["pose"] is not None and x["grip_state"] == "CAUGHT" for x in locs)
    world_in_base = vector_to_pose(load_rig_config([f"rig.sim.dataset={asym_toy}"]).sim.world_in_base)
    scene = SimScene.from_dataset(asym_toy, None, world_in_base)
    for x in locs:
        assert x["angle_deg"] in (90.0, 60.0, 120.0, 45.0, 135.0) and len(x["touches"]) == 2
        f = scene.fragments[x["sim_truth"]["fragment"]]
        true = cKDTree(true_outline_mm(f, np.asarray(x["sim_truth"]["pose"])))
        pts = np.vstack([t["points_mm"] for t in x["touches"]])
        assert np.median(true.query(pts)[0]) < 0.2
    # Each locating grasp came before its piece's sampling grasp, and that order is what the plan assumed.
    order = list(steps)
    assert all(order.index(f"locate/{i}") < order.index(f"sample/{i}") for i in ("frag_00", "frag_01", "frag_02"))
    al = r["alignment"]["per_fragment"]
    assert len(al) == 3 and all(a["locating_grasp"] and a["touch_presses"] == 4 for a in al)
    assert all(a["rms_mm"] < 1.5 and a["rotation_deg"] < 2.0 for a in al)
    s3 = r["stages"]["3_find_identify"]
    assert s3["sampling_grasps"] == 3 and s3["locating_grasps"] == 3 and s3["rig_seconds_assumed"] == 54.0
    p = r["placement"]
    assert p["placed"] == 2 and p["max_translation_mm"] < 3.0 and p["max_rotation_deg"] < 2.0
