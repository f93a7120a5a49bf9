"""ICP and geometry helpers on constructed cases."""
from __future__ import annotations

import numpy as np

from reassembly.geometry import (
    apply_transform,
    circular_interval,
    invert_transform,
    make_transform,
    resample_polyline,
    rotation_deg,
    transform_error,
)
from reassembly.icp import icp_2d, rigid_fit
from reassembly.synth import random_polygon


def test_rigid_fit_exact(rng: np.random.Generator) -> None:
    src = rng.normal(size=(30, 2))
    T = make_transform(0.7, 3.0, -2.0)
    est = rigid_fit(src, apply_transform(T, src))
    assert np.allclose(est, T, atol=1e-9)


def test_icp_recovers_known_rigid_transform(rng: np.random.Generator) -> None:
    poly = resample_polyline(random_polygon(rng, 20.0), spacing=0.3)
    T = make_transform(np.radians(8.0), 1.5, -1.0)
    target = apply_transform(T, poly)
    res = icp_2d(poly, target, max_iter=100)
    rot, trans = transform_error(res.transform, T, at=poly.mean(axis=0))
    assert rot < 0.05 and trans < 0.02
    assert res.rmse < 0.05


def test_icp_partial_overlap_with_max_dist(rng: np.random.Generator) -> None:
    poly = resample_polyline(random_polygon(rng, 20.0), spacing=0.2)
    T = make_transform(np.radians(3.0), 0.5, 0.3)
    part = poly[: len(poly) // 3]  # a third of the outline, like one tactile patch
    res = icp_2d(part, apply_transform(T, poly), max_dist=2.0)
    rot, trans = transform_error(res.transform, T, at=part.mean(axis=0))
    assert rot < 0.3 and trans < 0.05


def test_transform_helpers() -> None:
    T = make_transform(np.radians(30), 2, 3, mirror=True)
    assert np.allclose(invert_transform(T) @ T, np.eye(3))
    assert abs(rotation_deg(T) - 30.0) < 1e-9
    start, length = circular_interval(np.array([9.5, 0.2, 0.6]), 10.0)
    assert abs(start - 9.5) < 1e-9 and abs(length - 1.1) < 1e-9
