"""Transform candidates and pose refinement from the intact outline (junctions and the rim circle).

Why: straight cuts and smooth rim arcs give many equally good local fits of fracture points (the
measured failure of complete-fracture matching). The intact outline is a global constraint: mates
meet at a junction with continuous tangent, and a round object's fragments share one rim circle.
A junction pair proposes a transform; the rim circle, when both fragments have one, pins the
translation (the circle fit uses tens of millimetres of arc, so its centre is far better
determined than any single contour point).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from reassembly.geometry import apply_transform, make_transform, rotation_part
from reassembly.icp import rigid_fit
from reassembly.matching.config import MatchConfig
from reassembly.matching.edgeset import EdgeSet
from reassembly.matching.junctions import Junction


def _angle(v: np.ndarray) -> float:
    return float(np.arctan2(v[1], v[0]))


def junction_transform(ja: Junction, jb: Junction) -> np.ndarray:
    """B -> A transform putting jb on ja with jb's intact tangent along ja's."""
    theta = _angle(ja.tangent) - _angle(jb.tangent)
    R = make_transform(theta)
    t = ja.point - R[:2, :2] @ jb.point
    return make_transform(theta, *t)


def junction_hypotheses(A: EdgeSet, B: EdgeSet) -> list[np.ndarray]:
    """One transform per complementary junction pair (A's run start with B's run end and vice versa)."""
    return [junction_transform(ja, jb) for ja in A.junctions for jb in B.junctions if ja.kind == -jb.kind]


def _circles_compatible(A: EdgeSet, B: EdgeSet, cfg: MatchConfig) -> bool:
    if A.circle is None or B.circle is None:
        return False
    ra, rb = A.circle.radius, B.circle.radius
    return abs(ra - rb) <= cfg.rim_radius_tol * max(ra, rb)


def matched_junctions(A: EdgeSet, B: EdgeSet, T: np.ndarray, cfg: MatchConfig) -> list[tuple[int, int]]:
    """Indices (in A.junctions, B.junctions) of complementary pairs that coincide under T."""
    R = rotation_part(T)
    out = []
    cos_tol = np.cos(np.radians(cfg.junction_angle_deg))
    for ib, jb in enumerate(B.junctions):
        p = apply_transform(T, jb.point[None])[0]
        t = R @ jb.tangent
        for ia, ja in enumerate(A.junctions):
            close = np.linalg.norm(p - ja.point) <= cfg.junction_tol_mm
            if ja.kind == -jb.kind and close and t @ ja.tangent >= cos_tol:
                out.append((ia, ib))
    return out


def rim_refine(A: EdgeSet, B: EdgeSet, T: np.ndarray,
               cfg: MatchConfig) -> tuple[np.ndarray, list[tuple[int, int]], bool]:
    """Re-fit T to the coinciding junctions (and the shared rim centre); returns (T, junction index
    pairs used, circle used).

    With the circle, junction + centre are two point pairs: rotation and translation both follow.
    Without it (a pane's straight side) the rotation comes from the tangents and the translation
    from the junction points.
    """
    pairs = matched_junctions(A, B, T, cfg)
    if not pairs:
        return T, [], False
    src = [B.junctions[ib].point for _, ib in pairs]
    dst = [A.junctions[ia].point for ia, _ in pairs]
    w = [1.0] * len(pairs)
    circle = False
    if _circles_compatible(A, B, cfg):
        cb = apply_transform(T, B.circle.centre[None])[0]
        if np.linalg.norm(cb - A.circle.centre) <= cfg.rim_centre_tol_mm:
            src.append(B.circle.centre)
            dst.append(A.circle.centre)
            w.append(cfg.rim_centre_weight)
            circle = True
    if len(src) >= 2:
        return rigid_fit(np.asarray(src), np.asarray(dst), np.asarray(w)), pairs, circle
    # One junction, no circle: the tangents give the rotation, the junction points the translation.
    ia, ib = pairs[0]
    return junction_transform(A.junctions[ia], B.junctions[ib]), pairs, False


def band_coverage(A: EdgeSet, B: EdgeSet, T: np.ndarray, band_mm: float) -> float:
    """Share of the smaller fracture set lying within ``band_mm`` of the other under T.

    Mating silhouettes of slanted breaks do not touch: they overlap by the projected face width (up
    to ~2 mm), so the contact tolerance of the score is too tight to tell a right pose from a wrong
    one; the band is the physical bound of that discrepancy.
    """
    d, _ = cKDTree(apply_transform(T, B.points)).query(A.points, k=1)
    db, _ = cKDTree(A.points).query(apply_transform(T, B.points), k=1)
    return float(min(np.sum(d <= band_mm), np.sum(db <= band_mm)) / min(len(A.points), len(B.points)))
