"""Hydra entry point: ``python -m training.train [experiment=...] [data.root=...] [key=value ...]``.

Returns the ``optimized_metric`` so the Optuna sweeper (``-m hparams_search=...``) can maximise it.
The fit-test skeleton is :func:`training.runner.fit`; this file says what is specific to segmentation.
"""
from __future__ import annotations

from typing import Any

import hydra
from omegaconf import DictConfig

from training.runner import Recipe, cli, container, fit


def data_meta(cfg: DictConfig, datamodule: Any) -> dict[str, Any]:
    """What inference needs to reproduce the inputs, plus the split counts (stored in the checkpoint)."""
    return {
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


def build_module(cfg: DictConfig, meta: dict[str, Any]) -> Any:
    from training.lit.segmentation import SegmentationModule

    return SegmentationModule(
        model=container(cfg.model),
        loss=container(cfg.loss),
        optim=container(cfg.optim),
        threshold=float(cfg.threshold),
        postprocess=container(cfg.postprocess),
        data_meta=meta,
        seed=int(cfg.seed),
    )


RECIPE = Recipe(data_meta=data_meta, module=build_module, has_test=lambda dm: bool(dm.splits.get("test")))


def run(cfg: DictConfig) -> dict[str, Any]:
    """Fit (and test) from a composed config; returns the final metrics as floats."""
    return fit(cfg, RECIPE)


@hydra.main(version_base="1.3", config_path="../conf", config_name="train")
def main(cfg: DictConfig) -> float | None:
    return cli(run, cfg)


if __name__ == "__main__":
    main()
