"""Fixtures for the rig tests: a toy dataset, a tiny ONNX segmenter, spy devices."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hardware.interfaces import GripState


@pytest.fixture(scope="session")
def toy_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from hardware.sim.scene_builder import write_toy_dataset

    return write_toy_dataset(tmp_path_factory.mktemp("toyds"), np.random.default_rng(7), n_fragments=2)


@pytest.fixture(scope="session")
def toy_segmenter(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from hardware.perception.toy_models import brightness_segmenter

    return brightness_segmenter(tmp_path_factory.mktemp("models") / "seg.onnx")


class SpyArm:
    """Records every call; the safety tests assert a refused command never reaches it."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []
        self.pose = np.eye(4)
        self.pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
        self.pose[:3, 3] = [0.0, -0.4, 0.3]

    def move_l(self, pose, speed, accel):
        self.calls.append(("move_l", pose, speed, accel))

    def move_j(self, joints, speed, accel):
        self.calls.append(("move_j", joints, speed, accel))

    def tcp_pose(self):
        return self.pose.copy()

    def joints(self):
        return np.zeros(6)

    def stop(self):
        self.calls.append(("stop",))


class SpyGripper:
    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def initialise(self, timeout_s=10.0):
        self.calls.append(("initialise",))

    def set_force(self, percent):
        self.calls.append(("set_force", percent))

    def set_speed(self, percent):
        self.calls.append(("set_speed", percent))

    def move_to(self, opening, wait=True, timeout_s=5.0):
        self.calls.append(("move_to", opening))
        return GripState.REACHED

    def position(self):
        return 1.0

    def state(self):
        return GripState.REACHED

    def stop(self):
        self.calls.append(("stop",))


@pytest.fixture
def spy_arm() -> SpyArm:
    return SpyArm()


@pytest.fixture
def spy_gripper() -> SpyGripper:
    return SpyGripper()
