"""Fixtures for the contact U-Net tests: tiny simulated frames (60x80, physical scale kept) in both the
``make tactile-dataset`` layout and the real-sensor folder layout, and the real Hydra configs."""
from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("lightning")

from hydra import compose, initialize_config_dir  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

from training.datamodules.tactile import make_toy_tactile_dataset  # noqa: E402

CONF_DIR = str(Path(__file__).resolve().parents[2] / "conf")
FRAME_HW = (60, 80)
# 1/16 of the paper's widths (4..32, bottleneck 64): same topology, milliseconds per step.
TINY = ["model.width_mult=0.0625", f"data.frame_size=[{FRAME_HW[0]},{FRAME_HW[1]}]", "input_size=[48,64]"]


@pytest.fixture(scope="session")
def sim_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Six fragments x two presses, each frame with its own simulated sensor."""
    return make_toy_tactile_dataset(tmp_path_factory.mktemp("tsim"), n_fragments=6, frames_per_fragment=2,
                                    size_hw=FRAME_HW, seed=11)


@pytest.fixture(scope="session")
def folder_root(sim_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same frames as a user with a real sensor would lay them out: frames/, masks/, background.png."""
    root = tmp_path_factory.mktemp("tfolder")
    (root / "frames").mkdir()
    (root / "masks").mkdir()
    ids = sorted(p.stem for p in (sim_root / "meta").glob("*.json"))
    for fid in ids:
        shutil.copy(sim_root / "frames" / f"{fid}.png", root / "frames" / f"{fid}.png")
        shutil.copy(sim_root / "contact" / f"{fid}.png", root / "masks" / f"{fid}.png")
    shutil.copy(sim_root / "background" / f"{ids[0]}.png", root / "background.png")
    return root


def compose_tactile(overrides: list[str], out_dir: Path) -> DictConfig:
    """conf/train_tactile.yaml composed with ``overrides``, as the CLI would."""
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose(config_name="train_tactile", overrides=[*overrides, f"paths.output_dir={out_dir}"])


def write_png(path: Path, rgb: np.ndarray) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR) if rgb.ndim == 3 else rgb)
    return path
