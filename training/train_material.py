"""Hydra entry point of the material classifier (paper IV.C):
``python -m training.train_material [experiment=material_paper] [data.root=...] [model.variant=fused|visual|tactile]``.

Fits, tests the best checkpoint (accuracy, per-class precision/recall, confusion matrix in
``test_report.json``) and exports it (``training.export_material``). Returns ``optimized_metric``.
"""
from __future__ import annotations

import json
import logging
import sys
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from reassembly.types import MATERIALS
from training.errors import TransFragInputError
from training.train import _container, _pin_job_device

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
    _pin_job_device(cfg)
    import lightning as L
    from hydra.utils import instantiate

    from training.lit.material import MaterialModule

    L.seed_everything(int(cfg.seed), workers=True)
    out_dir = Path(cfg.paths.output_dir)
    out_dir.mkdir(parents=True, exist_ok=True)

    datamodule = instantiate(cfg.data)
    datamodule.setup("fit")  # fail early, with one line, on a bad data dir
    data_meta = build_data_meta(cfg, datamodule)
    module = MaterialModule(model=_container(cfg.model), optim=_container(cfg.optim), class_names=MATERIALS,
                            label_smoothing=float(cfg.label_smoothing), data_meta=data_meta, seed=int(cfg.seed))
    callbacks = [instantiate(c) for c in (cfg.get("callbacks") or {}).values() if c is not None]
    loggers = [instantiate(c) for c in (cfg.get("logger") or {}).values() if c is not None]
    if not loggers:  # LearningRateMonitor needs a logger
        callbacks = [c for c in callbacks if type(c).__name__ != "LearningRateMonitor"]
    trainer = instantiate(cfg.trainer, callbacks=callbacks, logger=loggers or False)
    (out_dir / "run_meta.json").write_text(json.dumps(
        {"seed": int(cfg.seed), "argv": sys.argv, "data": data_meta, "config": OmegaConf.to_container(cfg)},
        indent=2, default=str))

    trainer.fit(module, datamodule=datamodule, ckpt_path=cfg.get("ckpt_path"))
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if getattr(v, "numel", lambda: 1)() == 1}
    fast = bool(cfg.trainer.get("fast_dev_run", False))
    best = trainer.checkpoint_callback.best_model_path if trainer.checkpoint_callback and not fast else ""
    if cfg.get("test_after_fit") and len(datamodule.datasets["test"]) and not fast:
        res = trainer.test(module, datamodule=datamodule, ckpt_path=best or None, weights_only=True)
        metrics.update({k: float(v) for k, v in (res[0] if res else {}).items()})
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
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


@hydra.main(version_base="1.3", config_path="../conf", config_name="train_material")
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
