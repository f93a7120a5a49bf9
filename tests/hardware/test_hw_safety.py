"""The safety envelope refuses out-of-envelope commands before any driver sees them."""
from __future__ import annotations

import numpy as np
import pytest

from hardware.errors import SafetyViolation, SensorLost
from hardware.safety import SafeArm, SafeGripper, SafetyLimits
from hardware.sim import kinematics as kin

LIMITS = SafetyLimits(max_tool_tilt_deg=30.0)


def _down(x, y, z):
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [x, y, z]
    return T


def _ik(pose, seed):
    return kin.ik(pose, seed)


@pytest.mark.parametrize("pose,speed,accel,match", [
    (_down(0.0, -0.4, -0.01), 0.1, 0.1, "workspace"),  # below the table
    (_down(0.9, -0.4, 0.2), 0.1, 0.1, "workspace"),
    (_down(0.0, -0.4, 0.2), 0.5, 0.1, "speed"),
    (_down(0.0, -0.4, 0.2), 0.1, 2.0, "acceleration"),
    (_down(0.0, -0.4, 0.2), 0.0, 0.1, "speed"),
    (_down(0.0, -0.4, 0.2), float("nan"), 0.1, "speed"),
    (np.diag([1.0, 1.0, 1.0, 1.0]) + np.diag([0, 0, 0, 0]) @ np.eye(4), 0.1, 0.1, "workspace|tilt"),
    (np.full((4, 4), np.nan), 0.1, 0.1, "rigid"),
    (_down(0.0, -0.4, 0.2) @ np.diag([2.0, 1.0, 1.0, 1.0]), 0.1, 0.1, "rigid"),
])
def test_refused_linear_moves_reach_no_driver(spy_arm, pose, speed, accel, match):
    arm = SafeArm(spy_arm, LIMITS)
    with pytest.raises(SafetyViolation, match=match):
        arm.move_l(pose, speed, accel)
    assert spy_arm.calls == []
    assert arm.log.refused() and arm.log.refused()[0]["cmd"] == "move_l"


def test_tilted_tool_refused(spy_arm):
    T = _down(0.0, -0.4, 0.2)
    c, s = np.cos(np.radians(45)), np.sin(np.radians(45))
    T[:3, :3] = T[:3, :3] @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    with pytest.raises(SafetyViolation, match="tilt"):
        SafeArm(spy_arm, LIMITS).move_l(T, 0.1, 0.1)
    assert spy_arm.calls == []


def test_joint_limits_and_fk_box(spy_arm):
    limits = SafetyLimits(joint_min=(-3.2, -3.2, -3.2, -3.2, -3.2, -3.2), joint_max=(3.2, 0.0, 3.2, 3.2, 3.2, 3.2))
    arm = SafeArm(spy_arm, limits, fk=kin.fk)
    with pytest.raises(SafetyViolation, match="q1="):
        arm.move_j([0, 0.5, 0, 0, 0, 0], 0.5, 0.5)
    with pytest.raises(SafetyViolation, match="joint speed"):
        arm.move_j([0, -1.5, 1.5, -1.5, -1.5, 0], 3.0, 0.5)
    with pytest.raises(SafetyViolation, match="workspace"):  # q = 0: arm stretched out along -x at z ~ 0
        arm.move_j(np.zeros(6), 0.5, 0.5)
    assert spy_arm.calls == []


def test_ik_limits_refuse_unreachable(spy_arm):
    arm = SafeArm(spy_arm, SafetyLimits(workspace_min=(-2, -2, -2), workspace_max=(2, 2, 2)), ik=_ik)
    with pytest.raises(SafetyViolation, match="inverse-kinematics"):
        arm.move_l(_down(0.0, -1.5, 0.2), 0.1, 0.1)  # beyond the UR5's reach
    assert spy_arm.calls == []


def test_allowed_commands_pass_and_dry_run_sends_nothing(spy_arm):
    arm = SafeArm(spy_arm, LIMITS)
    arm.move_l(_down(0.0, -0.4, 0.2), 0.1, 0.2)
    assert [c[0] for c in spy_arm.calls] == ["move_l"]
    dry_spy = type(spy_arm)()
    dry = SafeArm(dry_spy, LIMITS, dry_run=True)
    dry.move_l(_down(0.1, -0.4, 0.2), 0.1, 0.2)
    assert dry_spy.calls == [] and dry.log.entries[-1]["status"] == "dry_run"
    assert dry.tcp_pose()[0, 3] == pytest.approx(0.1)  # the virtual pose follows the dry-run command


def test_gripper_force_cap(spy_gripper):
    g = SafeGripper(spy_gripper, LIMITS)
    with pytest.raises(SafetyViolation, match="before a capped force"):
        g.move_to(0.2)
    with pytest.raises(SafetyViolation, match="fragile cap"):
        g.set_force(80)
    with pytest.raises(SafetyViolation, match="opening"):
        g.move_to(1.5)
    assert spy_gripper.calls == []
    g.initialise()
    assert spy_gripper.calls == [("initialise",), ("set_force", 30.0)]
    g.move_to(0.2)
    assert spy_gripper.calls[-1] == ("move_to", 0.2)


def test_rig_stops_on_exception_and_sensor_loss(toy_dataset, spy_arm, spy_gripper):
    from hardware.config import load_rig_config
    from hardware.rig import build_rig

    rig = build_rig(load_rig_config([f"rig.sim.dataset={toy_dataset}"]))
    rig.raw_arm, rig.raw_gripper = spy_arm, spy_gripper  # spy on the emergency path
    with pytest.raises(SensorLost), rig:
        raise SensorLost("tactile.left: no frame (unplugged?)")
    assert ("stop",) in spy_arm.calls and ("stop",) in spy_gripper.calls
    assert rig.stopped_for and "SensorLost" in rig.stopped_for[0]
    rig2 = build_rig(load_rig_config([f"rig.sim.dataset={toy_dataset}"]))
    rig2.raw_arm = type(spy_arm)()
    with pytest.raises(KeyboardInterrupt), rig2:
        raise KeyboardInterrupt
    assert ("stop",) in rig2.raw_arm.calls
    rig3 = build_rig(load_rig_config([f"rig.sim.dataset={toy_dataset}"]))
    rig3.raw_arm = type(spy_arm)()
    with rig3:
        pass
    assert rig3.raw_arm.calls == []  # a clean exit does not stop anything
