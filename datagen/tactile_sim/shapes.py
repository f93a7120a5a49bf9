"""Analytic indenters (penetration maps in the sensor frame) and small stand-in meshes.

They give exact ground truth for the end-to-end tests: a ball (sphere cap), a rod lying in the
gel plane (cylinder edge), and a straight shard edge (wedge with a given included angle).
"""

from __future__ import annotations

import numpy as np
import trimesh

from datagen.tactile_sim.sensor import MINI, SensorSpec


def _across(sensor: SensorSpec, angle_rad: float, offset_mm: float) -> np.ndarray:
    """Signed distance (mm) of each pixel from a line through the centre at ``angle_rad`` to x."""
    x, y = sensor.pixel_grid_mm()
    return -np.sin(angle_rad) * x + np.cos(angle_rad) * y - offset_mm


def sphere_cap(
    radius_mm: float, depth_mm: float, centre_mm: tuple[float, float] = (0.0, 0.0), sensor: SensorSpec = MINI
) -> np.ndarray:
    x, y = sensor.pixel_grid_mm()
    r2 = (x - centre_mm[0]) ** 2 + (y - centre_mm[1]) ** 2
    return np.clip(np.sqrt(np.maximum(radius_mm**2 - r2, 0.0)) - (radius_mm - depth_mm), 0.0, None)


def cylinder_edge(
    radius_mm: float,
    depth_mm: float,
    angle_rad: float = 0.0,
    offset_mm: float = 0.0,
    sensor: SensorSpec = MINI,
) -> np.ndarray:
    t = _across(sensor, angle_rad, offset_mm)
    return np.clip(np.sqrt(np.maximum(radius_mm**2 - t**2, 0.0)) - (radius_mm - depth_mm), 0.0, None)


def wedge(
    included_angle_deg: float,
    depth_mm: float,
    angle_rad: float = 0.0,
    offset_mm: float = 0.0,
    sensor: SensorSpec = MINI,
) -> np.ndarray:
    """A straight edge whose two faces meet at ``included_angle_deg`` (180 = flat)."""
    slope = 1.0 / np.tan(np.deg2rad(included_angle_deg) / 2)
    t = _across(sensor, angle_rad, offset_mm)
    return np.clip(depth_mm - np.abs(t) * slope, 0.0, None)


def slab_mesh(
    length_m: float = 0.04, width_m: float = 0.03, thickness_m: float = 0.004
) -> tuple[trimesh.Trimesh, np.ndarray]:
    """A thin glass-pane stand-in and its fracture faces (the four narrow sides), metres."""
    mesh = trimesh.creation.box(extents=(length_m, width_m, thickness_m))
    fractured = np.abs(mesh.face_normals[:, 2]) < 0.5
    return mesh, fractured


def wedge_mesh(
    included_angle_deg: float = 100.0, length_m: float = 0.04, height_m: float = 0.01
) -> trimesh.Trimesh:
    """A triangular prism whose apex edge (along x) points to +z, metres."""
    half = height_m * np.tan(np.deg2rad(included_angle_deg) / 2)
    prof = np.array([[0.0, 0.0], [-half, -height_m], [half, -height_m]])  # (y, z)
    lx = length_m / 2
    v = np.array([[x, y, z] for x in (-lx, lx) for y, z in prof])
    f = np.array([[0, 2, 1], [3, 4, 5], [0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4], [2, 0, 3], [2, 3, 5]])
    mesh = trimesh.Trimesh(v, f, process=True)
    mesh.fix_normals()
    return mesh
