"""Physically stable, non-overlapping placement of fragments on the support plane (z = 0)."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import trimesh


@dataclass
class Placement:
    pose: np.ndarray        # 4x4, fragment local frame -> world
    footprint: np.ndarray   # (N, 2) convex hull of the resting footprint in world xy, metres
    stable_probability: float


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    return t


def _facet_pose(normal: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Rigid transform that turns outward ``normal`` to -z and puts the plane through ``origin`` at z = 0."""
    down = np.array([0.0, 0.0, -1.0])
    axis = np.cross(normal, down)
    s, c = np.linalg.norm(axis), float(np.dot(normal, down))
    if s < 1e-12:
        rot = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        k = axis / s
        kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        rot = np.eye(3) + s * kx + (1 - c) * kx @ kx  # Rodrigues
    pose = np.eye(4)
    pose[:3, :3] = rot
    pose[:3, 3] = -rot @ origin
    return pose


# A facet the centre of mass projects into is a stable base in the quasi-static sense, however little
# it takes to topple the body off it. A flat shard standing on its 5 mm cut edge (square cuts, datagen
# fracture.seeds_mid_wall) tips over at 2-8 deg: a dropped piece does not stay there, yet the solid angle
# of that edge gave it a share of the landings (a demo pane piece stood on edge, seen as a line by the
# camera). Facets whose tipping angle is below this are not resting poses. At 20 deg no shard of a 5-6
# mm wall wider than the generator's 20 mm minimum stands on its cut edge (atan(2.8 / 10) = 16 deg for
# a 20 mm one; at 10 deg a 24 mm demo piece still stood), while a wine glass keeps its foot (26 deg);
# a bottle stood upright tips at ~19 deg and, dropped, lies down.
MIN_TIPPING_DEG = 20.0


def _tipping_deg(com: np.ndarray, p: np.ndarray, normal: np.ndarray, vertices: np.ndarray,
                 boundary: np.ndarray) -> float:
    """Tilt that moves the centre of mass's projection ``p`` over the nearest edge of the facet."""
    a, b = vertices[boundary[:, 0]], vertices[boundary[:, 1]]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-30), 0.0, 1.0)
    d = float(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1))) if len(boundary) else 0.0
    h = float(abs(np.dot(com - p, normal)))
    return float(np.degrees(np.arctan2(d, max(h, 1e-12))))


def resting_poses(mesh: trimesh.Trimesh, max_poses: int = 8,
                  min_tipping_deg: float = MIN_TIPPING_DEG) -> tuple[list[np.ndarray], np.ndarray]:
    """Stable resting poses on z = 0, with quasi-static probabilities.

    A facet of the convex hull is a stable base when the centre of mass projects inside it, at least
    ``min_tipping_deg`` of tilt away from toppling over its nearest edge; the chance of landing on it
    is taken as the solid angle it subtends from the centre of mass (the usual quasi-static estimate).
    This is ~50x cheaper than a topple-graph analysis.
    """
    hull = mesh.convex_hull
    com = mesh.center_mass if mesh.is_volume else mesh.centroid
    poses, weights = [], []
    boundaries = hull.facets_boundary
    for facet, normal, boundary in zip(hull.facets, hull.facets_normal, boundaries, strict=True):
        tri = hull.triangles[facet]  # (k, 3, 3)
        origin = tri[0, 0]
        # projection of the centre of mass onto the facet plane, inside one of its triangles?
        p = com - np.dot(com - origin, normal) * normal
        bary = trimesh.triangles.points_to_barycentric(tri, np.repeat(p[None], len(tri), axis=0))
        if not np.any(np.all(bary >= -1e-9, axis=1)):
            continue
        if min_tipping_deg > 0 and _tipping_deg(com, p, normal, hull.vertices, boundary) < min_tipping_deg:
            continue
        vecs = tri - com
        # solid angle of each triangle (Van Oosterom & Strackee)
        a, b, c = vecs[:, 0], vecs[:, 1], vecs[:, 2]
        la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
        num = np.abs(np.einsum("ij,ij->i", a, np.cross(b, c)))
        den = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", a, c) * lb \
            + np.einsum("ij,ij->i", b, c) * la
        weights.append(float(np.sum(2 * np.arctan2(num, den))))
        poses.append(_facet_pose(normal, origin))
    if not poses:  # numerically degenerate hull: lie on the largest hull facet
        i = int(np.argmax(hull.facets_area)) if len(hull.facets) else 0
        normal = hull.facets_normal[i] if len(hull.facets) else hull.face_normals[0]
        poses, weights = [_facet_pose(normal, hull.vertices[hull.faces[0, 0]])], [1.0]
    order = np.argsort(weights)[::-1][:max_poses]
    w = np.asarray(weights)[order]
    return [poses[i] for i in order], w / w.sum()


class TableLayout:
    """Occupancy grid over the scatter area; fragments are accepted only where their footprint is free."""

    def __init__(self, area: tuple[float, float], gap: float, cell: float = 0.001) -> None:
        self.area = (float(area[0]), float(area[1]))
        self.gap = float(gap)
        self.cell = float(cell)
        self.grid = np.zeros((int(np.ceil(area[1] / cell)), int(np.ceil(area[0] / cell))), np.uint8)

    def _raster(self, hull_xy: np.ndarray, dilate: float) -> np.ndarray:
        img = np.zeros_like(self.grid)
        px = np.round((hull_xy + np.array(self.area) / 2) / self.cell).astype(np.int32)
        cv2.fillConvexPoly(img, px, 1)
        if dilate > 0:
            k = max(1, int(round(dilate / self.cell)))
            img = cv2.dilate(img, np.ones((2 * k + 1, 2 * k + 1), np.uint8))
        return img

    def try_place(self, mesh: trimesh.Trimesh, rng: np.random.Generator, max_tries: int) -> Placement | None:
        poses, probs = resting_poses(mesh)
        for _ in range(max_tries):
            k = int(rng.choice(len(poses), p=probs))
            pose = _rot_z(rng.uniform(0, 2 * np.pi)) @ poses[k]
            verts = trimesh.transform_points(mesh.vertices, pose)
            # a hair above the plane so the surfaces never coincide in the renderer
            pose[2, 3] += 1e-4 - verts[:, 2].min()
            centre = (verts[:, :2].min(axis=0) + verts[:, :2].max(axis=0)) / 2
            half = np.array(self.area) / 2 - np.ptp(verts[:, :2], axis=0) / 2
            if np.any(half < 0):
                return None  # bigger than the whole scatter area
            pose[:2, 3] += rng.uniform(-half, half) - centre
            world_xy = trimesh.transform_points(mesh.vertices, pose)[:, :2]
            hull = world_xy[cv2.convexHull(world_xy.astype(np.float32), returnPoints=False).ravel()]
            footprint = self._raster(hull, self.gap)
            if np.any(footprint & self.grid):
                continue
            self.grid |= self._raster(hull, 0.0)
            return Placement(pose=pose, footprint=hull, stable_probability=float(probs[k]))
        return None
