"""Hydra entry point of the material classifier (paper IV.C):
``python -m training.train_material [experiment=material_paper] [data.root=...] [model.variant=fused|visual|tactile]``.

Fits, tests the best checkpoint (accuracy, per-class precision/recall, confusion matrix in
``test_report.json``) and exports it (``training.export_material``). Returns ``optimized_metric``.
"""
from __future__ import annotations

import json
import logging
from typing import Any

import hydra
from omegaconf import DictConfig

from core.materials import MATERIALS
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

log = logging.getLogger(__name__)


def build_data_meta(cfg: DictConfig, datamodule: Any) -> dict[str, Any]:
    """What inference needs to reproduce the inputs, plus the split counts (stored in the checkpoint)."""
    return {
        "variant": str(cfg.model.variant),
        "visual_size": int(cfg.visual_size),
        "tactile_size": int(cfg.tactile_size),
        "visual_mean": list(datamodule.visual_mean),
        "visual_std": list(datamodule.visual_std),
        "tactile_mean": list(datamodule.tactile_mean),
        "tactile_std": list(datamodule.tactile_std),
        "crop_margin": float(cfg.data.crop_margin),
        "mask_background": bool(cfg.data.mask_background),
        "channel_order": "RGB",
        "layout": str(cfg.data.layout),
        "root": str(cfg.data.root),
        "tactile_root": None if cfg.data.tactile_root is None else str(cfg.data.tactile_root),
        "split_seed": int(cfg.data.split_seed),
        "group_by": str(cfg.data.group_by),
        "splits": datamodule.summary(),
    }


def run(cfg: DictConfig) -> dict[str, Any]:
    """Fit, test and export from a composed config; returns the final metrics as floats."""
    out_dir = prepare(cfg)
    from hydra.utils import instantiate

    from training.lit.material import MaterialModule

    datamodule = instantiate(cfg.data)
    datamodule.setup("fit")  # fail early, with one line, on a bad data dir
    data_meta = build_data_meta(cfg, datamodule)
    module = MaterialModule(model=container(cfg.model), optim=container(cfg.optim), class_names=MATERIALS,
                            label_smoothing=float(cfg.label_smoothing), data_meta=data_meta, seed=int(cfg.seed))
    trainer = build_trainer(cfg)
    write_run_meta(out_dir, cfg, data_meta)

    trainer.fit(module, datamodule=datamodule, ckpt_path=cfg.get("ckpt_path"))
    metrics = scalar_metrics(trainer)
    fast = is_fast_dev_run(cfg)
    best = best_checkpoint(trainer, cfg)
    if cfg.get("test_after_fit") and len(datamodule.datasets["test"]) and not fast:
        metrics.update(test_checkpoint(trainer, module, datamodule, best))
        report = getattr(module, "test_report", None)
        if report:
            (out_dir / "test_report.json").write_text(json.dumps({"seed": int(cfg.seed), **report}, indent=2))
    exp = cfg.get("export") or {}
    if exp.get("after_fit") and best and not fast:
        from training.export_material import export_material

        meta = export_material(best, out_dir / "export", int(exp.get("opset", 18)),
                               exporter=str(exp.get("exporter", "dynamo")))
        metrics["export/parity_passed"] = float(meta["parity"]["passed"])
        log.info("exported %s to %s", meta["variant"], out_dir / "export")
    write_metrics(out_dir, metrics)
    return metrics


@hydra.main(version_base="1.3", config_path="../conf", config_name="train_material")
def main(cfg: DictConfig) -> float | None:
    return cli(run, cfg)


if __name__ == "__main__":
    main()
