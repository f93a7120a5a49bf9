"""Side presses of one fragment registered to each other where they overlap (tactile stitching).

Each side press is placed in the fragment's frame by the robot's belief of where the gel was, off by its pose
error (0.3 mm and 1 deg per press in the simulation, independent from press to press). Where two presses touched
the same stretch of edge, their top-view edge points (``touch_outline.touched_edge_points``) should lie on one
line; the disagreement across the edge measures the difference of their pose errors. Not exactly: placed at
their true poses, overlapping presses of demo tuning seed 100 still disagree by 0.12 mm (median of the pair
means; sd 0.2 mm), and a tilted retouch against a vertical press by up to 0.9 mm (the gel meets a slanted face
elsewhere across the thickness), so pairs of different tilt are not used and a pair weighs as 0.2 mm against
the presses' 0.3 mm. ``stitch_presses`` fits one small rigid correction per
press (translation and rotation about its centre) by least squares: every overlapping pair's points pulled onto
each other across the edge, every press held to its belief by its pose error as a Gaussian prior. Two presses
that overlap end up at the mean of their errors; a chain of overlaps spreads that averaging along the outline.
What no overlap constrains (a press alone, the whole set's common error) stays where the prior keeps it.

The corrected presses then redraw the outline as before (``touch_outline.fuse_touched_edge``).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from reassembly import _validate as v
from reassembly.face_match import FacePatch
from reassembly.touch_outline import touched_edge_points


@dataclass(frozen=True)
class StitchConfig:
    """``press_sigma_mm`` / ``press_sigma_deg``: one press's pose error (the prior); ``pair_sigma_mm``: the error of
    one overlapping pair's offset across the edge (the reconstructed recess of two frames); ``overlap_mm``: edge
    points of two presses this close are one stretch of edge; ``max_normal_deg``: presses whose directions differ
    more are on different sides (a corner) and are not paired; ``min_points``: the overlap a pair needs."""

    press_sigma_mm: float = 0.3
    press_sigma_deg: float = 1.0
    pair_sigma_mm: float = 0.2
    overlap_mm: float = 1.5
    max_normal_deg: float = 30.0
    min_points: int = 8

    def __post_init__(self) -> None:
        v.positive(self, "press_sigma_mm", "press_sigma_deg", "pair_sigma_mm", "overlap_mm", "max_normal_deg")
        v.positive_int(self, "min_points")


@dataclass
class StitchResult:
    patches: list[FacePatch]  # the presses with their corrected poses (same order)
    corrections: np.ndarray  # (P, 3): per press (dx mm, dy mm, dtheta rad), fragment frame, about its centre
    pairs: int  # overlapping pairs used

    def summary(self) -> dict:
        c = self.corrections
        return {"pairs": self.pairs, "presses": len(c),
                "median_shift_mm": round(float(np.median(np.hypot(c[:, 0], c[:, 1]))), 4) if len(c) else 0.0,
                "median_rotation_deg": round(float(np.degrees(np.median(np.abs(c[:, 2])))), 4) if len(c) else 0.0}


def _perp(d: np.ndarray) -> np.ndarray:
    return np.column_stack([-d[:, 1], d[:, 0]])


def _moved(p: FacePatch, c: np.ndarray) -> FacePatch:
    """``p`` moved rigidly by correction ``c`` = (dx, dy, dtheta) about its own centre."""
    ca, sa = np.cos(c[2]), np.sin(c[2])
    R = np.array([[ca, -sa], [sa, ca]])
    out = replace(p, centre_mm=np.asarray(p.centre_mm, float) + c[:2], axis=R @ p.axis, normal=R @ p.normal)
    out._fft_cache = {}  # the pose changed; the relief's own FFTs would not, but keep nothing stale
    return out


def stitch_presses(patches: Sequence[FacePatch], config: StitchConfig | None = None) -> StitchResult:
    """Per-press rigid corrections that make overlapping presses agree (module docstring)."""
    cfg = config or StitchConfig()
    patches = list(patches)
    P = len(patches)
    pts = [touched_edge_points([p]) for p in patches]
    centres = [np.asarray(p.centre_mm, float) for p in patches]
    trees = [cKDTree(x) if len(x) else None for x in pts]
    prior = np.tile([1.0 / cfg.press_sigma_mm**2, 1.0 / cfg.press_sigma_mm**2,
                     1.0 / np.radians(cfg.press_sigma_deg) ** 2], P)
    H = np.diag(prior)
    g = np.zeros(3 * P)
    cos_max = np.cos(np.radians(cfg.max_normal_deg))
    n_pairs = 0
    for k in range(P):
        for m in range(k + 1, P):
            if trees[k] is None or trees[m] is None or float(patches[k].normal @ patches[m].normal) < cos_max:
                continue
            # A tilted gel meets a slanted face elsewhere across the thickness than a vertical one: their
            # edge points are not one line (at the true poses such pairs disagree by up to 0.9 mm).
            if abs(float(patches[k].meta.get("tilt_deg", 0.0)) - float(patches[m].meta.get("tilt_deg", 0.0))) > 2.0:
                continue
            d, i = trees[k].query(pts[m], distance_upper_bound=cfg.overlap_mm)
            ok = np.isfinite(d)
            if ok.sum() < cfg.min_points:
                continue
            pm, qk = pts[m][ok], pts[k][i[ok]]
            n = patches[k].normal + patches[m].normal
            n = n / np.linalg.norm(n)
            r = (pm - qk) @ n  # how far m's edge lies from k's, across the edge
            # d r / d (m's correction) = [n, perp(pm - c_m) . n]; d r / d (k's) = -[n, perp(qk - c_k) . n]
            Jm = np.column_stack([np.full(len(pm), n[0]), np.full(len(pm), n[1]), _perp(pm - centres[m]) @ n])
            Jk = -np.column_stack([np.full(len(qk), n[0]), np.full(len(qk), n[1]), _perp(qk - centres[k]) @ n])
            # The pair's points share one reconstruction error: the pair is about two measurements (offset and
            # turn), not one per column.
            w = 2.0 / (cfg.pair_sigma_mm**2 * len(r))
            J = np.zeros((len(r), 3 * P))
            J[:, 3 * m:3 * m + 3], J[:, 3 * k:3 * k + 3] = Jm, Jk
            H += w * J.T @ J
            g -= w * J.T @ r
            n_pairs += 1
    corr = np.linalg.solve(H, g).reshape(P, 3) if P else np.zeros((0, 3))
    return StitchResult([_moved(p, c) for p, c in zip(patches, corr, strict=True)], corr, n_pairs)
