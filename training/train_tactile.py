"""Hydra entry point of the contact U-Net: ``python -m training.train_tactile [experiment=tactile_smoke]
[data.root=...] [key=value ...]`` (conf/train_tactile.yaml; ``make train-tactile``).

Fits, tests on the held-out fragments (IoU overall and per material -> ``iou_per_material.json``) and
exports the best checkpoint (ONNX + safetensors + metadata, parity-checked) to ``<run>/export``.
Returns ``optimized_metric`` for a sweeper, like ``training.train``.
"""
from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig

from training.runner import (
    best_checkpoint,
    build_trainer,
    cli,
    container,
    prepare,
    scalar_metrics,
    test_checkpoint,
    write_metrics,
    write_run_meta,
)


def run(cfg: DictConfig) -> dict[str, Any]:
    """Fit, test and export from a composed config; returns the final metrics as floats."""
    out_dir = prepare(cfg)
    from hydra.utils import instantiate

    from training.lit.tactile import TactileSegmentationModule

    datamodule = instantiate(cfg.data)
    datamodule.setup("fit")  # fail early, with one line, on a bad data dir or frame size
    data_meta = {**datamodule.data_meta(), "layout": str(cfg.data.layout)}
    module = TactileSegmentationModule(
        model=container(cfg.model),
        loss=container(cfg.loss),
        optim=container(cfg.optim),
        threshold=float(cfg.threshold),
        postprocess={"threshold": float(cfg.threshold)},  # the U-Net mask is used as is (no fragment filter)
        data_meta=data_meta,
        seed=int(cfg.seed),
    )
    trainer = build_trainer(cfg)
    write_run_meta(out_dir, cfg, data_meta)

    trainer.fit(module, datamodule=datamodule, ckpt_path=cfg.get("ckpt_path"))
    metrics = scalar_metrics(trainer)
    best = best_checkpoint(trainer, cfg)
    if cfg.get("test_after_fit") and datamodule.splits.get("test"):
        metrics.update(test_checkpoint(trainer, module, datamodule, best))
        (out_dir / "iou_per_material.json").write_text(json.dumps({
            "split": "test (held-out fragments)", "seed": int(cfg.seed), "split_seed": int(cfg.data.split_seed),
            "checkpoint": best or "in-memory weights", "input_size_hw": data_meta["input_size_hw"],
            "mean_iou": metrics.get("test/iou"), "per_material": module.test_iou_per_material,
            "test_fragments": data_meta["fragments"]["test"],
        }, indent=2))
    if cfg.get("export_after_fit") and best:
        metrics.update(_export(best, out_dir / "export", cfg))
    write_metrics(out_dir, metrics)
    return metrics


def _export(checkpoint: str, out: Path, cfg: DictConfig) -> dict[str, float]:
    from training.export import export

    for noisy in ("onnx_ir", "onnxscript", "torch.onnx"):  # per-initializer INFO lines drown the log
        logging.getLogger(noisy).setLevel(logging.WARNING)
    meta = export(checkpoint, out, opset=int(cfg.export.opset), threshold=float(cfg.threshold),
                  parity=container(cfg.export.parity))
    if not meta["parity"]["passed"]:
        raise RuntimeError(f"ONNX export of {checkpoint} failed its parity check: {meta['parity']}")
    print(f"exported {out / meta['files']['onnx']} (parity max |dp| {meta['parity']['max_abs_prob_diff']:.2e})")
    return {"export/parity_max_abs_prob_diff": float(meta["parity"]["max_abs_prob_diff"])}


@hydra.main(version_base="1.3", config_path="../conf", config_name="train_tactile")
def main(cfg: DictConfig) -> float | None:
    return cli(run, cfg)


if __name__ == "__main__":
    main()
