"""GelSight Mini reader over OpenCV / V4L2 (clean-room; no vendor SDK code).

The Mini is a UVC camera.  The reader finds it by name or serial (two Minis on one gripper are
told apart by serial), crops the unlit border, resizes to the processed 320x240 the tactile
pipeline expects, drops the first frames while auto exposure settles and averages a no-contact
reference.  The capture source is injectable: anything with ``read() -> (ok, bgr)``,
``isOpened()``, ``release()`` (cv2.VideoCapture's protocol).

Each reader carries the reconstruction calibration of its sensor (``calibration``): by default the
real GelSight Mini calibration shipped with ``reassembly.tactile`` (``gelsight_mini_real``, fitted on
real Mini ball presses; the simulator's ``default`` calibration is 2-3x off on real frames).  A file path
selects a unit's own calibration (``python -m reassembly.tactile.calibrate``).  The simulated rig's
sensor has no such attribute and keeps the simulator's calibration: ``tactile_calibration(sensor)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import cv2
import numpy as np

from hardware.drivers.v4l2_devices import VideoDevice, find_video_device, list_video_devices
from hardware.errors import DeviceNotFound, RigConfigError, SensorLost

PROCESSED_SIZE = (320, 240)  # (W, H) of frames handed to reassembly.tactile
# A real Mini's reconstruction calibration unless the rig config names another (shipped name or JSON path).
REAL_MINI_CALIBRATION = "gelsight_mini_real"


class Capture(Protocol):
    def read(self) -> tuple[bool, np.ndarray | None]: ...

    def isOpened(self) -> bool: ...  # noqa: N802 - cv2.VideoCapture's name

    def release(self) -> None: ...


def opencv_capture(path: str, width: int | None = None, height: int | None = None) -> Capture:
    """cv2.VideoCapture on a V4L2 node with an optional requested raw size."""
    cap = cv2.VideoCapture(path, cv2.CAP_V4L2)
    if width and height:
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
    return cap


@dataclass(frozen=True)
class MiniConfig:
    name_contains: str = "GelSight Mini"
    serial: str | None = None
    device: str | None = None  # explicit /dev/videoN: skips discovery but the name is still checked
    crop_fraction: float = 1.0 / 7.0  # of each side: the Mini's raw image has an unlit rim
    size: tuple[int, int] = PROCESSED_SIZE
    warmup_frames: int = 10
    reference_frames: int = 10
    capture_width: int | None = None
    capture_height: int | None = None
    max_failed_reads: int = 3
    calibration: str = REAL_MINI_CALIBRATION

    def __post_init__(self) -> None:
        if not isinstance(self.calibration, str) or not self.calibration.strip():
            raise ValueError(f"tactile.calibration: expected a shipped calibration name or a JSON path, "
                             f"got {self.calibration!r}")
        if not 0.0 <= self.crop_fraction < 0.5:
            raise ValueError(f"tactile.crop_fraction: must be in [0, 0.5), got {self.crop_fraction}")
        if self.reference_frames < 1:
            raise ValueError(f"tactile.reference_frames: must be >= 1, got {self.reference_frames}")


def crop_resize(bgr: np.ndarray, crop_fraction: float, size: tuple[int, int]) -> np.ndarray:
    """Crop ``crop_fraction`` off every side, resize to ``size`` (W, H), BGR -> RGB uint8."""
    h, w = bgr.shape[:2]
    dy, dx = int(round(h * crop_fraction)), int(round(w * crop_fraction))
    core = bgr[dy:h - dy, dx:w - dx]
    out = cv2.resize(core, size, interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(out, cv2.COLOR_BGR2RGB)


class GelSightMini:
    """The TactileSensor interface on one GelSight Mini."""

    def __init__(self, config: MiniConfig = MiniConfig(), name: str = "tactile",  # noqa: B008 - frozen
                 capture_factory: Callable[[str], Capture] | None = None,
                 devices: list[VideoDevice] | None = None) -> None:
        self.config = config
        self.name = name
        self.device = self._resolve(devices)
        # Loaded (and validated) before the capture opens: a bad calibration is a config error, not a
        # failure at the first press.  TactileInputError is a ValueError naming the file and field.
        from reassembly.tactile.calibration import resolve_calibration

        try:
            self.calibration = resolve_calibration(config.calibration)
        except ValueError as e:
            raise RigConfigError(f"{name}.calibration: {e}") from None
        factory = capture_factory or (lambda p: opencv_capture(p, config.capture_width, config.capture_height))
        self._cap = factory(self.device.path)
        if not self._cap.isOpened():
            raise DeviceNotFound(f"{name}: cannot open {self.device.describe()} (in use or no permission?)")
        self._reference: np.ndarray | None = None
        for _ in range(config.warmup_frames):  # auto exposure / white balance settle on the first frames
            self._grab()

    def _resolve(self, devices: list[VideoDevice] | None) -> VideoDevice:
        c = self.config
        if c.device:
            pool = devices if devices is not None else list_video_devices()
            dev = next((d for d in pool if d.path == c.device), None)
            if dev is None:
                raise DeviceNotFound(f"{self.name}.device: {c.device} does not exist (unplugged?)")
            if c.name_contains.lower() not in dev.name.lower():
                raise DeviceNotFound(f"{self.name}.device: {c.device} is {dev.name!r}, not a {c.name_contains!r}")
            if c.serial and (dev.serial or "").lower() != c.serial.lower() and c.serial.lower() not in dev.name.lower():
                raise DeviceNotFound(f"{self.name}.device: {c.device} has serial {dev.serial!r}, expected {c.serial!r}")
            return dev
        return find_video_device(c.name_contains, c.serial, devices, what=self.name)

    def _grab(self) -> np.ndarray:
        for _ in range(self.config.max_failed_reads):
            ok, frame = self._cap.read()
            if ok and frame is not None and frame.size:
                return frame
        raise SensorLost(f"{self.name}: no frame from {self.device.describe()} "
                         f"after {self.config.max_failed_reads} tries (unplugged?)")

    def read(self) -> np.ndarray:
        """One processed frame: (240, 320, 3) uint8 RGB."""
        return crop_resize(self._grab(), self.config.crop_fraction, self.config.size)

    def capture_reference(self) -> np.ndarray:
        """Average ``reference_frames`` processed frames of the untouched gel (lowers read noise)."""
        acc = np.zeros((self.config.size[1], self.config.size[0], 3), np.float64)
        for _ in range(self.config.reference_frames):
            acc += self.read()
        self._reference = np.clip(np.rint(acc / self.config.reference_frames), 0, 255).astype(np.uint8)
        return self._reference

    def reference(self) -> np.ndarray:
        return self._reference if self._reference is not None else self.capture_reference()

    def close(self) -> None:
        self._cap.release()

    def info(self) -> dict[str, Any]:
        return {"name": self.name, "device": self.device.path, "product": self.device.name,
                "serial": self.device.serial, "calibration": self.config.calibration}


def tactile_calibration(sensor: object) -> Any:
    """The reconstruction calibration for frames of ``sensor``: its own (a real Mini's), else the simulator's.

    A ``GelSightMini`` carries ``calibration`` (default ``gelsight_mini_real``); a simulated sensor has
    none, and its frames come from the simulator the ``default`` calibration matches.
    """
    cal = getattr(sensor, "calibration", None)
    if cal is not None:
        return cal
    from reassembly.tactile.calibration import default_calibration

    return default_calibration()
