"""``reassembly.press_stitching``: presses that overlap are registered to each other; lone ones are left as posed."""
from __future__ import annotations

import numpy as np
import pytest

from reassembly.face_match import FacePatch
from reassembly.press_stitching import StitchConfig, stitch_presses
from reassembly.touch_outline import touched_edge_points


def _press_with_error(x_mm: float, rng: np.random.Generator, sigma_mm: float = 0.3, sigma_deg: float = 1.0,
                      step: float = 0.125) -> FacePatch:
    """A press on the straight edge y = 0 (15 mm of it, centred at x), posed with a pose error as the robot
    believes it: the centre off by N(0, sigma) per axis, the direction turned by N(0, sigma_deg)."""
    rows, cols = 24, 120
    recess = 0.01 * rng.random((rows, cols))
    th = np.radians(sigma_deg) * rng.normal()
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    return FacePatch(np.zeros((rows, cols)), step, -(cols - 1) / 2 * step, -(rows - 1) / 2 * step,
                     np.array([x_mm, 0.0]) + sigma_mm * rng.normal(size=2), R @ np.array([1.0, 0.0]),
                     R @ np.array([0.0, 1.0]), recess=recess)


def _line_misfit(patches: list[FacePatch]) -> float:
    """RMS distance of all presses' edge points from the best line through them: what the pose errors do to the
    edge's shape (one common offset or turn of every press changes nothing)."""
    p = touched_edge_points(patches)
    c = p - p.mean(axis=0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    return float(np.sqrt(np.mean((c @ vt[1]) ** 2)))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_overlapping_presses_are_pulled_onto_one_edge(seed: int) -> None:
    rng = np.random.default_rng(seed)
    presses = [_press_with_error(x, rng) for x in np.arange(0.0, 61.0, 7.5)]  # 15 mm pads every 7.5 mm: half overlap
    res = stitch_presses(presses)
    assert res.pairs >= len(presses) - 1
    before, after = _line_misfit(presses), _line_misfit(res.patches)
    assert after < 0.6 * before  # the pair noise (0.2 mm) against the pose error (0.3 mm) leaves some


def test_presses_that_do_not_overlap_keep_their_poses() -> None:
    # Negative control: pads 20 mm apart share no stretch of edge; only the prior acts and nothing moves.
    rng = np.random.default_rng(3)
    presses = [_press_with_error(x, rng) for x in (0.0, 20.0, 40.0)]
    res = stitch_presses(presses)
    assert res.pairs == 0
    assert np.abs(res.corrections).max() < 1e-12
    assert _line_misfit(res.patches) == pytest.approx(_line_misfit(presses))


def test_presses_of_another_tilt_or_side_are_not_paired() -> None:
    rng = np.random.default_rng(4)
    a, b = _press_with_error(0.0, rng), _press_with_error(5.0, rng)
    b.meta["tilt_deg"] = 15.0  # a tilted retouch meets a slanted face elsewhere across the thickness
    assert stitch_presses([a, b]).pairs == 0
    a2, b2 = _press_with_error(0.0, rng), _press_with_error(5.0, rng)
    assert stitch_presses([a2, b2]).pairs == 1


@pytest.mark.parametrize("field, value", [("press_sigma_mm", 0.0), ("pair_sigma_mm", -1.0), ("min_points", 0)])
def test_stitch_config_rejects_bad_values(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        StitchConfig(**{field: value})
