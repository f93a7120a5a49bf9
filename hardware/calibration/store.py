"""The one rig calibration file (YAML): camera intrinsics, camera -> flange, sensor -> finger.

```yaml
format: transfrag-rig-calibration/1
camera: {K: 3x3, distortion: [k1, k2, p1, p2, k3], image_size: [w, h], cam_in_flange: 4x4}
tactile:
  left:  {sensor_to_finger: 4x4, mm_per_px: 0.0634, light_calibration: null}
  right: {sensor_to_finger: 4x4, mm_per_px: 0.0634, light_calibration: null}
checks: {handeye: {...}, tactile_left: {...}}   # what the last check measured, with dates
```
All 4x4 are row-major nested lists acting on column vectors, metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hardware.errors import RigConfigError
from hardware.geometry import SIDES
from hardware.transforms import is_rigid

FORMAT = "transfrag-rig-calibration/1"


@dataclass
class TactileMount:
    sensor_to_finger: np.ndarray = field(default_factory=lambda: np.eye(4))
    mm_per_px: float = 0.0634
    light_calibration: str | None = None  # reassembly.tactile Calibration JSON, None = default


@dataclass
class RigCalibration:
    K: np.ndarray
    cam_in_flange: np.ndarray
    distortion: np.ndarray = field(default_factory=lambda: np.zeros(5))
    image_size: tuple[int, int] | None = None
    tactile: dict[str, TactileMount] = field(default_factory=lambda: {s: TactileMount() for s in SIDES})
    checks: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "camera": {"K": np.asarray(self.K).tolist(), "distortion": np.asarray(self.distortion).ravel().tolist(),
                       "image_size": list(self.image_size) if self.image_size else None,
                       "cam_in_flange": np.asarray(self.cam_in_flange).tolist()},
            "tactile": {s: {"sensor_to_finger": np.asarray(m.sensor_to_finger).tolist(), "mm_per_px": m.mm_per_px,
                            "light_calibration": m.light_calibration} for s, m in self.tactile.items()},
            "checks": self.checks,
        }

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(yaml.safe_dump(_plain(self.to_dict()), sort_keys=False))
        tmp.replace(path)  # never leave a half-written calibration under the real name
        return path


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


def _matrix(d: dict, key: str, shape: tuple[int, int], where: str) -> np.ndarray:
    if key not in d:
        raise RigConfigError(f"{where}.{key}: missing")
    try:
        m = np.asarray(d[key], dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise RigConfigError(f"{where}.{key}: not a numeric matrix") from e
    if m.shape != shape:
        raise RigConfigError(f"{where}.{key}: expected shape {shape}, got {m.shape}")
    if not np.isfinite(m).all():  # a NaN would pass the rigidity test below and poison every pose
        raise RigConfigError(f"{where}.{key}: holds non-finite values")
    if shape == (4, 4) and not is_rigid(m, 1e-4):
        raise RigConfigError(f"{where}.{key}: not a rigid transform (rotation not orthonormal or last row not 0 0 0 1)")
    return m


def _mapping(v: Any, where: str) -> dict:
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise RigConfigError(f"{where}: expected a mapping, got {type(v).__name__}")
    return v


def load_calibration(path: str | Path) -> RigCalibration:
    """Read and check the calibration file; one-line RigConfigError naming the file and field."""
    path = Path(path)
    if not path.is_file():
        raise RigConfigError(f"rig.calibration: {path} does not exist (run python -m hardware.cli calibrate-handeye)")
    try:
        d = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise RigConfigError(f"rig.calibration: {path} is not valid YAML ({str(e).splitlines()[0]})") from None
    try:
        return _parse(_mapping(d, "calibration"), path)
    except RigConfigError as e:
        msg = str(e)
        raise RigConfigError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None


def _parse(d: dict, path: Path) -> RigCalibration:
    if d.get("format") != FORMAT:
        raise RigConfigError(f"{path}: format: expected {FORMAT!r}, got {d.get('format')!r}")
    cam = _mapping(d.get("camera"), "camera")
    K = _matrix(cam, "K", (3, 3), "camera")
    if not (K[0, 0] > 0 and K[1, 1] > 0 and np.allclose(K[2], [0.0, 0.0, 1.0]) and K[1, 0] == 0 and K[2, 0] == 0):
        raise RigConfigError("camera.K: not a camera matrix (need fx, fy > 0 and last row 0 0 1)")
    X = _matrix(cam, "cam_in_flange", (4, 4), "camera")
    tactile = {}
    for side in SIDES:
        t = _mapping(d.get("tactile"), "tactile").get(side)
        if t is None:
            raise RigConfigError(f"tactile.{side}: missing from {path}")
        t = _mapping(t, f"tactile.{side}")
        try:
            mm = float(t.get("mm_per_px", 0.0634))
        except (TypeError, ValueError):
            raise RigConfigError(f"tactile.{side}.mm_per_px: expected a number, got {t.get('mm_per_px')!r}") from None
        if not (np.isfinite(mm) and 0.0 < mm < 10.0):
            raise RigConfigError(f"tactile.{side}.mm_per_px: must be finite, 0 < mm_per_px < 10, got {mm}")
        tactile[side] = TactileMount(_matrix(t, "sensor_to_finger", (4, 4), f"tactile.{side}"), mm,
                                     t.get("light_calibration"))
    try:
        dist = np.asarray(cam.get("distortion") or np.zeros(5), dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        dist = np.array([np.nan])
    if dist.size not in (4, 5, 8, 12, 14) or not np.isfinite(dist).all():
        raise RigConfigError(f"camera.distortion: expected 4, 5, 8, 12 or 14 finite OpenCV coefficients, "
                             f"got {cam.get('distortion')!r}")
    size = cam.get("image_size")
    if size is not None and not (isinstance(size, list | tuple) and len(size) == 2
                                 and all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in size)):
        raise RigConfigError(f"camera.image_size: expected [width, height] in pixels, got {size!r}")
    return RigCalibration(K, X, dist, tuple(size) if size else None, tactile, _mapping(d.get("checks"), "checks"))
