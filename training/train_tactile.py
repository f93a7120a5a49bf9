"""Hydra entry point of the contact U-Net: ``python -m training.train_tactile [experiment=tactile_smoke]
[data.root=...] [key=value ...]`` (conf/train_tactile.yaml; ``make train-tactile``).

Fits, tests on the held-out fragments (IoU overall and per material -> ``iou_per_material.json``) and
exports the best checkpoint (ONNX + safetensors + metadata, parity-checked) to ``<run>/export``.
Returns ``optimized_metric`` for a sweeper, like ``training.train``; the skeleton is
:func:`training.runner.fit`.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig

from training.runner import Recipe, cli, container, fit


def data_meta(cfg: DictConfig, datamodule: Any) -> dict[str, Any]:
    return {**datamodule.data_meta(), "layout": str(cfg.data.layout)}


def build_module(cfg: DictConfig, meta: dict[str, Any]) -> Any:
    from training.lit.tactile import TactileSegmentationModule

    return TactileSegmentationModule(
        model=container(cfg.model),
        loss=container(cfg.loss),
        optim=container(cfg.optim),
        threshold=float(cfg.threshold),
        postprocess={"threshold": float(cfg.threshold)},  # the U-Net mask is used as is (no fragment filter)
        data_meta=meta,
        seed=int(cfg.seed),
    )


def write_iou_report(cfg: DictConfig, module: Any, checkpoint: str, metrics: dict[str, float], out_dir: Path,
                     meta: dict[str, Any]) -> None:
    (out_dir / "iou_per_material.json").write_text(json.dumps({
        "split": "test (held-out fragments)", "seed": int(cfg.seed), "split_seed": int(cfg.data.split_seed),
        "checkpoint": checkpoint or "in-memory weights", "input_size_hw": meta["input_size_hw"],
        "mean_iou": metrics.get("test/iou"), "per_material": module.test_iou_per_material,
        "test_fragments": meta["fragments"]["test"],
    }, indent=2))


def export_best(cfg: DictConfig, checkpoint: str, out_dir: Path) -> dict[str, float]:
    if not cfg.get("export_after_fit"):
        return {}
    from training.export import export, quiet_exporters

    quiet_exporters()
    out = out_dir / "export"
    meta = export(checkpoint, out, opset=int(cfg.export.opset), threshold=float(cfg.threshold),
                  parity=container(cfg.export.parity))
    if not meta["parity"]["passed"]:
        raise RuntimeError(f"ONNX export of {checkpoint} failed its parity check: {meta['parity']}")
    print(f"exported {out / meta['files']['onnx']} (parity max |dp| {meta['parity']['max_abs_prob_diff']:.2e})")
    return {"export/parity_max_abs_prob_diff": float(meta["parity"]["max_abs_prob_diff"])}


# Tested under fast_dev_run too (in-memory weights), as this entry point always did.
RECIPE = Recipe(data_meta=data_meta, module=build_module, has_test=lambda dm: bool(dm.splits.get("test")),
                test_under_fast_dev_run=True, after_test=write_iou_report, export=export_best)


def run(cfg: DictConfig) -> dict[str, Any]:
    """Fit, test and export from a composed config; returns the final metrics as floats."""
    return fit(cfg, RECIPE)


@hydra.main(version_base="1.3", config_path="../conf", config_name="train_tactile")
def main(cfg: DictConfig) -> float | None:
    return cli(run, cfg)


if __name__ == "__main__":
    main()
