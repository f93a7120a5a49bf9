"""Transform candidates and pose refinement from the intact outline (junctions and the rim circle).

Why: straight cuts and smooth rim arcs give many equally good local fits of fracture points (the
measured failure of complete-fracture matching). The intact outline is a global constraint: mates
meet at a junction with continuous tangent, and a round object's fragments share one rim circle.
A junction pair proposes a transform; the rim circle, when both fragments have one, pins the
translation (the circle fit uses tens of millimetres of arc, so its centre is far better
determined than any single contour point).
"""
from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
from scipy.spatial import cKDTree

from reassembly.geometry import apply_transform, make_transform, rasterize, rotation_part
from reassembly.icp import rigid_fit
from reassembly.matching.config import MatchConfig
from reassembly.matching.edgeset import EdgeSet
from reassembly.matching.junctions import Junction, fit_circles_common_radius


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


def _rim_tangent(point: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Unit tangent (CCW) of the circle about ``centre`` at ``point``: the radius turned by 90 deg."""
    r = point - centre
    return np.array([-r[1], r[0]]) / max(float(np.linalg.norm(r)), 1e-12)


def _on_circle_tangent(j: Junction, centre: np.ndarray) -> Junction:
    """The junction with its tangent taken from the rim circle (perpendicular to the radius), in its
    direction of travel."""
    t = _rim_tangent(j.point, centre)
    return replace(j, tangent=t if t @ j.tangent >= 0 else -t)


def pair_rim(A: EdgeSet, B: EdgeSet, cfg: MatchConfig) -> tuple[EdgeSet, EdgeSet]:
    """A and B with rim circles re-fitted jointly (one radius) and junction tangents taken from them.

    Only when both fragments' intact outlines are round on their own (``circle`` set) and each still
    fits the common-radius circle within ``cfg.rim_max_rms_mm``; otherwise A and B come back as they
    are. Why: a local tangent fitted to a few centimetres of a noisy mask outline is 6-20 deg off;
    the radius of the rim through both fragments' arcs is far better determined, and a junction on
    the rim has the tangent perpendicular to it.
    """
    if A.circle is None or B.circle is None or A.intact is None or B.intact is None:
        return A, B
    inside = [None if es.outline is None else es.outline.mean(axis=0) for es in (A, B)]
    fit = fit_circles_common_radius(A.intact, B.intact, *inside)
    if fit is None or max(fit[0].rms, fit[1].rms) > cfg.rim_max_rms_mm:
        return A, B
    out = []
    for es, c in ((A, fit[0]), (B, fit[1])):
        on_rim = [abs(np.linalg.norm(j.point - c.centre) - c.radius) <= cfg.junction_tol_mm for j in es.junctions]
        js = [_on_circle_tangent(j, c.centre) if ok else j for j, ok in zip(es.junctions, on_rim, strict=True)]
        out.append(replace(es, circle=c, junctions=js))
    return out[0], out[1]


def _inside_depth(outline: np.ndarray, raster_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Distance (mm) into a closed outline, rasterised: (grid, origin); 0 outside."""
    lo = outline.min(axis=0) - 2 * raster_mm
    shape = tuple(int(np.ceil(x)) + 3 for x in ((outline.max(axis=0) - lo) / raster_mm)[::-1])
    inside = rasterize(outline, shape, lo, raster_mm).astype(np.uint8)
    return cv2.distanceTransform(inside, cv2.DIST_L2, 3) * raster_mm, lo


def _lookup(grid: np.ndarray, origin: np.ndarray, raster_mm: float, pts: np.ndarray) -> np.ndarray:
    ij = np.round((pts - origin) / raster_mm).astype(int)
    ok = (ij[:, 0] >= 0) & (ij[:, 1] >= 0) & (ij[:, 0] < grid.shape[1]) & (ij[:, 1] < grid.shape[0])
    out = np.zeros(len(pts))
    out[ok] = grid[ij[ok, 1], ij[ok, 0]]
    return out


SWEEP_RASTER_MM = 0.1  # raster of the sweep's "within the band of A's fracture points" test


def _near_points(points: np.ndarray, radius_mm: float, raster_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Raster that is 1 within ``radius_mm`` of any of ``points`` (exact distances to the pixel centres
    of the points, so the band's edge is off by at most raster_mm / sqrt(2)): (grid, origin)."""
    lo = points.min(axis=0) - radius_mm - 2 * raster_mm
    shape = tuple(int(np.ceil(x)) + 3 for x in ((points.max(axis=0) + radius_mm - lo) / raster_mm)[::-1])
    seeds = np.full(shape, 255, np.uint8)
    ij = np.round((points - lo) / raster_mm).astype(int)
    seeds[ij[:, 1], ij[:, 0]] = 0
    dist = cv2.distanceTransform(seeds, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * raster_mm
    return (dist <= radius_mm).astype(np.uint8), lo


def _lookup_many(grid: np.ndarray, origin: np.ndarray, raster_mm: float, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``_lookup`` for coordinate arrays of any shape (0 outside the grid)."""
    i = np.round((x - origin[0]) / raster_mm).astype(int)
    j = np.round((y - origin[1]) / raster_mm).astype(int)
    ok = (i >= 0) & (j >= 0) & (i < grid.shape[1]) & (j < grid.shape[0])
    out = np.zeros(x.shape, dtype=grid.dtype)
    out[ok] = grid[j[ok], i[ok]]
    return out


def rim_sweep_hypotheses(A: EdgeSet, B: EdgeSet, cfg: MatchConfig, step_deg: float = 1.0,
                         top: int = 4) -> list[np.ndarray]:
    """Rotations of B about the shared rim centre (centres coincide) at the strongest local maxima of
    fracture-point coverage within the slant band, less the share of B's outline pushed deeper than
    the band into A.

    The rim fixes two of the three degrees of freedom, so a 1-D sweep replaces the junction guess:
    it still works when a noisy mask puts the junction corner or its tangent off, and no pose in it
    slides a piece off the rim (the wrong slides of long straight breaks that win on coverage).
    """
    if not _circles_compatible(A, B, cfg) or A.outline is None or B.outline is None:
        return []
    cA, cB = A.circle.centre, B.circle.centre
    depth, origin = _inside_depth(A.outline, cfg.overlap_raster_mm)
    near, near_origin = _near_points(A.points, cfg.band_mm, SWEEP_RASTER_MM)
    th = np.radians(np.arange(0.0, 360.0, step_deg))
    Bf, Bo = B.points - cB, B.outline - cB
    score = np.empty(len(th))
    # All angles at once, in blocks (memory): lookups in A's "within the band" and "depth inside" rasters.
    for i0 in range(0, len(th), 60):
        t = th[i0:i0 + 60]
        c, s_ = np.cos(t)[:, None], np.sin(t)[:, None]
        # p @ R with R = [[c, s], [-s, c]] (rotate by t), for every angle of the block
        fx, fy = Bf[None, :, 0] * c - Bf[None, :, 1] * s_ + cA[0], Bf[None, :, 0] * s_ + Bf[None, :, 1] * c + cA[1]
        ox, oy = Bo[None, :, 0] * c - Bo[None, :, 1] * s_ + cA[0], Bo[None, :, 0] * s_ + Bo[None, :, 1] * c + cA[1]
        hit = _lookup_many(near, near_origin, SWEEP_RASTER_MM, fx, fy) > 0
        deep = _lookup_many(depth, origin, cfg.overlap_raster_mm, ox, oy) > cfg.band_mm
        score[i0:i0 + 60] = hit.mean(axis=1) - deep.mean(axis=1)
    peak = (score >= np.roll(score, 1)) & (score > np.roll(score, -1)) & (score >= cfg.min_band_coverage)
    best = sorted(np.nonzero(peak)[0], key=lambda i: -score[i])[:top]
    out = []
    for i in best:
        R = make_transform(th[i])[:2, :2]
        out.append(make_transform(th[i], *(cA - R @ cB)))
    return out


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


def rim_centred(A: EdgeSet, B: EdgeSet, T: np.ndarray, cfg: MatchConfig) -> np.ndarray | None:
    """T's rotation, with the translation that puts B's rim centre on A's; None without a shared rim
    (or when T puts the centres more than ``rim_centre_tol_mm`` apart).

    Why: the slant band (mating silhouettes overlap by the projected face width) biases the fracture
    ICP's translation by up to its width, but hardly its rotation, while the rim centres are fixed
    by tens of millimetres of arc; the junction corners, the other pose source, move with every
    wobble of a segmentation mask. Measured on exp5's true pairs, diag: right poses 0.62 -> 0.74
    (visual-tactile) and 0.76 -> 0.79 (vision) on exact masks, 0.12 -> 0.24 vision on noisy masks.

    Along the rim, though, a short noisy arc places its centre poorly (1-2 mm for 0.5 mm of wobble
    on a 30 mm arc). There the pose takes T's own slide along the rim tangent, weighted by the
    centres' variance along it against ``cfg.rim_slide_sigma_mm`` (the ICP's bias, about the band):
    exact masks keep the centres, noisy ones move toward the ICP.
    """
    if not _circles_compatible(A, B, cfg):
        return None
    cb = apply_transform(T, B.circle.centre[None])[0]
    if np.linalg.norm(cb - A.circle.centre) > cfg.rim_centre_tol_mm:
        return None
    R = rotation_part(T)
    out = T.copy()
    out[:2, 2] = A.circle.centre - R @ B.circle.centre
    if A.circle.centre_cov is None or B.circle.centre_cov is None:
        return out
    d, _ = cKDTree(apply_transform(T, B.points)).query(A.points, k=1)
    contact = A.points[d <= cfg.band_mm]
    if len(contact) == 0:
        return out
    u = _rim_tangent(contact.mean(axis=0), A.circle.centre)
    var = float(u @ (A.circle.centre_cov + R @ B.circle.centre_cov @ R.T) @ u)
    w = var / (var + cfg.rim_slide_sigma_mm**2)
    out[:2, 2] += w * float((T[:2, 2] - out[:2, 2]) @ u) * u
    return out


def band_coverage(A: EdgeSet, B: EdgeSet, T: np.ndarray, band_mm: float) -> float:
    """Share of the smaller fracture set lying within ``band_mm`` of the other under T.

    Mating silhouettes of slanted breaks do not touch: they overlap by the projected face width (up
    to ~2 mm), so the contact tolerance of the score is too tight to tell a right pose from a wrong
    one; the band is the physical bound of that discrepancy.
    """
    d, _ = cKDTree(apply_transform(T, B.points)).query(A.points, k=1)
    db, _ = cKDTree(A.points).query(apply_transform(T, B.points), k=1)
    return float(min(np.sum(d <= band_mm), np.sum(db <= band_mm)) / min(len(A.points), len(B.points)))
