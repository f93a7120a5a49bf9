"""Candidate rigid transforms for a pair of edge sets, searched rather than assumed.

Every pair of equal-length contour segments (one per side, the second traversed backwards
because complementary boundaries of CCW contours run in opposite directions) gives a
closed-form rigid hypothesis. Hypotheses are ranked by segment fit, merged when they are close
in angle and translation, and ranked again by how many edge points they bring into contact.
This sweeps all relative rotations implicitly: each segment pairing fixes one.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from reassembly.geometry import apply_transform, arc_lengths
from reassembly.icp import rigid_fit_batch
from reassembly.matching.config import MatchConfig
from reassembly.matching.edgeset import EdgeSet


def segment_windows(es: EdgeSet, length_mm: float, stride_mm: float, n_points: int) -> np.ndarray:
    """(W, n_points, 2) arc-length-uniform windows along every run; a short run gives one window."""
    out = []
    for run in es.runs:
        pts = es.points[run]
        if len(pts) < 2:
            continue
        s = arc_lengths(pts, closed=False)
        total = s[-1]
        if total < 0.5 * length_mm:
            continue  # too short to constrain a rotation reliably
        starts = np.arange(0.0, max(total - length_mm, 0.0) + 1e-9, stride_mm)
        for s0 in starts:
            t = np.linspace(s0, min(s0 + length_mm, total), n_points)
            out.append(np.column_stack([np.interp(t, s, pts[:, 0]), np.interp(t, s, pts[:, 1])]))
    return np.asarray(out).reshape(-1, n_points, 2)


def hypotheses(A: EdgeSet, B: EdgeSet, cfg: MatchConfig) -> np.ndarray:
    """Candidate transforms (m, 3, 3) taking B's frame into A's, best first."""
    wa = segment_windows(A, cfg.window_len_mm, cfg.window_stride_mm, cfg.window_points)
    wb = segment_windows(B, cfg.window_len_mm, cfg.window_stride_mm, cfg.window_points)
    # Open edges (a single tactile frame) have no orientation convention: try both directions.
    wb = np.concatenate([wb[:, ::-1], wb]) if A.outline is None or B.outline is None else wb[:, ::-1]
    if len(wa) == 0 or len(wb) == 0:
        return np.zeros((0, 3, 3))
    na, nb = len(wa), len(wb)
    src = np.broadcast_to(wb[None], (na, nb, *wb.shape[1:])).reshape(-1, *wb.shape[1:])
    dst = np.broadcast_to(wa[:, None], (na, nb, *wa.shape[1:])).reshape(-1, *wa.shape[1:])
    T, rms = rigid_fit_batch(src, dst)
    keep = np.nonzero(rms <= cfg.max_window_rms_mm)[0]
    keep = keep[np.argsort(rms[keep])]
    T = T[keep]
    if len(T) == 0:
        return T
    # Merge near-duplicates: the best-fitting hypothesis of each (angle, translation) cell survives.
    ang = np.degrees(np.arctan2(T[:, 1, 0], T[:, 0, 0]))
    cell = np.column_stack([np.floor(ang / cfg.angle_bin_deg), np.floor(T[:, :2, 2] / cfg.translation_bin_mm)])
    _, first = np.unique(cell, axis=0, return_index=True)
    T = T[np.sort(first)][: 4 * cfg.max_hypotheses]
    # Rank by a soft contact count: a Gaussian kernel of width contact_tol/2 rewards tight contact
    # over long stretches; a hard count lets loose, spurious fits of jagged edges rank first.
    tree = cKDTree(A.points)
    sigma = 0.5 * cfg.contact_tol_mm
    soft = np.array([_soft_contact(tree, apply_transform(t, B.points), sigma) for t in T])
    order = np.argsort(-soft, kind="stable")
    return T[order][: cfg.max_hypotheses]


def _soft_contact(tree: cKDTree, points: np.ndarray, sigma: float) -> float:
    """Sum over ``points`` of exp(-(d / sigma)^2), d: distance to the tree's nearest point.

    The search is bounded at 5 sigma, where a point adds under 1e-10: the bound prunes the tree search
    (2-4x faster on exp5's panes, 240 hypotheses of 1-2.4k points) and leaves the ranking as it was.
    """
    d = tree.query(points, k=1, distance_upper_bound=5.0 * sigma)[0]
    d = d[np.isfinite(d)]
    return float(np.sum(np.exp(-(d / sigma) ** 2)))
