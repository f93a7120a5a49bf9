"""Hydra entry point of the material classifier (paper IV.C):
``python -m training.train_material [experiment=material_paper] [data.root=...] [model.variant=fused|visual|tactile]``.

Fits, tests the best checkpoint (accuracy, per-class precision/recall, confusion matrix in
``test_report.json``) and exports it (``training.export_material``). Returns ``optimized_metric``;
the skeleton is :func:`training.runner.fit`.
"""
from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig

from core.materials import MATERIALS
from training.runner import Recipe, cli, container, fit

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


def build_module(cfg: DictConfig, meta: dict[str, Any]) -> Any:
    from training.lit.material import MaterialModule

    return MaterialModule(model=container(cfg.model), optim=container(cfg.optim), class_names=MATERIALS,
                          label_smoothing=float(cfg.label_smoothing), data_meta=meta, seed=int(cfg.seed))


def write_test_report(cfg: DictConfig, module: Any, checkpoint: str, metrics: dict[str, float], out_dir: Path,
                      meta: dict[str, Any]) -> None:
    report = getattr(module, "test_report", None)
    if report:
        (out_dir / "test_report.json").write_text(json.dumps({"seed": int(cfg.seed), **report}, indent=2))


def export_best(cfg: DictConfig, checkpoint: str, out_dir: Path) -> dict[str, float]:
    exp = cfg.get("export") or {}
    if not exp.get("after_fit"):
        return {}
    from training.export_material import export_material

    meta = export_material(checkpoint, out_dir / "export", int(exp.get("opset", 18)),
                           exporter=str(exp.get("exporter", "dynamo")))
    log.info("exported %s to %s", meta["variant"], out_dir / "export")
    return {"export/parity_passed": float(meta["parity"]["passed"])}


RECIPE = Recipe(data_meta=build_data_meta, module=build_module, has_test=lambda dm: len(dm.datasets["test"]) > 0,
                after_test=write_test_report, export=export_best)


def run(cfg: DictConfig) -> dict[str, Any]:
    """Fit, test and export from a composed config; returns the final metrics as floats."""
    return fit(cfg, RECIPE)


@hydra.main(version_base="1.3", config_path="../conf", config_name="train_material")
def main(cfg: DictConfig) -> float | None:
    return cli(run, cfg)


if __name__ == "__main__":
    main()
