"""Edge-sampling plan: side presses cover a known polygon's broken sides; the intact outline is left alone."""
from __future__ import annotations

import numpy as np
import pytest

from reassembly.edge_sampling import EdgeSamplingConfig, plan_edge_sampling, press_footprint
from reassembly.geometry import ensure_ccw, tangents_and_inward_normals


def _square(side: float = 40.0, step: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """CCW square outline sampled every ``step`` mm; labels: sides 0 (bottom) and 1 (right) broken."""
    t = np.arange(0, side, step)
    sides = [np.column_stack([t, np.zeros_like(t)]), np.column_stack([np.full_like(t, side), t]),
             np.column_stack([side - t, np.full_like(t, side)]), np.column_stack([np.zeros_like(t), side - t])]
    pts = ensure_ccw(np.vstack(sides))
    broken = np.concatenate([np.full(len(t), k in (0, 1)) for k in range(4)])
    return pts, broken


def test_plan_covers_the_broken_sides_of_a_square() -> None:
    pts, broken = _square()
    plan = plan_edge_sampling(pts, broken)
    assert plan.broken_length_mm == pytest.approx(80.0, abs=1.0)
    assert plan.coverage >= 0.95
    # A 40 mm side needs at least 3 presses of an 18.6 mm pad: no fewer is possible.
    assert len(plan.indices) >= 5
    # The intact sides get no press of their own.
    assert broken[plan.indices].all()
    assert plan.rig_seconds == pytest.approx(len(plan.grasps) * EdgeSamplingConfig().seconds_per_grasp)


def test_evenly_spaced_presses_of_the_old_sampling_leave_gaps_the_plan_closes() -> None:
    """Negative control: one press per 24 mm (the old 12 mm spacing with every other press missed) covers less."""
    pts, broken = _square()
    cfg = EdgeSamplingConfig()
    idx = np.flatnonzero(broken)[::48]
    _, inward = tangents_and_inward_normals(pts)
    touched = np.zeros(len(pts), dtype=bool)
    for i in idx:
        touched |= press_footprint(pts, int(i), inward[i], cfg)
    sparse = (touched & broken).sum() / broken.sum()
    assert sparse < 0.9 <= plan_edge_sampling(pts, broken, cfg).coverage


def test_opposite_broken_sides_are_paired_into_grasps() -> None:
    pts, _ = _square(30.0)
    n = len(pts) // 4
    broken = np.zeros(len(pts), dtype=bool)
    broken[:n] = True  # bottom
    broken[2 * n:3 * n] = True  # top: antipodal to the bottom
    plan = plan_edge_sampling(pts, broken)
    paired = [g for g in plan.grasps if g[1] is not None]
    assert paired, "presses on opposite sides should share a grasp"
    for a, b in paired:
        assert plan.normals[a] @ plan.normals[b] < -0.9
    assert len(plan.grasps) < len(plan.indices)


def test_a_curved_edge_is_touched_over_a_shorter_chord() -> None:
    th = np.linspace(0, 2 * np.pi, 600, endpoint=False)
    circle = np.column_stack([10 * np.cos(th), 10 * np.sin(th)])  # r = 10 mm: strongly curved
    inward = -circle[0] / 10.0
    foot = press_footprint(circle, 0, inward, EdgeSamplingConfig())
    chord = np.ptp(circle[foot][:, 1])
    assert 5.0 < chord < 8.0  # 2 sqrt(2 r d) = 6.9 mm for d = 0.6 mm, far below the 18.6 mm pad


@pytest.mark.parametrize("kwargs,field", [({"pad_width_mm": 0.0}, "pad_width_mm"),
                                          ({"target_coverage": 1.5}, "target_coverage"),
                                          ({"press_depth_mm": float("inf")}, "press_depth_mm")])
def test_bad_config_names_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=f"EdgeSamplingConfig.{field}"):
        EdgeSamplingConfig(**kwargs)


def test_bad_shapes_are_refused() -> None:
    pts, broken = _square()
    with pytest.raises(ValueError, match="plan_edge_sampling.broken"):
        plan_edge_sampling(pts, broken[:-1])
    with pytest.raises(ValueError, match="plan_edge_sampling.contour_mm"):
        plan_edge_sampling(pts[:, :1], broken)
