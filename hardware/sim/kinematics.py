"""UR5 kinematics from Universal Robots' published DH parameters (written here, no robot model copied).

Standard DH: a = (0, -0.425, -0.39225, 0, 0, 0), d = (0.089159, 0, 0, 0.10915, 0.09465, 0.0823),
alpha = (pi/2, 0, 0, pi/2, -pi/2, 0).  ``fk`` gives the flange (tool0) pose in the base frame;
``ik_all`` the closed-form solutions (each verified by FK), ``ik`` the one nearest a seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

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
    """The IK solution nearest ``seed`` in joint space (each joint shifted by 2 pi towards the seed
    where that stays inside the limits), or None when the pose is unreachable."""
    seed = np.zeros(6) if seed is None else np.asarray(seed, dtype=np.float64).reshape(6)
    lo = np.full(6, -2 * np.pi) if joint_min is None else np.asarray(joint_min, dtype=np.float64)
    hi = np.full(6, 2 * np.pi) if joint_max is None else np.asarray(joint_max, dtype=np.float64)
    best, best_cost = None, np.inf
    for q in ik_all(target, dh):
        q = q + 2 * np.pi * np.round((seed - q) / (2 * np.pi))
        q = np.where(q > hi, q - 2 * np.pi, np.where(q < lo, q + 2 * np.pi, q))
        if np.any(q < lo) or np.any(q > hi):
            continue
        # Euclidean, not the largest joint change: a tool turned by nearly pi about its axis
        # (wrist 3 alone) must not lose to the flipped wrist (q4, q5, q6 each changed by ~pi).
        cost = float(np.linalg.norm(q - seed))
        if cost < best_cost:
            best, best_cost = q, cost
    return best


def _frame_columns(Q: np.ndarray, dh: DH) -> list[tuple[np.ndarray, ...]]:
    """(x, y, z, p), each (n, 3), of frames 0..6 for (n, 6) joints.

    Stacked 4x4 products are slow in numpy, so each frame is built column by column:
    R_{i+1} = R_i Rz(q_i) Rx(alpha_i) and p_{i+1} = p_i + R_i (a_i cos q_i, a_i sin q_i, d_i)."""
    n = Q.shape[0]
    x, y, z = (np.tile(e, (n, 1)) for e in np.eye(3))
    p = np.zeros((n, 3))
    cols = [(x, y, z, p)]
    for i in range(6):
        ct, st = np.cos(Q[:, i])[:, None], np.sin(Q[:, i])[:, None]
        ca, sa = np.cos(dh.alpha[i]), np.sin(dh.alpha[i])
        p = p + dh.a[i] * (ct * x + st * y) + dh.d[i] * z
        x, y, z = ct * x + st * y, ca * (ct * y - st * x) + sa * z, sa * (st * x - ct * y) + ca * z
        cols.append((x, y, z, p))
    return cols


def fk_frames_batch(Q: np.ndarray, dh: DH = UR5_DH) -> np.ndarray:
    """``fk_frames`` for many configurations at once: (n, 6) joints -> (n, 7, 4, 4) frames 0..6."""
    Q = np.asarray(Q, dtype=np.float64).reshape(-1, 6)
    out = np.zeros((Q.shape[0], 7, 4, 4))
    out[:, :, 3, 3] = 1.0
    for k, (x, y, z, p) in enumerate(_frame_columns(Q, dh)):
        out[:, k, :3, 0], out[:, k, :3, 1], out[:, k, :3, 2], out[:, k, :3, 3] = x, y, z, p
    return out


# The points of the arm the safety layer tracks along a move: frame k's origin lies on joint k+1's
# axis (standard DH), so frames 2..5 are the elbow and the three wrist joints, 6 the flange.
ARM_POINTS = ("elbow", "wrist 1", "wrist 2", "wrist 3", "flange", "tool")
_POINT_FRAMES = (2, 3, 4, 5, 6, 6)


@dataclass(frozen=True)
class ArmChain:
    """The UR5 chain plus the flange -> TCP transform: what the safety layer checks moves with."""

    tcp_offset: np.ndarray = field(default_factory=lambda: np.eye(4))
    dh: DH = UR5_DH

    def fk(self, q: np.ndarray) -> np.ndarray:
        """TCP pose (4x4, base frame)."""
        return fk(q, self.dh) @ self.tcp_offset

    def points(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n, 6) joints -> positions (n, len(ARM_POINTS), 3) of ARM_POINTS and TCP rotations (n, 3, 3)."""
        cols = _frame_columns(np.asarray(Q, dtype=np.float64).reshape(-1, 6), self.dh)
        x, y, z, p = cols[6]
        R6 = np.stack([x, y, z], axis=2)  # (n, 3, 3) flange rotation
        T = np.asarray(self.tcp_offset, dtype=np.float64)
        P = np.stack([cols[f][3] for f in _POINT_FRAMES], axis=1)
        P[:, -1] = p + R6 @ T[:3, 3]
        return P, R6 @ T[:3, :3]

    def reach(self) -> np.ndarray:
        """(6 joints, len(ARM_POINTS)) upper bounds on each point's distance from each joint's axis.

        Joint i turns about frame i's z axis through frame i's origin; the origins of frames
        i..k are linked by the DH offsets d_j (along z) and a_j (along x), so |o_k - o_i| is at most
        the sum of |a_j| + |d_j| (plus the TCP offset for the tool).  Turning joint i by dq moves a
        point by at most dq times that distance: the displacement bound the path sampling uses."""
        link = np.abs(np.asarray(self.dh.a)) + np.abs(np.asarray(self.dh.d))
        tcp = float(np.linalg.norm(np.asarray(self.tcp_offset)[:3, 3]))
        R = np.zeros((6, len(ARM_POINTS)))
        for k, f in enumerate(_POINT_FRAMES):
            for i in range(min(f, 6)):
                R[i, k] = link[i:f].sum() + (tcp if ARM_POINTS[k] == "tool" else 0.0)
        return R

    def track(self, target_tcp: np.ndarray, seed: np.ndarray, tol: float = 1e-9,
              max_iter: int = 8) -> np.ndarray | None:
        """Joints reaching ``target_tcp`` by Newton steps from ``seed`` (the continuous branch a
        linear move follows), or None when it does not converge (singularity, out of reach)."""
        flange = np.asarray(target_tcp, dtype=np.float64) @ np.linalg.inv(self.tcp_offset)
        q = np.asarray(seed, dtype=np.float64).reshape(6).copy()
        J = np.zeros((6, 6))
        for _ in range(max_iter):
            frames = fk_frames(q, self.dh)
            T = frames[-1]
            dp = flange[:3, 3] - T[:3, 3]
            Re = flange[:3, :3] @ T[:3, :3].T
            w = 0.5 * np.array([Re[2, 1] - Re[1, 2], Re[0, 2] - Re[2, 0], Re[1, 0] - Re[0, 1]])
            ang = np.arccos(np.clip((np.trace(Re) - 1.0) / 2.0, -1.0, 1.0))
            if ang > 1e-6:  # the skew part is sin(angle) * axis; rescale it to angle * axis
                w = w * (ang / max(np.sin(ang), 1e-12))
            err = np.concatenate([dp, w])
            if np.abs(err).max() < tol:
                return q
            for i in range(6):  # geometric Jacobian from the frames just computed
                z, o = frames[i][:3, 2], frames[i][:3, 3]
                J[:3, i], J[3:, i] = np.cross(z, T[:3, 3] - o), z
            if abs(np.linalg.det(J)) < 1e-6:
                return None
            q = q + np.linalg.solve(J, err)
        return q if np.abs(fk(q, self.dh) - flange).max() < 1e-7 else None

    def track_line(self, q0: np.ndarray, target_tcp: np.ndarray, step_m: float = 0.005,
                   step_rad: float = np.radians(2.0), max_joint_step: float = 0.3) -> tuple[np.ndarray, float]:
        """Joint knots (k, 6) of a linear move from joints ``q0`` to ``target_tcp`` on ``q0``'s branch.

        The TCP moves on the straight line (orientation by slerp) as URScript movel does; the
        joints follow by Newton steps from knot to knot.  Returns (knots, 1.0) when the whole line
        is tracked, else (knots so far, fraction of the line where tracking failed: a knot did not
        converge or a joint jumped by more than ``max_joint_step``, i.e. a singularity or a
        configuration change the arm cannot make on a line)."""
        from scipy.spatial.transform import Rotation, Slerp

        T0, T1 = self.fk(q0), np.asarray(target_tcp, dtype=np.float64)
        rots = Rotation.from_matrix(np.stack([T0[:3, :3], T1[:3, :3]]))
        n = max(1, int(np.ceil(np.linalg.norm(T1[:3, 3] - T0[:3, 3]) / step_m)),
                int(np.ceil((rots[0].inv() * rots[1]).magnitude() / step_rad)))
        s = np.linspace(0.0, 1.0, n + 1)
        Rs = Slerp([0.0, 1.0], rots)(s).as_matrix()
        knots = [np.asarray(q0, dtype=np.float64).reshape(6)]
        step = np.zeros(6)
        for k in range(1, n + 1):
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = Rs[k], T0[:3, 3] + s[k] * (T1[:3, 3] - T0[:3, 3])
            q = self.track(T, knots[-1] + step)  # predictor: the last step again
            if q is None or np.abs(q - knots[-1]).max() > max_joint_step:
                return np.stack(knots), float(s[k])
            step = q - knots[-1]
            knots.append(q)
        return np.stack(knots), 1.0

    def line_reachable(self, q0: np.ndarray, target_tcp: np.ndarray, joint_min: np.ndarray,
                       joint_max: np.ndarray) -> bool:
        """Whether a linear TCP move from joints ``q0`` to ``target_tcp`` stays on ``q0``'s branch
        inside the joint limits (``track_line`` with coarse knots: a feasibility test)."""
        knots, done = self.track_line(q0, target_tcp, step_m=0.01, step_rad=np.radians(4.0), max_joint_step=0.5)
        return done == 1.0 and bool(np.all(knots >= joint_min) and np.all(knots <= joint_max))

    def ik_on_work_branch(self, target_tcp: np.ndarray, work_tcp: np.ndarray, seed: np.ndarray,
                          joint_min: np.ndarray, joint_max: np.ndarray) -> np.ndarray | None:
        """The IK solution of ``target_tcp`` from which a linear move reaches ``work_tcp`` without a
        configuration change (nearest ``seed`` among those), or None.

        The nearest-seed solution alone can sit on a branch (shoulder or elbow flipped) from which
        the table cannot be reached on a straight line: every later linear move would then be
        refused by the safety layer, and a joint move back would sweep the arm around."""
        lo, hi = np.asarray(joint_min, dtype=np.float64), np.asarray(joint_max, dtype=np.float64)
        seed = np.asarray(seed, dtype=np.float64).reshape(6)
        flange = np.asarray(target_tcp, dtype=np.float64) @ np.linalg.inv(self.tcp_offset)
        cands = []
        for q in ik_all(flange, self.dh):
            q = q + 2 * np.pi * np.round((seed - q) / (2 * np.pi))
            q = np.where(q > hi, q - 2 * np.pi, np.where(q < lo, q + 2 * np.pi, q))
            if not (np.any(q < lo) or np.any(q > hi)):
                cands.append(q)
        for q in sorted(cands, key=lambda c: float(np.abs(c - seed).max())):  # nearest first
            if self.line_reachable(q, work_tcp, lo, hi):
                return q
        return None
