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


def resting_poses(mesh: trimesh.Trimesh, max_poses: int = 8) -> tuple[list[np.ndarray], np.ndarray]:
    """Stable resting poses of a mesh on z = 0 (trimesh's convex-hull quasi-static analysis)."""
    try:
        transforms, probs = trimesh.poses.compute_stable_poses(mesh, n_samples=1, threshold=0.0)
    except Exception:  # degenerate hull: fall back to lying on the OBB's largest face
        transforms, probs = [], np.zeros(0)
    if len(transforms) == 0:
        to_obb = np.linalg.inv(mesh.bounding_box_oriented.primitive.transform)
        verts = trimesh.transform_points(mesh.vertices, to_obb)
        # put the smallest extent along z so it lies flat
        order = np.argsort(np.ptp(verts, axis=0))[::-1]
        perm = np.eye(4)[[*order, 3]]
        if np.linalg.det(perm[:3, :3]) < 0:
            perm[0] *= -1
        t = perm @ to_obb
        t[2, 3] -= trimesh.transform_points(mesh.vertices, t)[:, 2].min()
        return [t], np.ones(1)
    transforms, probs = list(transforms[:max_poses]), np.asarray(probs[:max_poses], dtype=float)
    if probs.sum() <= 0:
        probs = np.ones(len(transforms))
    return transforms, probs / probs.sum()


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
