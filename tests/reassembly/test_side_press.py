"""Side-press touch points (reassembly.side_press) on constructed presses with a known answer."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from reassembly.contour import SOURCE_TOUCH
from reassembly.geometry import ensure_ccw, resample_polyline
from reassembly.side_press import (
    SidePress,
    SidePressFusionConfig,
    fuse_side_presses,
    side_press_points,
)
from reassembly.types import TactileProfile

H, W, S = 240, 320, 0.0634  # the Mini's processed frame and scale
D0, AMP, WAVE = 0.35, 0.15, 4.0  # mean protrusion, in-plane relief amplitude and wavelength (mm)
BAND = (150, 230)  # contact rows: a 5 mm thick pane's edge face


def _pose(yaw_deg: float, t_m: tuple[float, float, float]) -> np.ndarray:
    """A vertical pad like the rig's: x (columns) horizontal along the edge, y (rows) down, z = press
    direction in the table plane (the convention of hardware.geometry.nominal_finger_in_tcp)."""
    a = np.radians(yaw_deg)
    ex = np.array([np.cos(a), np.sin(a), 0.0])
    ey = np.array([0.0, 0.0, -1.0])
    T = np.eye(4)
    T[:3, :3] = np.column_stack([ex, ey, np.cross(ex, ey)])
    T[:3, 3] = t_m
    return T


def _x() -> np.ndarray:
    return (np.arange(W) - (W - 1) / 2.0) * S


def _relief(x: np.ndarray) -> np.ndarray:
    return D0 + AMP * np.sin(2 * np.pi * x / WAVE)


def _profile(pen: np.ndarray) -> TactileProfile:
    contact = pen > 0.01
    gy, gx = np.gradient(pen, S)
    return TactileProfile(contact, contact.copy(), np.stack([gx, gy], -1), pen, S)


def _press_map(gel_sigma_mm: float = 0.12) -> np.ndarray:
    """Penetration of a straight edge face with a sinusoidal in-plane relief, seen through the gel's
    elastic smoothing (datagen.tactile_sim.gel's kernel)."""
    pen = np.zeros((H, W))
    pen[BAND[0]:BAND[1]] = _relief(_x())[None, :]
    return gaussian_filter(pen, gel_sigma_mm / S, mode="nearest")


def _true_edge_table_mm(T: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The edge's outermost line in table mm: sensor point (x, ., -relief(x)) through the pose."""
    local = np.column_stack([x, np.zeros_like(x), -_relief(x)])
    return (local @ T[:3, :3].T + T[:3, 3] * 1000.0)[:, :2]


def test_side_press_recovers_a_sinusoidal_edge_within_0_1_mm():
    T = _pose(30.0, (0.12, -0.45, 0.007))
    sp = side_press_points(_profile(_press_map()), T)
    # Every column of the frame touches (the relief never leaves the gel); the band's edge rows are
    # smoothed but the max over rows is the face itself.
    assert len(sp) == W
    truth = _true_edge_table_mm(T, _x()[sp.columns])
    err = np.linalg.norm(sp.points_mm - truth, axis=1)
    assert err.max() < 0.1 and np.median(err) < 0.02
    # Distance to the densely sampled true curve too (not only column by column).
    dense = _true_edge_table_mm(T, np.linspace(_x()[0], _x()[-1], 20000))
    d = np.min(np.linalg.norm(sp.points_mm[:, None] - dense[None], axis=2), axis=1)
    assert d.max() < 0.1
    # The protrusion lies along the press direction, behind the rest plane's line by the relief.
    rest = (np.column_stack([_x(), np.zeros(W), np.zeros(W)]) @ T[:3, :3].T + T[:3, 3] * 1000.0)[:, :2]
    off = (sp.points_mm - rest[sp.columns]) @ sp.press_dir
    np.testing.assert_allclose(-off, sp.height_mm, atol=1e-9)
    assert np.ptp(sp.height_mm) == pytest.approx(2 * AMP, abs=0.02)


def test_side_press_mirrored_pad_and_partial_contact():
    """The right pad faces the other way (yaw + 180); only columns that touch give points."""
    T = _pose(210.0, (0.0, 0.0, 0.007))
    pen = np.zeros((H, W))
    x = _x()
    tilt = 0.4 - 0.05 * (x - x[0])  # an edge at an angle to the pad: only the first ~8 mm touch
    pen[BAND[0]:BAND[1]] = np.clip(tilt, 0.0, None)[None, :]
    sp = side_press_points(_profile(pen), T, min_height_mm=0.03, min_height_fraction=0.0)
    assert 0 < len(sp) < W and sp.columns.max() < np.nonzero(tilt < 0.03)[0][0]
    local = np.column_stack([x[sp.columns], np.zeros(len(sp)), -tilt[sp.columns]])
    truth = (local @ T[:3, :3].T + T[:3, 3] * 1000.0)[:, :2]
    assert np.abs(sp.points_mm - truth).max() < 1e-9
    # The gradient is d(height)/ds along the edge times the edge direction: here -0.05 along +x.
    ex = T[:2, 0]
    np.testing.assert_allclose(sp.gradient[5:-5] @ ex, -0.05, atol=1e-9)


def test_side_press_rejects_wrong_inputs_naming_the_field():
    prof = _profile(_press_map())
    with pytest.raises(ValueError, match="sensor_pose: expected a 4x4"):
        side_press_points(prof, np.eye(3))
    with pytest.raises(ValueError, match="sensor_pose: .*not a side press"):
        side_press_points(prof, np.eye(4))  # press direction straight down: a top press
    bad = _pose(0.0, (0, 0, 0))
    bad[:3, :3] *= 2.0
    with pytest.raises(ValueError, match="sensor_pose: rotation part"):
        side_press_points(prof, bad)
    with pytest.raises(ValueError, match="TactileProfile.height_mm"):
        TactileProfile(prof.contact_mask, prof.edge_mask, prof.gradient, prof.height_mm[:, :10], S)
    with pytest.raises(ValueError, match="profile: expected a TactileProfile"):
        side_press_points({"height_mm": prof.height_mm}, _pose(0.0, (0, 0, 0)))
    with pytest.raises(ValueError, match="contour_mm: expected"):
        fuse_side_presses(np.zeros((10, 3)), [])
    with pytest.raises(ValueError, match="SidePressFusionConfig.pose_uncertainty_mm"):
        SidePressFusionConfig(pose_uncertainty_mm=0.0)


def _square_with_pressed_edges(bias_mm: float):
    """A 30 mm square fragment; its true +y edge has the sinusoidal relief, pressed from outside.
    The visual outline is the straight square pushed ``bias_mm`` outward (a biased silhouette)."""
    # yaw 0: ex = +x, ez = ex x ey = +y. The pad sits on the -y side at y = -15 mm pressing +y, so the
    # edge line is y = -15 - relief(x).
    T = _pose(0.0, (0.0, -0.015, 0.002))
    sp = side_press_points(_profile(_press_map()), T)
    half = 15.0 + bias_mm
    sq = np.array([[-half, -half - D0], [half, -half - D0], [half, half], [-half, half]])
    visual = ensure_ccw(resample_polyline(sq, spacing=0.5))
    return T, sp, visual


def test_fusion_replaces_the_covered_arc_with_touch_and_keeps_vision_elsewhere():
    T, sp, visual = _square_with_pressed_edges(0.0)
    fused = fuse_side_presses(visual, [sp, None], SidePressFusionConfig(register=False))
    assert fused.alignments[0].accepted and not fused.alignments[1].accepted
    assert fused.alignments[1].reason == "no contact"
    t = fused.touch
    assert t.any() and (~t).any() and (fused.source[t] == SOURCE_TOUCH).all()
    # The touched points are the true relief within 0.1 mm; heights are the protrusions.
    dense = _true_edge_table_mm(T, np.linspace(_x()[0], _x()[-1], 20000))
    d = np.min(np.linalg.norm(fused.points_mm[t][:, None] - dense[None], axis=2), axis=1)
    assert d.max() < 0.1
    assert np.isfinite(fused.height_mm[t]).all() and np.isnan(fused.height_mm[~t]).all()
    assert (fused.profile_index[t] == 0).all() and (fused.profile_index[~t] == -1).all()
    # No visual point is left on the touched arc (|x| < the pad's half width on the -y edge).
    on_arc = (np.abs(fused.points_mm[:, 0]) < 9.5) & (fused.points_mm[:, 1] < -14.0)
    assert fused.touch[on_arc].all()
    # The outline stays closed and CCW-ordered: consecutive points are close.
    step = np.linalg.norm(np.diff(np.vstack([fused.points_mm, fused.points_mm[:1]]), axis=0), axis=1)
    assert step.max() < 1.0


def test_fusion_bounds_the_pose_correction_by_the_rig_uncertainty():
    """A silhouette 2 mm outward pulls the press by at most 0.5 mm (the bound), not onto itself."""
    T, sp, visual = _square_with_pressed_edges(2.0)
    fused = fuse_side_presses(visual, [sp], SidePressFusionConfig(pose_uncertainty_mm=0.5,
                                                                  pose_uncertainty_deg=1.0))
    al = fused.alignments[0]
    assert al.accepted
    moved = fused.points_mm[fused.touch]
    shift = np.abs(np.median(moved[:, 1]) - np.median(sp.points_mm[:, 1]))
    assert 0.3 < shift <= 0.5 + 1e-6
    theta = np.degrees(np.arctan2(al.correction[1, 0], al.correction[0, 0]))
    assert abs(theta) <= 1.0 + 1e-9


def test_fusion_rejects_a_press_far_from_the_outline():
    T, sp, visual = _square_with_pressed_edges(0.0)
    far = SidePress(sp.points_mm + [0.0, -12.0], sp.height_mm, sp.gradient, sp.columns, sp.z_mm, sp.press_dir)
    fused = fuse_side_presses(visual, [far])
    assert not fused.touch.any() and "from the visual outline" in fused.alignments[0].reason
    np.testing.assert_allclose(fused.points_mm, visual)


def test_side_press_json_round_trip():
    sp = side_press_points(_profile(_press_map()), _pose(10.0, (0.1, 0.2, 0.007)))
    back = SidePress.from_json(sp.to_json(decimals=9))
    np.testing.assert_allclose(back.points_mm, sp.points_mm, atol=1e-8)
    assert (back.columns == sp.columns).all()
