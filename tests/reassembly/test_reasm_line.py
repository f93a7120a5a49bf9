"""The straight-side constraint (matching/line.py) on a pane cut corner to side, with mask-like wobble."""
from __future__ import annotations

import numpy as np
import pytest

from reassembly.contour import FusedContour
from reassembly.geometry import (
    apply_transform,
    invert_transform,
    make_transform,
    resample_polyline,
    tangents_and_inward_normals,
    transform_error,
)
from reassembly.matching import match_pair
from reassembly.matching.config import MatchConfig
from reassembly.matching.edgeset import edge_set_from_contour
from reassembly.matching.line import intact_lines, line_centred
from reassembly.synth import jagged_line


def _part(points: np.ndarray, fracture: bool) -> tuple[np.ndarray, np.ndarray]:
    p = resample_polyline(points, spacing=0.25, closed=False)[:-1]
    return p, np.full(len(p), fracture)


def _pane(rng: np.random.Generator, wobble_mm: float) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray]:
    """A 120 x 80 mm pane broken by one jagged cut from its top side to its right side.

    Returns per piece (points in its own frame, fracture labels) and the true pair transform
    (piece B frame -> piece A frame). ``wobble_mm``: smooth boundary noise, as a mask would have.
    """
    p0, p1 = np.array([50.0, 80.0]), np.array([120.0, 25.0])
    cut = jagged_line(rng, p0, p1, 2.0, 0.8)
    # A: the top-right corner piece, CCW: right side up, top side left, then the cut back down.
    a_parts = [_part(np.array([p1, [120.0, 80.0]]), False), _part(np.array([[120.0, 80.0], p0]), False),
               _part(cut, True)]
    # B: the rest, CCW: bottom, right side up to the cut, the cut back up to the top, top side, left side.
    b_parts = [_part(np.array([[0.0, 0.0], [120.0, 0.0], p1]), False), _part(cut[::-1], True),
               _part(np.array([p0, [0.0, 80.0], [0.0, 0.0]]), False)]
    out_pts, out_lab, poses = [], [], []
    for parts in (a_parts, b_parts):
        pts = np.vstack([p for p, _ in parts])
        lab = np.concatenate([lab for _, lab in parts])
        if wobble_mm > 0:  # smooth noise along the normal (a few harmonics of the outline)
            s = np.linspace(0, 2 * np.pi, len(pts), endpoint=False)
            k = np.arange(8, 40)
            amp = rng.normal(0, 1, len(k)) / k
            wob = (amp[:, None] * np.sin(k[:, None] * s[None] + rng.uniform(0, 2 * np.pi, len(k))[:, None])).sum(0)
            wob *= wobble_mm / max(np.std(wob), 1e-9)
            _, normal = tangents_and_inward_normals(pts)
            pts = pts + wob[:, None] * normal
        pose = make_transform(rng.uniform(-np.pi, np.pi), *rng.uniform(-40, 40, 2))  # piece -> pane frame
        out_pts.append(apply_transform(invert_transform(pose), pts))
        out_lab.append(lab)
        poses.append(pose)
    return out_pts, out_lab, invert_transform(poses[0]) @ poses[1]


def _errors(seed: int, wobble_mm: float, use_lines: bool) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    (pa, pb), (la, lb), T_true = _pane(rng, wobble_mm)
    cfg = MatchConfig(use_lines=use_lines)
    m = match_pair(FusedContour.from_points(pa), FusedContour.from_points(pb), cfg, la, lb)
    return transform_error(m.transform, T_true, at=pb.mean(axis=0))


def test_intact_lines_finds_the_straight_sides() -> None:
    (pa, pb), (la, lb), _ = _pane(np.random.default_rng(0), 0.0)
    lines_a, lines_b = intact_lines(pa, la), intact_lines(pb, lb)
    assert len(lines_a) == 2  # right side piece and top side piece
    assert len(lines_b) == 4  # bottom, right below the cut, top left of the cut, left
    assert all(line.rms_mm < 0.05 for line in lines_a + lines_b)
    # A round rim gives no lines.
    a = np.linspace(0, 1.5 * np.pi, 600)
    arc = 70 * np.column_stack([np.cos(a), np.sin(a)])
    assert intact_lines(arc, np.zeros(len(arc), bool)) == []


def test_line_centred_snaps_a_near_pose_onto_the_shared_side() -> None:
    (pa, pb), (la, lb), T_true = _pane(np.random.default_rng(1), 0.0)
    A = edge_set_from_contour(FusedContour.from_points(pa), la)
    B = edge_set_from_contour(FusedContour.from_points(pb), lb)
    near = make_transform(np.radians(2.0), 0.8, -0.6) @ T_true  # 2 deg / 1 mm off
    T = line_centred(A, B, near, MatchConfig())
    assert T is not None
    rot_err, _ = transform_error(T, T_true)
    assert rot_err < 0.3  # the side fixes the rotation; the slide is what the fit left
    far = make_transform(np.radians(20.0), 0, 0) @ T_true
    assert line_centred(A, B, far, MatchConfig()) is None


@pytest.mark.slow
def test_the_line_constraint_recovers_a_pane_from_wobbly_outlines() -> None:
    """On 0.5 mm mask-like wobble the junction tangents are off by degrees; the sides are not.
    Negative control: the same cases without the constraint miss the tolerance more often."""
    with_lines = [_errors(seed, 0.5, True) for seed in range(6)]
    without = [_errors(seed, 0.5, False) for seed in range(6)]
    ok_with = sum(r <= 2.0 and t <= 1.0 for r, t in with_lines)
    ok_without = sum(r <= 2.0 and t <= 1.0 for r, t in without)
    assert ok_with >= 5, with_lines
    assert np.median([r for r, _ in with_lines]) < np.median([r for r, _ in without]), (with_lines, without)
    assert ok_with > ok_without, (with_lines, without)


if __name__ == "__main__":  # the per-seed errors, for the docs
    for lines in (True, False):
        print(lines, [tuple(round(x, 2) for x in _errors(s, 0.5, lines)) for s in range(6)])
