"""2D geometry shared by every reassembly stage.

Conventions (used everywhere in reassembly/):

* points are float arrays of shape (N, 2) holding (x, y) with x along image columns and y along rows;
  a pixel centre (row r, col c) sits at (c, r) in pixel units and at (c, r) * mm_per_px in mm;
* a rigid transform is a 3x3 homogeneous matrix acting on column vectors, ``p' = T @ [x, y, 1]``;
  ``make_transform`` builds ``R(theta) @ M`` where ``M`` is an optional mirror x -> -x, so a mirrored
  transform is a reflection followed by a rotation;
* closed contours are ordered polylines without the closing duplicate point, oriented
  counter-clockwise in (x, y) (positive shoelace area) so complementary boundaries run in opposite
  directions.
"""
from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial import cKDTree


def make_transform(theta_rad: float, tx: float = 0.0, ty: float = 0.0, mirror: bool = False) -> np.ndarray:
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    T = np.array([[c, -s, tx], [s, c, ty], [0.0, 0.0, 1.0]])
    if mirror:
        T[:2, 0] *= -1.0  # R @ diag(-1, 1): reflect x first, then rotate
    return T


def apply_transform(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    points = np.asarray(points, dtype=float)
    return points @ T[:2, :2].T + T[:2, 2]


def invert_transform(T: np.ndarray) -> np.ndarray:
    A = T[:2, :2]
    inv = np.eye(3)
    inv[:2, :2] = np.linalg.inv(A)
    inv[:2, 2] = -inv[:2, :2] @ T[:2, 2]
    return inv


def is_mirrored(T: np.ndarray) -> bool:
    return bool(np.linalg.det(T[:2, :2]) < 0)


def rotation_deg(T: np.ndarray) -> float:
    """Rotation angle of T in degrees, (-180, 180]; for a mirrored T, the rotation after the x-reflection."""
    A = T[:2, :2].copy()
    if is_mirrored(T):
        A[:, 0] *= -1.0
    return float(np.degrees(np.arctan2(A[1, 0], A[0, 0])))


def rotation_part(T: np.ndarray) -> np.ndarray:
    """Nearest orthogonal matrix to T's linear part (polar decomposition); strips a pose's mm/px scale."""
    U, _, Vt = np.linalg.svd(T[:2, :2])
    return U @ Vt


def transform_error(T_est: np.ndarray, T_true: np.ndarray, at: np.ndarray | None = None) -> tuple[float, float]:
    """(rotation error in degrees, translation error) between two rigid transforms.

    The translation error is the displacement of the point ``at`` (default: the frame origin).
    Pass the object's centroid: measured at a far-away origin, a tiny rotation error would show up
    as a large translation error.
    """
    D = invert_transform(T_true) @ T_est
    rot = abs(np.degrees(np.arctan2(D[1, 0], D[0, 0])))
    p = np.zeros(2) if at is None else np.asarray(at, dtype=float)
    return float(rot), float(np.linalg.norm(apply_transform(T_est, p[None]) - apply_transform(T_true, p[None])))


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Wrap radians to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def signed_area(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def ensure_ccw(points: np.ndarray) -> np.ndarray:
    return points if signed_area(points) >= 0 else points[::-1].copy()


def mask_to_contour(mask: np.ndarray) -> np.ndarray:
    """Outer boundary of the largest connected region, in pixel units, CCW, closing point dropped."""
    m = (np.asarray(mask) > 0).astype(np.uint8)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise ValueError("mask_to_contour: mask is empty")
    best = max(contours, key=cv2.contourArea)
    pts = best[:, 0, :].astype(float)
    if len(pts) < 3:
        raise ValueError(f"mask_to_contour: largest region has only {len(pts)} boundary pixels")
    return ensure_ccw(pts)


def arc_lengths(points: np.ndarray, closed: bool = True) -> np.ndarray:
    """Cumulative arc length at each vertex (starting at 0); for closed curves the total is appended."""
    seg = np.diff(np.vstack([points, points[:1]]) if closed else points, axis=0)
    return np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])


def vertex_lengths(points: np.ndarray) -> np.ndarray:
    """Arc length each vertex of a closed curve stands for: half of each adjacent segment."""
    seg = np.linalg.norm(np.roll(points, -1, axis=0) - points, axis=1)
    return 0.5 * (seg + np.roll(seg, 1))


def tangents_and_inward_normals(contour: np.ndarray, window: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangents (central difference over +/- ``window`` vertices) and inward normals of a closed
    CCW contour (the interior lies on the left of the tangent)."""
    tangent = np.roll(contour, -window, axis=0) - np.roll(contour, window, axis=0)
    tangent = tangent / np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-9)
    return tangent, np.column_stack([-tangent[:, 1], tangent[:, 0]])


def resample_polyline(points: np.ndarray, spacing: float | None = None, n: int | None = None,
                      closed: bool = True) -> np.ndarray:
    """Uniform resampling by arc length, either at ``spacing`` or to ``n`` points."""
    pts = np.asarray(points, dtype=float)
    s = arc_lengths(pts, closed)
    total = s[-1]
    ext = np.vstack([pts, pts[:1]]) if closed else pts
    if n is None:
        if spacing is None or spacing <= 0:
            raise ValueError("resample_polyline: give spacing > 0 or n")
        n = max(int(round(total / spacing)), 3 if closed else 2)
    if total <= 0:
        return np.repeat(pts[:1], n, axis=0)
    t = np.linspace(0.0, total, n, endpoint=not closed)
    return np.column_stack([np.interp(t, s, ext[:, 0]), np.interp(t, s, ext[:, 1])])


def polygon_area(points: np.ndarray) -> float:
    return abs(signed_area(points))


def rasterize(points: np.ndarray, shape: tuple[int, int], origin: np.ndarray | tuple[float, float] = (0.0, 0.0),
              px: float = 1.0) -> np.ndarray:
    """Fill a polygon given in world units into a bool grid whose pixel (0, 0) centre sits at ``origin``."""
    grid = np.zeros(shape, dtype=np.uint8)
    # fillPoly's fixed-point shift keeps sub-pixel vertex positions (8 fractional bits).
    shift = 8
    pix = (np.asarray(points, dtype=float) - np.asarray(origin, dtype=float)) / px
    pix = np.round(pix * (1 << shift)).astype(np.int32)
    cv2.fillPoly(grid, [pix.reshape(-1, 1, 2)], 1, lineType=cv2.LINE_8, shift=shift)
    return grid.astype(bool)


def outline_overlap(a: np.ndarray, b: np.ndarray, raster_mm: float) -> float:
    """Interpenetration of two closed outlines (same frame): overlap area / the smaller outline's area.

    Both rasters are eroded by one pixel first: touching outlines share a rasterised boundary band
    that is contact, not interpenetration.
    """
    lo = np.minimum(a.min(axis=0), b.min(axis=0)) - raster_mm
    hi = np.maximum(a.max(axis=0), b.max(axis=0)) + raster_mm
    if np.any(np.maximum(a.min(axis=0), b.min(axis=0)) > np.minimum(a.max(axis=0), b.max(axis=0))):
        return 0.0  # bounding boxes apart
    shape = tuple(int(np.ceil(x)) + 1 for x in ((hi - lo) / raster_mm)[::-1])
    k = np.ones((3, 3), np.uint8)
    ra = cv2.erode(rasterize(a, shape, lo, raster_mm).astype(np.uint8), k)
    rb = cv2.erode(rasterize(b, shape, lo, raster_mm).astype(np.uint8), k)
    inter = int(np.count_nonzero(ra & rb))
    return float(inter * raster_mm**2 / max(min(polygon_area(a), polygon_area(b)), 1e-12))


def nn_distances(a: np.ndarray, b: np.ndarray | cKDTree) -> np.ndarray:
    tree = b if isinstance(b, cKDTree) else cKDTree(np.asarray(b, dtype=float))
    d, _ = tree.query(np.asarray(a, dtype=float), k=1)
    return d


def chamfer(a: np.ndarray, b: np.ndarray, tree_a: cKDTree | None = None, tree_b: cKDTree | None = None) -> float:
    """Symmetric mean nearest-neighbour distance: (mean_a d(a, B) + mean_b d(b, A)) / 2."""
    da = nn_distances(a, tree_b if tree_b is not None else b)
    db = nn_distances(b, tree_a if tree_a is not None else a)
    return float(0.5 * (da.mean() + db.mean()))


def iou(a: np.ndarray, b: np.ndarray) -> float:
    inter = np.logical_and(a, b).sum()
    union = np.logical_or(a, b).sum()
    return float(inter / union) if union else 0.0


def circular_interval(params: np.ndarray, period: float) -> tuple[float, float]:
    """Smallest circular interval [start, start + length] covering all params on a circle of ``period``.

    Returned as (start, length); the complement of the largest gap between sorted values.
    """
    p = np.sort(np.mod(params, period))
    if len(p) == 1:
        return float(p[0]), 0.0
    gaps = np.diff(np.concatenate([p, [p[0] + period]]))
    k = int(np.argmax(gaps))
    start = p[(k + 1) % len(p)]
    # max(0, .): with all params equal, rounding can make period - gaps[k] a tiny negative number, and an
    # interval of negative length covers nothing (fuse_contour then took the mean of an empty arc).
    return float(start), max(0.0, float(period - gaps[k]))
