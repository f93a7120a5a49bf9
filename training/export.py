"""``python -m training.export checkpoint=CKPT [key=value ...]`` (conf/export.yaml): ONNX (fixed input
size, dynamic batch), safetensors weights and metadata (ONNX metadata_props + sidecar JSON), followed by
a PyTorch-vs-ONNX-Runtime parity check. The export fails (exit 1) if parity fails.

Both export commands are Hydra commands with this one body (:func:`run_export_cli`):
``training.export_material`` (the material classifier) takes its overrides the same way.

Exporter: torch's dynamo exporter (the default in current torch; needs onnxscript). The legacy
TorchScript exporter has no symbolic for torchvision::deform_conv2d; the dynamo one maps it to the
ONNX DeformConv op (opset 19), which ONNX Runtime's CPU provider implements. For runtimes without
DeformConv, ``deform_impl=grid_sample`` exports the same weights through GridSample instead.
"""
from __future__ import annotations

import json
import logging
import math
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf

from core.cli import fail, report
from training import fileio
from training.errors import TransFragInputError, check_postprocess, check_threshold

DEFORM_IMPLS = ("torchvision", "grid_sample")


def set_onnx_metadata(onnx_path: Path, meta: dict[str, Any]) -> None:
    """Replace the ONNX file's metadata_props by ``meta`` (non-strings as JSON): what the rig reads."""
    import onnx

    model = onnx.load(str(onnx_path))
    del model.metadata_props[:]
    for k, v in meta.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = k, v if isinstance(v, str) else json.dumps(v)
    onnx.save(model, str(onnx_path))

def export(
    checkpoint: str | Path,
    out_dir: str | Path | None = None,
    opset: int = 19,
    deform_impl: str = "torchvision",
    threshold: float | None = None,
    postprocess: dict[str, Any] | None = None,
    parity: dict[str, Any] | None = None,
    exporter: str = "dynamo",
) -> dict[str, Any]:
    """Export a checkpoint; returns the metadata dict (also written as ``model.json``).

    ``exporter``: ``dynamo`` (torch's default; the only one with DeformConv) or ``legacy`` (TorchScript,
    several times faster, for networks of plain ops such as the U-Net), as training.export_material has.

    The three files are written into a hidden staging folder beside ``out_dir`` and moved in only when
    all exist, so an export that fails half-way leaves no ONNX file without its metadata.
    """
    from core.postprocess import PostprocessParams
    from training.checkpoint_io import model_from_checkpoint

    # Argument checks before the (slow) model rebuild and export.
    if exporter not in ("dynamo", "legacy"):
        raise TransFragInputError(f"exporter={exporter!r}: must be dynamo or legacy")
    if deform_impl not in DEFORM_IMPLS:
        raise TransFragInputError(f"deform_impl={deform_impl!r}: must be one of {list(DEFORM_IMPLS)}")
    check_opset(opset, "opset")
    if threshold is not None:
        check_threshold(threshold, "threshold")
    check_parity(parity, "parity")
    ckpt = Path(checkpoint).expanduser()
    net, hp = model_from_checkpoint(ckpt, {"deform_impl": deform_impl})
    if hp["model"].get("deform_impl") == "torchvision" and opset < 19:
        raise TransFragInputError(f"opset={opset}: deform_impl=torchvision needs opset >= 19 (ONNX DeformConv)")
    dm = hp.get("data_meta") or {}
    size = int(dm.get("img_size", hp["model"].get("img_size", 224)))
    # Non-square or non-RGB inputs (the tactile U-Net: 6 channels at 240x320) say so in data_meta.
    hw = [int(v) for v in dm.get("input_size_hw") or (size, size)]
    channels = int(dm.get("in_channels", 3))
    pp = {**(hp.get("postprocess") or {}), **(postprocess or {})}
    if threshold is not None:
        pp["threshold"] = float(threshold)
    try:
        params = PostprocessParams.from_dict(pp)
    except (TypeError, ValueError) as e:
        raise TransFragInputError(f"postprocess: {e}") from None
    check_postprocess(params.to_dict(), "postprocess")
    out, created = fileio.ensure_dir(Path(out_dir) if out_dir else ckpt.parent / "export" / ckpt.stem, "out_dir")
    with fileio.staging_dir(out, created) as stage:
        meta = _export_into(stage, net, hp, dm, hw, channels, params, ckpt, opset, parity, exporter)
        fileio.publish(stage, out, ["model.onnx", "model.safetensors", "model.json"])
    return meta


PARITY_KEYS = ("batch", "seed", "atol", "max_mask_disagreement")


def check_parity(parity: object, name: str, known: Sequence[str] = PARITY_KEYS) -> None:
    """The parity-check options: ``known`` keys only, batch >= 1, seed >= 0, finite atol > 0,
    disagreement in [0, 1]. Shared with training.export_material (which has no mask to disagree on)."""
    if parity is None:
        return
    if not isinstance(parity, dict):
        raise TransFragInputError(f"{name}={parity!r}: must be a mapping")
    unknown = sorted(set(parity) - set(known))
    if unknown:
        raise TransFragInputError(f"{name}.{unknown[0]}: unknown option (known: {sorted(known)})")
    for key, value in parity.items():
        number = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
        low = 1 if key == "batch" else 0
        if key in ("batch", "seed") and not (number and isinstance(value, int) and value >= low):
            raise TransFragInputError(f"{name}.{key}={value!r}: must be an integer >= {low}")
        if key == "atol" and not (number and value > 0):
            raise TransFragInputError(f"{name}.atol={value!r}: must be a finite number > 0")
        if key == "max_mask_disagreement" and not (number and 0 <= value <= 1):
            raise TransFragInputError(f"{name}.max_mask_disagreement={value!r}: must lie in [0, 1]")


def check_opset(opset: object, name: str) -> int:
    """An ONNX opset this onnx package knows (the exporters fail with long traces otherwise)."""
    import onnx

    top = int(onnx.defs.onnx_opset_version())
    if isinstance(opset, bool) or not isinstance(opset, int) or not 7 <= opset <= top:
        raise TransFragInputError(f"{name}={opset!r}: must be an integer opset between 7 and {top}")
    return opset


def _export_into(out: Path, net: Any, hp: dict[str, Any], dm: dict[str, Any], hw: list[int], channels: int,
                 params: Any, ckpt: Path, opset: int, parity: dict[str, Any] | None,
                 exporter: str = "dynamo") -> dict[str, Any]:
    """Write model.onnx, model.safetensors and model.json into ``out`` (a staging folder)."""
    import torch
    from safetensors.torch import save_file

    from training.checkpoint_io import sha256_file
    from training.infer.contracts import contact_contract, is_contact, segmenter_contract

    onnx_path, st_path, meta_path = out / "model.onnx", out / "model.safetensors", out / "model.json"

    # Every I/O parameter comes from the model's contract (core.contracts): what the rig reads back and
    # what training's evaluation uses.  Provenance and descriptive fields follow.
    where = f"checkpoint={ckpt}"
    contract = contact_contract(hp, params.threshold, where) if is_contact(hp) else \
        segmenter_contract(hp, params, where)
    if tuple(contract.input_size_hw) != tuple(hw):
        raise TransFragInputError(f"{where}: data_meta input size {hw} disagrees with its contract")
    meta: dict[str, Any] = {
        "format": dm.get("format", "transfrag-segmentation/1"),
        "model": hp["model"],
        "input_shape": ["batch", channels, *hw],
        "postprocess": params.to_dict(),
        "source_checkpoint": str(ckpt),
        "source_checkpoint_sha256": sha256_file(ckpt),
        "seed": hp.get("seed"),
        "opset": opset,
        "exporter": exporter,
    }
    # Descriptive task fields (e.g. "inputs"); none may contradict the contract, which is written last.
    meta.update(dm.get("export_meta") or {})
    meta.update(contract.to_metadata())

    x = torch.zeros(2, channels, *hw)  # batch 1 would be specialised away by torch.export (0/1 rule)
    batch = torch.export.Dim("batch", min=1, max=1024)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if exporter == "legacy":
            torch.onnx.export(net, (x,), str(onnx_path), dynamo=False, opset_version=opset, input_names=["image"],
                              output_names=["logits"], dynamic_axes={"image": {0: "batch"}, "logits": {0: "batch"}})
        else:
            prog = torch.onnx.export(
                net, (x,), dynamo=True, opset_version=opset, input_names=["image"], output_names=["logits"],
                dynamic_shapes={"x": {0: batch}}, external_data=False, verbose=False,
            )
            prog.save(str(onnx_path))
    set_onnx_metadata(onnx_path, meta)

    hp_json = json.dumps({k: hp.get(k) for k in ("model", "postprocess", "data_meta", "seed", "threshold")})
    save_file({k: v.contiguous() for k, v in net.state_dict().items()}, str(st_path),
              metadata={"hyper_parameters": hp_json, "source_checkpoint_sha256": meta["source_checkpoint_sha256"]})

    meta["parity"] = parity_check(net, onnx_path, hw, **{"channels": channels, **(parity or {})})
    meta["files"] = {"onnx": onnx_path.name, "safetensors": st_path.name}
    fileio.write_json(meta_path, meta, indent=2)
    return meta


def parity_check(
    net: Any, onnx_path: Path, size: int | Sequence[int], batch: int = 2, seed: int = 0, atol: float = 1e-3,
    max_mask_disagreement: float = 1e-3, channels: int = 3,
) -> dict[str, Any]:
    """Compare PyTorch and ONNX Runtime (CPU) probabilities on a seeded random batch.

    ``size`` is the square side or ``(H, W)``; ``channels`` the input channel count.
    """
    import onnxruntime as ort
    import torch

    hw = (int(size), int(size)) if isinstance(size, int) else tuple(int(v) for v in size)
    x = np.random.default_rng(seed).normal(0, 1, (batch, int(channels), *hw)).astype(np.float32)
    with torch.no_grad():
        ref = torch.sigmoid(net(torch.from_numpy(x))).numpy()
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    got = 1.0 / (1.0 + np.exp(-sess.run(None, {"image": x})[0]))
    diff = float(np.abs(ref - got).max())
    disagree = float(np.mean((ref >= 0.5) != (got >= 0.5)))
    ok = diff <= atol and disagree <= max_mask_disagreement
    return {"batch": batch, "seed": seed, "max_abs_prob_diff": diff, "mask_disagreement": disagree,
            "atol": atol, "passed": bool(ok)}


def quiet_exporters() -> None:
    """Silence the exporters' per-initializer INFO lines, which drown the result."""
    for noisy in ("onnx_ir", "onnxscript", "torch.onnx"):
        logging.getLogger(noisy).setLevel(logging.WARNING)


def run_export_cli(cfg: DictConfig, export_fn: Callable[[DictConfig], dict[str, Any]],
                   describe: Callable[[dict[str, Any]], str]) -> None:
    """The body of both export commands (``training.export``, ``training.export_material``).

    Bad input is one ``error:`` line and exit 2, and the Hydra run dir is removed if it holds only Hydra's
    own log; a failed parity check exits 1 after the export (its files are kept, to inspect).
    """
    quiet_exporters()
    try:
        if OmegaConf.is_missing(cfg, "checkpoint"):
            raise TransFragInputError("checkpoint: missing; give checkpoint=PATH (a .ckpt or .safetensors)")
        meta = export_fn(cfg)
    except (TransFragInputError, FileNotFoundError) as e:
        from hydra.core.hydra_config import HydraConfig

        fileio.remove_run_dir_if_bare(HydraConfig.get().runtime.output_dir)  # only Hydra's own log in it
        fail(e)
    par = meta["parity"]
    print(f"exported {describe(meta)} (parity max |dp| {par['max_abs_prob_diff']:.2e}, passed={par['passed']})")
    if not par["passed"]:
        report("ONNX Runtime output differs from PyTorch beyond tolerance")
        sys.exit(1)


def _export_from_config(cfg: DictConfig) -> dict[str, Any]:
    if cfg.postprocess is not None and not isinstance(cfg.postprocess, DictConfig):
        raise TransFragInputError(f"postprocess={cfg.postprocess!r}: must be a mapping of overrides or null")
    return export(
        cfg.checkpoint, cfg.out_dir, cfg.opset, str(cfg.deform_impl), cfg.threshold,
        OmegaConf.to_container(cfg.postprocess) if cfg.postprocess else None,
        OmegaConf.to_container(cfg.parity) if isinstance(cfg.parity, DictConfig) else cfg.parity,
    )


@hydra.main(version_base="1.3", config_path="../conf", config_name="export")
def main(cfg: DictConfig) -> None:
    run_export_cli(cfg, _export_from_config, lambda meta: str(meta["files"]))


if __name__ == "__main__":
    main()
