"""UR5 over RTDE with the ur_rtde library (``pip install ur-rtde``).

``rtde_control`` / ``rtde_receive`` are imported only when a real connection is made, so this
module imports (and is tested with fakes) on machines without the library or a robot.
Never construct this directly in the runtime: wrap it in hardware.safety.SafeArm.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from hardware.errors import DeviceNotFound, DriverError, SensorLost
from hardware.transforms import pose_to_vector, vector_to_pose


def _default_control(host: str) -> Any:
    import rtde_control

    return rtde_control.RTDEControlInterface(host)


def _default_receive(host: str) -> Any:
    import rtde_receive

    return rtde_receive.RTDEReceiveInterface(host)


class UR5Arm:
    """The Arm interface on a UR5 (CB3 or e-Series) via RTDE.

    ``tcp_offset`` (UR pose vector, flange -> TCP) is sent with setTcp at connect, so every pose
    in and out of this class is the TCP's pose in the robot base frame.
    """

    def __init__(self, host: str, tcp_offset: Sequence[float] | None = None,
                 control_factory: Callable[[str], Any] = _default_control,
                 receive_factory: Callable[[str], Any] = _default_receive,
                 stop_decel: float = 2.0) -> None:
        self.host = host
        self.stop_decel = stop_decel
        try:
            self._rx = receive_factory(host)
            self._ctl = control_factory(host)
        except ImportError as e:
            raise DeviceNotFound(f"arm: ur_rtde is not installed ({e}); pip install ur-rtde") from e
        except RuntimeError as e:  # ur_rtde raises RuntimeError when the robot does not answer
            raise DeviceNotFound(f"arm.host: no UR controller answers at {host!r}: {e}") from e
        if tcp_offset is not None and not self._ctl.setTcp(list(map(float, tcp_offset))):
            raise DriverError(f"arm: setTcp({list(tcp_offset)}) refused by {host}")

    def _check_connected(self) -> None:
        if not self._rx.isConnected():
            raise SensorLost(f"arm: RTDE receive connection to {self.host} lost")
        if not self._ctl.isConnected():
            raise SensorLost(f"arm: RTDE control connection to {self.host} lost")

    def move_l(self, pose: np.ndarray, speed: float, accel: float) -> None:
        self._check_connected()
        target = pose_to_vector(pose)
        if not self._ctl.moveL(target, float(speed), float(accel)):
            raise DriverError(f"arm: moveL to {np.round(target, 4).tolist()} failed on {self.host}")

    def move_j(self, joints: np.ndarray, speed: float, accel: float) -> None:
        self._check_connected()
        q = [float(v) for v in np.asarray(joints).reshape(6)]
        if not self._ctl.moveJ(q, float(speed), float(accel)):
            raise DriverError(f"arm: moveJ to {np.round(q, 4).tolist()} failed on {self.host}")

    def tcp_pose(self) -> np.ndarray:
        self._check_connected()
        return vector_to_pose(self._rx.getActualTCPPose())

    def joints(self) -> np.ndarray:
        self._check_connected()
        return np.asarray(self._rx.getActualQ(), dtype=np.float64)

    def stop(self) -> None:
        # stopL then stopJ: whichever motion type is running decelerates; both are harmless when idle.
        # Never raise from stop: it is called from the emergency path.
        for name in ("stopL", "stopJ"):
            with contextlib.suppress(Exception):
                getattr(self._ctl, name)(self.stop_decel)

    def protective_state(self) -> dict[str, Any]:
        """Safety status as the controller reports it (for the run log)."""
        return {"safety_mode": int(self._rx.getSafetyMode()), "robot_mode": int(self._rx.getRobotMode())}

    def close(self) -> None:
        # Closing a dead connection must not mask the error that brought us here.
        for obj, name in ((self._ctl, "stopScript"), (self._ctl, "disconnect"), (self._rx, "disconnect")):
            with contextlib.suppress(Exception):
                getattr(obj, name)()
