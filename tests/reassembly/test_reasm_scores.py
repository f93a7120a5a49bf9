"""Score functions of pairwise matching on hand-made cases."""
from __future__ import annotations

import numpy as np
import pytest

from reassembly.geometry import apply_transform, make_transform
from reassembly.matching import (
    complementary_distance,
    edge_score,
    flip_profile,
    gradient_score,
    height_range_ratio,
    height_score,
    local_gradient_score,
    orientation_histogram,
    profile_extrema,
)
from reassembly.types import TactileProfile


def test_edge_score_identity_and_offset() -> None:
    E = np.column_stack([np.linspace(0, 10, 50), np.zeros(50)])
    assert edge_score(E, E) == 1.0
    # E2 shifted by 0.5 mm perpendicular: every nearest distance is 0.5 -> exp(-0.5)
    assert abs(edge_score(E, E + [0.0, 0.5]) - np.exp(-0.5)) < 1e-12
    # ...and the candidate transform that undoes the shift restores 1
    assert abs(edge_score(E, E + [0.0, 0.5], make_transform(0.0, 0.0, -0.5)) - 1.0) < 1e-12


def test_orientation_histogram_and_dominant_angle() -> None:
    g = np.tile([[0.0, 2.0]], (10, 1))  # all pointing +y
    h, phi = orientation_histogram(g, 16)
    assert abs(h.sum() - 1.0) < 1e-12
    assert abs(phi - np.pi / 2) < 1e-6
    h0, _ = orientation_histogram(np.zeros((5, 2)), 16)
    assert h0.sum() == 0


def test_local_gradient_score_cases() -> None:
    h = np.zeros(16)
    h[3] = 1.0
    assert local_gradient_score(h, 0.3, h, 0.3, 0.5, 0.5) == 1.0
    # opposite dominant angle, same histogram: exp(-pi / sigma_phi)
    assert abs(local_gradient_score(h, 0.0, h, np.pi, 0.5, 0.5) - np.exp(-np.pi / 0.5)) < 1e-9
    h2 = np.zeros(16)
    h2[4] = 1.0
    assert abs(local_gradient_score(h, 0.0, h2, 0.0, 0.5, 0.5) - np.exp(-np.sqrt(2) / 0.5)) < 1e-9


def test_gradient_score_identical_fields_is_one() -> None:
    P = np.column_stack([np.linspace(0, 10, 41), np.zeros(41)])
    G = np.column_stack([np.cos(P[:, 0]), np.sin(P[:, 0])])
    pairs = np.column_stack([np.arange(41), np.arange(41)])
    assert abs(gradient_score(P, G, P, G, pairs, 1.0, 0.5, 0.5) - 1.0) < 1e-9
    assert gradient_score(P, np.full_like(G, np.nan), P, G, pairs, 1.0, 0.5, 0.5) is None


def test_height_score_complementary_extrema() -> None:
    s = np.linspace(0, 4 * np.pi, 200)
    h1 = np.sin(s)
    imax, imin = profile_extrema(h1, k=2)
    assert np.allclose(np.sort(s[imax]), [np.pi / 2, 5 * np.pi / 2], atol=0.1)
    pts = np.column_stack([s, np.zeros_like(s)])
    h2 = -h1  # the mating surface: peaks where the first has troughs
    jmax, jmin = profile_extrema(h2, k=2)
    d = complementary_distance(pts[imax], pts[imin], pts[jmax], pts[jmin])
    assert d < 0.1
    assert abs(height_range_ratio(h1, h2) - 1.0) < 1e-9
    assert height_score(0.0, 1.0, alpha=0.5, delta=1.0) == 1.0
    assert abs(height_score(1.0, 0.5, alpha=0.5, delta=1.0) - (0.25 + 0.25)) < 1e-12
    assert height_score(np.inf, 0.4, alpha=0.5, delta=1.0) == 0.5 * 0.4


def test_flip_profile_keeps_pose_consistent(rng: np.random.Generator) -> None:
    H, W = 20, 30
    height = rng.normal(size=(H, W))
    gy, gx = np.gradient(height)
    pose = make_transform(0.4, 5.0, 2.0) @ np.diag([0.05, 0.05, 1.0])
    p = TactileProfile(contact_mask=height > 0, edge_mask=height > 1, gradient=np.dstack([gx, gy]),
                       height_mm=height, mm_per_px=0.05, pose=pose)
    f = flip_profile(p)
    assert np.array_equal(f.height_mm[:, ::-1], p.height_mm)
    assert np.allclose(f.gradient[:, ::-1, 0], -p.gradient[..., 0])
    # pixel (c, r) of the flipped frame shows pixel (W-1-c, r) and maps to the same fragment point
    assert np.allclose(apply_transform(f.pose, np.array([[3.0, 7.0]])),
                       apply_transform(p.pose, np.array([[W - 1 - 3.0, 7.0]])))
    back = flip_profile(f)
    assert np.allclose(back.gradient, p.gradient) and np.allclose(back.pose, p.pose)


def test_gradient_score_one_sided_windows() -> None:
    # Matching fields on the first half of the edge; the second half is touched on one side only.
    P = np.column_stack([np.arange(20.0), np.zeros(20)])
    G = np.tile([[0.0, 1.0]], (20, 1))
    G2 = G.copy()
    G2[10:] = np.nan
    pairs = np.column_stack([np.arange(20), np.arange(20)])
    assert gradient_score(P, G, P, G2, pairs, 0.5, 0.5, 0.5) == pytest.approx(0.5)  # one-sided = mismatch
    assert gradient_score(P, G, P, G2, pairs, 0.5, 0.5, 0.5, one_sided_as_mismatch=False) == pytest.approx(1.0)
