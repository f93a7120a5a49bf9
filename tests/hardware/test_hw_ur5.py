"""UR5 driver with the RTDE interfaces faked at the module boundary (no robot here)."""
from __future__ import annotations

import numpy as np
import pytest

from hardware.drivers.ur5 import UR5Arm
from hardware.errors import DeviceNotFound, DriverError, SensorLost
from hardware.transforms import vector_to_pose


class FakeControl:
    def __init__(self, host):
        self.calls, self.connected, self.ok = [], True, True

    def setTcp(self, v):  # noqa: N802 - ur_rtde's names
        self.calls.append(("setTcp", v))
        return True

    def moveL(self, pose, speed, accel):  # noqa: N802
        self.calls.append(("moveL", pose, speed, accel))
        return self.ok

    def moveJ(self, q, speed, accel):  # noqa: N802
        self.calls.append(("moveJ", q, speed, accel))
        return self.ok

    def stopL(self, a):  # noqa: N802
        self.calls.append(("stopL", a))
        raise RuntimeError("controller gone")  # stop must swallow this

    def stopJ(self, a):  # noqa: N802
        self.calls.append(("stopJ", a))

    def isConnected(self):  # noqa: N802
        return self.connected

    def stopScript(self):  # noqa: N802
        self.calls.append(("stopScript",))

    def disconnect(self):
        self.calls.append(("disconnect",))


class FakeReceive:
    def __init__(self, host):
        self.connected = True

    def isConnected(self):  # noqa: N802
        return self.connected

    def getActualTCPPose(self):  # noqa: N802
        return [0.1, -0.4, 0.3, 0.0, 3.14159, 0.0]

    def getActualQ(self):  # noqa: N802
        return [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]

    def getSafetyMode(self):  # noqa: N802
        return 1

    def getRobotMode(self):  # noqa: N802
        return 7

    def disconnect(self):
        pass


def _arm():
    ctl, rx = {}, {}
    arm = UR5Arm("10.0.0.2", tcp_offset=[0, 0, 0.2, 0, 0, 0],
                 control_factory=lambda h: ctl.setdefault("c", FakeControl(h)),
                 receive_factory=lambda h: rx.setdefault("r", FakeReceive(h)))
    return arm, ctl["c"], rx["r"]


def test_moves_convert_poses_to_ur_vectors():
    arm, ctl, _ = _arm()
    assert ctl.calls[0] == ("setTcp", [0.0, 0.0, 0.2, 0.0, 0.0, 0.0])
    target = vector_to_pose([0.1, -0.5, 0.2, 0.0, 3.0, 0.1])
    arm.move_l(target, 0.1, 0.3)
    name, vec, v, a = ctl.calls[-1]
    assert name == "moveL" and (v, a) == (0.1, 0.3)
    np.testing.assert_allclose(vector_to_pose(vec), target, atol=1e-12)
    arm.move_j(np.zeros(6), 0.5, 0.8)
    assert ctl.calls[-1][0] == "moveJ" and ctl.calls[-1][1] == [0.0] * 6


def test_reads_pose_and_joints():
    arm, _, _ = _arm()
    T = arm.tcp_pose()
    assert T.shape == (4, 4) and T[:3, 3].tolist() == pytest.approx([0.1, -0.4, 0.3])
    assert arm.joints().shape == (6,)
    assert arm.protective_state() == {"safety_mode": 1, "robot_mode": 7}


def test_failed_move_and_lost_connection():
    arm, ctl, rx = _arm()
    ctl.ok = False
    with pytest.raises(DriverError, match="moveL"):
        arm.move_l(np.eye(4), 0.1, 0.1)
    rx.connected = False
    with pytest.raises(SensorLost, match="receive connection"):
        arm.tcp_pose()


def test_stop_never_raises_and_tries_both():
    arm, ctl, _ = _arm()
    arm.stop()
    assert [c[0] for c in ctl.calls[-2:]] == ["stopL", "stopJ"]
    arm.close()


def test_no_robot_is_one_line_error():
    def refuse(host):
        raise RuntimeError("One of the RTDE input registers is already in use!")

    with pytest.raises(DeviceNotFound, match="arm.host") as e:
        UR5Arm("10.0.0.9", control_factory=refuse, receive_factory=refuse)
    assert "\n" not in str(e.value)
