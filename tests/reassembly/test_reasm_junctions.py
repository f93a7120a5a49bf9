"""Intact-outline structure (junctions, rim circle) and junction-driven matching on a cut pie."""
from __future__ import annotations

import numpy as np

from reassembly.assembly import compute_pair_matches, exclusive_junction_matches, plan_assembly
from reassembly.contour import FusedContour
from reassembly.geometry import apply_transform, invert_transform, make_transform, resample_polyline, transform_error
from reassembly.matching import match_pair
from reassembly.matching.config import MatchConfig
from reassembly.matching.edgeset import edge_set_from_contour
from reassembly.matching.junctions import (
    RUN_END,
    RUN_START,
    estimate_fracture,
    find_junctions,
    fit_circle,
    fit_circles_common_radius,
)
from reassembly.matching.pairwise import PairMatch, ScoreBreakdown
from reassembly.matching.rim import pair_rim, rim_sweep_hypotheses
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


def _wobble(points: np.ndarray, rng: np.random.Generator, amp_mm: float, scale_mm: float,
            spacing_mm: float = 0.5) -> np.ndarray:
    """A closed outline displaced along its normal by smooth noise: a segmentation-like mask edge."""
    from scipy.ndimage import gaussian_filter1d

    w = gaussian_filter1d(rng.normal(0, 1, len(points)), scale_mm / spacing_mm, mode="wrap")
    w *= amp_mm / w.std()
    t = np.roll(points, -1, axis=0) - np.roll(points, 1, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    return points + np.column_stack([t[:, 1], -t[:, 0]]) * w[:, None]


def test_common_radius_fit_pins_a_short_arc_on_the_long_ones_rim(rng: np.random.Generator) -> None:
    a_long, a_short = np.linspace(0, np.radians(100), 700), np.linspace(2.0, 2.0 + np.radians(12), 80)
    long_arc = 80 * np.column_stack([np.cos(a_long), np.sin(a_long)]) + rng.normal(0, 0.3, (700, 2))
    short_arc = 80 * np.column_stack([np.cos(a_short), np.sin(a_short)]) + rng.normal(0, 0.3, (80, 2))
    own = fit_circle(short_arc)
    assert own is not None and abs(own.radius - 80) > 20  # on its own the short arc's radius is noise
    ca, cb = fit_circles_common_radius(long_arc, short_arc, np.zeros(2), np.zeros(2))
    assert abs(ca.radius - 80) < 0.5 and np.linalg.norm(cb.centre) < 2.0 and np.linalg.norm(ca.centre) < 0.5
    assert ca.rms < 0.5 and cb.rms < 0.5
    # Two different rims: one side cannot follow the shared radius.
    other = 60 * np.column_stack([np.cos(a_long), np.sin(a_long)]) + rng.normal(0, 0.3, (700, 2))
    assert max(c.rms for c in fit_circles_common_radius(long_arc, other)) > 1.0


def _noisy_pie_pairs(rng: np.random.Generator):
    pts, labels, poses = _pie(rng)
    pts = [_wobble(p, rng, 0.5, 3.0) for p in pts]
    es = [edge_set_from_contour(FusedContour.from_points(p), lab) for p, lab in zip(pts, labels, strict=True)]
    for k in range(len(pts)):
        j = (k + 1) % len(pts)
        yield es[k], es[j], poses[k], poses[j], pts[j]


def _tangent_error_deg(es, pose: np.ndarray) -> float:
    """Worst angle between a junction's tangent and the true rim tangent (disc centred at the origin)."""
    worst = 0.0
    for jn in es.junctions:
        radial = apply_transform(pose, jn.point[None])[0]
        radial /= np.linalg.norm(radial)
        worst = max(worst, float(np.degrees(np.arcsin(min(1.0, abs((pose[:2, :2] @ jn.tangent) @ radial))))))
    return worst


def test_pair_rim_takes_junction_tangents_from_the_shared_circle() -> None:
    cfg = MatchConfig()
    before, after = [], []
    for seed in range(3):
        for A, B, pose_a, pose_b, _ in _noisy_pie_pairs(np.random.default_rng(seed)):
            A2, B2 = pair_rim(A, B, cfg)
            assert A2.circle is not None and A2.circle.radius == B2.circle.radius
            assert abs(A2.circle.radius - RADIUS) < 2.0
            before += [_tangent_error_deg(A, pose_a), _tangent_error_deg(B, pose_b)]
            after += [_tangent_error_deg(A2, pose_a), _tangent_error_deg(B2, pose_b)]
    assert np.median(after) < 2.0 and np.median(after) < 0.5 * np.median(before)
    assert max(after) < 4.0


def test_rim_sweep_proposes_the_true_rotation_about_the_rim_centre() -> None:
    cfg = MatchConfig()
    found = []
    for seed in range(3):
        for A, B, pose_a, pose_b, pts_b in _noisy_pie_pairs(np.random.default_rng(seed)):
            A2, B2 = pair_rim(A, B, cfg)
            H = rim_sweep_hypotheses(A2, B2, cfg)
            assert 0 < len(H) <= 4
            truth = invert_transform(pose_a) @ pose_b
            errs = [transform_error(T, truth, at=pts_b.mean(axis=0)) for T in H]
            found.append(any(r < 6.0 and t < 3.0 for r, t in errs))
    assert np.mean(found) >= 0.75


def test_placements_on_a_closed_ring_are_verified_and_a_bare_tree_is_not(rng: np.random.Generator) -> None:
    pts, labels, _ = _pie(rng)
    ids = [f"w{k}" for k in range(len(pts))]
    frags = {i: FusedContour.from_points(p) for i, p in zip(ids, pts, strict=True)}
    fracture = dict(zip(ids, labels, strict=True))
    pairs = compute_pair_matches(frags, fracture=fracture)
    ring = plan_assembly(frags, pairs, fracture=fracture).assemblies[0]
    assert len(ring.placements) == 4 and any(lc.consistent for lc in ring.loops)
    assert all(p.verified for p in ring.placements[1:])
    # Without one of the ring's matches no cycle is left: every placement rests on one match alone.
    cut = {k: m for k, m in pairs.items() if k != ("w0", "w1")}
    chain = plan_assembly(frags, cut, fracture=fracture).assemblies[0]
    assert len(chain.placements) == 4 and not any(p.verified for p in chain.placements[1:])


def test_rim_centred_pose_trusts_the_centres_as_far_as_their_covariance_allows() -> None:
    """Centres known to 0.01 mm fix the translation; centres known to 10 mm along the rim let the
    ICP's own slide along the rim tangent through, and only along it."""
    from reassembly.matching.edgeset import EdgeSet
    from reassembly.matching.junctions import Circle
    from reassembly.matching.rim import rim_centred

    cfg = MatchConfig()
    pts = np.column_stack([np.zeros(40), np.linspace(-10, 10, 40)])  # a break along y at x = 0 ...
    centre = np.array([-100.0, 0.0])  # ... with the rim centre 100 mm to its left: the rim tangent is y

    def es(cov: float) -> EdgeSet:
        return EdgeSet(pts, np.full(40, np.nan), np.zeros((40, 2)), [np.arange(40)], None, [],
                       Circle(centre.copy(), 100.0, 0.1, np.eye(2) * cov))

    T = make_transform(0.0, 0.4, 1.5)  # the ICP's pose: 0.4 mm across the rim, 1.5 mm along it
    sure = rim_centred(es(1e-4), es(1e-4), T, cfg)
    assert np.allclose(sure[:2, 2], [0.0, 0.0], atol=1e-3)
    loose = rim_centred(es(100.0), es(100.0), T, cfg)
    assert abs(loose[0, 2]) < 1e-6 and 1.45 < loose[1, 2] < 1.5  # the slide along y passes, x does not
    assert np.allclose(loose[:2, :2], T[:2, :2])


def test_a_junction_pose_needs_the_contact_length_a_segment_match_needs(rng: np.random.Generator) -> None:
    # Adjacent wedges meet over their whole cut (~50 mm). With the floor above that the junction match
    # is refused and says why; with no floor (the old rule: any contact) it is accepted. On the demo's
    # tuning seeds the junction poses refused this way (1-4 mm of contact) were all strangers.
    pts, labels, _ = _pie(rng)
    a, b = FusedContour.from_points(pts[0]), FusedContour.from_points(pts[1])
    m = match_pair(a, b, MatchConfig(), a_use=labels[0], b_use=labels[1])
    assert m.method == "junctions" and m.accepted and m.scores.contact_mm > 20.0
    floor = m.scores.contact_mm + 1.0
    high = match_pair(a, b, MatchConfig(min_contact_mm=floor), a_use=labels[0], b_use=labels[1])
    assert high.method == "junctions" and not high.accepted and f"< {floor}" in high.reason
    assert match_pair(a, b, MatchConfig(min_contact_mm=0.0), a_use=labels[0], b_use=labels[1]).accepted
