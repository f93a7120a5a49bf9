"""Rig configuration: compose conf/rig.yaml with Hydra and check it into typed dataclasses.

Every problem is one line that starts with the dotted field name, e.g.
``rig.gripper.port: missing (required for rig=real)`` or
``safety.workspace_min[2]: 0.7 >= safety.workspace_max[2] 0.6``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core import validate
from hardware.drivers.gelsight_mini import MiniConfig
from hardware.errors import RigConfigError
from hardware.grippers import DEFAULT_DRIVER, gripper_driver
from hardware.safety import SafetyLimits

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
_MISSING = "???"


@dataclass(frozen=True)
class ArmConfig:
    host: str | None
    tcp_offset: tuple[float, ...]
    observe_joints: tuple[float, ...] | None


@dataclass(frozen=True)
class GripperConfig:
    driver: str  # a registered gripper driver (hardware.grippers): ag95 on rig=real, sim on rig=sim by default
    options: Mapping[str, Any] = field(default_factory=dict)  # the driver's keys of rig.gripper, as it checked them


@dataclass(frozen=True)
class CameraConfig:
    serial: str | None
    width: int = 640
    height: int = 480
    fps: int = 30


@dataclass(frozen=True)
class SimRigConfig:
    dataset: str
    stem: str | None
    world_in_base: tuple[float, ...]
    tactile_noise: bool = True


@dataclass(frozen=True)
class MotionConfig:
    linear_speed: float = 0.10
    linear_accel: float = 0.30
    joint_speed: float = 0.6
    joint_accel: float = 0.8
    approach_height: float = 0.06
    press_force: float = 25.0
    place_clearance: float = 0.004


@dataclass(frozen=True)
class GripperGeometry:
    closing_axis: tuple[float, float, float] = (0.0, 1.0, 0.0)
    stroke_m: float = 0.095
    pad_centre_height_m: float = 0.0065


@dataclass(frozen=True)
class RunConfig:
    out_dir: str = "outputs/rig_run"
    seed: int = 0
    dry_run: bool = False
    resume: bool = False
    max_fragments: int = 8
    # One more grasp per piece, before its sampling grasp, at another angle (hardware.locating): its two
    # touches fix where the piece lies along the sampling grasp's pads. Used by the stored-data planner.
    locating_grasp: bool = False


@dataclass(frozen=True)
class ModelsConfig:
    segmenter: str | None = None
    classifier: str | None = None
    contact_unet: str | None = None


@dataclass(frozen=True)
class RegistrationConfig:
    """The database step (``runtime.register``): how the query outline is aligned to the stored ones."""

    # Contour points of the retrieval's shape alignment (reassembly.shape_align.AlignConfig.n_points); the
    # reassembly default of 160 rejects true matches on the rig's outlines (docs/reassembly.md, exp. 6).
    align_points: int = 480


@dataclass(frozen=True)
class RigConfig:
    kind: str
    arm: ArmConfig
    gripper: GripperConfig
    tactile: dict[str, MiniConfig]
    camera: CameraConfig
    calibration: str | None
    sim: SimRigConfig | None
    safety: SafetyLimits
    motion: MotionConfig = field(default_factory=MotionConfig)
    geometry: GripperGeometry = field(default_factory=GripperGeometry)
    run: RunConfig = field(default_factory=RunConfig)
    models: ModelsConfig = field(default_factory=ModelsConfig)
    database: str = "outputs/rig_run/fragments.sqlite"
    registration: RegistrationConfig = field(default_factory=RegistrationConfig)


class Section:
    """Typed access into one section of the config (a plain dict) that names the dotted field in every
    error; gripper drivers read their own keys through it (hardware.grippers)."""

    def __init__(self, data: Mapping[str, Any], prefix: str, kind: str) -> None:
        self.data, self.prefix, self.kind = data, prefix, kind

    def name(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def sub(self, key: str, required: bool = True) -> Section | None:
        v = self.data.get(key)
        if v is None or v == _MISSING:
            if required:
                raise RigConfigError(f"{self.name(key)}: missing section")
            return None
        if not isinstance(v, Mapping):
            raise RigConfigError(f"{self.name(key)}: expected a mapping, got {type(v).__name__}")
        return Section(v, self.name(key), self.kind)

    def get(self, key: str, typ: type | tuple[type, ...], default: Any = _MISSING, required: bool = False) -> Any:
        v = self.data.get(key, default)
        if v == _MISSING or (v is None and required):
            if required or default == _MISSING:
                raise RigConfigError(f"{self.name(key)}: missing (required for rig={self.kind})")
            return default
        if v is None:
            return None
        return validate.of_type(self.name(key), v, typ, error=RigConfigError)

    def serial(self, key: str, required: bool) -> str | None:
        """Serial numbers: YAML reads all-digit ones (RealSense serials) as int; keep them as text."""
        v = self.get(key, (str, int), None, required)
        return None if v is None else str(v)

    def vec(self, key: str, n: int, default: Any = _MISSING, required: bool = False) -> tuple[float, ...] | None:
        v = self.get(key, (list, tuple), default, required)
        if v is None:
            return None
        return validate.vector(self.name(key), v, n, error=RigConfigError)


def _no_unknown(r: Section, known: Mapping[str, Any]) -> None:
    """A misspelt limit (``max_linear_sped``) would silently keep the default: refuse it."""
    for k in r.data:
        if k not in known:
            raise RigConfigError(f"{r.name(str(k))}: unknown key (known: {', '.join(known)})")


def _fields(r: Section, cls: type, spec: Mapping[str, tuple[type, ...] | type]) -> dict[str, Any]:
    defaults = cls()
    return {k: r.get(k, t, getattr(defaults, k)) for k, t in spec.items()}


def parse_rig_config(cfg: Mapping[str, Any]) -> RigConfig:
    """A composed rig config (plain dict or DictConfig) -> RigConfig, or a one-line RigConfigError."""
    try:
        from omegaconf import DictConfig, OmegaConf

        if isinstance(cfg, DictConfig):
            cfg = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=False)
    except ImportError:  # plain dicts work without omegaconf
        pass
    top = Section(cfg, "", "?")
    rig = top.sub("rig")
    kind = rig.get("kind", str, required=True)
    if kind not in ("sim", "real"):
        raise RigConfigError(f"rig.kind: must be 'sim' or 'real', got {kind!r}")
    top.kind = rig.kind = kind
    real = kind == "real"

    a = rig.sub("arm")
    arm = ArmConfig(host=a.get("host", str, None, required=real), tcp_offset=a.vec("tcp_offset", 6),
                    observe_joints=a.vec("observe_joints", 6, None, required=real))
    g = rig.sub("gripper")
    driver = gripper_driver(g.get("driver", str, DEFAULT_DRIVER[kind]), kind)
    gripper = GripperConfig(driver.name, driver.check(g) if driver.check else {})

    t = rig.sub("tactile")
    tactile: dict[str, MiniConfig] = {}
    for side in ("left", "right"):
        s = t.sub(side)
        d = MiniConfig()
        try:
            tactile[side] = MiniConfig(
                name_contains=s.get("name_contains", str, d.name_contains),
                serial=s.serial("serial", real), device=s.get("device", str, None),
                crop_fraction=s.get("crop_fraction", float, d.crop_fraction),
                warmup_frames=s.get("warmup_frames", int, d.warmup_frames),
                reference_frames=s.get("reference_frames", int, d.reference_frames))
        except ValueError as e:
            if isinstance(e, RigConfigError):
                raise
            raise RigConfigError(f"rig.{str(e).replace('tactile.', f'tactile.{side}.', 1)}") from e
    if real and tactile["left"].serial == tactile["right"].serial:
        raise RigConfigError(f"rig.tactile.right.serial: same as left ({tactile['left'].serial!r}); "
                             "the two Minis must be told apart")

    for side in ("left", "right"):
        for k, low in (("warmup_frames", 0), ("reference_frames", 1)):
            validate.number(f"rig.tactile.{side}.{k}", getattr(tactile[side], k), low=low, integer=True,
                            reason=f"must be >= {low}", error=RigConfigError)

    c = rig.sub("camera")
    camera = CameraConfig(serial=c.serial("serial", real), width=c.get("width", int, 640),
                          height=c.get("height", int, 480), fps=c.get("fps", int, 30))
    for k in ("width", "height", "fps"):
        validate.number(f"rig.camera.{k}", getattr(camera, k), low=0, low_open=True, integer=True,
                        reason="must be > 0", error=RigConfigError)
    calibration = rig.get("calibration", str, None, required=real)

    sim = None
    if kind == "sim":
        s = rig.sub("sim")
        sim = SimRigConfig(dataset=s.get("dataset", str, required=True), stem=s.get("stem", (str, int), None),
                           world_in_base=s.vec("world_in_base", 6, (0.0, -0.45, 0.0, 0.0, 0.0, 0.0)),
                           tactile_noise=s.get("tactile_noise", bool, True))
        if sim.stem is not None:
            sim = SimRigConfig(sim.dataset, str(sim.stem), sim.world_in_base, sim.tactile_noise)

    sf = top.sub("safety")
    _no_unknown(sf, SafetyLimits.__dataclass_fields__)
    spec = {k: float for k in ("max_linear_speed", "max_linear_accel", "max_joint_speed", "max_joint_accel",
                               "max_tool_tilt_deg", "max_path_tilt_deg", "max_gripper_force", "min_gripper_force",
                               "path_tolerance")}
    sd = SafetyLimits()
    try:  # SafetyLimits checks every limit is finite and in its sane range (hardware/safety.py)
        safety = SafetyLimits(**{k: sf.vec(k, n, getattr(sd, k)) for k, n in (
            ("workspace_min", 3), ("workspace_max", 3), ("arm_min", 3), ("arm_max", 3), ("joint_min", 6),
            ("joint_max", 6))}, **_fields(sf, SafetyLimits, spec))
    except RigConfigError:
        raise
    except ValueError as e:
        raise RigConfigError(str(e)) from e
    if arm.observe_joints is not None:
        for i, (v, lo, hi) in enumerate(zip(arm.observe_joints, safety.joint_min, safety.joint_max, strict=True)):
            if not lo <= v <= hi:
                raise RigConfigError(f"rig.arm.observe_joints[{i}]: {v} outside safety.joint_min..joint_max "
                                     f"[{lo}, {hi}]")
    tcp = float(np.linalg.norm(arm.tcp_offset[:3]))
    if tcp > 0.5 or float(np.linalg.norm(arm.tcp_offset[3:])) > np.pi + 1e-9:
        raise RigConfigError(f"rig.arm.tcp_offset: {list(arm.tcp_offset)} is no gripper on a UR5 flange "
                             "(translation <= 0.5 m, rotation vector <= pi)")

    m = top.sub("motion", required=False)
    if m:
        _no_unknown(m, MotionConfig.__dataclass_fields__)
    motion = MotionConfig(**_fields(m, MotionConfig, dict.fromkeys(MotionConfig.__dataclass_fields__, float))) \
        if m else MotionConfig()
    for k, v in vars(motion).items():
        validate.number(f"motion.{k}", v, low=0, low_open=True, reason="must be finite and > 0", error=RigConfigError)
    for k, hi in (("approach_height", 0.3), ("place_clearance", 0.05)):
        if getattr(motion, k) > hi:
            raise RigConfigError(f"motion.{k}: {getattr(motion, k)} m is more than {hi} m")
    for k, lim in (("linear_speed", safety.max_linear_speed), ("linear_accel", safety.max_linear_accel),
                   ("joint_speed", safety.max_joint_speed), ("joint_accel", safety.max_joint_accel)):
        if getattr(motion, k) > lim:
            raise RigConfigError(f"motion.{k}: {getattr(motion, k)} exceeds safety.max_{k} {lim}")
    if not safety.min_gripper_force <= motion.press_force <= safety.max_gripper_force:
        raise RigConfigError(f"motion.press_force: {motion.press_force} outside safety gripper force "
                             f"{safety.min_gripper_force}..{safety.max_gripper_force}")

    gg = top.sub("gripper_geometry", required=False)
    geometry = GripperGeometry(closing_axis=gg.vec("closing_axis", 3, (0.0, 1.0, 0.0)),
                               stroke_m=gg.get("stroke_m", float, 0.095),
                               pad_centre_height_m=gg.get("pad_centre_height_m", float, 0.0065)) \
        if gg else GripperGeometry()
    if abs(float(np.linalg.norm(geometry.closing_axis)) - 1.0) > 1e-3:
        raise RigConfigError(f"gripper_geometry.closing_axis: must be a unit vector, got {list(geometry.closing_axis)}")
    validate.number("gripper_geometry.stroke_m", geometry.stroke_m, low=0.0, low_open=True, high=0.3,
                    reason="must be finite, 0 < stroke <= 0.3 m", error=RigConfigError)
    validate.number("gripper_geometry.pad_centre_height_m", geometry.pad_centre_height_m, low=0.0, high=0.05,
                    reason="must be finite, 0..0.05 m", error=RigConfigError)
    ru = top.sub("run", required=False)
    run = RunConfig(**_fields(ru, RunConfig, {"out_dir": str, "seed": int, "dry_run": bool, "resume": bool,
                                              "max_fragments": int, "locating_grasp": bool})) if ru else RunConfig()
    # numpy's generators take no negative seed
    validate.number("run.seed", run.seed, low=0, integer=True, reason="must be >= 0", error=RigConfigError)
    validate.number("run.max_fragments", run.max_fragments, low=1, integer=True, reason="must be >= 1",
                    error=RigConfigError)
    if not run.out_dir.strip():
        raise RigConfigError("run.out_dir: empty path")
    mo = top.sub("models", required=False)
    models = ModelsConfig(**{k: mo.get(k, str, None) for k in ("segmenter", "classifier", "contact_unet")}) \
        if mo else ModelsConfig()
    database = top.get("database", str, f"{run.out_dir}/fragments.sqlite")
    rg = top.sub("registration", required=False)
    if rg:
        _no_unknown(rg, RegistrationConfig.__dataclass_fields__)
    registration = RegistrationConfig(**_fields(rg, RegistrationConfig, {"align_points": int})) if rg \
        else RegistrationConfig()
    validate.number("registration.align_points", registration.align_points, low=1, integer=True,
                    reason="must be >= 1", error=RigConfigError)
    return RigConfig(kind, arm, gripper, tactile, camera, calibration, sim, safety, motion, geometry, run, models,
                     database, registration)


def compose_rig_config(overrides: Sequence[str] = (), config_dir: str | Path | None = None) -> Any:
    """Compose conf/rig.yaml (+ group ``rig=sim|real``) with Hydra, without starting a Hydra app."""
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    try:
        with initialize_config_dir(version_base=None, config_dir=str(Path(config_dir or CONF_DIR).resolve())):
            return compose(config_name="rig", overrides=list(overrides))
    except (HydraException, OmegaConfBaseException) as e:
        lines = [ln.strip() for ln in str(e).strip().splitlines() if ln.strip()] or [type(e).__name__]
        hint = next((ln for ln in lines[1:] if ln.startswith("To append")), "")  # Hydra's "+key=value" hint
        raise RigConfigError(f"conf/rig.yaml: {lines[0]}{' ' + hint if hint else ''}") from e


def load_rig_config(overrides: Sequence[str] = (), config_dir: str | Path | None = None) -> RigConfig:
    return parse_rig_config(compose_rig_config(overrides, config_dir))
