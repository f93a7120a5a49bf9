"""Hydra entry point: ``python -m training.train [experiment=...] [data.root=...] [key=value ...]``.

Returns the ``optimized_metric`` so the Optuna sweeper (``-m hparams_search=...``) can maximise it.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from training.errors import TransFragInputError


def _container(node: Any) -> Any:
    return OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else node


def _pin_job_device(cfg: DictConfig) -> None:
    """In a parallel multirun, give job n the GPU job_devices[n % len]; must run before CUDA init."""
    devices = cfg.get("job_devices")
    if not devices or "CUDA_VISIBLE_DEVICES" in os.environ:
        return
    from hydra.core.hydra_config import HydraConfig

    num = HydraConfig.get().job.get("num", 0) or 0
    os.environ["CUDA_VISIBLE_DEVICES"] = str(list(devices)[int(num) % len(devices)])


def run(cfg: DictConfig) -> dict[str, Any]:
    """Fit (and test) from a composed config; returns the final metrics as floats."""
    _pin_job_device(cfg)
    import lightning as L
    from hydra.utils import instantiate

    from training.lit.segmentation import SegmentationModule

    L.seed_everything(int(cfg.seed), workers=True)
    out_dir = Path(cfg.paths.output_dir)
    out_dir.mkdir(parents=True, exist_ok=True)

    datamodule = instantiate(cfg.data)
    datamodule.setup("fit")  # fail early, with one line, on a bad data dir
    data_meta = {
        "img_size": int(cfg.img_size),
        "mean": list(datamodule.mean),
        "std": list(datamodule.std),
        "channel_order": "RGB",
        "layout": cfg.data.layout,
        "root": str(cfg.data.root),
        "split_seed": int(cfg.data.split_seed),
        "n_train": len(datamodule.splits["train"]),
        "n_val": len(datamodule.splits["val"]),
    }
    module = SegmentationModule(
        model=_container(cfg.model),
        loss=_container(cfg.loss),
        optim=_container(cfg.optim),
        threshold=float(cfg.threshold),
        postprocess=_container(cfg.postprocess),
        data_meta=data_meta,
        seed=int(cfg.seed),
    )
    callbacks = [instantiate(c) for c in (cfg.get("callbacks") or {}).values() if c is not None]
    loggers = [instantiate(c) for c in (cfg.get("logger") or {}).values() if c is not None]
    if not loggers:  # LearningRateMonitor needs a logger
        callbacks = [c for c in callbacks if type(c).__name__ != "LearningRateMonitor"]
    trainer = instantiate(cfg.trainer, callbacks=callbacks, logger=loggers or False)

    (out_dir / "run_meta.json").write_text(
        json.dumps(
            {"seed": int(cfg.seed), "argv": sys.argv, "data": data_meta, "config": OmegaConf.to_container(cfg)},
            indent=2,
            default=str,
        )
    )
    trainer.fit(module, datamodule=datamodule, ckpt_path=cfg.get("ckpt_path"))

    metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if getattr(v, "numel", lambda: 1)() == 1}
    fast = bool(cfg.trainer.get("fast_dev_run", False))
    if cfg.get("test_after_fit") and datamodule.splits.get("test") and not fast:
        best = trainer.checkpoint_callback.best_model_path if trainer.checkpoint_callback else ""
        res = trainer.test(module, datamodule=datamodule, ckpt_path=best or None, weights_only=True)
        metrics.update({k: float(v) for k, v in (res[0] if res else {}).items()})
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


@hydra.main(version_base="1.3", config_path="../conf", config_name="train")
def main(cfg: DictConfig) -> float | None:
    try:
        metrics = run(cfg)
    except (TransFragInputError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    name = cfg.get("optimized_metric")
    return metrics.get(name) if name else None


if __name__ == "__main__":
    main()
