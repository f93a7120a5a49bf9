"""Find V4L2 cameras by name or USB serial from sysfs and the udev database (no pyudev needed).

For each /sys/class/video4linux/videoN with ``index`` 0 (the capture node; UVC cameras also
expose a metadata node with index 1) this reads the ``name`` file, the USB serial from the udev
database (/run/udev/data/c<major>:<minor>, ``E:ID_SERIAL_SHORT=``) and, failing that, the
``serial`` attribute of the USB device found by walking up the sysfs device path.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class VideoDevice:
    path: str  # /dev/videoN
    name: str
    serial: str | None
    index: int  # V4L2 node index within its device (0 = capture)

    def describe(self) -> str:
        return f"{self.path} {self.name!r} serial={self.serial or '?'}"


def _read(p: Path) -> str | None:
    try:
        return p.read_text().strip()
    except OSError:
        return None


def _udev_serial(udev_root: Path, dev_numbers: str | None) -> str | None:
    if not dev_numbers:
        return None
    text = _read(udev_root / f"c{dev_numbers}")
    if not text:
        return None
    props = dict(line[2:].split("=", 1) for line in text.splitlines() if line.startswith("E:") and "=" in line)
    return props.get("ID_SERIAL_SHORT") or props.get("ID_SERIAL")


def _sysfs_serial(node: Path) -> str | None:
    # videoN/device -> the USB interface; its parent USB device carries ``serial``.
    try:
        cur = (node / "device").resolve()
    except OSError:
        return None
    for _ in range(4):
        s = _read(cur / "serial")
        if s:
            return s
        cur = cur.parent
    return None


def list_video_devices(sysfs_root: str | os.PathLike = "/sys/class/video4linux",
                       udev_root: str | os.PathLike = "/run/udev/data", dev_root: str = "/dev") -> list[VideoDevice]:
    """All V4L2 capture nodes, sorted by path."""
    root = Path(sysfs_root)
    if not root.is_dir():
        return []
    out = []
    for node in sorted(root.glob("video*")):
        index = _read(node / "index")
        idx = int(index) if index and index.isdigit() else 0
        serial = _udev_serial(Path(udev_root), _read(node / "dev")) or _sysfs_serial(node)
        out.append(VideoDevice(f"{dev_root}/{node.name}", _read(node / "name") or "", serial, idx))
    return out


def find_video_device(name_contains: str, serial: str | None = None, devices: list[VideoDevice] | None = None,
                      what: str = "camera") -> VideoDevice:
    """The one capture node whose name contains ``name_contains`` (and whose serial is ``serial``).

    The serial matches the udev/sysfs serial or, as GelSight Minis also carry it in their product
    name ("GelSight Mini R0B 2BG8-0H3X"), a substring of the name.  Raises a one-line
    DeviceNotFound that lists what was found.
    """
    from hardware.errors import DeviceNotFound

    devices = list_video_devices() if devices is None else devices
    named = [d for d in devices if d.index == 0 and name_contains.lower() in d.name.lower()]
    found = "; ".join(d.describe() for d in devices if d.index == 0) or "no video devices"
    if serial:
        s = serial.lower()
        hits = [d for d in named if (d.serial or "").lower() == s or s in d.name.lower()]
        if not hits:
            raise DeviceNotFound(f"{what}: no {name_contains!r} with serial {serial!r} (unplugged?); found: {found}")
        return hits[0]
    if not named:
        raise DeviceNotFound(f"{what}: no video device named like {name_contains!r} (unplugged?); found: {found}")
    if len(named) > 1:
        raise DeviceNotFound(f"{what}: {len(named)} devices named like {name_contains!r}; set the serial to one of: "
                             + ", ".join(repr(d.serial or d.name) for d in named))
    return named[0]
