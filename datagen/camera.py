"""Camera poses (overhead and an oblique ring aimed at the fragments) and intrinsics.

Poses are OpenCV convention (x right, y down, z forward), camera-to-world; the Blender side
converts to its own -z forward convention.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from datagen.ranges import uniform, weighted_choice


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray | None = None) -> np.ndarray:
    """OpenCV camera-to-world matrix of a camera at ``eye`` looking at ``target``."""
    up = np.array([0.0, 0.0, 1.0]) if up is None else up
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-8:  # looking straight down: any horizontal x will do
        x = np.array([1.0, 0.0, 0.0])
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, z, eye
    return pose


def intrinsics(focal_mm: float, sensor_width_mm: float, width: int, height: int) -> np.ndarray:
    """Pinhole K with square pixels and the principal point at the image centre (Blender's model)."""
    f = focal_mm / sensor_width_mm * width
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


def sample_camera(cfg: Mapping[str, Any], target: np.ndarray, width: int, height: int,
                  rng: np.random.Generator, fit_radius: float = 0.0) -> dict:
    """Sample a camera aimed at ``target``; it backs off until a sphere of ``fit_radius`` is in view."""
    mode = weighted_choice(rng, cfg["mode_weights"])
    distance = uniform(rng, cfg["distance"])
    focal = uniform(rng, cfg["focal_mm"])
    # half field of view across the shorter image side, with 10% margin
    half_fov = np.arctan(0.5 * float(cfg["sensor_width_mm"]) * min(width, height) / width / focal)
    distance = max(distance, 1.1 * fit_radius / np.sin(half_fov))
    azimuth = rng.uniform(0, 2 * np.pi)
    if mode == "overhead":
        elevation = np.pi / 2 - np.deg2rad(uniform(rng, cfg["overhead_tilt_deg"]))
    else:
        elevation = np.deg2rad(uniform(rng, cfg["oblique_elevation_deg"]))
    target = target + np.append(rng.uniform(-1, 1, 2) * float(cfg["target_jitter"]), 0.0)
    eye = target + distance * np.array([np.cos(elevation) * np.cos(azimuth),
                                        np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    # the overhead view gets a random roll; the oblique ring keeps the horizon level
    roll = rng.uniform(0, 2 * np.pi)
    up = np.array([np.cos(roll), np.sin(roll), 0.0]) if mode == "overhead" else None
    cam_to_world = look_at(eye, target, up=up)
    k = intrinsics(focal, float(cfg["sensor_width_mm"]), width, height)
    return {"mode": mode, "focal_mm": focal, "sensor_width_mm": float(cfg["sensor_width_mm"]),
            "K": k.tolist(), "cam_to_world": cam_to_world.tolist(),
            "world_to_cam": np.linalg.inv(cam_to_world).tolist()}
