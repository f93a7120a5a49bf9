"""Bounded visual-tactile fusion: a trusted tactile pose is not dragged onto a slanted silhouette."""
from __future__ import annotations

import numpy as np
import pytest

from reassembly.contour import SOURCE_TOUCH, FusedContour, FusionConfig, clamp_correction, fuse_contour
from reassembly.geometry import apply_transform, make_transform
from reassembly.synth import edge_profile, polygon_mask

TOP_Y = 25.0  # the true (touched) top edge, object mm
POSE_ERR_DEG, POSE_ERR_MM = 0.5, (0.1, 0.25)  # the rig's small, known pose error
FRAME_RADIUS_MM = 5.0  # half-diagonal of edge_profile's 8 x 6 mm frame


def _scene(rng: np.random.Generator, config: FusionConfig) -> tuple[FusedContour, np.ndarray]:
    """A 30 x 20 mm plate whose silhouette's top edge sits 1.5-2.5 mm outside the top edge.

    This is the slanted break: the camera sees the lower rim of the wall, the sensor touches the top.
    Returns the fusion and the silhouette offset at each fused point (for the assertions).
    """
    true_poly = np.array([[0.0, 0.0], [30.0, 0.0], [30.0, 20.0], [0.0, 20.0]]) + 5.0
    silhouette = true_poly.copy()
    silhouette[2, 1] += 2.5  # right end of the top edge
    silhouette[3, 1] += 1.5  # left end
    mm_per_px = 0.25
    mask, origin = polygon_mask(silhouette, mm_per_px)
    centre = np.array([20.0, TOP_Y]) - origin
    prof = edge_profile(rng, true_poly - origin, centre, 0.0)
    # The error acts about the press centre, as the rig's does.
    err = make_transform(0.0, *centre) @ make_transform(np.radians(POSE_ERR_DEG), *POSE_ERR_MM) \
        @ make_transform(0.0, *(-centre))
    prof = type(prof)(**{**prof.__dict__, "pose": err @ prof.pose})
    fused = fuse_contour(mask, mm_per_px, [prof], config)
    return fused, fused.points_mm[:, 1] - (TOP_Y - origin[1])


def test_touched_points_stay_within_pose_bound(rng: np.random.Generator) -> None:
    cfg = FusionConfig()
    assert cfg.pose_uncertainty_mm == 0.5 and cfg.pose_uncertainty_deg == 1.0
    fused, dy = _scene(rng, cfg)
    assert len(fused.alignments) == 1 and fused.alignments[0].accepted
    touch = fused.source == SOURCE_TOUCH
    assert touch.sum() > 20 and (~touch).sum() > 50  # vision is kept where nothing was touched
    # Each touched point is off the true edge by at most the pose error plus the clamped correction.
    err_mm = np.hypot(*POSE_ERR_MM) + np.radians(POSE_ERR_DEG) * FRAME_RADIUS_MM
    bound_mm = cfg.pose_uncertainty_mm + np.radians(cfg.pose_uncertainty_deg) * FRAME_RADIUS_MM
    assert np.abs(dy[touch]).max() <= err_mm + bound_mm
    # ...while the silhouette there is >= 1.5 mm out: the touch was not pulled onto it.
    assert np.abs(dy[touch]).max() < 1.2
    # The recorded correction respects the bound (shift at the profile, rotation).
    corr = fused.alignments[0].correction
    c = fused.points_mm[touch].mean(axis=0)
    assert np.linalg.norm(apply_transform(corr, c[None])[0] - c) <= cfg.pose_uncertainty_mm + 0.05
    assert abs(np.degrees(np.arctan2(corr[1, 0], corr[0, 0]))) <= cfg.pose_uncertainty_deg + 1e-9


def test_unbounded_fusion_is_pulled_toward_the_silhouette(rng: np.random.Generator) -> None:
    # The diagnosed failure, kept reachable for comparison: without a bound the touch moves outward.
    bounded, dy_b = _scene(np.random.default_rng(7), FusionConfig())
    free, dy_f = _scene(np.random.default_rng(7), FusionConfig(pose_uncertainty_mm=None, pose_uncertainty_deg=None))
    tb, tf = bounded.source == SOURCE_TOUCH, free.source == SOURCE_TOUCH
    assert tf.any() and tb.any()
    assert np.median(np.abs(dy_f[tf])) > np.median(np.abs(dy_b[tb])) + 0.3


def test_clamp_correction_limits_shift_and_rotation() -> None:
    centre = np.array([10.0, -4.0])
    big = make_transform(np.radians(5.0), 3.0, -2.0)
    out = clamp_correction(big, centre, 0.5, 1.0)
    shift = apply_transform(out, centre[None])[0] - centre
    assert np.linalg.norm(shift) == pytest.approx(0.5)
    assert np.degrees(np.arctan2(out[1, 0], out[0, 0])) == pytest.approx(1.0)
    small = make_transform(np.radians(0.2), 0.1, 0.0)
    small_about_c = make_transform(0.0, *centre) @ small @ make_transform(0.0, *(-centre))
    assert np.allclose(clamp_correction(small_about_c, centre, 0.5, 1.0), small_about_c)


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"pose_uncertainty_mm": 0.0}, "pose_uncertainty_mm"),
    ({"pose_uncertainty_deg": float("nan")}, "pose_uncertainty_deg"),
    ({"pose_uncertainty_mm": None}, "pose_uncertainty_deg"),
    ({"max_silhouette_gap_mm": -1.0}, "max_silhouette_gap_mm"),
])
def test_bound_config_is_validated(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=f"FusionConfig.{field}:") as info:
        FusionConfig(**kwargs)
    assert "\n" not in str(info.value)


# --- pane corners in the junction finder (kept here with the fusion fix; both target exp. 5/6 panes) ---


def _pane_corner(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A pane fragment: intact sides along +x (30 mm) and +y (20 mm) meeting at a 90 deg corner, and a
    jagged break between their far ends. CCW; returns (points at 0.5 mm, fracture labels)."""
    from reassembly.geometry import resample_polyline
    from reassembly.synth import jagged_line

    side = resample_polyline(np.array([[0.0, 20.0], [0.0, 0.0], [30.0, 0.0]]), spacing=0.5, closed=False)
    brk = resample_polyline(jagged_line(rng, np.array([30.0, 0.0]), np.array([0.0, 20.0]), 2.0, 0.6),
                            spacing=0.5, closed=False)[1:-1]
    return np.vstack([side, brk]), np.concatenate([np.zeros(len(side), bool), np.ones(len(brk), bool)])


def test_junction_tangents_do_not_cross_a_pane_corner(rng: np.random.Generator) -> None:
    from reassembly.matching.junctions import RUN_END, RUN_START, find_junctions

    pts, lab = _pane_corner(rng)
    junctions, _ = find_junctions(pts, lab)
    by_kind = {j.kind: j for j in junctions}
    assert sorted(by_kind) == [RUN_END, RUN_START] and len(junctions) == 2
    # RUN_START: the +x side ends at (30, 0), travelling +x; RUN_END: the +y side starts at (0, 20), travelling -y.
    assert np.linalg.norm(by_kind[RUN_START].point - [30.0, 0.0]) < 1.0
    assert np.linalg.norm(by_kind[RUN_END].point - [0.0, 20.0]) < 1.0
    assert by_kind[RUN_START].tangent @ [1.0, 0.0] > np.cos(np.radians(1.0))
    assert by_kind[RUN_END].tangent @ [0.0, -1.0] > np.cos(np.radians(1.0))
    # Without the split (corner_deg 180: never a corner) the 25 mm fit crosses the corner and tilts.
    old, _ = find_junctions(pts, lab, corner_deg=180.0)
    assert min(j.tangent @ t for j, t in zip(old, ([1.0, 0.0], [0.0, -1.0]), strict=True)) < np.cos(np.radians(3.0))
