"""Fixtures for training tests: tiny on-the-fly datasets and the real Hydra configs."""
from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("torch")
pytest.importorskip("timm")
pytest.importorskip("lightning")

from hydra import compose, initialize_config_dir  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

from training.datamodules.toy import make_toy_dataset  # noqa: E402

CONF_DIR = str(Path(__file__).resolve().parents[2] / "conf")

# A 1-block Swin keeps every training test to seconds on 2 CPU cores.
TINY_SWIN = [
    "model.backbone_kwargs={embed_dim:16,depths:[1,1,1,1],num_heads:[1,1,1,1]}",
]


@pytest.fixture(scope="session")
def ours_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_toy_dataset(tmp_path_factory.mktemp("ours"), "ours", n=8, size=(64, 64), seed=3)


@pytest.fixture(scope="session")
def k27_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    # Not square and not a multiple of the input size: exercises the resize path.
    return make_toy_dataset(tmp_path_factory.mktemp("k27"), "transfrag27k", n=6, size=(60, 80), seed=4)


def compose_train(overrides: list[str], out_dir: Path) -> DictConfig:
    """The real conf/train.yaml composed with ``overrides`` (as the CLI would)."""
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose(config_name="train", overrides=[*overrides, f"paths.output_dir={out_dir}"])


@pytest.fixture
def train_cfg(tmp_path: Path):  # noqa: ANN201 - returns a factory
    """Factory: ``train_cfg(data_root, *overrides)`` -> the composed smoke config writing to tmp_path."""

    def make(data_root: Path, *overrides: str, layout_group: str = "transfrag") -> DictConfig:
        base = [
            "experiment=smoke",
            f"data={layout_group}",
            f"data.root={data_root}",
            "img_size=32",
            "data.batch_size=2",
            "logger=csv",
            *TINY_SWIN,
        ]
        return compose_train([*base, *overrides], tmp_path / "run")

    return make


def _save_tiny_checkpoint(path: Path, seed: int) -> Path:
    """An untrained 1-block TransFragNet at 32x32 in Lightning checkpoint format."""
    import torch

    from training.lit.segmentation import SegmentationModule

    torch.manual_seed(0)
    tiny = {"embed_dim": 16, "depths": [1, 1, 1, 1], "num_heads": [1, 1, 1, 1]}
    model = {"name": "transfragnet", "img_size": 32, "fpn_dim": 16, "decoder_dims": [8, 8], "weights": None,
             "backbone": "swin_tiny_patch4_window7_224", "deform_impl": "torchvision", "backbone_kwargs": tiny}
    mod = SegmentationModule(model, {"name": "tversky"}, {"name": "adam", "lr": 1e-4},
                             postprocess={"min_fragment_area": 10}, data_meta={"img_size": 32}, seed=seed)
    torch.save({"state_dict": mod.state_dict(), "hyper_parameters": dict(mod.hparams)}, path)
    return path


@pytest.fixture(scope="session")
def save_tiny_checkpoint():  # noqa: ANN201 - returns the writer
    """``save_tiny_checkpoint(path, seed)``: export, evaluate and loading tests need no trained model."""
    return _save_tiny_checkpoint
