"""Intel RealSense RGB-D camera via pyrealsense2, depth aligned to colour.

pyrealsense2 is imported when the camera is opened; tests pass a fake module with the same
surface (``rs=``).  Also here: RecordedRGBD, a camera that replays captures written by
``save_frame`` (for tests and for re-running a logged session offline).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from hardware.errors import DeviceNotFound, SensorLost
from hardware.interfaces import RGBDFrame


class RealSenseCamera:
    """The RGBDCamera interface on a RealSense (D4xx) selected by serial."""

    def __init__(self, serial: str | None = None, width: int = 640, height: int = 480, fps: int = 30,
                 timeout_ms: int = 2000, warmup_frames: int = 15, rs: Any = None) -> None:
        if rs is None:
            try:
                import pyrealsense2 as rs
            except ImportError as e:
                raise DeviceNotFound(f"camera: pyrealsense2 is not installed ({e}); pip install pyrealsense2") from e
        self.rs = rs
        self.serial = serial
        self.timeout_ms = timeout_ms
        available = [d.get_info(rs.camera_info.serial_number) for d in rs.context().query_devices()]
        if serial and serial not in available:
            raise DeviceNotFound(f"camera.serial: no RealSense {serial!r} connected; found: {available or 'none'}")
        if not available:
            raise DeviceNotFound("camera: no RealSense connected")
        cfg = rs.config()
        if serial:
            cfg.enable_device(serial)
        cfg.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
        cfg.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
        self.pipeline = rs.pipeline()
        profile = self.pipeline.start(cfg)
        self.depth_scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
        # Align depth onto the colour grid so a mask pixel indexes its own depth.
        self.align = rs.align(rs.stream.color)
        intr = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        self.K = np.array([[intr.fx, 0.0, intr.ppx], [0.0, intr.fy, intr.ppy], [0.0, 0.0, 1.0]])
        self.distortion = np.asarray(list(intr.coeffs), dtype=np.float64)
        for _ in range(warmup_frames):  # auto exposure settles on the first frames
            self._frames()

    def _frames(self) -> Any:
        try:
            return self.pipeline.wait_for_frames(self.timeout_ms)
        except RuntimeError as e:  # pyrealsense2 raises RuntimeError on timeout / disconnect
            raise SensorLost(f"camera: no frames from RealSense {self.serial or ''} in {self.timeout_ms} ms: {e}") \
                from e

    def capture(self) -> RGBDFrame:
        aligned = self.align.process(self._frames())
        depth, color = aligned.get_depth_frame(), aligned.get_color_frame()
        if not depth or not color:
            raise SensorLost(f"camera: RealSense {self.serial or ''} delivered an incomplete frame set")
        z = np.asanyarray(depth.get_data()).astype(np.float32) * self.depth_scale
        rgb = np.asanyarray(color.get_data()).copy()
        return RGBDFrame(rgb=rgb, depth_m=z, K=self.K.copy(), timestamp=time.time(),
                         meta={"serial": self.serial, "depth_scale": self.depth_scale})

    def close(self) -> None:
        self.pipeline.stop()


def save_frame(frame: RGBDFrame, directory: str | Path, stem: str) -> None:
    """Write a capture as <stem>.png (RGB), <stem>_depth.npy and <stem>.json (K, meta)."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(d / f"{stem}.png"), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
    np.save(d / f"{stem}_depth.npy", frame.depth_m.astype(np.float32))
    (d / f"{stem}.json").write_text(json.dumps({"K": frame.K.tolist(), "timestamp": frame.timestamp,
                                                "meta": frame.meta}, default=str))


class RecordedRGBD:
    """Replays frames saved by ``save_frame`` in stem order (loops when ``loop``)."""

    def __init__(self, directory: str | Path, loop: bool = False) -> None:
        self.dir = Path(directory)
        self.stems = sorted(p.stem for p in self.dir.glob("*.json"))
        if not self.stems:
            raise DeviceNotFound(f"camera.recording: no recorded frames in {self.dir}")
        self.loop = loop
        self._i = 0

    def capture(self) -> RGBDFrame:
        if self._i >= len(self.stems):
            if not self.loop:
                raise SensorLost(f"camera.recording: {self.dir} has no more frames ({len(self.stems)} replayed)")
            self._i = 0
        stem = self.stems[self._i]
        self._i += 1
        bgr = cv2.imread(str(self.dir / f"{stem}.png"), cv2.IMREAD_COLOR)
        if bgr is None:
            raise SensorLost(f"camera.recording: cannot read {self.dir / (stem + '.png')}")
        info = json.loads((self.dir / f"{stem}.json").read_text())
        depth = np.load(self.dir / f"{stem}_depth.npy")
        return RGBDFrame(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth, np.asarray(info["K"], dtype=np.float64),
                         float(info.get("timestamp", 0.0)), {"recorded": stem, **info.get("meta", {})})

    def close(self) -> None:
        pass
