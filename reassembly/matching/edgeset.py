"""Edge point sets to be matched: ordered runs of boundary points with tactile samples."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from reassembly.contour import FusedContour, profile_edge_samples
from reassembly.geometry import arc_lengths
from reassembly.matching.junctions import Circle, Junction, find_junctions, intact_circle
from reassembly.matching.line import Line, intact_lines
from reassembly.types import TactileProfile


@dataclass
class EdgeSet:
    """Points (n, 2) in mm, ordered within each run; ``runs`` index into ``points``.

    ``outline`` is the closed fragment contour used to reject interpenetrating placements; None for
    open edges such as a single tactile frame.
    """

    points: np.ndarray
    height: np.ndarray
    gradient: np.ndarray
    runs: list[np.ndarray]
    outline: np.ndarray | None = None
    # Intact-outline structure (only when the fracture labels are known or estimated, not for touch-only
    # selections): junctions where the break meets the intact outline, and the rim circle if round.
    junctions: list[Junction] = field(default_factory=list)
    circle: Circle | None = None
    intact: np.ndarray | None = None  # (m, 2) intact outline points, for the pair's common rim fit
    lines: list[Line] = field(default_factory=list)  # straight intact sides (a pane's), when not round


def _circular_runs(sel: np.ndarray) -> list[np.ndarray]:
    """Contiguous runs of True in a circular bool array, as ordered index arrays."""
    idx = np.nonzero(sel)[0]
    if len(idx) == 0:
        return []
    if len(idx) == len(sel):
        return [idx]
    breaks = np.nonzero(np.diff(idx) > 1)[0]
    runs = np.split(idx, breaks + 1)
    if sel[0] and sel[-1] and len(runs) > 1:  # the run through the index origin
        runs = [np.concatenate([runs[-1], runs[0]])] + runs[1:-1]
    return runs


def edge_set_from_contour(contour: FusedContour, use: np.ndarray | None = None,
                          structure: bool | None = None) -> EdgeSet:
    """The fracture part of a contour: ``use`` if given, else its touch points, else all points.

    Touch points are the default because the robot samples fracture edges with touch; a
    vision-only contour falls back to the whole outline. ``structure`` (default: when ``use`` is
    given) adds the junctions and rim circle of the intact outline: ``use`` must then label the
    whole broken outline, which touch points (sparse presses) do not.
    """
    if structure is None:
        structure = use is not None
    junctions: list[Junction] = []
    circle = intact = None
    lines: list[Line] = []
    if structure and use is not None:
        junctions, _ = find_junctions(contour.points_mm, use)
        # The rim circle from the vision part of the intact outline: presses near a junction touch the
        # rim too, and each press carries the robot's pose error (0.3 mm / 1 deg), which the long arc
        # seen by the camera averages out. Touched rim is used only when under 15 mm of rim is seen.
        rim = ~np.asarray(use, dtype=bool)
        seen = rim & ~np.asarray(contour.touch, dtype=bool)
        step = np.diff(arc_lengths(contour.points_mm))
        rim = seen if step[seen].sum() >= 15.0 else rim
        circle = intact_circle(contour.points_mm, ~rim)
        intact = contour.points_mm[rim]
        if circle is None:
            lines = intact_lines(contour.points_mm, np.asarray(use, dtype=bool))
    if use is None:
        use = contour.touch if contour.touch.any() else np.ones(len(contour.points_mm), dtype=bool)
    use = np.asarray(use, dtype=bool)
    runs = _circular_runs(use)
    if not runs:
        raise ValueError("edge_set_from_contour: the selection is empty")
    order = np.concatenate(runs)
    sizes = np.cumsum([0] + [len(r) for r in runs])
    return EdgeSet(points=contour.points_mm[order], height=contour.height_mm[order],
                   gradient=contour.gradient[order],
                   runs=[np.arange(sizes[i], sizes[i + 1]) for i in range(len(runs))], outline=contour.points_mm,
                   junctions=junctions, circle=circle, intact=intact, lines=lines)


def edge_set_from_profile(profile: TactileProfile, window_px: int = 5) -> EdgeSet:
    """Edge pixels of one tactile frame in sensor mm, thinned to a polyline along their principal axis.

    The edge mask is a band a few pixels wide; averaging it in one-pixel bins along the principal
    axis gives an ordered centre line (fine for the nearly straight edge one frame sees).
    """
    px, h, g = profile_edge_samples(profile, window_px)
    if len(px) < 3:
        raise ValueError(f"edge_set_from_profile: only {len(px)} edge pixels")
    pts = px * profile.mm_per_px
    c = pts - pts.mean(axis=0)
    axis = np.linalg.svd(c, full_matrices=False)[2][0]
    t = c @ axis
    b = np.floor((t - t.min()) / profile.mm_per_px).astype(int)
    used, inv = np.unique(b, return_inverse=True)
    cnt = np.bincount(inv)

    def mean(x: np.ndarray) -> np.ndarray:
        return np.bincount(inv, weights=np.nan_to_num(x), minlength=len(used)) / cnt

    P = np.column_stack([mean(pts[:, 0]), mean(pts[:, 1])])
    G = np.column_stack([mean(g[:, 0]), mean(g[:, 1])])
    return EdgeSet(points=P, height=mean(h), gradient=G, runs=[np.arange(len(P))])
