"""UR5 kinematics from Universal Robots' published DH parameters (written here, no robot model copied).

Standard DH: a = (0, -0.425, -0.39225, 0, 0, 0), d = (0.089159, 0, 0, 0.10915, 0.09465, 0.0823),
alpha = (pi/2, 0, 0, pi/2, -pi/2, 0).  ``fk`` gives the flange (tool0) pose in the base frame;
``ik_all`` the closed-form solutions (each verified by FK), ``ik`` the one nearest a seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DH:
    a: tuple[float, ...] = (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)
    d: tuple[float, ...] = (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823)
    alpha: tuple[float, ...] = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)


UR5_DH = DH()


def _link(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])


def fk_frames(q: np.ndarray, dh: DH = UR5_DH) -> list[np.ndarray]:
    """Base-frame poses of frames 0..6 (frame 6 = flange)."""
    T = np.eye(4)
    frames = [T]
    for i in range(6):
        T = T @ _link(dh.a[i], dh.d[i], dh.alpha[i], float(q[i]))
        frames.append(T)
    return frames


def fk(q: np.ndarray, dh: DH = UR5_DH) -> np.ndarray:
    """Flange pose (4x4, base frame) for joint angles ``q`` (6 rad)."""
    return fk_frames(np.asarray(q, dtype=np.float64).reshape(6), dh)[-1]


def jacobian(q: np.ndarray, dh: DH = UR5_DH) -> np.ndarray:
    """Geometric Jacobian (6x6): rows (v, w) of the flange in the base frame."""
    frames = fk_frames(q, dh)
    p = frames[-1][:3, 3]
    J = np.zeros((6, 6))
    for i in range(6):
        z, o = frames[i][:3, 2], frames[i][:3, 3]
        J[:3, i] = np.cross(z, p - o)
        J[3:, i] = z
    return J


def _wrap(q: np.ndarray) -> np.ndarray:
    return (q + np.pi) % (2 * np.pi) - np.pi


def ik_all(target: np.ndarray, dh: DH = UR5_DH, tol: float = 1e-7) -> list[np.ndarray]:
    """All closed-form solutions (up to 8, wrapped to (-pi, pi]) whose FK matches ``target``.

    The shoulder/wrist/elbow branches follow the standard decomposition of a UR arm (wrist
    centre -> q1, q5, q6 -> planar 2-link -> q2, q3 -> q4); every candidate is verified by FK,
    so a branch that is numerically off near a singularity is simply dropped.
    """
    T = np.asarray(target, dtype=np.float64)
    a, d = dh.a, dh.d
    p05 = T @ np.array([0.0, 0.0, -d[5], 1.0])
    r05 = np.hypot(p05[0], p05[1])
    if r05 < abs(d[3]):
        return []
    sols = []
    for s1 in (1.0, -1.0):
        q1 = np.arctan2(p05[1], p05[0]) + s1 * np.arccos(np.clip(d[3] / r05, -1.0, 1.0)) + np.pi / 2
        c1, sn1 = np.cos(q1), np.sin(q1)
        c5 = np.clip((T[0, 3] * sn1 - T[1, 3] * c1 - d[3]) / d[5], -1.0, 1.0)
        for s5 in (1.0, -1.0):
            q5 = s5 * np.arccos(c5)
            sn5 = np.sin(q5)
            T60 = np.linalg.inv(T)
            if abs(sn5) < 1e-10:
                q6 = 0.0  # wrist singularity: q4 and q6 are coupled, any split works
            else:
                q6 = np.arctan2((-T60[1, 0] * sn1 + T60[1, 1] * c1) / sn5, (T60[0, 0] * sn1 - T60[0, 1] * c1) / sn5)
            T01 = _link(a[0], d[0], dh.alpha[0], q1)
            T45 = _link(a[4], d[4], dh.alpha[4], q5)
            T56 = _link(a[5], d[5], dh.alpha[5], q6)
            T14 = np.linalg.inv(T01) @ T @ np.linalg.inv(T45 @ T56)
            px, pz = T14[0, 3], T14[1, 3]
            r = np.hypot(px, pz)
            c3 = (r * r - a[1] ** 2 - a[2] ** 2) / (2 * a[1] * a[2])
            if abs(c3) > 1.0 + 1e-9:
                continue
            for s3 in (1.0, -1.0):
                q3 = s3 * np.arccos(np.clip(c3, -1.0, 1.0))
                q2 = np.arctan2(-pz, -px) - np.arcsin(np.clip(-a[2] * np.sin(q3) / r, -1.0, 1.0))
                T13 = _link(a[1], d[1], dh.alpha[1], q2) @ _link(a[2], d[2], dh.alpha[2], q3)
                T34 = np.linalg.inv(T13) @ T14
                q4 = np.arctan2(T34[1, 0], T34[0, 0])
                q = _wrap(np.array([q1, q2, q3, q4, q5, q6]))
                if np.abs(fk(q, dh) - T).max() < tol:
                    sols.append(q)
    return sols


def ik(target: np.ndarray, seed: np.ndarray | None = None, dh: DH = UR5_DH,
       joint_min: np.ndarray | None = None, joint_max: np.ndarray | None = None) -> np.ndarray | None:
    """The IK solution nearest ``seed`` (each joint shifted by 2 pi towards the seed where that
    stays inside the limits), or None when the pose is unreachable."""
    seed = np.zeros(6) if seed is None else np.asarray(seed, dtype=np.float64).reshape(6)
    lo = np.full(6, -2 * np.pi) if joint_min is None else np.asarray(joint_min, dtype=np.float64)
    hi = np.full(6, 2 * np.pi) if joint_max is None else np.asarray(joint_max, dtype=np.float64)
    best, best_cost = None, np.inf
    for q in ik_all(target, dh):
        q = q + 2 * np.pi * np.round((seed - q) / (2 * np.pi))
        q = np.where(q > hi, q - 2 * np.pi, np.where(q < lo, q + 2 * np.pi, q))
        if np.any(q < lo) or np.any(q > hi):
            continue
        cost = float(np.abs(q - seed).max())
        if cost < best_cost:
            best, best_cost = q, cost
    return best
