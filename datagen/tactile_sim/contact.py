"""Where and how the finger presses: contacts on fracture edges and the sensor frame they define."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh


@dataclass(frozen=True)
class Contact:
    """One press: ``point`` on the mesh (metres), unit ``direction`` the finger moves along
    (into the object), in-plane ``rotation_rad`` of the sensor about that direction, and the
    press ``depth_mm`` past first touch."""

    point: np.ndarray
    direction: np.ndarray
    rotation_rad: float = 0.0
    depth_mm: float = 0.8


def sensor_axes(direction: np.ndarray, rotation_rad: float) -> np.ndarray:
    """Rows (ex, ey, ez) of the sensor frame: ez = pressing direction, ex/ey span the gel plane.

    ex is the image x axis (columns) and ey the y axis (rows); ez = ex x ey keeps it right-handed,
    so looking along ez the image is not mirrored.
    """
    ez = np.asarray(direction, dtype=np.float64)
    ez = ez / np.linalg.norm(ez)
    # Any vector not parallel to ez seeds the basis; the choice is fixed so rotation 0 is reproducible.
    seed = np.array([0.0, 0.0, 1.0]) if abs(ez[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    ex0 = np.cross(seed, ez)
    ex0 /= np.linalg.norm(ex0)
    ey0 = np.cross(ez, ex0)
    c, s = np.cos(rotation_rad), np.sin(rotation_rad)
    ex = c * ex0 + s * ey0
    ey = np.cross(ez, ex)
    return np.stack([ex, ey, ez])


def fracture_patches(
    mesh: trimesh.Trimesh, fractured_faces: np.ndarray | None, max_bend_deg: float = 25.0
) -> list[np.ndarray]:
    """Face-index groups, one per fracture "edge": connected, nearly flat patches of fracture faces.

    Adjacent fracture faces bending by more than ``max_bend_deg`` start a new patch, so the
    differently oriented cut faces of one Voronoi cell stay apart.  Without labels, coplanar
    facets stand in (a Voronoi cell's cut faces are planar).
    """
    if fractured_faces is None:
        return [np.asarray(f) for f in mesh.facets] or [np.arange(len(mesh.faces))]
    fractured_faces = np.asarray(fractured_faces, dtype=bool)
    if fractured_faces.shape != (len(mesh.faces),):
        raise ValueError(f"fractured_faces: expected ({len(mesh.faces)},) bools, got {fractured_faces.shape}")
    idx = np.flatnonzero(fractured_faces)
    if idx.size == 0:
        raise ValueError("fractured_faces: no face is marked as fractured")
    adj = mesh.face_adjacency
    keep = fractured_faces[adj[:, 0]] & fractured_faces[adj[:, 1]]
    keep &= mesh.face_adjacency_angles < np.deg2rad(max_bend_deg)
    return [np.asarray(c) for c in trimesh.graph.connected_components(adj[keep], nodes=idx, min_len=1)]


def sample_edge_contacts(
    mesh: trimesh.Trimesh,
    rng: np.random.Generator,
    fractured_faces: np.ndarray | None = None,
    per_edge: int = 3,
    depth_range_mm: tuple[float, float] = (0.4, 1.2),
    tilt_deg: float = 8.0,
    rotation_jitter_deg: float = 20.0,
    min_patch_area_m2: float = 1e-7,
) -> list[Contact]:
    """Sample ``per_edge`` presses on every fracture patch.

    The finger presses against the patch (direction = minus its mean normal, tilted by up to
    ``tilt_deg`` because a gripper never lands square); the image x axis follows the patch's long
    axis, the way a finger closes across a shard edge, jittered by ``rotation_jitter_deg``.
    """
    contacts: list[Contact] = []
    for patch in fracture_patches(mesh, fractured_faces):
        areas = mesh.area_faces[patch]
        if areas.sum() < min_patch_area_m2:
            continue
        normal = (mesh.face_normals[patch] * areas[:, None]).sum(0)
        normal /= np.linalg.norm(normal) + 1e-12
        # Long axis of the patch from the area-weighted covariance of its face centres.
        centres = mesh.triangles_center[patch]
        mean = np.average(centres, axis=0, weights=areas)
        cov = np.cov((centres - mean).T, aweights=areas) if len(patch) > 2 else np.eye(3)
        long_axis = np.linalg.eigh(cov)[1][:, -1]
        for _ in range(per_edge):
            face = rng.choice(patch, p=areas / areas.sum())
            tri = mesh.triangles[face]
            a, b = rng.random(2)
            if a + b > 1:
                a, b = 1 - a, 1 - b
            point = tri[0] + a * (tri[1] - tri[0]) + b * (tri[2] - tri[0])
            tilt = np.deg2rad(tilt_deg) * np.sqrt(rng.random())
            perp = np.cross(normal, rng.normal(size=3))
            perp /= np.linalg.norm(perp) + 1e-12
            direction = -(np.cos(tilt) * normal + np.sin(tilt) * perp)
            ex0 = sensor_axes(direction, 0.0)
            lx = long_axis - long_axis.dot(ex0[2]) * ex0[2]
            base = float(np.arctan2(lx.dot(ex0[1]), lx.dot(ex0[0])))
            rot = base + np.deg2rad(rotation_jitter_deg) * rng.uniform(-1, 1)
            depth = float(rng.uniform(*depth_range_mm))
            contacts.append(Contact(point=point, direction=direction, rotation_rad=rot, depth_mm=depth))
    return contacts
