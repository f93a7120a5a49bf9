"""DCT Poisson solver: exactness on discrete surfaces and the 1..N frequency-index trap."""

from __future__ import annotations

import numpy as np
import pytest

from datagen.tactile_sim import shapes
from reassembly.tactile import poisson_dct

S = 0.0634


def _forward(h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    gx = np.zeros_like(h)
    gy = np.zeros_like(h)
    gx[:, :-1] = np.diff(h, axis=1)
    gy[:-1, :] = np.diff(h, axis=0)
    return gx, gy


@pytest.mark.parametrize("shape", [(240, 320), (37, 53)])
def test_exact_on_forward_differences(shape: tuple[int, int], rng: np.random.Generator) -> None:
    yy, xx = np.mgrid[0 : shape[0], 0 : shape[1]] / 10.0
    for h in (np.sin(xx) * np.cos(0.7 * yy) + 0.1 * xx * yy, rng.normal(size=shape)):
        gx, gy = _forward(h)
        rec = poisson_dct(gx, gy, stencil="forward")
        assert np.abs(rec - (h - h.mean())).max() < 1e-10


def test_central_stencil_exact_on_quadratics() -> None:
    x, y = np.meshgrid(np.arange(320) * S, np.arange(240) * S)
    h = 0.3 * x**2 - 0.2 * x * y + 0.1 * y**2 + 0.5 * x
    gx, gy = 0.6 * x - 0.2 * y + 0.5, -0.2 * x + 0.2 * y  # analytic derivatives at pixel centres
    rec = poisson_dct(gx, gy, spacing=S, stencil="central")
    assert np.abs(rec - (h - h.mean())).max() < 1e-10


def _sphere_gradient(radius: float, depth: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    h = shapes.sphere_cap(radius, depth)
    x, y = shapes.MINI.pixel_grid_mm()
    z = np.sqrt(np.maximum(radius**2 - x**2 - y**2, 1e-12))
    inside = h > 0
    return h, np.where(inside, -x / z, 0.0), np.where(inside, -y / z, 0.0)


def test_sphere_cap_depth_and_the_one_based_index_bug() -> None:
    h, gx, gy = _sphere_gradient(4.0, 1.0)
    inside = h > 0
    ours = poisson_dct(gx, gy, spacing=S)
    buggy = poisson_dct(gx, gy, spacing=S, first_index=1)
    ours -= np.median(ours[~inside])
    buggy -= np.median(buggy[~inside])
    assert abs(ours.max() / h.max() - 1) < 0.03
    assert np.sqrt(np.mean((ours - h) ** 2)) < 0.01
    # Frequencies 1..N over-damp the low modes: the dent comes out far too shallow.
    assert buggy.max() / h.max() < 0.8


def test_full_frame_320x240() -> None:
    """The rig's frame size: finite, the input's shape, and the same answer twice (its speed is
    benchmarks/bench_tactile.py's job; tests do not assert wall-clock time)."""
    _, gx, gy = _sphere_gradient(4.0, 1.0)
    a = poisson_dct(gx, gy)
    b = poisson_dct(gx, gy)
    assert a.shape == gx.shape and np.isfinite(a).all()
    assert np.array_equal(a, b)
