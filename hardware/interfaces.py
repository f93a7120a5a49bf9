"""The four device interfaces the runtime depends on (and nothing else).

Conventions: poses are 4x4 homogeneous matrices (metres) of the tool flange / TCP in the robot
base frame; joint vectors are radians; images are numpy arrays (RGB uint8, depth float32 metres).
Real drivers (hardware.drivers), the simulated rig (hardware.sim) and the safety wrappers
(hardware.safety) all implement these, so the runtime never knows which one it drives.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Protocol, runtime_checkable

import numpy as np


class GripState(IntEnum):
    """Finger state, numbered as the DH grippers report it in register 0x0201."""

    MOVING = 0
    REACHED = 1  # reached the commanded position, nothing in between
    CAUGHT = 2  # stopped on an object
    DROPPED = 3  # an object was caught and then lost


@dataclass(frozen=True)
class RGBDFrame:
    """One aligned RGB-D capture: depth is in metres on the colour image's pixel grid."""

    rgb: np.ndarray  # (H, W, 3) uint8, RGB order
    depth_m: np.ndarray  # (H, W) float32, 0 where unknown
    K: np.ndarray  # (3, 3) colour intrinsics (depth is aligned to colour)
    timestamp: float = 0.0
    meta: dict = field(default_factory=dict)


@runtime_checkable
class Arm(Protocol):
    """A 6-axis arm moved by linear (Cartesian) and joint motions."""

    def move_l(self, pose: np.ndarray, speed: float, accel: float) -> None:
        """Linear move of the TCP to ``pose`` (4x4, base frame); speed m/s, accel m/s^2."""
        ...

    def move_j(self, joints: np.ndarray, speed: float, accel: float) -> None:
        """Joint move to ``joints`` (6 rad); speed rad/s, accel rad/s^2."""
        ...

    def tcp_pose(self) -> np.ndarray:
        """Current TCP pose (4x4, base frame)."""
        ...

    def joints(self) -> np.ndarray:
        """Current joint angles (6 rad)."""
        ...

    def stop(self) -> None:
        """Decelerate to standstill now; must be safe to call at any time, repeatedly."""
        ...


@runtime_checkable
class Gripper(Protocol):
    """A two-finger gripper.  ``opening`` is normalised: 0 = fully closed, 1 = fully open (the AG-95
    reports 0..1000 per mille of its stroke); force and speed are percent of the gripper's range."""

    def initialise(self, timeout_s: float = 10.0) -> None: ...

    def set_force(self, percent: float) -> None: ...

    def set_speed(self, percent: float) -> None: ...

    def move_to(self, opening: float, wait: bool = True, timeout_s: float = 5.0) -> GripState: ...

    def position(self) -> float: ...

    def state(self) -> GripState: ...

    def stop(self) -> None: ...


@runtime_checkable
class TurnOver(Protocol):
    """Optional gripper capability: turn the held fragment upside down.

    The fragment is rotated 180 deg about the closing axis through the TCP, so on release its
    footprint is the old one reflected about the grasp line (the line through the TCP along the
    closing axis, in the table plane).  A face-down pane fragment needs it before it can be placed
    against a face-up mate.  The simulated gripper does it kinematically; the AG-95 alone cannot
    (a real rig needs a regrasp fixture or a second gripper), so the runtime checks for it with
    ``isinstance(gripper, TurnOver)`` / ``supports_turn_over`` and reports the fragment instead.
    """

    def turn_over(self) -> None: ...


@runtime_checkable
class TactileSensor(Protocol):
    """A GelSight-style sensor: processed frames (H, W, 3) uint8 and a no-contact reference."""

    name: str

    def read(self) -> np.ndarray: ...

    def reference(self) -> np.ndarray: ...

    def close(self) -> None: ...


@runtime_checkable
class RGBDCamera(Protocol):
    """An RGB-D camera delivering depth aligned to colour."""

    def capture(self) -> RGBDFrame: ...

    def close(self) -> None: ...
