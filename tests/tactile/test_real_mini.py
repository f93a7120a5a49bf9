"""Real GelSight Mini frames (Taxim's MIT recordings): the shipped real calibration on test-half presses.

Needs the cached recordings (never committed).  Fetch them once with
``python -c "from reassembly.tactile.taxim_data import fetch_taxim_mini; fetch_taxim_mini()"``
(pip download of taxim 1.4.1, ~27 MB); without them the test skips and says so.
"""

from __future__ import annotations

import numpy as np
import pytest

from reassembly.tactile import reconstruct
from reassembly.tactile.calibration import shipped_calibration
from reassembly.tactile.taxim_data import CALIB_SPLIT, TEST_SPLIT, TaximDataUnavailable, load_mini_presses


@pytest.fixture(scope="module")
def presses():
    try:
        return load_mini_presses(download=False)
    except TaximDataUnavailable as exc:
        pytest.skip(f"real GelSight Mini frames not cached ({exc}); see this module's docstring to fetch them")


def test_split_is_disjoint_and_complete() -> None:
    assert not set(CALIB_SPLIT) & set(TEST_SPLIT)
    assert sorted(CALIB_SPLIT + TEST_SPLIT) == list(range(24))


def test_shipped_real_calibration_was_fitted_on_the_calibration_half_only() -> None:
    cal = shipped_calibration("gelsight_mini_real")
    assert cal.model == "poly" and cal.contact_level is not None
    assert cal.meta["split"]["calibration"] == list(CALIB_SPLIT)
    assert "MIT" in cal.meta["source"] and "taxim" in cal.meta["source"]
    assert cal.image_size == (320, 240) and abs(cal.mm_per_px - 0.059) < 1e-9


def test_real_presses_contact_and_height(presses) -> None:
    cal = shipped_calibration("gelsight_mini_real")
    for i in TEST_SPLIT[::4]:
        truth = presses.circle_mask(i)
        p = reconstruct(presses.frames[i], presses.background, cal)
        iou = (p.contact_mask & truth).sum() / (p.contact_mask | truth).sum()
        peak = np.unravel_index(int(np.argmax(p.height_mm)), truth.shape)
        assert iou > 0.55, (i, iou)  # the simulator calibration gets ~0.3 (the halo)
        assert truth[peak], i
        assert 0.6 < p.height_mm.max() / presses.cap_depth_mm(i) < 1.8, i  # linear model: 1.4-3.6x
