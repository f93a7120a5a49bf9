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

from hardware.drivers.gelsight_mini import MiniConfig
from hardware.errors import RigConfigError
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
    port: str | None
    unit: int = 1
    baudrate: int = 115200
    open_raw: int = 1000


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


@dataclass(frozen=True)
class ModelsConfig:
    segmenter: str | None = None
    classifier: str | None = None
    contact_unet: str | None = None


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


class _Reader:
    """Typed access into a plain dict that names the dotted field in every error."""

    def __init__(self, data: Mapping[str, Any], prefix: str, kind: str) -> None:
        self.data, self.prefix, self.kind = data, prefix, kind

    def name(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def sub(self, key: str, required: bool = True) -> _Reader | None:
        v = self.data.get(key)
        if v is None or v == _MISSING:
            if required:
                raise RigConfigError(f"{self.name(key)}: missing section")
            return None
        if not isinstance(v, Mapping):
            raise RigConfigError(f"{self.name(key)}: expected a mapping, got {type(v).__name__}")
        return _Reader(v, self.name(key), self.kind)

    def get(self, key: str, typ: type | tuple[type, ...], default: Any = _MISSING, required: bool = False) -> Any:
        v = self.data.get(key, default)
        if v == _MISSING or (v is None and required):
            if required or default == _MISSING:
                raise RigConfigError(f"{self.name(key)}: missing (required for rig={self.kind})")
            return default
        if v is None:
            return None
        if typ is float and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if not isinstance(v, typ) or (isinstance(v, bool) and typ in (int, float)):
            tname = typ.__name__ if isinstance(typ, type) else "/".join(t.__name__ for t in typ)
            raise RigConfigError(f"{self.name(key)}: expected {tname}, got {v!r}")
        return v

    def serial(self, key: str, required: bool) -> str | None:
        """Serial numbers: YAML reads all-digit ones (RealSense serials) as int; keep them as text."""
        v = self.get(key, (str, int), None, required)
        return None if v is None else str(v)

    def vec(self, key: str, n: int, default: Any = _MISSING, required: bool = False) -> tuple[float, ...] | None:
        v = self.get(key, (list, tuple), default, required)
        if v is None:
            return None
        try:
            arr = np.asarray(v, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as e:
            raise RigConfigError(f"{self.name(key)}: expected {n} numbers, got {v!r}") from e
        if arr.size != n or not np.isfinite(arr).all():
            raise RigConfigError(f"{self.name(key)}: expected {n} finite numbers, got {list(v)!r}")
        return tuple(float(x) for x in arr)


def _no_unknown(r: _Reader, known: Mapping[str, Any]) -> None:
    """A misspelt limit (``max_linear_sped``) would silently keep the default: refuse it."""
    for k in r.data:
        if k not in known:
            raise RigConfigError(f"{r.name(str(k))}: unknown key (known: {', '.join(known)})")


def _fields(r: _Reader, cls: type, spec: Mapping[str, tuple[type, ...] | type]) -> dict[str, Any]:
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
    top = _Reader(cfg, "", "?")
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
    gripper = GripperConfig(port=g.get("port", str, None, required=real), unit=g.get("unit", int, 1),
                            baudrate=g.get("baudrate", int, 115200), open_raw=g.get("open_raw", int, 1000))
    if not 1 <= gripper.unit <= 247:
        raise RigConfigError(f"rig.gripper.unit: Modbus id must be 1..247, got {gripper.unit}")
    if gripper.open_raw not in (0, 1000):
        raise RigConfigError(f"rig.gripper.open_raw: must be 0 or 1000, got {gripper.open_raw}")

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

    if gripper.baudrate <= 0:
        raise RigConfigError(f"rig.gripper.baudrate: must be > 0, got {gripper.baudrate}")
    for side in ("left", "right"):
        for k in ("warmup_frames", "reference_frames"):
            if getattr(tactile[side], k) < (0 if k == "warmup_frames" else 1):
                raise RigConfigError(f"rig.tactile.{side}.{k}: must be >= {0 if k == 'warmup_frames' else 1}, "
                                     f"got {getattr(tactile[side], k)}")

    c = rig.sub("camera")
    camera = CameraConfig(serial=c.serial("serial", real), width=c.get("width", int, 640),
                          height=c.get("height", int, 480), fps=c.get("fps", int, 30))
    for k in ("width", "height", "fps"):
        if getattr(camera, k) <= 0:
            raise RigConfigError(f"rig.camera.{k}: must be > 0, got {getattr(camera, k)}")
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
        if not (np.isfinite(v) and v > 0):
            raise RigConfigError(f"motion.{k}: must be finite and > 0, got {v}")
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
    if not (np.isfinite(geometry.stroke_m) and 0.0 < geometry.stroke_m <= 0.3):
        raise RigConfigError(f"gripper_geometry.stroke_m: must be finite, 0 < stroke <= 0.3 m, got {geometry.stroke_m}")
    if not (np.isfinite(geometry.pad_centre_height_m) and 0.0 <= geometry.pad_centre_height_m <= 0.05):
        raise RigConfigError("gripper_geometry.pad_centre_height_m: must be finite, 0..0.05 m, got "
                             f"{geometry.pad_centre_height_m}")
    ru = top.sub("run", required=False)
    run = RunConfig(**_fields(ru, RunConfig, {"out_dir": str, "seed": int, "dry_run": bool, "resume": bool,
                                              "max_fragments": int})) if ru else RunConfig()
    if run.seed < 0:  # numpy's generators take no negative seed
        raise RigConfigError(f"run.seed: must be >= 0, got {run.seed}")
    if run.max_fragments < 1:
        raise RigConfigError(f"run.max_fragments: must be >= 1, got {run.max_fragments}")
    if not run.out_dir.strip():
        raise RigConfigError("run.out_dir: empty path")
    mo = top.sub("models", required=False)
    models = ModelsConfig(**{k: mo.get(k, str, None) for k in ("segmenter", "classifier", "contact_unet")}) \
        if mo else ModelsConfig()
    database = top.get("database", str, f"{run.out_dir}/fragments.sqlite")
    return RigConfig(kind, arm, gripper, tactile, camera, calibration, sim, safety, motion, geometry, run, models,
                     database)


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
