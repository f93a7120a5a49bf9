"""The safety envelope: every arm and gripper command passes here before any driver sees it.

Glass in a gripper next to people: a refused command raises SafetyViolation and is never sent;
dry-run logs commands without moving; ``SafetyLimits`` come from conf/rig.yaml (``safety:``).
The emergency stop path (hardware.rig.Rig.__exit__) calls ``stop`` on the raw drivers.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hardware.errors import SafetyViolation
from hardware.interfaces import Arm, Gripper, GripState
from hardware.transforms import is_rigid

log = logging.getLogger(__name__)


def _vec(v: Sequence[float], n: int, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (n,):
        raise ValueError(f"safety.{name}: expected {n} values, got {a.size}")
    return a


@dataclass(frozen=True)
class SafetyLimits:
    """Limits in the robot base frame: metres, radians, seconds; gripper force in percent."""

    workspace_min: tuple[float, float, float] = (-0.45, -0.75, 0.005)
    workspace_max: tuple[float, float, float] = (0.45, -0.15, 0.60)
    joint_min: tuple[float, ...] = (-2 * np.pi,) * 6
    joint_max: tuple[float, ...] = (2 * np.pi,) * 6
    max_linear_speed: float = 0.25
    max_linear_accel: float = 0.5
    max_joint_speed: float = 1.0
    max_joint_accel: float = 1.4
    max_tool_tilt_deg: float = 180.0  # angle between the tool z axis and straight down
    max_gripper_force: float = 30.0  # percent; AG-95 20 % is about 45 N
    min_gripper_force: float = 20.0

    def __post_init__(self) -> None:
        lo, hi = _vec(self.workspace_min, 3, "workspace_min"), _vec(self.workspace_max, 3, "workspace_max")
        for i in range(3):
            if lo[i] >= hi[i]:
                raise ValueError(f"safety.workspace_min[{i}]: {lo[i]} >= safety.workspace_max[{i}] {hi[i]}")
        jlo, jhi = _vec(self.joint_min, 6, "joint_min"), _vec(self.joint_max, 6, "joint_max")
        for i in range(6):
            if jlo[i] >= jhi[i]:
                raise ValueError(f"safety.joint_min[{i}]: {jlo[i]} >= safety.joint_max[{i}] {jhi[i]}")
        for name in ("max_linear_speed", "max_linear_accel", "max_joint_speed", "max_joint_accel"):
            if not getattr(self, name) > 0:
                raise ValueError(f"safety.{name}: must be > 0, got {getattr(self, name)}")
        if not 0 < self.min_gripper_force <= self.max_gripper_force <= 100:
            raise ValueError(f"safety.max_gripper_force: need 0 < min_gripper_force ({self.min_gripper_force}) "
                             f"<= max_gripper_force ({self.max_gripper_force}) <= 100")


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

    ``fk`` (joints -> TCP pose) lets joint moves be checked against the workspace box too, and
    ``ik`` (pose, seed joints -> joints or None) lets linear moves be checked against joint
    limits; both come from the UR5 kinematics in hardware.sim.kinematics.
    """

    def __init__(self, arm: Arm, limits: SafetyLimits, dry_run: bool = False,
                 fk: Callable[[np.ndarray], np.ndarray] | None = None,
                 ik: Callable[[np.ndarray, np.ndarray], np.ndarray | None] | None = None,
                 log_: CommandLog | None = None) -> None:
        self._arm = arm
        self.limits = limits
        self.dry_run = dry_run
        self.fk, self.ik = fk, ik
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
        tilt = np.degrees(np.arccos(np.clip(-pose[2, 2], -1.0, 1.0)))  # tool z vs base -z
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

    # --- Arm interface ---------------------------------------------------------------------------
    def move_l(self, pose: np.ndarray, speed: float, accel: float) -> None:
        entry = {"cmd": "move_l", "pose": np.asarray(pose).tolist(), "speed": speed, "accel": accel}
        try:
            self._check_motion(speed, accel, self.limits.max_linear_speed, self.limits.max_linear_accel, "linear")
            self.check_pose(pose)
            # The box is convex and the start pose was checked when we moved there, so the straight
            # segment stays inside; the end pose must also be reachable within the joint limits.
            if self.ik is not None:
                q = self.ik(np.asarray(pose, dtype=np.float64), self.joints())
                if q is None:
                    raise SafetyViolation("arm: refused pose with no inverse-kinematics solution")
                self.check_joints(q)
        except SafetyViolation as e:
            self.log.add(status="refused", reason=str(e), **entry)
            raise
        self._send(entry, lambda: self._arm.move_l(pose, speed, accel))
        if self.dry_run:
            self._virtual_pose = np.asarray(pose, dtype=np.float64).copy()

    def move_j(self, joints: np.ndarray, speed: float, accel: float) -> None:
        q = np.asarray(joints, dtype=np.float64).reshape(-1)
        entry = {"cmd": "move_j", "joints": q.tolist(), "speed": speed, "accel": accel}
        try:
            self._check_motion(speed, accel, self.limits.max_joint_speed, self.limits.max_joint_accel, "joint")
            self.check_joints(q)
            if self.fk is not None:
                self.check_pose(self.fk(q))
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
