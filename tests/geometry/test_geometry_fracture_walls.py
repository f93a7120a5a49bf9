"""``FractureConfig.seeds_mid_wall``: cuts cross a thin wall near square, as cracks in plates do.

With the pipeline's seed jitter (``conf/dataset.yaml``: 0.15 of the object's size) drawn in 3D, the
seeds land above and below a pane and the bisectors lean by tens of degrees (the negative control);
seeds put in the wall and jittered along it give faces a few degrees off square.
"""
from __future__ import annotations

import numpy as np
import pytest

from datagen.geometry.fracture import FractureConfig, fracture_object
from datagen.geometry.objects import make_object

PIPELINE = {"seed_count": (5, 9), "seed_noise": 0.15, "margin": 0.0002, "jagged_amplitude": 0.0008,
            "jagged_resolution": 0.004}


def _slant_deg(mid_wall: bool, seeds: range = range(3)) -> tuple[float, float]:
    """Area-weighted median and 90th percentile of the fracture faces' lean off vertical, pooled."""
    lean, area = [], []
    for k in seeds:
        res = fracture_object(make_object("pane", np.random.default_rng(k)),
                              FractureConfig(**PIPELINE, seeds_mid_wall=mid_wall), np.random.default_rng(100 + k))
        for f in res.fragments:
            n = f.mesh.face_normals[f.fractured_faces]
            lean.append(np.degrees(np.arcsin(np.clip(np.abs(n[:, 2]), 0.0, 1.0))))
            area.append(f.mesh.area_faces[f.fractured_faces])
    lean_all, w = np.concatenate(lean), np.concatenate(area)
    order = np.argsort(lean_all)
    cdf = np.cumsum(w[order]) / w.sum()
    return tuple(float(lean_all[order][np.searchsorted(cdf, q)]) for q in (0.5, 0.9))


def test_seeds_in_the_wall_cut_a_pane_near_square() -> None:
    med, p90 = _slant_deg(True)
    assert med < 4.0 and p90 < 15.0
    old_med, old_p90 = _slant_deg(False)  # negative control: 3D jitter leans the cuts
    assert old_med > 8.0 and old_p90 > 25.0


def test_seeds_mid_wall_draws_the_same_numbers() -> None:
    """The option moves the seeds, not the generator: the next draw after fracturing is the same."""
    draws = []
    for mid in (False, True):
        rng = np.random.default_rng(7)
        res = fracture_object(make_object("pane", np.random.default_rng(1)),
                              FractureConfig(**PIPELINE, seeds_mid_wall=mid), rng)
        assert res.fragments
        draws.append(rng.random())
    assert draws[0] == pytest.approx(draws[1])
