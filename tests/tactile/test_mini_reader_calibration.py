"""The hardware GelSight Mini reader reconstructs with the real Mini calibration; the sim rig keeps its own."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hardware.drivers.gelsight_mini import GelSightMini, MiniConfig, tactile_calibration
from hardware.drivers.v4l2_devices import VideoDevice
from hardware.errors import RigConfigError
from reassembly.tactile.calibration import default_calibration, shipped_calibration

DEVICES = [VideoDevice(path="/dev/video2", name="GelSight Mini R0B 2BG8-0H3X", serial="2BG80H3X", index=0)]


class _Capture:
    def read(self) -> tuple[bool, np.ndarray]:
        return True, np.full((480, 640, 3), 128, np.uint8)

    def isOpened(self) -> bool:  # noqa: N802 - cv2.VideoCapture's name
        return True

    def release(self) -> None:
        pass


def _mini(**kw: object) -> GelSightMini:
    return GelSightMini(MiniConfig(serial="2BG80H3X", warmup_frames=0, **kw), capture_factory=lambda p: _Capture(),
                        devices=DEVICES)


def test_real_reader_defaults_to_the_real_mini_calibration() -> None:
    cal = tactile_calibration(_mini())
    real = shipped_calibration("gelsight_mini_real")
    assert cal.model == "poly" and cal.contact_level == real.contact_level
    assert cal.to_dict() == real.to_dict()
    assert cal.to_dict() != default_calibration().to_dict()


def test_reader_takes_a_units_own_calibration_file(tmp_path: Path) -> None:
    path = tmp_path / "unit.json"
    default_calibration().save(path)
    assert tactile_calibration(_mini(calibration=str(path))).to_dict() == default_calibration().to_dict()


def test_bad_reader_calibration_is_a_one_line_config_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    d = default_calibration().to_dict()
    d["mm_per_px"] = -1.0
    bad.write_text(json.dumps(d))
    for spec in (str(tmp_path / "missing.json"), str(bad)):
        with pytest.raises(RigConfigError, match="tactile.calibration") as e:
            _mini(calibration=spec)
        assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="tactile.calibration"):
        MiniConfig(calibration="")


def test_sim_rig_sensor_keeps_the_simulator_calibration() -> None:
    from hardware.sim.world import SimGelSight

    assert not hasattr(SimGelSight, "calibration")
    sim = SimGelSight.__new__(SimGelSight)  # no world needed: only the calibration choice is under test
    assert tactile_calibration(sim).to_dict() == default_calibration().to_dict()


def test_rig_reconstructs_each_side_with_its_sensors_calibration() -> None:
    """hardware.runtime.reconstruct_profiles: the real reader's frames go through gelsight_mini_real."""
    from types import SimpleNamespace

    from datagen.tactile_sim import SimConfig, shapes, simulate_from_penetration
    from hardware.runtime import reconstruct_profiles
    from hardware.sim.world import SimGelSight
    from reassembly.tactile import reconstruct

    s = simulate_from_penetration(shapes.sphere_cap(3.0, 0.6), np.random.default_rng(4), SimConfig())
    images = {"f.png": s.rgb, "b.png": s.background}
    log = SimpleNamespace(load_image=lambda name: images[name], save_image=lambda name, arr: name)
    rig = SimpleNamespace(tactile={"left": _mini(), "right": SimGelSight.__new__(SimGelSight)})
    sample = {"frames": {"left": "f.png", "right": "f.png"}, "references": {"left": "b.png", "right": "b.png"}}
    out = reconstruct_profiles(rig, sample, log)
    real = reconstruct(s.rgb, s.background, shipped_calibration("gelsight_mini_real"))
    sim = reconstruct(s.rgb, s.background, default_calibration())
    assert out["left"]["height_max_mm"] == pytest.approx(float(np.nanmax(real.height_mm)))
    assert out["right"]["height_max_mm"] == pytest.approx(float(np.nanmax(sim.height_mm)))
    assert out["left"]["height_max_mm"] != pytest.approx(out["right"]["height_max_mm"], rel=0.05)
