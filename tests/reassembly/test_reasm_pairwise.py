"""Pairwise matcher on two halves of a disc cut along a jagged line."""
from __future__ import annotations

import numpy as np

from reassembly.geometry import apply_transform, invert_transform, make_transform, transform_error
from reassembly.matching import MatchConfig, match_pair, match_profiles, score_transform
from reassembly.matching.edgeset import edge_set_from_contour
from reassembly.matching.flip import complement_gradients, flip_profile
from reassembly.synth import cut_disc, edge_profile, jagged_line


def test_two_halves_of_cut_disc_match_with_correct_transform(rng: np.random.Generator) -> None:
    scene = cut_disc(rng, n_pieces=2)
    a, b = scene.fragments["p0"], scene.fragments["p1"]
    m = match_pair(a, b)
    truth = invert_transform(scene.poses["p0"]) @ scene.poses["p1"]
    rot, trans = transform_error(m.transform, truth, at=b.points_mm.mean(axis=0))
    assert m.accepted, m.reason
    assert rot < 0.5 and trans < 0.3
    s = m.scores
    assert s.edge > 0.85 and s.grad is not None and s.grad > 0.6 and s.height is not None and s.height > 0.85
    cfg = MatchConfig()
    assert abs(s.total - (cfg.w_edge * s.edge + cfg.w_grad * s.grad + cfg.w_height * s.height)) < 1e-9
    assert s.overlap < 0.01 and s.coverage > 0.9


def test_truth_outscores_perturbed_transforms(rng: np.random.Generator) -> None:
    scene = cut_disc(rng, n_pieces=2)
    A = edge_set_from_contour(complement_gradients(scene.fragments["p0"]))
    B = edge_set_from_contour(scene.fragments["p1"])
    truth = invert_transform(scene.poses["p0"]) @ scene.poses["p1"]
    cfg = MatchConfig()
    best = score_transform(A, B, truth, cfg).total
    c = B.points.mean(axis=0)
    for dtheta, dx in ((2.0, 0.0), (0.0, 1.5), (5.0, 3.0)):
        # perturb about the fragment centroid
        P = make_transform(0.0, *c) @ make_transform(np.radians(dtheta), dx, 0.0) @ make_transform(0.0, *(-c))
        assert score_transform(A, B, truth @ P, cfg).total < best


def test_vision_only_contours_still_match(rng: np.random.Generator) -> None:
    scene = cut_disc(rng, n_pieces=2)
    a, b = scene.fragments["p0"], scene.fragments["p1"]
    m = match_pair(type(a).from_points(a.points_mm), type(b).from_points(b.points_mm), a_use=a.touch,
                   b_use=b.touch)
    truth = invert_transform(scene.poses["p0"]) @ scene.poses["p1"]
    rot, trans = transform_error(m.transform, truth, at=b.points_mm.mean(axis=0))
    assert rot < 0.5 and trans < 0.3
    assert m.scores.grad is None and m.scores.height is None and m.scores.total == m.scores.edge


def test_match_profiles_in_sensor_space(rng: np.random.Generator) -> None:
    # One frame of a jagged edge, and the "other sensor's" view: the same frame mirrored, then rigidly moved.
    poly = np.vstack([jagged_line(rng, np.array([0.0, 0.0]), np.array([12.0, 0.0]), 0.5, 0.25), [[12, -8], [0, -8]]])
    p1 = edge_profile(rng, poly, np.array([6.0, 0.0]), np.pi / 2, shape=(200, 120), mm_per_px=0.05)
    f = flip_profile(p1)
    m = match_profiles(p1, f, MatchConfig(window_len_mm=4.0, window_stride_mm=0.5, min_contact_mm=2.0))
    # p2 == flipped p1, so the transform (sensor-2 mm -> flipped sensor-1 mm) is the identity.
    pts = np.argwhere(f.edge_mask)[:, ::-1] * f.mm_per_px
    assert np.median(np.linalg.norm(apply_transform(m.transform, pts) - pts, axis=1)) < 0.1
