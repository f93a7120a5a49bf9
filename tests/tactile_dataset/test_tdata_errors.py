"""Bad configs and broken source datasets fail early with one-line messages naming the field or file."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from datagen.ranges import ConfigError
from datagen.tactile_dataset import run, validate_tactile_config
from datagen.writers.layout import DatasetFileError
from tests.tactile_dataset.conftest import REPO, make_cfg


@pytest.mark.parametrize(("override", "message"), [
    ({"depth_range_mm": [1.2, 0.4]}, "depth_range_mm: min 1.2 > max 0.4"),
    ({"depth_range_mm": [0.0, 1.0]}, "depth_range_mm: min 0.0 is below"),
    ({"depth_range_mm": "deep"}, "depth_range_mm: expected [min, max]"),
    ({"variation.noise_dn": [3.0, 1.0]}, "variation.noise_dn: min 3.0 > max 1.0"),
    ({"variation.background_frames": [0, 4]}, "variation.background_frames: min 0 is below"),
    ({"contacts_per_edge": 0}, "contacts_per_edge: expected an integer >= 1"),
    ({"max_frames_per_fragment": 0}, "max_frames_per_fragment: expected an integer >= 1 or null"),
    ({"optics": "toy"}, "optics: expected one of lambertian, taxim"),
    ({"markers.enabled": "yes"}, "markers.enabled: expected true or false"),
    ({"markers.radius_mm": [0.5, 1.0]}, "markers.radius_mm: dots would touch"),
    ({"depth_range_mm": [float("nan"), 1.0]}, "depth_range_mm: range bounds must be finite numbers"),
    ({"variation.led_gain": [1.0, float("inf")]}, "variation.led_gain: range bounds must be finite numbers"),
    ({"sensor.mm_per_px": float("inf")}, "sensor.mm_per_px: expected a number >= 0.0001"),
])
def test_bad_config(visual_dataset: Path, override: dict, message: str) -> None:
    with pytest.raises(ConfigError, match="^" + message.replace("[", r"\[").replace("]", r"\]")):
        validate_tactile_config(make_cfg(visual_dataset, **override))


def test_missing_dataset_dir(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="dataset_dir: directory does not exist"):
        validate_tactile_config(make_cfg(tmp_path / "nope"))
    cfg = make_cfg(tmp_path)
    cfg["dataset_dir"] = None
    with pytest.raises(ConfigError, match="dataset_dir: required"):
        validate_tactile_config(cfg)
    with pytest.raises(ConfigError, match="not a `make dataset` output"):
        validate_tactile_config(make_cfg(tmp_path))


def test_missing_mesh_file(visual_dataset: Path) -> None:
    (visual_dataset / "meshes" / "000000_o0_f01.ply").unlink()
    with pytest.raises(DatasetFileError, match=r"^mesh file missing: .*000000_o0_f01\.ply \(fragment 000000_o0_f01"):
        run(make_cfg(visual_dataset))


def test_changed_config_into_same_output_refused(visual_dataset: Path) -> None:
    run(make_cfg(visual_dataset, limit_fragments=1, max_frames_per_fragment=1))
    with pytest.raises(ConfigError, match="output_dir: .* different config"):
        run(make_cfg(visual_dataset, limit_fragments=1, max_frames_per_fragment=1, seed=9))


def test_cli_one_line_error(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "datagen.tactile_dataset", f"dataset_dir={tmp_path / 'absent'}",
         f"hydra.run.dir={tmp_path / 'hydra'}"],
        cwd=REPO, capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert lines[-1].startswith("error: dataset_dir: directory does not exist")
    assert not (tmp_path / "absent").exists()


def test_output_dir_must_not_pollute_the_visual_dataset(visual_dataset: Path, tmp_path: Path) -> None:
    # Frames anywhere in the visual dataset but tactile/ would be files its manifest does not list.
    for out in (visual_dataset, visual_dataset / "images" / "t"):
        with pytest.raises(ConfigError, match="^output_dir: .* is inside the visual dataset"):
            validate_tactile_config(make_cfg(visual_dataset, output_dir=out))
    validate_tactile_config(make_cfg(visual_dataset, output_dir=visual_dataset / "tactile" / "v2"))
    (tmp_path / "afile").write_text("x")
    with pytest.raises(ConfigError, match=r"^output_dir: .*afile is not a directory"):
        validate_tactile_config(make_cfg(visual_dataset, output_dir=tmp_path / "afile" / "out"))
