"""Scene builder of the simulated reassembly benchmarks: masks, ground truth, tactile presses."""
from __future__ import annotations

import numpy as np
import pytest

from reassembly.geometry import apply_transform, invert_transform
from simworld.scenes import (
    break_object,
    degrade_mask,
    fused_contour,
    gt_pair_transform,
    render_silhouette,
    replace_on_table,
    sample_edge_profiles,
    shared_outline_mm,
    true_neighbours,
)


@pytest.fixture(scope="module")
def pane():
    return break_object("T", "pane", "glass", np.random.default_rng(11), pieces=(3, 3), mm_per_px=0.25)


def test_render_silhouette_square_area() -> None:
    v = np.array([[0, 0, 0], [20, 0, 0], [20, 10, 0], [0, 10, 0]], float)
    mask, off = render_silhouette(v, np.array([[0, 1, 2], [0, 2, 3]]), 0.5)
    # 20 x 10 mm at 0.5 mm/px: 40 x 20 px (+1 row/col of boundary pixels), no parity holes
    assert abs(mask.sum() - 41 * 21) <= 41 + 21
    assert np.all(off <= 0)


def test_fragments_lie_flat_and_gt_maps_into_object(pane) -> None:
    assert len(pane.fragments) >= 2
    for f in pane.fragments:
        assert not f.flipped and f.tilt_deg < 0.01 and f.planar_rms_mm < 1e-6
        obj = apply_transform(f.gt_pose, f.contour_mm())
        w, d = pane.meta["params"]["width"] * 1000, pane.meta["params"]["depth"] * 1000
        assert np.all(np.abs(obj) <= np.array([w, d]) / 2 + 1.0)  # inside the intact pane
        assert 0.2 < f.fracture_flags(f.contour_mm()).mean() < 1.0


def test_neighbours_and_pair_transform(pane) -> None:
    nb = true_neighbours(pane.fragments)
    assert nb
    frags = {f.id: f for f in pane.fragments}
    a, b = frags[nb[0][0]], frags[nb[0][1]]
    T = gt_pair_transform(a, b)
    assert np.allclose(a.gt_pose @ T, b.gt_pose)


def test_shared_outline_grades_every_pair(pane) -> None:
    shared = shared_outline_mm(pane.fragments)
    ids = sorted(f.id for f in pane.fragments)
    assert list(shared) == [(a, b) for i, a in enumerate(ids) for b in ids[i + 1:]]  # every pair, sorted
    assert true_neighbours(pane.fragments) == [p for p, mm in shared.items() if mm >= 8.0]
    # A mate's shared length is about its break: at most the shorter outline, well above the 8 mm floor here.
    lengths = {f.id: len(f.contour_mm(0.5)) * 0.5 for f in pane.fragments}
    for (a, b), mm in shared.items():
        assert 0.0 <= mm <= min(lengths[a], lengths[b]) + 1.0
    # Moving one fragment far away leaves it sharing nothing with anyone.
    from dataclasses import replace
    far = pane.fragments[0]
    moved = replace(far, gt_pose=np.array([[1, 0, 1e4], [0, 1, 0], [0, 0, 1]], float) @ far.gt_pose)
    apart = shared_outline_mm([moved, *pane.fragments[1:]])
    assert all(mm == 0.0 for pair, mm in apart.items() if far.id in pair)


def test_replace_on_table_keeps_ground_truth(pane) -> None:
    f = pane.fragments[0]
    q = replace_on_table(f, np.random.default_rng(3))
    T = invert_transform(f.gt_pose) @ q.gt_pose  # query mm -> original mm
    moved = apply_transform(T, q.contour_mm())
    from scipy.spatial import cKDTree
    d, _ = cKDTree(f.contour_mm(0.25)).query(moved)
    assert np.median(d) < 0.3  # within about a pixel


def test_circular_interval_of_equal_params_is_not_negative() -> None:
    # Regression: rounding made the length of an all-equal set slightly negative (empty arc in fusion).
    from reassembly.geometry import circular_interval

    start, length = circular_interval(np.full(5, 123.4567891), 1000.1234567)
    assert length >= 0.0 and start == pytest.approx(123.4567891)


def test_degrade_mask_changes_boundary_only() -> None:
    m = np.zeros((200, 200), bool)
    m[50:150, 40:160] = True
    out = degrade_mask(m, np.random.default_rng(0), 2.0)
    assert 0.85 < (out & m).sum() / (out | m).sum() < 0.999
    assert np.array_equal(degrade_mask(m, np.random.default_rng(0), 0.0), m)


def test_tactile_presses_register_on_the_broken_outline(pane) -> None:
    f = max(pane.fragments, key=lambda x: x.mask.sum())
    from simworld.scenes import TactileSampling
    profs = sample_edge_profiles(f, np.random.default_rng(5), TactileSampling(spacing_mm=25.0))
    assert profs and all(p.pose is not None for p in profs)
    fused = fused_contour(f, profs)
    assert sum(a.accepted for a in fused.alignments) >= len(profs) // 2
    assert fused.touch.any()
    assert np.isfinite(fused.height_mm[fused.touch]).mean() > 0.5


def test_fracture_flags_follow_the_nearest_silhouette_point(pane) -> None:
    """A point moved 1.5 mm inward from the outline (a touch point on a slanted break's half-depth
    line) keeps the label of the outline point it came from."""
    f = max(pane.fragments, key=lambda g: len(g.contour_mm()))
    pts = f.contour_mm()
    lab = f.fracture_flags(pts)
    centroid = pts.mean(axis=0)
    inward = pts + 1.5 * (centroid - pts) / np.linalg.norm(centroid - pts, axis=1, keepdims=True)
    assert lab.any() and (~lab).any()
    assert np.mean(f.fracture_flags(inward) == lab) > 0.95
