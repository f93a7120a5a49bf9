"""The simulated rig: same interfaces, kinematic UR5, gripper catching fragments, GelSight frames."""
from __future__ import annotations

import numpy as np
import pytest

from hardware.config import load_rig_config
from hardware.errors import SafetyViolation, SensorLost
from hardware.interfaces import Arm, Gripper, GripState, RGBDCamera, TactileSensor
from hardware.rig import build_rig
from hardware.table import pixel_to_table, sampling_pose


@pytest.fixture
def rig(toy_dataset):
    with build_rig(load_rig_config([f"rig.sim.dataset={toy_dataset}"])) as r:
        yield r


def test_implements_the_interfaces(rig):
    assert isinstance(rig.raw_arm, Arm) and isinstance(rig.raw_gripper, Gripper)
    assert isinstance(rig.camera, RGBDCamera) and all(isinstance(t, TactileSensor) for t in rig.tactile.values())
    assert isinstance(rig.arm, Arm) and isinstance(rig.gripper, Gripper)  # the safety wrappers too


def test_camera_only_at_rendered_viewpoint(rig):
    frame = rig.camera.capture()
    assert frame.rgb.shape == (480, 640, 3) and frame.depth_m.shape == (480, 640)
    pose = rig.arm.tcp_pose()
    pose[0, 3] += 0.02
    rig.arm.move_l(pose, 0.1, 0.1)
    with pytest.raises(SensorLost, match="rendered viewpoint"):
        rig.camera.capture()


def test_grasp_and_press_a_fragment(rig):
    scene = rig.world.scene
    frag = next(iter(scene.fragments.values()))
    v = frag.vertices_base()
    centre = v.mean(0)
    # Close across the fragment's x extent at its centre.
    p1, p2 = centre - [0.0, 0.03, 0.0], centre + [0.0, 0.03, 0.0]
    pose = sampling_pose(p1, p2, rig.config.geometry.pad_centre_height_m + 0.0005)
    rig.gripper.initialise()
    ref = rig.tactile["left"].reference()
    rig.arm.move_l(pose, 0.1, 0.2)
    assert rig.gripper.move_to(0.0) == GripState.CAUGHT
    left = rig.tactile["left"].read()
    assert left.shape == (240, 320, 3)
    pen = rig.tactile["left"].penetration_mm()
    assert pen.max() == pytest.approx(0.45, abs=0.1)  # the force-dependent squeeze at 25 %... or the cap
    assert np.abs(left.astype(int) - ref.astype(int)).max() > 10
    # The fragment follows the TCP while held, and settles on the table when released.
    lifted = pose.copy()
    lifted[2, 3] += 0.05
    rig.arm.move_l(lifted, 0.1, 0.2)
    assert frag.vertices_base()[:, 2].min() > 0.03
    rig.gripper.move_to(1.0)
    assert frag.vertices_base()[:, 2].min() == pytest.approx(0.0, abs=1e-9)


def test_force_cap_applies_in_sim(rig):
    rig.gripper.initialise()
    with pytest.raises(SafetyViolation):
        rig.gripper.set_force(90)
    assert rig.raw_gripper.force == 30.0  # the cap written at initialise, not 90


def test_pixel_table_round_trip(rig):
    frame = rig.camera.capture()
    from hardware.runtime import camera_in_base
    from hardware.table import table_to_pixel

    cam = camera_in_base(rig)
    p = pixel_to_table(np.array([100.0, 200.0]), frame.K, cam)
    assert p[2] == pytest.approx(0.0)
    np.testing.assert_allclose(table_to_pixel(p, frame.K, cam), [100.0, 200.0], atol=1e-6)
