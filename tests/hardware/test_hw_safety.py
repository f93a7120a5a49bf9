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
    arm = SafeArm(spy_arm, SafetyLimits(workspace_min=(-2, -2, 0), workspace_max=(2, 2, 2)), ik=_ik)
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


# --- swept paths (issue 15) ---------------------------------------------------------------------
from hardware.config import load_rig_config  # noqa: E402
from hardware.sim.kinematics import ARM_POINTS, ArmChain  # noqa: E402
from hardware.transforms import vector_to_pose  # noqa: E402

CHAIN = ArmChain(vector_to_pose([0.0, 0.0, 0.20, 0.0, 0.0, 0.0]))  # conf/rig: the TCP 20 cm below the flange
RIG_LIMITS = load_rig_config(["rig.sim.dataset=/x"]).safety  # the shipped limits (tilt 30 deg, q2 in [-pi, 0])


class JointArm:
    """A driver that teleports to each command and reports the joints it is at."""

    def __init__(self, q) -> None:
        self.q = np.asarray(q, dtype=np.float64)
        self.calls: list[tuple] = []

    def move_j(self, joints, speed, accel):
        self.calls.append(("move_j", joints))
        self.q = np.asarray(joints, dtype=np.float64)

    def move_l(self, pose, speed, accel):
        self.calls.append(("move_l", pose))
        self.q = kin.ik(np.asarray(pose) @ np.linalg.inv(CHAIN.tcp_offset), self.q)

    def joints(self):
        return self.q.copy()

    def tcp_pose(self):
        return CHAIN.fk(self.q)

    def stop(self):
        self.calls.append(("stop",))


def _tool_down(x, y, z, yaw=0.0, tilt_deg=0.0, tilt_axis=0.0):
    from scipy.spatial.transform import Rotation

    ax = np.array([np.cos(tilt_axis), np.sin(tilt_axis), 0.0])
    R = Rotation.from_rotvec(ax * np.radians(tilt_deg)) * Rotation.from_rotvec([0, 0, yaw]) \
        * Rotation.from_matrix(np.diag([1.0, -1.0, -1.0]))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R.as_matrix(), [x, y, z]
    return T


def _solutions(pose, limits):
    """Every IK solution of a TCP pose inside the joint limits, each joint also shifted by +-2 pi."""
    lo, hi = np.asarray(limits.joint_min), np.asarray(limits.joint_max)
    out = []
    for q in kin.ik_all(pose @ np.linalg.inv(CHAIN.tcp_offset)):
        for shift in (-2 * np.pi, 0.0, 2 * np.pi):  # the base alone: enough to make long sweeps
            s = q.copy()
            s[0] += shift
            if np.all(s >= lo) and np.all(s <= hi):
                out.append(s)
    return out


def _fine_excess(q0, q1, limits, n):
    """Worst box excess (m) of each tracked point and the worst tilt (deg) on ``n`` path samples."""
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    P, Rt = CHAIN.points(q0 + t * (q1 - q0))
    lo = np.array([limits.arm_min] * 5 + [limits.workspace_min])
    hi = np.array([limits.arm_max] * 5 + [limits.workspace_max])
    excess = np.maximum(np.maximum(lo - P, P - hi), 0.0).max(axis=(0, 2))
    tilt = np.degrees(np.arccos(np.clip(-Rt[:, 2, 2], -1.0, 1.0))).max()
    return excess, tilt


def test_base_sweep_of_343_degrees_between_in_box_poses_is_refused():
    """The issue's case: both tool poses in the box, but the joint path turns the base ~343 deg."""
    a = _solutions(_tool_down(0.05, -0.45, 0.2), RIG_LIMITS)
    b = _solutions(_tool_down(0.05, -0.45, 0.2) @ np.eye(4), RIG_LIMITS)
    # pose B: A turned 17 deg about the base axis, reached the long way round (base -343 deg)
    Rz = vector_to_pose([0.0, 0.0, 0.0, 0.0, 0.0, np.radians(17.0)])
    b = _solutions(Rz @ _tool_down(0.05, -0.45, 0.2), RIG_LIMITS)
    qa = next(q for q in a if q[0] > 0.5)
    qb = min((q for q in b if np.allclose(q[1:], qa[1:], atol=1e-6)), key=lambda q: q[0])
    assert np.degrees(qa[0] - qb[0]) == pytest.approx(343.0, abs=0.5)
    for q in (qa, qb):  # the targets alone are fine: the old target-only check accepted the move
        SafeArm(JointArm(q), RIG_LIMITS, fk=CHAIN.fk).check_pose(CHAIN.fk(q))
    drv = JointArm(qa)
    arm = SafeArm(drv, RIG_LIMITS, chain=CHAIN)
    with pytest.raises(SafetyViolation, match=r"move_j: the tool leaves the workspace box at \d+% of the path "
                                              r"\(y=.*> -0\.1500"):
        arm.move_j(qb, 0.5, 0.5)
    assert drv.calls == [] and arm.log.refused()[0]["cmd"] == "move_j"
    arm.move_j(qa + np.array([0.2, 0, 0, 0, 0, 0]), 0.5, 0.5)  # a short base turn in the box is fine
    assert [c[0] for c in drv.calls] == ["move_j"]


@pytest.mark.slow  # ~10 s: 400 moves, each re-sampled 8x finer than the checker
def test_random_joint_moves_between_in_box_poses_never_leave_the_box():
    """Hundreds of seeded joint moves between in-box poses: every accepted move's path, sampled 8x
    finer than the checker, keeps the tool in the workspace box, the elbow, wrists and flange in the
    arm box (within path_tolerance) and the tilt within its limit."""
    rng = np.random.default_rng(15)
    lim = RIG_LIMITS
    lo, hi = np.asarray(lim.workspace_min), np.asarray(lim.workspace_max)
    configs = []
    while len(configs) < 120:
        p = rng.uniform(lo, hi)
        pose = _tool_down(*p, yaw=rng.uniform(-np.pi, np.pi), tilt_deg=rng.uniform(0, 25),
                          tilt_axis=rng.uniform(-np.pi, np.pi))
        sols = _solutions(pose, lim)
        if sols:
            configs.append(sols[rng.integers(len(sols))])
    accepted = refused = 0
    R = CHAIN.reach()
    for _ in range(400):
        i, j = rng.choice(len(configs), 2, replace=False)
        qa, qb = configs[i], configs[j]
        if _fine_excess(qa, qa, lim, 1)[0].max() > 0:  # a start outside the arm box: not this test
            continue
        arm = SafeArm(JointArm(qa), lim, chain=CHAIN)
        try:
            arm.move_j(qb, 0.5, 0.5)
        except SafetyViolation as e:
            assert "\n" not in str(e) and any(f"the {n} " in str(e) for n in (*ARM_POINTS, "tool tilts"))
            refused += 1
            continue
        accepted += 1
        n_checker = int(np.ceil((np.abs(qb - qa) @ R).max() / (2 * lim.path_tolerance)))
        excess, tilt = _fine_excess(qa, qb, lim, max(8 * n_checker, 200))
        assert excess.max() <= lim.path_tolerance, dict(zip(ARM_POINTS, excess.round(4), strict=True))
        assert tilt <= lim.max_path_tilt_deg + 0.25
    assert accepted >= 40 and refused >= 40, (accepted, refused)  # both kinds really exercised


def test_reach_bounds_displacement_per_joint_step():
    """The sampling guarantee rests on |dp| <= sum |dq_i| * reach[i]: check it on random steps."""
    rng = np.random.default_rng(3)
    R = CHAIN.reach()
    for _ in range(200):
        q = rng.uniform(-np.pi, np.pi, 6)
        dq = rng.normal(0, 0.05, 6)
        P0, _ = CHAIN.points(q)
        P1, _ = CHAIN.points(q + dq)
        assert np.all(np.linalg.norm(P1[0] - P0[0], axis=1) <= np.abs(dq) @ R + 1e-12)


def test_move_l_is_tracked_on_the_arm_branch():
    """A straight line the arm cannot follow on its branch (here the shoulder would pass its
    -pi limit) is refused, though the target alone has an IK solution within the limits."""
    q_obs = np.array([-1.267, -2.972, 1.34, 0.061, -1.571, 0.304])  # the old sim viewing pose
    target = _tool_down(-0.101, -0.535, 0.067)
    lo, hi = np.asarray(RIG_LIMITS.joint_min), np.asarray(RIG_LIMITS.joint_max)

    def ik(pose, seed):
        return kin.ik(pose @ np.linalg.inv(CHAIN.tcp_offset), seed, joint_min=lo, joint_max=hi)

    assert ik(target, q_obs) is not None  # the old check (target IK in limits) let it through
    drv = JointArm(q_obs)
    with pytest.raises(SafetyViolation, match=r"move_l: joint q1 leaves its limits .* of the path"):
        SafeArm(drv, RIG_LIMITS, ik=ik, chain=CHAIN).move_l(target, 0.1, 0.1)
    assert drv.calls == []
    q_work = ik(target, np.array([1.2, -1.4, 1.8, -2.0, -1.57, 1.5]))
    drv = JointArm(q_work)
    arm = SafeArm(drv, RIG_LIMITS, ik=ik, chain=CHAIN)
    above = target.copy()
    above[2, 3] += 0.1
    arm.move_l(above, 0.1, 0.1)  # straight up on the working branch: accepted
    assert [c[0] for c in drv.calls] == ["move_l"]


def test_move_starting_outside_the_box_may_come_back_but_not_go_further_out():
    """An arm jogged out of the box by hand can be brought back, but not swept further out."""
    lim = RIG_LIMITS
    q_in = next(q for q in _solutions(_tool_down(0.0, -0.45, 0.2), lim)
                if CHAIN.points(q)[0][0, 0, 2] > 0.3 and q[0] > 0)  # elbow up
    q_out = q_in.copy()
    q_out[0] += 1.6  # base turned: the tool is beside the box (y > -0.15)
    p = CHAIN.fk(q_out)[:3, 3]
    assert not np.all((np.asarray(lim.workspace_min) <= p) & (p <= np.asarray(lim.workspace_max)))
    drv = JointArm(q_out)
    SafeArm(drv, lim, chain=CHAIN).move_j(q_in, 0.5, 0.5)  # back into the box: allowed
    assert [c[0] for c in drv.calls] == ["move_j"]
    long_way = q_in.copy()
    long_way[0] -= 2 * np.pi  # the same pose, reached by turning the base the other way round
    drv = JointArm(q_out)
    with pytest.raises(SafetyViolation, match="the tool leaves the workspace box"):
        SafeArm(drv, lim, chain=CHAIN).move_j(long_way, 0.5, 0.5)
    assert drv.calls == []


def test_move_l_tilt_is_checked_along_the_line():
    """Two orientations within the tilt limit can slerp through a larger tilt (up to ~12 deg more):
    the old check looked at the target only."""
    from scipy.spatial.transform import Rotation, Slerp

    rng = np.random.default_rng(5)
    lim = RIG_LIMITS
    for _ in range(2000):
        a, b = (_tool_down(0.0, -0.45, 0.25, yaw=rng.uniform(-np.pi, np.pi), tilt_deg=rng.uniform(20, 29),
                           tilt_axis=rng.uniform(-np.pi, np.pi)) for _ in range(2))
        s = Slerp([0, 1], Rotation.from_matrix([a[:3, :3], b[:3, :3]]))(np.linspace(0, 1, 51)).as_matrix()
        if np.degrees(np.arccos(np.clip(-s[:, 2, 2], -1, 1))).max() > lim.max_tool_tilt_deg + 2:
            starts = [q for q in _solutions(a, lim) if CHAIN.points(q)[0][0, 0, 2] > 0.3]
            if starts:
                break
    else:
        pytest.fail("no test pair found")
    drv = JointArm(starts[0])
    arm = SafeArm(drv, lim, chain=CHAIN)
    arm.check_pose(b)  # the target alone is fine
    with pytest.raises(SafetyViolation, match=r"move_l: the tool tilts \d+\.\d deg > 30\.0 at \d+% of the path"):
        arm.move_l(b, 0.1, 0.1)
    assert drv.calls == []


def test_move_l_past_the_wrist_limit_is_planned_through_an_unwind():
    """Successive placements turn the tool and wind wrist 3 towards -360 deg: a line that would
    pass the limit goes through one planned waypoint (wrist 3 a full turn back, same pose)."""
    lim = RIG_LIMITS
    q0 = next(q for q in _solutions(_tool_down(0.0, -0.45, 0.1), lim) if CHAIN.points(q)[0][0, 0, 2] > 0.3).copy()
    q0[5] = -2 * np.pi + 0.1
    target = CHAIN.fk(q0) @ vector_to_pose([0, 0, 0, 0, 0, -0.5])  # turn the tool 0.5 rad about its axis
    drv = JointArm(q0)
    arm = SafeArm(drv, lim, chain=CHAIN)
    knots = arm.chain.track_line(q0, target)[0]
    assert knots[-1, 5] < lim.joint_min[5]  # straight from here the wrist would pass its limit
    arm.move_l(target, 0.1, 0.1)
    assert [c[0] for c in drv.calls] == ["move_j", "move_l"]
    np.testing.assert_allclose(drv.calls[0][1], q0 + [0, 0, 0, 0, 0, 2 * np.pi])
    assert arm.log.entries[0]["planned"] == "wrist unwind before move_l"
    # with wrist limits too tight for a full turn back the line is refused, nothing is sent
    tight = SafetyLimits(**{**vars(lim), "joint_min": (*lim.joint_min[:5], -6.25),
                            "joint_max": (*lim.joint_max[:5], -0.5)})
    drv = JointArm(q0)
    with pytest.raises(SafetyViolation, match="joint q5 leaves its limits"):
        SafeArm(drv, tight, chain=CHAIN).move_l(target, 0.1, 0.1)
    assert drv.calls == []


def test_ik_keeps_the_wrist_branch_for_a_half_turn_of_the_tool():
    """The sim arm's move_l jumps to kin.ik's nearest solution: for a tool turned 179 deg about its
    axis that must be wrist 3 turning, not the flipped wrist (demo seed 0 flipped, and the joint
    move back to the viewing pose then tilted the tool 90 deg)."""
    q = np.array([1.25, -1.4, 1.8, -1.98, -1.52, 0.3])
    target = kin.fk(q) @ vector_to_pose([0, 0, 0, 0, 0, np.radians(179.0)])
    best = kin.ik(target, q)
    assert best[4] == pytest.approx(q[4], abs=1e-6) and best[5] == pytest.approx(q[5] + np.radians(179.0), abs=1e-6)
