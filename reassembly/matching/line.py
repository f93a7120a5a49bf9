"""The straight-side constraint: what the rim circle gives dishes, a pane's intact sides give panes.

Two mates that share a side of a pane have their intact pieces of that side on one line: the
rotation and the offset across the side are fixed by tens of millimetres of straight outline, which
a segmentation mask's wobble hardly moves, while the junction tangent the pose otherwise takes its
rotation from is fitted on a few millimetres next to a corner (6-20 deg off on noisy masks). What
the line leaves free is one slide along it; the fracture contact (ICP, the junctions) and the touched
faces fix that.

Both pieces are traversed counter-clockwise with the pane's inside on the left, so along a shared
side they travel the same way: the constraint is R d_B = d_A with B's line on A's.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

from reassembly.geometry import apply_transform, arc_lengths, make_transform, rotation_part
from reassembly.matching.config import MatchConfig
from reassembly.matching.junctions import circular_runs, corner_positions

if TYPE_CHECKING:  # EdgeSet holds Lines: a runtime import would be circular
    from reassembly.matching.edgeset import EdgeSet


@dataclass
class Line:
    """A straight piece of intact outline: ``point`` on it, unit ``direction`` of travel (CCW outline),
    the extent ``span`` (s0, s1) of its points along the direction measured from ``point``."""

    point: np.ndarray
    direction: np.ndarray
    span: tuple[float, float]
    rms_mm: float

    @property
    def length_mm(self) -> float:
        return self.span[1] - self.span[0]


def intact_lines(points: np.ndarray, fracture: np.ndarray, min_length_mm: float = 15.0, max_rms_mm: float = 0.6,
                 corner_deg: float = 45.0, corner_window_mm: float = 2.0) -> list[Line]:
    """Straight sides of the intact outline of a closed CCW contour with per-point fracture labels.

    Each intact run is cut at its corners (turn > ``corner_deg`` over ``corner_window_mm`` chords,
    ``junctions.corner_positions``), the rounding next to each corner dropped; a piece of at least
    ``min_length_mm`` whose points lie within ``max_rms_mm`` RMS of their principal axis is a side.
    A round rim gives none: 15 mm of a 70 mm radius is already 0.4 mm off its chord at the middle,
    and round fragments take the rim circle anyway (``rim.pair_rim``).
    """
    pts = np.asarray(points, dtype=float)
    lab = np.asarray(fracture, dtype=bool)
    out: list[Line] = []
    if lab.all():
        return out
    step = np.diff(arc_lengths(pts))
    for run in circular_runs(~lab):
        if len(run) < 3:
            continue
        cum = np.concatenate([[0.0], np.cumsum(step[run[:-1]])])
        corners = corner_positions(pts[run], cum, corner_window_mm, corner_deg) if len(run) < len(pts) else []
        cuts = [-np.inf] + [cum[c] for c in corners] + [np.inf]
        for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
            piece = run[(cum > lo + corner_window_mm) & (cum < hi - corner_window_mm)]
            if len(piece) < 3:
                continue
            p = pts[piece]
            centre = p.mean(axis=0)
            d = np.linalg.svd(p - centre, full_matrices=False)[2][0]
            if float(d @ (p[-1] - p[0])) < 0:  # direction of travel
                d = -d
            s = (p - centre) @ d
            resid = (p - centre) @ np.array([-d[1], d[0]])
            rms = float(np.sqrt(np.mean(resid**2)))
            if s.max() - s.min() >= min_length_mm and rms <= max_rms_mm:
                out.append(Line(centre, d, (float(s.min()), float(s.max())), rms))
    return out


def _aligning_rotation(la: Line, lb: Line) -> float:
    """Angle that turns B's direction onto A's."""
    return float(np.arctan2(la.direction[1], la.direction[0]) - np.arctan2(lb.direction[1], lb.direction[0]))


def _on_line(la: Line, lb: Line, slide: float) -> np.ndarray:
    """The transform with B's line on A's, B's line point ``slide`` mm along A's from A's line point."""
    th = _aligning_rotation(la, lb)
    R = make_transform(th)[:2, :2]
    t = la.point + slide * la.direction - R @ lb.point
    return make_transform(th, *t)


def line_hypotheses(A: EdgeSet, B: EdgeSet, cfg: MatchConfig, sweep_mm: float = 4.0,
                    step_mm: float = 0.25) -> list[np.ndarray]:
    """Poses with a side of B on a side of A, end to end: B's side right after A's (B follows A along
    the travel direction) or right before it, each slid within ``sweep_mm`` to the most fracture
    points in the slant band (less B's outline pushed deeper than the band into A)."""
    if not A.lines or not B.lines or A.outline is None or B.outline is None:
        return []
    tree = cKDTree(A.points)
    # The rim sweep's depth raster; imported here because rim -> edgeset -> line would be a cycle.
    from reassembly.matching.rim import _inside_depth, _lookup

    depth, origin = _inside_depth(A.outline, cfg.overlap_raster_mm)
    out: list[tuple[float, np.ndarray]] = []
    offsets = np.arange(-sweep_mm, sweep_mm + 1e-9, step_mm)
    for la in A.lines:
        for lb in B.lines:
            # Along A's line, B's side spans [slide + s0_b, slide + s1_b]; end to end with A's [s0_a, s1_a].
            for base in (la.span[1] - lb.span[0], la.span[0] - lb.span[1]):
                best: tuple[float, np.ndarray] | None = None
                for off in offsets:
                    T = _on_line(la, lb, base + off)
                    d, _ = tree.query(apply_transform(T, B.points), k=1, distance_upper_bound=cfg.band_mm)
                    deep = _lookup(depth, origin, cfg.overlap_raster_mm, apply_transform(T, B.outline)) > cfg.band_mm
                    score = float(np.mean(np.isfinite(d)) - np.mean(deep))
                    if best is None or score > best[0]:
                        best = (score, T)
                if best is not None and best[0] >= cfg.min_band_coverage:
                    out.append(best)
    out.sort(key=lambda x: -x[0])
    return [T for _, T in out[: cfg.line_top]]


def line_centred(A: EdgeSet, B: EdgeSet, T: np.ndarray, cfg: MatchConfig) -> np.ndarray | None:
    """T projected onto the shared-side constraint: B's side laid exactly on A's, T's slide along it kept;
    None when no side of B lies along a side of A under T (within ``line_angle_deg`` / ``line_offset_mm``,
    and the two sides adjoining within ``line_gap_mm``)."""
    if not A.lines or not B.lines:
        return None
    R = rotation_part(T)
    best: tuple[float, np.ndarray] | None = None
    for la in A.lines:
        n_a = np.array([-la.direction[1], la.direction[0]])
        for lb in B.lines:
            db = R @ lb.direction
            ang = np.degrees(np.arccos(np.clip(float(db @ la.direction), -1.0, 1.0)))
            pb = apply_transform(T, lb.point[None])[0]
            off = float((pb - la.point) @ n_a)
            if ang > cfg.line_angle_deg or abs(off) > cfg.line_offset_mm:
                continue
            slide = float((pb - la.point) @ la.direction)
            lo_b, hi_b = slide + lb.span[0], slide + lb.span[1]
            gap = max(lo_b - la.span[1], la.span[0] - hi_b)  # < 0: the sides overlap along the line
            if gap > cfg.line_gap_mm or gap < -cfg.line_gap_mm:
                continue
            weight = min(la.length_mm, lb.length_mm)
            if best is None or weight > best[0]:
                best = (weight, _on_line(la, lb, slide))
    return None if best is None else best[1]

__all__ = ["Line", "intact_lines", "line_centred", "line_hypotheses"]
