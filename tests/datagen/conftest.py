"""Fixtures for the dataset-job tests: the real Hydra config, composed with overrides."""
from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"
ROOT = CONF_DIR.parent


def compose_dataset(*overrides: str) -> dict:
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="dataset", overrides=list(overrides))
    plain = OmegaConf.to_container(cfg, resolve=True)
    plain["assets_manifest"] = str(ROOT / plain["assets_manifest"])
    return plain


# A scene small enough to render in a second or two with Cycles on 2 cores.
TINY = ("resolution=[64,48]", "render.samples=2", "render.denoiser=NONE", "render.adaptive_threshold=0",
        "objects.per_scene=[1,1]", "fragments.per_image=[1,3]", "fracture.seed_count=[4,6]",
        "fracture.jagged_amplitude=0.0005")


@pytest.fixture
def tiny_cfg(tmp_path: Path) -> dict:
    return compose_dataset(*TINY, "num_images=2", f"output_dir={tmp_path / 'ds'}")


@pytest.fixture
def make_cfg():
    """The real dataset config composed with overrides (a function)."""
    return compose_dataset
