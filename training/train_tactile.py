"""Hydra entry point of the contact U-Net: ``python -m training.train_tactile [experiment=tactile_smoke]
[data.root=...] [key=value ...]`` (conf/train_tactile.yaml; ``make train-tactile``).

Fits, tests on the held-out fragments (IoU overall and per material -> ``iou_per_material.json``) and
exports the best checkpoint (ONNX + safetensors + metadata, parity-checked) to ``<run>/export``.
Returns ``optimized_metric`` for a sweeper, like ``training.train``.
"""
from __future__ import annotations

import json
import logging
import sys
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from training.errors import TransFragInputError
from training.train import _container, _pin_job_device


def run(cfg: DictConfig) -> dict[str, Any]:
    """Fit, test and export from a composed config; returns the final metrics as floats."""
    _pin_job_device(cfg)
    import lightning as L
    from hydra.utils import instantiate

    from training.lit.tactile import TactileSegmentationModule

    L.seed_everything(int(cfg.seed), workers=True)
    out_dir = Path(cfg.paths.output_dir)
    out_dir.mkdir(parents=True, exist_ok=True)

    datamodule = instantiate(cfg.data)
    datamodule.setup("fit")  # fail early, with one line, on a bad data dir or frame size
    data_meta = {**datamodule.data_meta(), "layout": str(cfg.data.layout)}
    module = TactileSegmentationModule(
        model=_container(cfg.model),
        loss=_container(cfg.loss),
        optim=_container(cfg.optim),
        threshold=float(cfg.threshold),
        postprocess={"threshold": float(cfg.threshold)},  # the U-Net mask is used as is (no fragment filter)
        data_meta=data_meta,
        seed=int(cfg.seed),
    )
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
    if cfg.get("test_after_fit") and datamodule.splits.get("test"):
        res = trainer.test(module, datamodule=datamodule, ckpt_path=best or None, weights_only=True)
        metrics.update({k: float(v) for k, v in (res[0] if res else {}).items()})
        (out_dir / "iou_per_material.json").write_text(json.dumps({
            "split": "test (held-out fragments)", "seed": int(cfg.seed), "split_seed": int(cfg.data.split_seed),
            "checkpoint": best or "in-memory weights", "input_size_hw": data_meta["input_size_hw"],
            "mean_iou": metrics.get("test/iou"), "per_material": module.test_iou_per_material,
            "test_fragments": data_meta["fragments"]["test"],
        }, indent=2))
    if cfg.get("export_after_fit") and best:
        metrics.update(_export(best, out_dir / "export", cfg))
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


def _export(checkpoint: str, out: Path, cfg: DictConfig) -> dict[str, float]:
    from training.export import export

    for noisy in ("onnx_ir", "onnxscript", "torch.onnx"):  # per-initializer INFO lines drown the log
        logging.getLogger(noisy).setLevel(logging.WARNING)
    meta = export(checkpoint, out, opset=int(cfg.export.opset), threshold=float(cfg.threshold),
                  parity=_container(cfg.export.parity))
    if not meta["parity"]["passed"]:
        raise RuntimeError(f"ONNX export of {checkpoint} failed its parity check: {meta['parity']}")
    print(f"exported {out / meta['files']['onnx']} (parity max |dp| {meta['parity']['max_abs_prob_diff']:.2e})")
    return {"export/parity_max_abs_prob_diff": float(meta["parity"]["max_abs_prob_diff"])}


@hydra.main(version_base="1.3", config_path="../conf", config_name="train_tactile")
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
