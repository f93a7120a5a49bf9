from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.tactile_unet.conftest import CONF_DIR, TINY, compose_tactile
from training.errors import TransFragInputError
from training.train_tactile import run


def test_paper_and_smoke_configs_compose(tmp_path: Path) -> None:
    paper = compose_tactile([], tmp_path)  # the default experiment
    assert paper.model.name == "tactile_unet" and list(paper.model.channels) == [64, 128, 256, 512]
    assert paper.model.width_mult == 1.0 and paper.model.use_difference and paper.data.use_difference
    assert list(paper.input_size) == [240, 320] == list(paper.data.input_size) == list(paper.data.frame_size)
    assert paper.loss.name == "bce_dice" and paper.trainer.max_epochs == 100
    assert set(paper.data.augment) == {"rotation_deg", "hflip", "vflip", "brightness", "contrast"}
    assert paper.data._target_.endswith("TactileDataModule") and list(paper.callbacks) == [
        "model_checkpoint", "learning_rate_monitor", "wall_clock", "resume_checkpoint"]  # the shared callbacks/ group
    smoke = compose_tactile(["experiment=tactile_smoke"], tmp_path)
    assert smoke.model.width_mult == 0.25 and list(smoke.input_size) == [120, 160]
    assert smoke.trainer.accelerator == "cpu" and smoke.logger.tensorboard is None
    assert Path(CONF_DIR, "experiment", "tactile_paper.yaml").is_file()


@pytest.mark.train
def test_fast_dev_run_from_real_configs(sim_root: Path, tmp_path: Path) -> None:
    cfg = compose_tactile(["experiment=tactile_smoke", f"data.root={sim_root}", "trainer.fast_dev_run=true",
                           "data.batch_size=2", "data.split=[0.6,0.2,0.2]", "logger=csv", *TINY], tmp_path / "run")
    metrics = run(cfg)
    assert 0.0 <= metrics["val/iou"] <= 1.0 and 0.0 <= metrics["test/iou"] <= 1.0
    out = Path(cfg.paths.output_dir)
    meta = json.loads((out / "run_meta.json").read_text())
    assert meta["seed"] == cfg.seed and meta["data"]["split_by"] == "fragment"
    per = json.loads((out / "iou_per_material.json").read_text())
    assert per["seed"] == cfg.seed and per["per_material"]
    assert all(0.0 <= r["mean_iou"] <= 1.0 and r["n_frames"] > 0 for r in per["per_material"].values())


def test_missing_data_dir_fails_early(tmp_path: Path) -> None:
    cfg = compose_tactile(["experiment=tactile_smoke", f"data.root={tmp_path / 'nothing'}"], tmp_path / "run")
    with pytest.raises(TransFragInputError, match="data.root=.*does not exist"):
        run(cfg)


@pytest.mark.slow
def test_cli_prints_one_line_error(sim_root: Path, tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "training.train_tactile", "experiment=tactile_smoke", f"data.root={sim_root}",
           f"hydra.run.dir={tmp_path / 'run'}"]  # frames are 80x60 but data.frame_size says 320x240
    out = subprocess.run(cmd, capture_output=True, text=True)
    assert out.returncode == 2
    err = [line for line in out.stderr.splitlines() if line.startswith("error:")]
    assert len(err) == 1 and "data.frame_size" in err[0] and "Traceback" not in out.stderr
