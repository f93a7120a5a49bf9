"""Hydra entry point: ``python -m training.train [experiment=...] [data.root=...] [key=value ...]``.

Returns the ``optimized_metric`` so the Optuna sweeper (``-m hparams_search=...``) can maximise it.
"""
from __future__ import annotations

from typing import Any

import hydra
from omegaconf import DictConfig

from training.runner import (
    best_checkpoint,
    build_trainer,
    cli,
    container,
    is_fast_dev_run,
    prepare,
    scalar_metrics,
    test_checkpoint,
    write_metrics,
    write_run_meta,
)


def run(cfg: DictConfig) -> dict[str, Any]:
    """Fit (and test) from a composed config; returns the final metrics as floats."""
    out_dir = prepare(cfg)
    from hydra.utils import instantiate

    from training.lit.segmentation import SegmentationModule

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
        model=container(cfg.model),
        loss=container(cfg.loss),
        optim=container(cfg.optim),
        threshold=float(cfg.threshold),
        postprocess=container(cfg.postprocess),
        data_meta=data_meta,
        seed=int(cfg.seed),
    )
    trainer = build_trainer(cfg)
    write_run_meta(out_dir, cfg, data_meta)
    trainer.fit(module, datamodule=datamodule, ckpt_path=cfg.get("ckpt_path"))

    metrics = scalar_metrics(trainer)
    if cfg.get("test_after_fit") and datamodule.splits.get("test") and not is_fast_dev_run(cfg):
        metrics.update(test_checkpoint(trainer, module, datamodule, best_checkpoint(trainer, cfg)))
    write_metrics(out_dir, metrics)
    return metrics


@hydra.main(version_base="1.3", config_path="../conf", config_name="train")
def main(cfg: DictConfig) -> float | None:
    return cli(run, cfg)


if __name__ == "__main__":
    main()
