"""Synthetic shapes with known answers, for tests and benchmarks.

Random fragment polygons, discs cut by jagged lines (with complementary height/gradient samples
along the cuts), masks rasterised with OpenCV and simulated tactile profiles of an edge. Every
function takes an explicit ``np.random.Generator``.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from reassembly.contour import FusedContour
from reassembly.geometry import (
    apply_transform,
    ensure_ccw,
    invert_transform,
    make_transform,
    mask_to_contour,
    rasterize,
    resample_polyline,
    rotation_part,
)
from reassembly.types import TactileProfile


def random_polygon(rng: np.random.Generator, radius_mm: float = 20.0, n_vertices: int = 9,
                   irregularity: float = 0.35) -> np.ndarray:
    """A star-shaped random polygon (CCW) around the origin: a plausible flat shard outline."""
    angles = np.sort(rng.uniform(0, 2 * np.pi, n_vertices))
    r = radius_mm * (1.0 + irregularity * rng.uniform(-1, 1, n_vertices))
    return ensure_ccw(np.column_stack([r * np.cos(angles), r * np.sin(angles)]))


def polygon_mask(points_mm: np.ndarray, mm_per_px: float, pad_px: int = 6,
                 T: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Rasterise a polygon (optionally moved by T) into a tight mask; returns (mask, origin_mm).

    ``origin_mm`` is the mm position of pixel (0, 0), so mask pixel p sits at p * mm_per_px + origin.
    """
    pts = np.asarray(points_mm, dtype=float) if T is None else apply_transform(T, points_mm)
    lo = pts.min(axis=0) - pad_px * mm_per_px
    hi = pts.max(axis=0) + pad_px * mm_per_px
    shape = tuple(int(np.ceil(x)) + 1 for x in ((hi - lo) / mm_per_px)[::-1])
    return rasterize(pts, shape, lo, mm_per_px), lo


def jagged_line(rng: np.random.Generator, start: np.ndarray, end: np.ndarray, step_mm: float = 2.0,
                amplitude_mm: float = 1.2) -> np.ndarray:
    """A polyline from start to end with random perpendicular offsets every ``step_mm``."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    d = end - start
    L = float(np.hypot(*d))
    n = max(int(L / step_mm), 2)
    t = np.linspace(0, 1, n + 1)
    normal = np.array([-d[1], d[0]]) / L
    off = rng.uniform(-amplitude_mm, amplitude_mm, n + 1)
    off[[0, -1]] = 0.0
    return start + t[:, None] * d + off[:, None] * normal


@dataclass
class CutScene:
    """A disc cut into pieces: per piece its contour in the world frame and a random placement."""

    world_contours: dict[str, np.ndarray]  # piece id -> (N, 2) world mm, CCW
    fracture: dict[str, np.ndarray]  # piece id -> (N,) bool, True on cut edges (not the rim)
    poses: dict[str, np.ndarray]  # piece id -> 3x3, fragment frame -> world
    fragments: dict[str, FusedContour]  # piece id -> contour in its own fragment frame, with tactile samples
    radius_mm: float


def _height_field(x: np.ndarray, y: np.ndarray, phase: np.ndarray) -> np.ndarray:
    # A smooth world-frame "fracture relief"; each side of a cut sees it with opposite sign.
    return 0.3 * np.sin(x / 2.3 + phase[0]) * np.cos(y / 3.1 + phase[1]) + 0.15 * np.sin((x + y) / 1.7 + phase[2])


def _height_grad(x: np.ndarray, y: np.ndarray, phase: np.ndarray) -> np.ndarray:
    gx = 0.3 / 2.3 * np.cos(x / 2.3 + phase[0]) * np.cos(y / 3.1 + phase[1]) + 0.15 / 1.7 * np.cos(
        (x + y) / 1.7 + phase[2])
    gy = -0.3 / 3.1 * np.sin(x / 2.3 + phase[0]) * np.sin(y / 3.1 + phase[1]) + 0.15 / 1.7 * np.cos(
        (x + y) / 1.7 + phase[2])
    return np.column_stack([gx, gy])


def cut_disc(rng: np.random.Generator, n_pieces: int = 4, radius_mm: float = 40.0, raster_mm: float = 0.1,
             spacing_mm: float = 0.25, place_spread_mm: float = 150.0) -> CutScene:
    """A disc cut by jagged lines into 2, 4 or 5 pieces, each placed at a random pose.

    2 pieces: one roughly horizontal cut. 4: plus a roughly vertical one. 5: plus a chord cutting
    one quadrant. Pieces are labelled on a fine raster and traced with OpenCV, so neighbours share
    their cut boundaries to within one raster pixel. Along cut edges each piece carries
    ``base +/- f`` heights and ``+/- grad f`` gradients (sign by side), i.e. complementary tactile
    samples, in its own fragment frame.
    """
    if n_pieces not in (2, 4, 5):
        raise ValueError(f"cut_disc: n_pieces must be 2, 4 or 5, got {n_pieces}")
    R = radius_mm
    n = int(np.ceil(2.4 * R / raster_mm))
    origin = np.full(2, -1.2 * R)
    cs = origin[0] + raster_mm * np.arange(n)
    X, Y = np.meshgrid(cs, cs)
    disc = X**2 + Y**2 <= R**2

    def side(line: np.ndarray) -> np.ndarray:
        """True on the left of a (long) jagged polyline: rasterise the polygon closed far on its left."""
        d = line[-1] - line[0]
        left = np.array([-d[1], d[0]]) / np.hypot(*d) * 4 * R
        poly = np.vstack([line, line[-1] + left, line[0] + left])
        return rasterize(poly, (n, n), origin, raster_mm)

    labels = np.zeros((n, n), dtype=np.int32)
    cut1 = jagged_line(rng, np.array([-1.3 * R, rng.uniform(-5, 5)]), np.array([1.3 * R, rng.uniform(-5, 5)]))
    s1 = side(cut1)
    labels += s1.astype(np.int32)
    sides = [s1]
    if n_pieces >= 4:
        cut2 = jagged_line(rng, np.array([rng.uniform(-5, 5), -1.3 * R]), np.array([rng.uniform(-5, 5), 1.3 * R]))
        s2 = side(cut2)
        labels += 2 * s2.astype(np.int32)
        sides.append(s2)
    if n_pieces == 5:
        c = 0.55 * R
        cut3 = jagged_line(rng, np.array([c + 0.5 * R, -1.2 * R]), np.array([c - 0.6 * R, 1.2 * R]))
        s3 = side(cut3)
        # Only the quadrant with label 0 is split by the chord.
        labels[(labels == 0) & ~s3] = 4
        sides.append(s3)
    labels[~disc] = -1

    phases = [rng.uniform(0, 2 * np.pi, 3) for _ in sides]
    world, frac, poses, frags = {}, {}, {}, {}
    for lab in range(n_pieces):
        mask = labels == lab
        if mask.sum() == 0:
            raise RuntimeError("cut_disc: an empty piece; use another seed")
        pid = f"p{lab}"
        pts = ensure_ccw(resample_polyline(mask_to_contour(mask) * raster_mm + origin, spacing=spacing_mm))
        rim = np.hypot(pts[:, 0], pts[:, 1]) > R - 2.5 * raster_mm
        fr = ~rim
        # Which cut does each fracture point lie on, and on which side of it is this piece?
        ij = np.clip(np.round((pts - origin) / raster_mm).astype(int), 0, n - 1)
        dist = []
        for s in sides:
            edge = cv2.morphologyEx(s.astype(np.uint8), cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8))
            dt = cv2.distanceTransform((1 - edge).astype(np.uint8), cv2.DIST_L2, 3)
            dist.append(dt[ij[:, 1], ij[:, 0]])
        which = np.argmin(np.stack(dist), axis=0)
        h = np.full(len(pts), np.nan)
        g = np.full((len(pts), 2), np.nan)
        # A surely-interior pixel (deepest point of the piece) tells the side of every cut.
        depth = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 3)
        cy, cx = np.unravel_index(int(np.argmax(depth)), depth.shape)
        for k, s in enumerate(sides):
            sel = fr & (which == k)
            if not sel.any():
                continue
            sign = 1.0 if s[cy, cx] else -1.0
            h[sel] = 1.0 + sign * _height_field(pts[sel, 0], pts[sel, 1], phases[k])
            g[sel] = sign * _height_grad(pts[sel, 0], pts[sel, 1], phases[k])
        pose = make_transform(rng.uniform(-np.pi, np.pi), *rng.uniform(-place_spread_mm, place_spread_mm, 2))
        inv = invert_transform(pose)
        local = FusedContour.from_points(apply_transform(inv, pts), h, g @ rotation_part(inv).T, touch=fr)
        world[pid], frac[pid], poses[pid], frags[pid] = pts, fr, pose, local
    return CutScene(world, frac, poses, frags, R)


def edge_profile(rng: np.random.Generator, polygon_mm: np.ndarray, centre_mm: np.ndarray, angle_rad: float,
                 shape: tuple[int, int] = (120, 160), mm_per_px: float = 0.05,
                 noise_mm: float = 0.002) -> TactileProfile:
    """Simulated GelSight frame of a polygon's edge, pose exact (sensor px -> fragment mm).

    The gel sees the fragment as a 0.3 mm-high plateau with a fine surface ripple, the edge as the
    plateau boundary inside the frame.
    """
    H, W = shape
    S = np.diag([mm_per_px, mm_per_px, 1.0])
    pose = make_transform(angle_rad, *centre_mm) @ make_transform(0.0, -W / 2 * mm_per_px, -H / 2 * mm_per_px) @ S
    cols, rows = np.meshgrid(np.arange(W), np.arange(H))
    pix = np.column_stack([cols.ravel(), rows.ravel()]).astype(float)
    world = apply_transform(pose, pix)
    # Inside test on a fine raster of the polygon.
    fine = 0.01
    mask, lo = polygon_mask(polygon_mm, fine, pad_px=2)
    ij = np.round((world - lo) / fine).astype(int)
    ok = (ij[:, 0] >= 0) & (ij[:, 1] >= 0) & (ij[:, 0] < mask.shape[1]) & (ij[:, 1] < mask.shape[0])
    inside = np.zeros(len(pix), dtype=bool)
    inside[ok] = mask[ij[ok, 1], ij[ok, 0]]
    contact = inside.reshape(H, W)
    ripple = 0.02 * np.sin(world[:, 0] * 3.0) * np.cos(world[:, 1] * 2.0)
    height = np.where(contact.ravel(), 0.3 + ripple, 0.0).reshape(H, W)
    height = cv2.GaussianBlur(height, (0, 0), 1.5) + rng.normal(0.0, noise_mm, (H, W))
    gy, gx = np.gradient(height, mm_per_px)
    edge = cv2.morphologyEx(contact.astype(np.uint8), cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)).astype(bool)
    edge[:2, :] = edge[-2:, :] = False
    edge[:, :2] = edge[:, -2:] = False
    return TactileProfile(contact_mask=contact, edge_mask=edge, gradient=np.dstack([gx, gy]),
                          height_mm=height, mm_per_px=mm_per_px, pose=pose)
