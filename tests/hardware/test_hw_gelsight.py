"""GelSight Mini reader: discovery from a fake sysfs / udev tree and frames from a fake capture."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hardware.drivers.gelsight_mini import GelSightMini, MiniConfig, crop_resize
from hardware.drivers.v4l2_devices import find_video_device, list_video_devices
from hardware.errors import DeviceNotFound, SensorLost


def _fake_tree(root: Path) -> tuple[Path, Path]:
    sysfs, udev = root / "sys", root / "udev"
    udev.mkdir(parents=True)
    nodes = [("video0", "Integrated Camera: Integrated C", "81:0", 0, "0001"),
             ("video2", "GelSight Mini R0B 2BG8-0H3X: Ge", "81:2", 0, "2BG80H3X"),
             ("video3", "GelSight Mini R0B 2BG8-0H3X: Ge", "81:3", 1, "2BG80H3X"),  # metadata node
             ("video4", "GelSight Mini R0B 28J3-CWXU: Ge", "81:4", 0, "28J3CWXU")]
    for name, label, dev, index, serial in nodes:
        n = sysfs / name
        n.mkdir(parents=True)
        (n / "name").write_text(label + "\n")
        (n / "dev").write_text(dev + "\n")
        (n / "index").write_text(f"{index}\n")
        (udev / f"c{dev}").write_text(f"E:ID_MODEL=GelSight_Mini\nE:ID_SERIAL_SHORT={serial}\n")
    return sysfs, udev


@pytest.fixture
def devices(tmp_path):
    sysfs, udev = _fake_tree(tmp_path)
    return list_video_devices(sysfs, udev)


def test_two_minis_told_apart_by_serial(devices):
    assert find_video_device("GelSight Mini", "2BG80H3X", devices).path == "/dev/video2"
    assert find_video_device("GelSight Mini", "28J3CWXU", devices).path == "/dev/video4"
    # The code printed in the product name works too.
    assert find_video_device("GelSight Mini", "28J3-CWXU", devices).path == "/dev/video4"


def test_ambiguous_unplugged_and_wrong_device_are_one_line(devices):
    with pytest.raises(DeviceNotFound, match="set the serial") as e:
        find_video_device("GelSight Mini", None, devices)
    assert "\n" not in str(e.value)
    with pytest.raises(DeviceNotFound, match="unplugged") as e:
        find_video_device("GelSight Mini", "NOPE1234", devices)
    assert "Integrated Camera" in str(e.value)  # lists what was found
    with pytest.raises(DeviceNotFound, match="not a 'GelSight Mini'"):
        GelSightMini(MiniConfig(device="/dev/video0"), capture_factory=lambda p: FakeCapture(), devices=devices)
    with pytest.raises(DeviceNotFound, match="does not exist"):
        GelSightMini(MiniConfig(device="/dev/video9"), capture_factory=lambda p: FakeCapture(), devices=devices)


def test_no_sysfs_means_no_devices(tmp_path):
    assert list_video_devices(tmp_path / "none") == []
    with pytest.raises(DeviceNotFound, match="no video devices"):
        find_video_device("GelSight Mini", None, [])


class FakeCapture:
    """A capture source: a 640x480 BGR frame with a dark rim, a lit core and Gaussian noise."""

    def __init__(self, seed: int = 0, fail_after: int | None = None, opened: bool = True):
        self.rng = np.random.default_rng(seed)
        self.reads, self.fail_after, self.opened, self.released = 0, fail_after, opened, False

    def read(self):
        self.reads += 1
        if self.fail_after is not None and self.reads > self.fail_after:
            return False, None
        img = np.full((480, 640, 3), 10.0)
        img[69:411, 91:549] = (120.0, 140.0, 160.0)
        img = img + self.rng.normal(0, 6.0, img.shape)
        return True, np.clip(img, 0, 255).astype(np.uint8)

    def isOpened(self):  # noqa: N802
        return self.opened

    def release(self):
        self.released = True


def test_frames_cropped_resized_rgb_and_warmup_dropped(devices):
    cap = FakeCapture()
    mini = GelSightMini(MiniConfig(serial="2BG80H3X", warmup_frames=7, reference_frames=8),
                        capture_factory=lambda p: cap, devices=devices)
    assert cap.reads == 7  # the first frames are dropped while exposure settles
    frame = mini.read()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    # The unlit rim is cropped away; channels are RGB (the fake is BGR 120, 140, 160).
    assert frame[..., 0].mean() == pytest.approx(160, abs=3) and frame[..., 2].mean() == pytest.approx(120, abs=3)
    ref = mini.reference()
    assert cap.reads == 7 + 1 + 8 and ref.shape == (240, 320, 3)
    assert np.std(ref.astype(float) - ref.mean((0, 1))) < np.std(frame.astype(float) - frame.mean((0, 1)))
    assert mini.info()["serial"] == "2BG80H3X"
    mini.close()
    assert cap.released


def test_unplugged_while_running_is_sensor_lost(devices):
    mini = GelSightMini(MiniConfig(serial="28J3CWXU", warmup_frames=2), capture_factory=lambda p: FakeCapture(
        fail_after=3), devices=devices)
    mini.read()
    with pytest.raises(SensorLost, match="unplugged") as e:
        mini.read()
    assert "\n" not in str(e.value)


def test_busy_device_cannot_open(devices):
    with pytest.raises(DeviceNotFound, match="cannot open"):
        GelSightMini(MiniConfig(serial="28J3CWXU"), capture_factory=lambda p: FakeCapture(opened=False),
                     devices=devices)


def test_crop_resize_geometry():
    img = np.zeros((700, 700, 3), np.uint8)
    img[100:600, 100:600] = 255
    out = crop_resize(img, 1 / 7, (320, 240))
    assert out.shape == (240, 320, 3) and out.min() == 255
