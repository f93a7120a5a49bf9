"""Intact-outline structure (junctions, rim circle) and junction-driven matching on a cut pie."""
from __future__ import annotations

import numpy as np

from reassembly.assembly import exclusive_junction_matches, plan_assembly
from reassembly.contour import FusedContour
from reassembly.geometry import apply_transform, invert_transform, make_transform, resample_polyline, transform_error
from reassembly.matching import match_pair
from reassembly.matching.edgeset import edge_set_from_contour
from reassembly.matching.junctions import RUN_END, RUN_START, estimate_fracture, find_junctions, fit_circle
from reassembly.matching.pairwise import PairMatch, ScoreBreakdown
from reassembly.synth import jagged_line

RADIUS = 50.0


def _pie(rng: np.random.Generator, n: int = 4) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """A disc cut from its centre by n jagged radial cuts: per wedge (points in its own frame, fracture
    labels, pose wedge frame -> disc frame). Neighbouring wedges share their cut exactly."""
    theta = np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(-0.2, 0.2, n)
    cuts = [jagged_line(rng, np.zeros(2), RADIUS * np.array([np.cos(t), np.sin(t)]), 2.0, 0.8) for t in theta]
    pts, labels, poses = [], [], []
    for k in range(n):
        t0, t1 = theta[k], theta[(k + 1) % n] + (2 * np.pi if k == n - 1 else 0.0)
        a = np.linspace(t0, t1, 400)
        arc = RADIUS * np.column_stack([np.cos(a), np.sin(a)])
        back = cuts[(k + 1) % n][::-1]  # rim -> centre
        fwd = cuts[k][1:]  # centre -> rim (ends at the arc's first point)
        # Each part resampled to 0.5 mm on its own, so every point keeps its part's label.
        arc = resample_polyline(arc, spacing=0.5, closed=False)[:-1]
        cut = resample_polyline(np.vstack([arc[-1:], back, fwd]), spacing=0.5, closed=False)[1:]
        r = np.vstack([arc, cut])
        lab = np.concatenate([np.zeros(len(arc), bool), np.ones(len(cut), bool)])
        pose = make_transform(rng.uniform(-np.pi, np.pi), *rng.uniform(-30, 30, 2))
        pts.append(apply_transform(invert_transform(pose), r))
        labels.append(lab)
        poses.append(pose)
    return pts, labels, poses


def test_fit_circle_recovers_an_arc(rng: np.random.Generator) -> None:
    a = np.linspace(0.3, 1.4, 200)
    p = np.column_stack([5 + 80 * np.cos(a), -3 + 80 * np.sin(a)]) + rng.normal(0, 0.02, (200, 2))
    c = fit_circle(p)
    assert c is not None and abs(c.radius - 80) < 0.2 and np.linalg.norm(c.centre - [5, -3]) < 0.3


def test_each_wedge_has_two_junctions_at_the_rim_corners(rng: np.random.Generator) -> None:
    pts, labels, poses = _pie(rng)
    for p, lab, pose in zip(pts, labels, poses, strict=True):
        junctions, _ = find_junctions(p, lab)
        assert sorted(j.kind for j in junctions) == [RUN_END, RUN_START]
        for j in junctions:
            world = apply_transform(pose, j.point[None])[0]
            assert abs(np.linalg.norm(world) - RADIUS) < 0.3  # on the rim
            radial = world / np.linalg.norm(world)
            t = pose[:2, :2] @ j.tangent
            assert abs(t @ radial) < 0.05  # tangent to the rim
            assert np.cross(radial, t) * 1.0 > 0  # CCW travel along the rim
        es = edge_set_from_contour(FusedContour.from_points(p), lab)
        assert es.circle is not None and abs(es.circle.radius - RADIUS) < 0.3


def test_adjacent_wedges_match_through_their_junction(rng: np.random.Generator) -> None:
    pts, labels, poses = _pie(rng)
    for k in range(len(pts)):
        j = (k + 1) % len(pts)
        m = match_pair(FusedContour.from_points(pts[k]), FusedContour.from_points(pts[j]), a_use=labels[k],
                       b_use=labels[j])
        truth = invert_transform(poses[k]) @ poses[j]
        rot, trans = transform_error(m.transform, truth, at=pts[j].mean(axis=0))
        assert m.accepted and m.method == "junctions", m.reason
        assert rot < 0.5 and trans < 0.3


def test_pie_assembles_exactly(rng: np.random.Generator) -> None:
    pts, labels, poses = _pie(rng)
    ids = [f"w{k}" for k in range(len(pts))]
    frags = {i: FusedContour.from_points(p) for i, p in zip(ids, pts, strict=True)}
    plan = plan_assembly(frags, fracture=dict(zip(ids, labels, strict=True)))
    assert len(plan.assemblies) == 1 and not plan.unplaced
    a = plan.assemblies[0]
    world_anchor = poses[ids.index(a.anchor)]
    for p in a.placements:
        k = ids.index(p.id)
        rot, trans = transform_error(world_anchor @ p.transform, poses[k], at=pts[k].mean(axis=0))
        assert rot < 0.5 and trans < 0.5


def _fake(conf: float, jp: list[tuple[int, int]]) -> PairMatch:
    sb = ScoreBreakdown(conf, None, None, conf, 1.0, 10.0, 0.0, 10)
    return PairMatch(np.eye(3), sb, True, "", 1, "junctions", jp)


def test_a_junction_mates_with_one_fragment_only() -> None:
    good = {("a", "b"): _fake(0.9, [(0, 1)]), ("a", "c"): _fake(0.8, [(0, 0)]), ("b", "c"): _fake(0.7, [(0, 1)])}
    kept = exclusive_junction_matches(good)
    # a's junction 0 goes to b (better); b-c uses b's junction 0 and c's 1, both free.
    assert set(kept) == {("a", "b"), ("b", "c")}


def test_estimate_fracture_separates_rim_from_jagged_cuts(rng: np.random.Generator) -> None:
    pts, labels, _ = _pie(rng)
    for p, lab in zip(pts, labels, strict=True):
        est = estimate_fracture(p)
        assert np.mean(est == lab) > 0.85
