"""The plumbing every training entry point shares (train, train_tactile, train_material).

Each entry point only says what is specific to its model: the module, its data meta, what to do
after fitting. Seeding, output dir, callbacks/loggers/trainer, run metadata, metric collection and
the one-line CLI error live here once.
"""
from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from training.errors import TransFragInputError


def container(node: Any) -> Any:
    """Plain Python containers from a (resolved) config node; anything else is returned as is."""
    return OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else node


def pin_job_device(cfg: DictConfig) -> None:
    """In a parallel multirun, give job n the GPU job_devices[n % len]; must run before CUDA init."""
    devices = cfg.get("job_devices")
    if not devices or "CUDA_VISIBLE_DEVICES" in os.environ:
        return
    from hydra.core.hydra_config import HydraConfig

    num = HydraConfig.get().job.get("num", 0) or 0
    os.environ["CUDA_VISIBLE_DEVICES"] = str(list(devices)[int(num) % len(devices)])


def prepare(cfg: DictConfig) -> Path:
    """Pin the device, seed everything and create the run's output dir."""
    pin_job_device(cfg)
    import lightning as L

    L.seed_everything(int(cfg.seed), workers=True)
    out_dir = Path(cfg.paths.output_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return out_dir


def build_trainer(cfg: DictConfig):
    """Instantiate callbacks, loggers and the Lightning Trainer from their config groups."""
    from hydra.utils import instantiate

    callbacks = [instantiate(c) for c in (cfg.get("callbacks") or {}).values() if c is not None]
    loggers = [instantiate(c) for c in (cfg.get("logger") or {}).values() if c is not None]
    if not loggers:  # LearningRateMonitor needs a logger
        callbacks = [c for c in callbacks if type(c).__name__ != "LearningRateMonitor"]
    return instantiate(cfg.trainer, callbacks=callbacks, logger=loggers or False)


def write_run_meta(out_dir: Path, cfg: DictConfig, data_meta: dict[str, Any]) -> None:
    (out_dir / "run_meta.json").write_text(json.dumps(
        {"seed": int(cfg.seed), "argv": sys.argv, "data": data_meta, "config": OmegaConf.to_container(cfg)},
        indent=2, default=str))


def is_fast_dev_run(cfg: DictConfig) -> bool:
    return bool(cfg.trainer.get("fast_dev_run", False))


def scalar_metrics(trainer) -> dict[str, float]:
    return {k: float(v) for k, v in trainer.callback_metrics.items() if getattr(v, "numel", lambda: 1)() == 1}


def best_checkpoint(trainer, cfg: DictConfig) -> str:
    """Path of the best checkpoint so far ('' under fast_dev_run, which saves none)."""
    if is_fast_dev_run(cfg) or not trainer.checkpoint_callback:
        return ""
    return trainer.checkpoint_callback.best_model_path or ""


def test_checkpoint(trainer, module, datamodule, checkpoint: str) -> dict[str, float]:
    """Test the given checkpoint (or the in-memory weights when it is '') with safe loading."""
    res = trainer.test(module, datamodule=datamodule, ckpt_path=checkpoint or None, weights_only=True)
    return {k: float(v) for k, v in (res[0] if res else {}).items()}


def write_metrics(out_dir: Path, metrics: dict[str, Any]) -> None:
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2))


def cli(run: Callable[[DictConfig], dict[str, Any]], cfg: DictConfig) -> float | None:
    """Run, turning bad input into a one-line error and exit 2; return the sweeper's metric."""
    try:
        metrics = run(cfg)
    except (TransFragInputError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    name = cfg.get("optimized_metric")
    return metrics.get(name) if name else None
