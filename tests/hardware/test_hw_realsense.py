"""RealSense driver against a fake pyrealsense2 module; recorded-frame replay."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from hardware.drivers.realsense import RealSenseCamera, RecordedRGBD, save_frame
from hardware.errors import DeviceNotFound, SensorLost


class _Frame:
    def __init__(self, data):
        self.data = data

    def get_data(self):
        return self.data

    def __bool__(self):
        return True


class FakeRS:
    """The slice of pyrealsense2 the driver uses."""

    def __init__(self, serials=("123",), fail=False):
        self.serials, self.fail, self.aligned_to = serials, fail, None
        self.camera_info = SimpleNamespace(serial_number="serial")
        self.stream = SimpleNamespace(depth="depth", color="color")
        self.format = SimpleNamespace(z16="z16", rgb8="rgb8")
        outer = self

        class Device:
            def __init__(self, s):
                self.s = s

            def get_info(self, _):
                return self.s

            def first_depth_sensor(self):
                return SimpleNamespace(get_depth_scale=lambda: 0.001)

        class Pipeline:
            def start(self, cfg):
                intr = SimpleNamespace(fx=600.0, fy=601.0, ppx=320.0, ppy=240.0, coeffs=[0, 0, 0, 0, 0])
                vsp = SimpleNamespace(get_intrinsics=lambda: intr)
                return SimpleNamespace(get_device=lambda: Device("123"),
                                       get_stream=lambda s: SimpleNamespace(as_video_stream_profile=lambda: vsp))

            def wait_for_frames(self, timeout_ms):
                if outer.fail:
                    raise RuntimeError("Frame didn't arrive within 2000")
                return "frames"

            def stop(self):
                pass

        class Align:
            def __init__(self, to):
                outer.aligned_to = to

            def process(self, frames):
                depth = np.full((480, 640), 500, np.uint16)
                rgb = np.zeros((480, 640, 3), np.uint8)
                return SimpleNamespace(get_depth_frame=lambda: _Frame(depth), get_color_frame=lambda: _Frame(rgb))

        self.pipeline = Pipeline
        self.align = Align
        self.config = lambda: SimpleNamespace(enable_device=lambda s: None, enable_stream=lambda *a: None)
        self.context = lambda: SimpleNamespace(query_devices=lambda: [Device(s) for s in outer.serials])


def test_depth_aligned_to_colour_in_metres():
    rs = FakeRS()
    cam = RealSenseCamera("123", warmup_frames=2, rs=rs)
    f = cam.capture()
    assert rs.aligned_to == "color"
    assert f.depth_m.dtype == np.float32 and f.depth_m[0, 0] == pytest.approx(0.5)
    assert f.K[0, 0] == 600.0 and f.K[1, 2] == 240.0
    cam.close()


def test_wrong_serial_and_timeout():
    with pytest.raises(DeviceNotFound, match="camera.serial"):
        RealSenseCamera("999", rs=FakeRS())
    with pytest.raises(SensorLost, match="no frames"):
        RealSenseCamera("123", rs=FakeRS(fail=True))


def test_recorded_roundtrip(tmp_path):
    from hardware.interfaces import RGBDFrame

    rgb = np.random.default_rng(0).integers(0, 255, (48, 64, 3), dtype=np.uint8)
    save_frame(RGBDFrame(rgb, np.ones((48, 64), np.float32), np.eye(3)), tmp_path, "000")
    rec = RecordedRGBD(tmp_path)
    f = rec.capture()
    np.testing.assert_array_equal(f.rgb, rgb)
    with pytest.raises(SensorLost, match="no more frames"):
        rec.capture()
    with pytest.raises(DeviceNotFound):
        RecordedRGBD(tmp_path / "empty")
