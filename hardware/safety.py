"""The safety envelope: every arm and gripper command passes here before any driver sees it.

Glass in a gripper next to people: a refused command raises SafetyViolation and is never sent;
dry-run logs commands without moving; ``SafetyLimits`` come from conf/rig.yaml (``safety:``).
The emergency stop path (hardware.rig.Rig.__exit__) calls ``stop`` on the raw drivers.

One module (~450 lines) on purpose: the limits, the arm's checks along every path, the gripper's caps
and the command log are the whole envelope, and a safety review should read it in one file.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hardware.errors import SafetyViolation
from hardware.interfaces import Arm, Gripper, GripState
from hardware.sim.kinematics import ARM_POINTS, ArmChain
from hardware.transforms import is_rigid

log = logging.getLogger(__name__)


def _vec(v: Sequence[float], n: int, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (n,):
        raise ValueError(f"safety.{name}: expected {n} values, got {a.size}")
    return a


# Sane ranges every limit must lie in: (low, high, low allowed?, unit).  A limit outside is a typo
# or an attempt to switch a check off (inf, nan) and is refused when the config loads.
_RANGES: dict[str, tuple[float, float, bool, str]] = {
    "max_linear_speed": (0.0, 1.0, False, "m/s"),  # a UR5's TCP tops out near 1 m/s
    "max_linear_accel": (0.0, 5.0, False, "m/s^2"),
    "max_joint_speed": (0.0, 3.15, False, "rad/s"),  # UR5 joints: 180 deg/s
    "max_joint_accel": (0.0, 15.0, False, "rad/s^2"),
    "max_tool_tilt_deg": (0.0, 180.0, True, "deg"),
    "max_path_tilt_deg": (0.0, 180.0, True, "deg"),
    "max_gripper_force": (0.0, 100.0, False, "%"),
    "min_gripper_force": (0.0, 100.0, False, "%"),
    "path_tolerance": (1e-4, 0.01, True, "m"),
}
_BOX_RANGE = 2.0  # m: a box corner further from the base than this is no UR5 cell (reach 0.85 m)
_JOINT_RANGE = 2 * np.pi + 1e-3  # rad: UR joints turn +-360 deg


@dataclass(frozen=True)
class SafetyLimits:
    """Limits in the robot base frame: metres, radians, seconds; gripper force in percent.

    ``workspace_min/max`` bound the TCP along every move, ``arm_min/max`` the elbow, the three
    wrist joints and the flange (its floor keeps them off the table); ``path_tolerance`` is how
    far, at most, any of them can stray between two checked samples of a move (docs/hardware.md,
    "Safety layer")."""

    workspace_min: tuple[float, float, float] = (-0.45, -0.75, 0.005)
    workspace_max: tuple[float, float, float] = (0.45, -0.15, 0.60)
    arm_min: tuple[float, float, float] = (-1.2, -1.2, 0.03)
    arm_max: tuple[float, float, float] = (1.2, 1.2, 1.2)
    joint_min: tuple[float, ...] = (-2 * np.pi,) * 6
    joint_max: tuple[float, ...] = (2 * np.pi,) * 6
    max_linear_speed: float = 0.25
    max_linear_accel: float = 0.5
    max_joint_speed: float = 1.0
    max_joint_accel: float = 1.4
    max_tool_tilt_deg: float = 180.0  # angle between the tool z axis and straight down
    max_path_tilt_deg: float = 180.0  # the same along a joint move (>= max_tool_tilt_deg)
    max_gripper_force: float = 30.0  # percent; AG-95 20 % is about 45 N
    min_gripper_force: float = 20.0
    path_tolerance: float = 0.001

    def __post_init__(self) -> None:
        for lo_name, hi_name, n, bound in (("workspace_min", "workspace_max", 3, _BOX_RANGE),
                                           ("arm_min", "arm_max", 3, _BOX_RANGE),
                                           ("joint_min", "joint_max", 6, _JOINT_RANGE)):
            lo, hi = _vec(getattr(self, lo_name), n, lo_name), _vec(getattr(self, hi_name), n, hi_name)
            for name, v in ((lo_name, lo), (hi_name, hi)):
                for i in range(n):
                    if not (np.isfinite(v[i]) and -bound <= v[i] <= bound):
                        raise ValueError(f"safety.{name}[{i}]: must be finite and within +-{bound:.4g}, got {v[i]}")
            for i in range(n):
                if lo[i] >= hi[i]:
                    raise ValueError(f"safety.{lo_name}[{i}]: {lo[i]} >= safety.{hi_name}[{i}] {hi[i]}")
        for name in ("workspace_min", "arm_min"):  # the table top is z = 0 (hardware.table.TABLE_Z)
            if getattr(self, name)[2] < 0.0:
                raise ValueError(f"safety.{name}[2]: {getattr(self, name)[2]} is below the table top (z = 0)")
        for name, (lo_, hi_, lo_ok, unit) in _RANGES.items():
            v = getattr(self, name)
            finite = isinstance(v, (int, float)) and not isinstance(v, bool) and bool(np.isfinite(v))
            if not (finite and (lo_ <= v if lo_ok else lo_ < v) and v <= hi_):
                rng = f"{lo_} <= v <= {hi_}" if lo_ok else f"{lo_} < v <= {hi_}"
                raise ValueError(f"safety.{name}: must be finite with {rng} {unit}, got {v}")
        if self.max_path_tilt_deg < self.max_tool_tilt_deg:
            raise ValueError(f"safety.max_path_tilt_deg: {self.max_path_tilt_deg} below "
                             f"safety.max_tool_tilt_deg {self.max_tool_tilt_deg}")
        if self.min_gripper_force > self.max_gripper_force:
            raise ValueError(f"safety.max_gripper_force: {self.max_gripper_force} below "
                             f"safety.min_gripper_force {self.min_gripper_force}")


def _tilt_deg(R: np.ndarray) -> np.ndarray:
    """Angle (deg) between the tool z axis and straight down, for (n, 3, 3) rotations."""
    return np.degrees(np.arccos(np.clip(-R[:, 2, 2], -1.0, 1.0)))


@dataclass
class CommandLog:
    """Every command seen by the envelope: sent, refused, or dry-run."""

    entries: list[dict[str, Any]] = field(default_factory=list)
    sink: Callable[[dict[str, Any]], None] | None = None

    def add(self, **entry: Any) -> None:
        self.entries.append(entry)
        if self.sink is not None:
            self.sink(entry)

    def refused(self) -> list[dict[str, Any]]:
        return [e for e in self.entries if e["status"] == "refused"]


class SafeArm:
    """An Arm that checks every command against SafetyLimits before forwarding it.

    With ``chain`` (the UR5 chain + TCP offset, hardware.sim.kinematics.ArmChain) the whole swept
    path of a move is checked, not only its target: a joint move is the straight line in joint
    space (what URScript movej does at any speed), sampled so finely that no tracked point (tool,
    elbow, wrists, flange) moves more than ``2 * limits.path_tolerance`` between two samples; a
    linear move is tracked along its Cartesian line on the arm's current IK branch.  ``fk``
    (joints -> TCP pose) alone checks only a joint move's target, ``ik`` (pose, seed joints ->
    joints or None) the reachability of a linear move's target within the joint limits.
    """

    MAX_SAMPLES_PER_CHUNK = 4000  # bounded memory on long moves; an early violation ends the check early
    LINE_STEP_M, LINE_STEP_RAD = 0.005, np.radians(2.0)  # knots of the tracked Cartesian line
    LINE_MAX_JOINT_STEP = 0.3  # rad between knots: more means a singularity or a branch flip

    def __init__(self, arm: Arm, limits: SafetyLimits, dry_run: bool = False,
                 fk: Callable[[np.ndarray], np.ndarray] | None = None,
                 ik: Callable[[np.ndarray, np.ndarray], np.ndarray | None] | None = None,
                 log_: CommandLog | None = None, chain: ArmChain | None = None) -> None:
        self._arm = arm
        self.limits = limits
        self.dry_run = dry_run
        self.chain = chain
        self.fk = fk if fk is not None or chain is None else chain.fk
        self.ik = ik
        self.log = log_ or CommandLog()
        self._virtual_pose: np.ndarray | None = None
        self._virtual_joints: np.ndarray | None = None

    # --- checks (pure: raise or return) ---------------------------------------------------------
    def check_pose(self, pose: np.ndarray) -> None:
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != (4, 4) or not np.isfinite(pose).all() or not is_rigid(pose, 1e-5):
            raise SafetyViolation("arm: refused pose that is not a finite rigid 4x4 transform")
        lo, hi = np.asarray(self.limits.workspace_min), np.asarray(self.limits.workspace_max)
        p = pose[:3, 3]
        out = [f"{'xyz'[i]}={p[i]:.4f} not in [{lo[i]:.4f}, {hi[i]:.4f}]" for i in range(3)
               if not lo[i] <= p[i] <= hi[i]]
        if out:
            raise SafetyViolation(f"arm: refused pose outside the workspace box ({'; '.join(out)})")
        tilt = _tilt_deg(pose[None, :3, :3])[0]
        if tilt > self.limits.max_tool_tilt_deg:
            raise SafetyViolation(f"arm: refused pose with tool tilt {tilt:.1f} deg > {self.limits.max_tool_tilt_deg}")

    def check_joints(self, joints: np.ndarray) -> None:
        q = np.asarray(joints, dtype=np.float64).reshape(-1)
        if q.shape != (6,) or not np.isfinite(q).all():
            raise SafetyViolation(f"arm: refused joint target {q.tolist()} (need 6 finite values)")
        lo, hi = np.asarray(self.limits.joint_min), np.asarray(self.limits.joint_max)
        bad = [f"q{i}={q[i]:.4f} not in [{lo[i]:.4f}, {hi[i]:.4f}]" for i in range(6) if not lo[i] <= q[i] <= hi[i]]
        if bad:
            raise SafetyViolation(f"arm: refused joint target outside joint limits ({'; '.join(bad)})")

    def _check_motion(self, speed: float, accel: float, vmax: float, amax: float, kind: str) -> None:
        if not (np.isfinite(speed) and 0 < speed <= vmax):
            raise SafetyViolation(f"arm: refused {kind} speed {speed} (limit 0 < v <= {vmax})")
        if not (np.isfinite(accel) and 0 < accel <= amax):
            raise SafetyViolation(f"arm: refused {kind} acceleration {accel} (limit 0 < a <= {amax})")

    def _start_joints(self, cmd: str) -> np.ndarray:
        q = np.asarray(self.joints(), dtype=np.float64).reshape(-1)
        if q.shape != (6,) or not np.isfinite(q).all():
            raise SafetyViolation(f"arm: refused {cmd}: the arm reports no valid current joints ({q.tolist()})")
        return q

    def _excess(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """How far (m) each tracked point lies outside its box: (n, points) for (n, points, 3)."""
        lim = self.limits
        lo = np.array([lim.arm_min] * (P.shape[1] - 1) + [lim.workspace_min])
        hi = np.array([lim.arm_max] * (P.shape[1] - 1) + [lim.workspace_max])
        over = np.maximum(lo - P, P - hi)  # > 0 where outside, per axis
        return np.maximum(over, 0.0).max(axis=2), over

    def check_joint_path(self, waypoints: np.ndarray, cmd: str = "move_j") -> None:
        """Check the joint-space polyline through ``waypoints`` (k, 6) against the boxes and the tilt.

        Each segment is sampled so that no tracked point moves more than ``2 * path_tolerance``
        between samples (joint i turning by dq moves a point at most dq times its reach from the
        axis, ArmChain.reach), so the continuous path is within ``path_tolerance`` of a checked
        sample.  A move that starts outside a box (the arm was jogged there) may leave no point
        further out than it started, so that it can come back in; a path that goes further out is
        refused, naming the point, the axis and where along the path it happens.
        """
        if self.chain is None:
            return
        W = np.asarray(waypoints, dtype=np.float64).reshape(-1, 6)
        lim, R = self.limits, self.chain.reach()
        P0, R0 = self.chain.points(W[:1])
        allowed = self._excess(P0)[0][0] + 1e-9
        # A linear move keeps the tool within max_tool_tilt_deg (its knots lie on the slerped line;
        # 0.05 deg for the chords between them); a joint move within max_path_tilt_deg.
        limit, slack = (lim.max_tool_tilt_deg, 0.05) if cmd == "move_l" else (lim.max_path_tilt_deg, 1e-6)
        tilt_allowed = max(limit, float(_tilt_deg(R0)[0])) + slack
        seg_len = [float((np.abs(b - a) @ R).max()) for a, b in zip(W[:-1], W[1:], strict=True)]
        seg_rot = [float(np.abs(b - a).sum()) for a, b in zip(W[:-1], W[1:], strict=True)]
        total = sum(seg_len) or 1.0
        done = 0.0
        for (a, b), L, A in zip(zip(W[:-1], W[1:], strict=True), seg_len, seg_rot, strict=True):
            # tool rotation per sample <= the sum of the joint steps: keep the tilt within 0.25 deg
            n = max(1, int(np.ceil(L / (2 * lim.path_tolerance))), int(np.ceil(np.degrees(A) / 0.25)))
            for c0 in range(0, n, self.MAX_SAMPLES_PER_CHUNK):
                t = np.arange(c0 + 1, min(n, c0 + self.MAX_SAMPLES_PER_CHUNK) + 1) / n
                Q = a + t[:, None] * (b - a)
                P, Rt = self.chain.points(Q)
                ex, over = self._excess(P)
                bad = np.argwhere(ex > allowed)
                tilt = _tilt_deg(Rt)
                bad_tilt = np.flatnonzero(tilt > tilt_allowed)
                j = int(bad[:, 0].min()) if bad.size else None
                if bad_tilt.size and (j is None or bad_tilt[0] < j):
                    frac = (done + t[bad_tilt[0]] * L) / total
                    raise SafetyViolation(f"arm: refused {cmd}: the tool tilts {tilt[bad_tilt[0]]:.1f} deg > "
                                          f"{limit} at {100 * frac:.0f}% of the path")
                if j is not None:
                    k = int(bad[bad[:, 0] == j, 1][np.argmax(ex[j, bad[bad[:, 0] == j, 1]])])
                    axis = int(np.argmax(over[j, k]))
                    box = "workspace" if ARM_POINTS[k] == "tool" else "arm"
                    lo, hi = getattr(lim, f"{box}_min")[axis], getattr(lim, f"{box}_max")[axis]
                    v = P[j, k, axis]
                    rel = f"< {lo:.4f}" if v < lo else f"> {hi:.4f}"
                    frac = (done + t[j] * L) / total
                    name = "workspace box" if box == "workspace" else "arm box (safety.arm_min/max)"
                    raise SafetyViolation(f"arm: refused {cmd}: the {ARM_POINTS[k]} leaves the {name} at "
                                          f"{100 * frac:.0f}% of the path ({'xyz'[axis]}={v:.4f} {rel}, "
                                          f"at {np.array2string(P[j, k], precision=3)})")
            done += L

    def track_line(self, q0: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Joint knots (k, 6) of a linear move from joints ``q0`` to TCP pose ``target``.

        The TCP moves on the straight line (orientation by slerp) as URScript movel does, and the
        joints follow the branch the arm is on (ArmChain.track_line).  A line the joints cannot
        follow (a singularity, a configuration change) or that takes a joint out of its limits is
        refused."""
        assert self.chain is not None
        knots, done = self.chain.track_line(q0, target, self.LINE_STEP_M, self.LINE_STEP_RAD,
                                            self.LINE_MAX_JOINT_STEP)
        if done < 1.0:
            raise SafetyViolation(f"arm: refused move_l: the line passes a singularity or needs an arm "
                                  f"configuration change at {100 * done:.0f}% of the path; use move_j")
        lo, hi = np.asarray(self.limits.joint_min), np.asarray(self.limits.joint_max)
        out = np.argwhere((knots < lo) | (knots > hi))
        if out.size:
            k, i = (int(v) for v in out[0])
            raise SafetyViolation(f"arm: refused move_l: joint q{i} leaves its limits ({knots[k, i]:.4f} not in "
                                  f"[{lo[i]:.4f}, {hi[i]:.4f}]) at {100 * k / (len(knots) - 1):.0f}% of the path")
        return knots

    def plan_line(self, q0: np.ndarray, target: np.ndarray) -> tuple[np.ndarray | None, np.ndarray]:
        """(wrist-unwind joints or None, checked joint knots) for a linear move from ``q0``.

        Turning the tool about its axis on successive placements winds the wrist towards its
        +-360 deg limit, and a line that would take it past is refused by the controller.  When
        that is the only problem, the move is planned through one safe waypoint: first a joint
        move that turns that wrist joint a full turn back (the same pose; the path checked like any
        move_j), then the line.  Anything else that is wrong with the line is refused."""
        try:
            knots = self.track_line(q0, target)
            self.check_joint_path(knots, "move_l")
            return None, knots
        except SafetyViolation as e:
            if "leaves its limits" not in str(e):
                raise
            first = e
        lo, hi = np.asarray(self.limits.joint_min), np.asarray(self.limits.joint_max)
        for i in (5, 4, 3):  # the wrists: a full turn leaves the TCP where it is (or close by)
            for shift in (-2 * np.pi, 2 * np.pi):
                qs = np.asarray(q0, dtype=np.float64).copy()
                qs[i] += shift
                if not lo[i] <= qs[i] <= hi[i]:
                    continue
                try:
                    self.check_joint_path(np.stack([q0, qs]), "move_j (wrist unwind)")
                    knots = self.track_line(qs, target)
                    self.check_joint_path(knots, "move_l")
                except SafetyViolation:
                    continue
                return qs, knots
        raise first

    # --- Arm interface ---------------------------------------------------------------------------
    def move_l(self, pose: np.ndarray, speed: float, accel: float) -> None:
        entry = {"cmd": "move_l", "pose": np.asarray(pose).tolist(), "speed": speed, "accel": accel}
        end_q = unwind = None
        try:
            self._check_motion(speed, accel, self.limits.max_linear_speed, self.limits.max_linear_accel, "linear")
            self.check_pose(pose)
            # The box is convex, so the straight TCP segment to an in-box target never goes further
            # out than its start; the tilt and the rest of the arm are checked along the line.
            if self.chain is not None:
                unwind, knots = self.plan_line(self._start_joints("move_l"), pose)
                end_q = knots[-1]
            if self.ik is not None:
                q = self.ik(np.asarray(pose, dtype=np.float64), self.joints())
                if q is None:
                    raise SafetyViolation("arm: refused pose with no inverse-kinematics solution")
                self.check_joints(q)
        except SafetyViolation as e:
            self.log.add(status="refused", reason=str(e), **entry)
            raise
        if unwind is not None:  # the planned waypoint, at half the joint limits: a slow turn on the spot
            js, ja = self.limits.max_joint_speed / 2, self.limits.max_joint_accel / 2
            log.info("move_l: wrist unwind first (%s)", np.round(unwind, 4).tolist())
            self._send({"cmd": "move_j", "joints": unwind.tolist(), "speed": js, "accel": ja,
                        "planned": "wrist unwind before move_l"}, lambda: self._arm.move_j(unwind, js, ja))
            if self.dry_run:
                self._virtual_joints = unwind.copy()
        self._send(entry, lambda: self._arm.move_l(pose, speed, accel))
        if self.dry_run:
            self._virtual_pose = np.asarray(pose, dtype=np.float64).copy()
            self._virtual_joints = end_q if end_q is not None else self._virtual_joints

    def move_j(self, joints: np.ndarray, speed: float, accel: float) -> None:
        q = np.asarray(joints, dtype=np.float64).reshape(-1)
        entry = {"cmd": "move_j", "joints": q.tolist(), "speed": speed, "accel": accel}
        try:
            self._check_motion(speed, accel, self.limits.max_joint_speed, self.limits.max_joint_accel, "joint")
            self.check_joints(q)
            if self.fk is not None:
                self.check_pose(self.fk(q))
            if self.chain is not None:
                self.check_joint_path(np.stack([self._start_joints("move_j"), q]), "move_j")
        except SafetyViolation as e:
            self.log.add(status="refused", reason=str(e), **entry)
            raise
        self._send(entry, lambda: self._arm.move_j(q, speed, accel))
        if self.dry_run:
            self._virtual_joints = q.copy()
            self._virtual_pose = self.fk(q) if self.fk is not None else self._virtual_pose

    def _send(self, entry: dict[str, Any], action: Callable[[], None]) -> None:
        if self.dry_run:
            log.info("dry-run: %s", entry["cmd"])
            self.log.add(status="dry_run", **entry)
            return
        self.log.add(status="sent", **entry)
        action()

    def tcp_pose(self) -> np.ndarray:
        if self.dry_run and self._virtual_pose is not None:
            return self._virtual_pose.copy()
        return self._arm.tcp_pose()

    def joints(self) -> np.ndarray:
        if self.dry_run and self._virtual_joints is not None:
            return self._virtual_joints.copy()
        return self._arm.joints()

    def stop(self) -> None:
        self.log.add(status="sent", cmd="stop")
        self._arm.stop()


class SafeGripper:
    """A Gripper whose force never exceeds the fragile-fragment cap.

    The force is set to the cap during ``initialise`` (a gripper keeps its last force across
    power cycles), and closing is refused until a force inside the limits has been set here.
    """

    def __init__(self, gripper: Gripper, limits: SafetyLimits, dry_run: bool = False,
                 log_: CommandLog | None = None) -> None:
        self._g = gripper
        self.limits = limits
        self.dry_run = dry_run
        self.log = log_ or CommandLog()
        self._force: float | None = None
        self._virtual_opening = 1.0

    def _run(self, entry: dict[str, Any], action: Callable[[], Any]) -> Any:
        if self.dry_run:
            self.log.add(status="dry_run", **entry)
            return None
        self.log.add(status="sent", **entry)
        return action()

    def _refuse(self, reason: str, **entry: Any) -> None:
        self.log.add(status="refused", reason=reason, **entry)
        raise SafetyViolation(reason)

    def initialise(self, timeout_s: float = 10.0) -> None:
        self._run({"cmd": "gripper.initialise"}, lambda: self._g.initialise(timeout_s))
        self.set_force(self.limits.max_gripper_force)

    def set_force(self, percent: float) -> None:
        lo, hi = self.limits.min_gripper_force, self.limits.max_gripper_force
        if not (np.isfinite(percent) and lo <= percent <= hi):
            self._refuse(f"gripper: refused force {percent} % (fragile cap {lo}..{hi} %)", cmd="gripper.set_force",
                         percent=percent)
        self._run({"cmd": "gripper.set_force", "percent": percent}, lambda: self._g.set_force(percent))
        self._force = float(percent)

    def set_speed(self, percent: float) -> None:
        if not (np.isfinite(percent) and 1 <= percent <= 100):
            self._refuse(f"gripper: refused speed {percent} % (1..100 %)", cmd="gripper.set_speed", percent=percent)
        self._run({"cmd": "gripper.set_speed", "percent": percent}, lambda: self._g.set_speed(percent))

    def move_to(self, opening: float, wait: bool = True, timeout_s: float = 5.0) -> GripState:
        entry = {"cmd": "gripper.move_to", "opening": opening}
        if not (np.isfinite(opening) and 0.0 <= opening <= 1.0):
            self._refuse(f"gripper: refused opening {opening} (0..1)", **entry)
        if self._force is None and opening < self._virtual_opening:
            self._refuse("gripper: refused closing before a capped force was set (call initialise or set_force)",
                         **entry)
        state = self._run(entry, lambda: self._g.move_to(opening, wait, timeout_s))
        if self.dry_run:
            self._virtual_opening = float(opening)
            return GripState.REACHED
        return state

    def position(self) -> float:
        return self._virtual_opening if self.dry_run else self._g.position()

    def state(self) -> GripState:
        return GripState.REACHED if self.dry_run else self._g.state()

    @property
    def supports_turn_over(self) -> bool:
        return callable(getattr(self._g, "turn_over", None))

    def turn_over(self) -> None:
        """Pass the optional turn-over (interfaces.TurnOver) on; refused when the driver has none."""
        if not self.supports_turn_over:
            self._refuse(f"gripper: turn_over is not supported by {type(self._g).__name__} (no regrasp fixture)",
                         cmd="gripper.turn_over")
        self._run({"cmd": "gripper.turn_over"}, self._g.turn_over)

    def stop(self) -> None:
        self.log.add(status="sent", cmd="gripper.stop")
        self._g.stop()
