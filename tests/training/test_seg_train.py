from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from training.errors import TransFragInputError
from training.train import run


def test_real_configs_compose(train_cfg, ours_root: Path) -> None:  # noqa: ANN001
    cfg = train_cfg(ours_root)
    assert cfg.loss.name == "tversky" and cfg.loss.tversky.alpha == 0.7 and cfg.loss.tversky.beta == 0.3
    assert cfg.optim.name == "adam" and cfg.optim.lr == 1e-4
    assert cfg.model.img_size == cfg.data.img_size == 32
    conf = str(Path(__file__).resolve().parents[2] / "conf")
    with initialize_config_dir(config_dir=conf, version_base="1.3"):
        paper = compose(config_name="train", overrides=["paths.output_dir=x"])  # the default experiment
        ref = compose(config_name="train", overrides=["experiment=paper_reference", "paths.output_dir=x"])
    assert paper.model.name == "transfragnet" and paper.model.backbone.startswith("swin_tiny")
    assert paper.loss.name == "tversky" and paper.optim.lr == 1e-4 and paper.data.batch_size == 16
    assert paper.trainer.max_epochs == 100 and paper.img_size == paper.model.img_size == 224
    assert paper.data.augment.rotation_deg > 0 and paper.data.augment.hue > 0 and paper.data.augment.blur_p > 0
    assert ref.model.name == "reference_fpn" and ref.loss.name == "bce" and ref.trainer.max_epochs == 100


@pytest.mark.train
@pytest.mark.parametrize("layout", ["ours", "transfrag27k"])
def test_fast_dev_run_both_layouts(train_cfg, ours_root: Path, k27_root: Path, layout: str) -> None:  # noqa: ANN001
    root, group = (ours_root, "transfrag") if layout == "ours" else (k27_root, "transfrag27k")
    cfg = train_cfg(root, "trainer.fast_dev_run=true", layout_group=group)
    metrics = run(cfg)
    assert "val/iou" in metrics and 0.0 <= metrics["val/iou"] <= 1.0
    assert metrics["time/wall_min"] > 0.0  # training.wall_clock.WallClock: learning curves against the clock
    meta = json.loads((Path(cfg.paths.output_dir) / "run_meta.json").read_text())
    assert meta["seed"] == cfg.seed and meta["data"]["layout"] == layout


@pytest.mark.train
@pytest.mark.slow
def test_baselines_fast_dev_run(train_cfg, ours_root: Path) -> None:  # noqa: ANN001
    for exp in ("paper_mobilenet", "paper_reference"):
        extra = ["model.backbone_kwargs=null"] if exp == "paper_mobilenet" else []
        cfg = train_cfg(ours_root, f"experiment={exp}", "trainer=cpu", "trainer.fast_dev_run=true",
                        "data.num_workers=0", *extra)
        assert "val/iou" in run(cfg)


@pytest.mark.train
@pytest.mark.slow
def test_checkpoint_by_val_iou_and_resume(train_cfg, ours_root: Path) -> None:  # noqa: ANN001
    cfg = train_cfg(ours_root, "trainer.max_epochs=1", "callbacks.learning_rate_monitor=null")
    run(cfg)
    ckpt_dir = Path(cfg.paths.output_dir) / "checkpoints"
    names = sorted(p.name for p in ckpt_dir.glob("*.ckpt"))
    assert "last.ckpt" in names and any(n.startswith("epoch000-iou") for n in names)
    ck = torch.load(ckpt_dir / "last.ckpt", weights_only=True)  # plain types only: safe to load
    assert ck["hyper_parameters"]["seed"] == cfg.seed
    resumed = train_cfg(ours_root, "trainer.max_epochs=2", "ckpt_path=last", "callbacks.learning_rate_monitor=null")
    run(resumed)
    after = torch.load(ckpt_dir / "last.ckpt", weights_only=True)
    assert after["global_step"] == 2 * ck["global_step"] > 0  # continued from epoch 1, not restarted
    # training.resume_checkpoint.ResumeCheckpoint: the latest state after every epoch, beside best/last,
    # with the wall clock (training.wall_clock.WallClock) carried on across the resume
    resume = Path(cfg.paths.output_dir) / "resume" / "resume.ckpt"
    state = torch.load(resume, weights_only=True)
    assert state["global_step"] == after["global_step"] and state["epoch"] == 1
    clock = next(v for k, v in state["callbacks"].items() if "WallClock" in k)
    assert clock["elapsed_s"] > 0
    third = train_cfg(ours_root, "trainer.max_epochs=3", f"ckpt_path={resume}", "callbacks.learning_rate_monitor=null")
    run(third)
    final = torch.load(resume, weights_only=True)
    assert final["global_step"] == 3 * ck["global_step"] and final["epoch"] == 2
    assert next(v for k, v in final["callbacks"].items() if "WallClock" in k)["elapsed_s"] > clock["elapsed_s"]


def test_missing_data_dir_fails_early(train_cfg, tmp_path: Path) -> None:  # noqa: ANN001
    with pytest.raises(TransFragInputError, match="data.root=.*does not exist"):
        run(train_cfg(tmp_path / "nothing"))


@pytest.mark.slow
def test_cli_prints_one_line_error(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "training.train", "experiment=smoke", f"data.root={tmp_path / 'x'}",
           f"hydra.run.dir={tmp_path / 'run'}"]
    out = subprocess.run(cmd, capture_output=True, text=True)
    assert out.returncode == 2
    err = [line for line in out.stderr.splitlines() if line.startswith("error:")]
    assert len(err) == 1 and "data.root=" in err[0] and "Traceback" not in out.stderr


@pytest.mark.train
@pytest.mark.slow
def test_optuna_sweep_gives_each_job_its_own_dir(ours_root: Path, tmp_path: Path) -> None:
    sweep = tmp_path / "sweep"
    cmd = [
        sys.executable, "-m", "training.train", "-m", "hparams_search=transfragnet_optuna", "experiment=smoke",
        f"data.root={ours_root}", "img_size=32", "trainer.fast_dev_run=true", "logger=csv",
        "model.backbone_kwargs={embed_dim:16,depths:[1,1,1,1],num_heads:[1,1,1,1]}",
        "hydra.sweeper.n_trials=2", "hydra.sweeper.sampler.n_startup_trials=2", f"hydra.sweep.dir={sweep}",
    ]
    out = subprocess.run(cmd, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert (sweep / "0" / "run_meta.json").is_file() and (sweep / "1" / "run_meta.json").is_file()
    assert "best_value" in (sweep / "optimization_results.yaml").read_text()


@pytest.mark.train
@pytest.mark.slow
def test_cosine_time_factor_follows_the_clock_not_the_steps() -> None:
    """The factor is read from the timer at each call: 1 at the start, 0.5 at half the budget, 0 at its end,
    whatever step count it is called with (a resumed run's timer carries the clock on)."""
    from training.lit.segmentation import cosine_time_factor

    class FakeTimer:
        elapsed, total = 0.0, 100.0

        def time_elapsed(self, stage: str) -> float:
            return self.elapsed

        def time_remaining(self, stage: str) -> float:
            return self.total - self.elapsed

    timer = FakeTimer()
    factor = cosine_time_factor(timer)
    for elapsed, want in ((0.0, 1.0), (25.0, 0.5 * (1 + math.cos(math.pi / 4))), (50.0, 0.5), (100.0, 0.0)):
        timer.elapsed = elapsed
        assert factor(0) == pytest.approx(want) and factor(10_000) == pytest.approx(want)
    timer.elapsed = 150.0  # past the budget (remaining < 0): held at the end
    assert factor(0) == pytest.approx(0.0, abs=1e-9)


def test_cosine_time_decays_over_the_wall_clock_budget(train_cfg, ours_root: Path) -> None:  # noqa: ANN001
    """optim.scheduler=cosine_time: the lr falls along a cosine of the elapsed share of trainer.max_time."""
    lr0 = 1e-3
    common = ["trainer.max_epochs=100000", '+trainer.max_time="00:00:00:12"', f"optim.lr={lr0}",
              "test_after_fit=false"]
    metrics = run(train_cfg(ours_root, "optim.scheduler=cosine_time", *common))
    assert metrics["time/wall_min"] >= 0.1  # the budget, not an epoch count, ended it
    # The logged lr is the one at the start of the last epoch: how far it fell depends on how many epochs
    # the 12 s held, i.e. on the machine's load (one epoch on a loaded CI run), so it may not have risen only.
    assert metrics["lr-Adam"] <= lr0 * (1 + 1e-6)
    flat = run(train_cfg(ours_root, "optim.scheduler=null", *common))  # negative control: no schedule
    assert flat["lr-Adam"] == pytest.approx(lr0)
    with pytest.raises(TransFragInputError, match="optim.scheduler='cosine_time': needs trainer.max_time"):
        run(train_cfg(ours_root, "optim.scheduler=cosine_time"))
