"""Rigid transforms: 4x4 matrices <-> UR pose vectors [x, y, z, rx, ry, rz] (axis-angle, metres)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation


def make_pose(R: np.ndarray, t: Sequence[float]) -> np.ndarray:
    """4x4 from a 3x3 rotation and a translation."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=np.float64)
    T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 (transpose rotation; cheaper and better conditioned than inv)."""
    R, t = T[:3, :3], T[:3, 3]
    return make_pose(R.T, -R.T @ t)


def table_xy_mm(points_m: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(x, y) in mm of 3D points (m) moved by the 4x4 ``T``: a fragment's footprint on the table."""
    return (np.asarray(points_m) @ T[:3, :3].T + T[:3, 3])[:, :2] * 1000.0


def pose_to_vector(T: np.ndarray) -> list[float]:
    """4x4 -> UR pose vector [x, y, z, rx, ry, rz] (rotation vector in radians)."""
    T = np.asarray(T, dtype=np.float64)
    rv = Rotation.from_matrix(T[:3, :3]).as_rotvec()
    return [float(v) for v in (*T[:3, 3], *rv)]


def vector_to_pose(v: Sequence[float]) -> np.ndarray:
    """UR pose vector [x, y, z, rx, ry, rz] -> 4x4."""
    v = np.asarray(v, dtype=np.float64).reshape(6)
    return make_pose(Rotation.from_rotvec(v[3:]).as_matrix(), v[:3])


def rotation_angle(R: np.ndarray) -> float:
    """Angle (rad) of a rotation matrix, robust near 0 and pi."""
    c = (np.trace(R) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def pose_distance(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    """(translation distance m, rotation angle rad) between two poses."""
    D = invert(A) @ B
    return float(np.linalg.norm(D[:3, 3])), rotation_angle(D[:3, :3])


def is_rigid(T: np.ndarray, tol: float = 1e-6) -> bool:
    """True for a proper rigid transform (orthonormal rotation, det +1, last row 0 0 0 1)."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        return False
    R = T[:3, :3]
    return bool(
        np.allclose(R @ R.T, np.eye(3), atol=tol)
        and abs(np.linalg.det(R) - 1.0) < tol
        and np.allclose(T[3], [0, 0, 0, 1], atol=tol)
    )


def look_at(eye: Sequence[float], target: Sequence[float], up: Sequence[float] = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Pose of an OpenCV camera (z forward, y down) at ``eye`` looking at ``target``."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking along ``up``: any perpendicular x will do
        x = np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_pose(np.stack([x, y, z], axis=1), eye)
