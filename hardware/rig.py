"""Assemble a rig (real or simulated) from a RigConfig, always behind the safety envelope.

``with build_rig(cfg) as rig:`` — on any exception (including KeyboardInterrupt and SensorLost)
the raw drivers are stopped before the exception propagates: the arm decelerates and the fingers
hold where they are (opening would drop the glass).
"""

from __future__ import annotations

import contextlib
import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hardware.calibration.store import RigCalibration, TactileMount, load_calibration
from hardware.config import RigConfig
from hardware.geometry import SIDES
from hardware.grippers import create_gripper
from hardware.interfaces import Arm, Gripper, RGBDCamera, TactileSensor
from hardware.safety import CommandLog, SafeArm, SafeGripper
from hardware.sim import kinematics as kin
from hardware.transforms import invert, vector_to_pose

log = logging.getLogger(__name__)


@dataclass
class Rig:
    arm: SafeArm
    gripper: SafeGripper
    tactile: dict[str, TactileSensor]
    camera: RGBDCamera
    calibration: RigCalibration
    config: RigConfig
    observe_joints: np.ndarray
    commands: CommandLog
    raw_arm: Arm
    raw_gripper: Gripper
    world: Any = None  # the SimWorld on the simulated rig (ground truth for reports), else None
    stopped_for: list[str] = field(default_factory=list)

    def emergency_stop(self, reason: str) -> None:
        """Stop both actuators through the raw drivers; never raises."""
        self.stopped_for.append(reason)
        log.error("rig stop: %s", reason)
        for dev in (self.raw_arm, self.raw_gripper):
            with contextlib.suppress(Exception):
                dev.stop()

    def close(self) -> None:
        for dev in (*self.tactile.values(), self.camera, self.raw_arm, self.raw_gripper):
            closer = getattr(dev, "close", None)
            if closer is not None:
                with contextlib.suppress(Exception):
                    closer()

    def __enter__(self) -> Rig:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: Any) -> bool:
        if exc is not None:
            self.emergency_stop(f"{type(exc).__name__}: {exc}")
        self.close()
        return False


def _ik_checker(tcp_offset: np.ndarray, cfg: RigConfig) -> tuple[Any, Any]:
    lo, hi = np.asarray(cfg.safety.joint_min), np.asarray(cfg.safety.joint_max)
    inv_tcp = invert(tcp_offset)

    def fk(q: np.ndarray) -> np.ndarray:
        return kin.fk(q) @ tcp_offset

    def ik(pose: np.ndarray, seed: np.ndarray) -> np.ndarray | None:
        return kin.ik(pose @ inv_tcp, seed, joint_min=lo, joint_max=hi)

    return fk, ik


def build_rig(cfg: RigConfig, rng: np.random.Generator | None = None) -> Rig:
    """Connect the configured devices (or build the simulated ones) and wrap them in the envelope."""
    rng = rng if rng is not None else np.random.default_rng(cfg.run.seed)
    tcp_offset = vector_to_pose(cfg.arm.tcp_offset)
    commands = CommandLog()
    world = None
    if cfg.kind == "sim":
        raw_arm, raw_gripper, tactile, camera, calibration, observe, world = _build_sim(cfg, tcp_offset, rng)
    else:
        raw_arm, raw_gripper, tactile, camera, calibration = _build_real(cfg)
        observe = np.asarray(cfg.arm.observe_joints, dtype=np.float64)
    fk, ik = _ik_checker(tcp_offset, cfg)
    arm = SafeArm(raw_arm, cfg.safety, cfg.run.dry_run, fk=fk, ik=ik, log_=commands, chain=kin.ArmChain(tcp_offset))
    gripper = SafeGripper(raw_gripper, cfg.safety, cfg.run.dry_run, log_=commands)
    return Rig(arm, gripper, tactile, camera, calibration, cfg, observe, commands, raw_arm, raw_gripper, world)


def _build_real(cfg: RigConfig) -> tuple[Any, ...]:
    from hardware.drivers.gelsight_mini import GelSightMini
    from hardware.drivers.realsense import RealSenseCamera
    from hardware.drivers.ur5 import UR5Arm

    calibration = load_calibration(cfg.calibration)
    opened: list[Any] = []
    try:  # a failure half way must not leave the arm connected
        arm = UR5Arm(cfg.arm.host, cfg.arm.tcp_offset)
        opened.append(arm)
        gripper = create_gripper(cfg.gripper)  # rig.gripper.driver (hardware.grippers)
        opened.append(gripper)
        tactile = {}
        for side in SIDES:
            tactile[side] = GelSightMini(cfg.tactile[side], name=f"tactile.{side}")
            opened.append(tactile[side])
        camera = RealSenseCamera(cfg.camera.serial, cfg.camera.width, cfg.camera.height, cfg.camera.fps)
    except BaseException:
        for dev in opened:
            with contextlib.suppress(Exception):
                dev.close()
        raise
    return arm, gripper, tactile, camera, calibration


def _build_sim(cfg: RigConfig, tcp_offset: np.ndarray, rng: np.random.Generator) -> tuple[Any, ...]:
    from hardware.errors import RigConfigError
    from hardware.sim.scene import SimScene
    from hardware.sim.world import SimArm, SimCamera, SimGelSight, SimWorld, default_cam_in_flange

    scene = SimScene.from_dataset(cfg.sim.dataset, cfg.sim.stem, vector_to_pose(cfg.sim.world_in_base))
    world = SimWorld(scene, tcp_offset, cfg.geometry.stroke_m, cfg.geometry.closing_axis)
    if cfg.calibration:
        calibration = load_calibration(cfg.calibration)
    else:
        calibration = RigCalibration(K=scene.K.copy(), cam_in_flange=default_cam_in_flange(),
                                     tactile={s: TactileMount() for s in SIDES},
                                     checks={"source": "simulator ground truth"})
    lo, hi = np.asarray(cfg.safety.joint_min), np.asarray(cfg.safety.joint_max)
    if cfg.arm.observe_joints is not None:
        observe = np.asarray(cfg.arm.observe_joints, dtype=np.float64)
    else:  # put the in-hand camera exactly where the dataset image was rendered
        flange = scene.cam_in_base @ invert(calibration.cam_in_flange)
        # On the branch that reaches the table on straight lines (the safety layer checks moves
        # along their path): tool down over the scene origin, at the approach height.
        work = np.diag([1.0, -1.0, -1.0, 1.0])
        work[:3, 3] = np.clip(scene.world_in_base[:3, 3], cfg.safety.workspace_min, cfg.safety.workspace_max)
        work[2, 3] = cfg.safety.workspace_min[2] + cfg.motion.approach_height
        observe = kin.ArmChain(tcp_offset).ik_on_work_branch(flange @ tcp_offset, work, world.q, lo, hi)
        if observe is None:
            raise RigConfigError("rig.sim.world_in_base: the rendered camera pose is out of the UR5's reach "
                                 "within the joint limits (or on no arm branch that reaches the table on a "
                                 "straight line); move the scene closer")
    world.set_joints(observe)
    arm = SimArm(world, lo, hi)
    gripper = create_gripper(cfg.gripper, world)
    tactile = {s: SimGelSight(world, s, rng, cfg.sim.tactile_noise, calibration.tactile[s].sensor_to_finger)
               for s in SIDES}
    camera = SimCamera(world, calibration.cam_in_flange)
    return arm, gripper, tactile, camera, calibration, observe, world
