"""``reassembly.touch_outline``: the broken outline redrawn from where the side presses touched the face."""
from __future__ import annotations

import numpy as np
import pytest

from reassembly.face_match import FacePatch
from reassembly.geometry import ensure_ccw, resample_polyline
from reassembly.touch_outline import TouchOutlineConfig, fuse_touched_edge, touched_edge_points


def _square_with_a_noisy_bottom(noise_mm: float = 0.6) -> tuple[np.ndarray, np.ndarray]:
    """A 40 mm square's outline (CCW, 0.5 mm spacing); its bottom side (y = 0, the break) seen with a
    smooth error up to ``noise_mm``, the other three sides (intact) exact."""
    sq = np.array([[0.0, 0.0], [40.0, 0.0], [40.0, 40.0], [0.0, 40.0]])
    pts = ensure_ccw(resample_polyline(sq, spacing=0.5))
    bottom = (pts[:, 1] < 1e-6) & (pts[:, 0] > 2.0) & (pts[:, 0] < 38.0)
    pts = pts.copy()
    pts[bottom, 1] = noise_mm * np.sin(pts[bottom, 0] / 3.0)
    return pts, bottom


def _press(x_mm: float, step: float = 0.125) -> FacePatch:
    """A press on the bottom side from below, first touch on the true edge at (x, 0); a square flat face."""
    rows, cols = 24, 120  # 3 mm across the thickness, 15 mm along the edge
    relief = np.zeros((rows, cols))
    recess = np.zeros((rows, cols))
    recess[:, :] = 0.01 * np.random.default_rng(int(x_mm)).random((rows, cols))  # the face's fine relief
    return FacePatch(relief, step, -(cols - 1) / 2 * step, -(rows - 1) / 2 * step, np.array([x_mm, 0.0]),
                     np.array([1.0, 0.0]), np.array([0.0, 1.0]), recess=recess)


def test_touched_points_lie_on_the_face_the_presses_met() -> None:
    pts = touched_edge_points([_press(10.0), _press(25.0)])
    assert len(pts) == 240
    assert np.abs(pts[:, 1]).max() < 0.011  # on y = 0, less the relief
    assert pts[:, 0].min() == pytest.approx(10.0 - 7.4375) and pts[:, 0].max() == pytest.approx(25.0 + 7.4375)


def test_the_break_moves_onto_the_touched_edge_and_the_rest_stays() -> None:
    seen, bottom = _square_with_a_noisy_bottom()
    patches = [_press(x) for x in (8.0, 20.0, 32.0)]
    fused, moved = fuse_touched_edge(seen, bottom, patches)
    w = TouchOutlineConfig().touch_weight
    assert 0.85 < w < 0.87
    touched = moved & bottom
    assert touched.sum() > 0.8 * bottom.sum()
    before = np.abs(seen[touched, 1]).mean()
    after = np.abs(fused[touched, 1]).mean()
    assert after < 0.2 * before  # the seen error shrinks to about (1 - w) of itself
    np.testing.assert_array_equal(fused[~bottom], seen[~bottom])  # intact outline untouched
    assert not (moved & ~bottom).any()
    # Negative controls: without presses, or with the presses far off this side, nothing moves.
    same, none = fuse_touched_edge(seen, bottom, [])
    np.testing.assert_array_equal(same, seen)
    assert not none.any()
    far = [FacePatch(p.relief, p.step_mm, p.s0_mm, p.z0_mm, p.centre_mm + [0.0, 10.0], p.axis, p.normal,
                     recess=p.recess) for p in patches]
    np.testing.assert_array_equal(fuse_touched_edge(seen, bottom, far)[0], seen)


def test_an_exact_silhouette_trusts_itself_more() -> None:
    seen, bottom = _square_with_a_noisy_bottom()
    sharp = TouchOutlineConfig(vision_sigma_mm=0.125)
    fused, moved = fuse_touched_edge(seen, bottom, [_press(20.0)], sharp)
    assert sharp.touch_weight < 0.2
    d = np.abs(fused[moved, 1] - seen[moved, 1]) / np.maximum(np.abs(seen[moved, 1]), 1e-9)
    assert np.median(d) < 0.25


def test_bad_shapes_are_refused_with_the_argument_named() -> None:
    seen, bottom = _square_with_a_noisy_bottom()
    with pytest.raises(ValueError, match="fuse_touched_edge.broken"):
        fuse_touched_edge(seen, bottom[:-1], [])
    with pytest.raises(ValueError, match="TouchOutlineConfig.touch_sigma_mm"):
        TouchOutlineConfig(touch_sigma_mm=0.0)
