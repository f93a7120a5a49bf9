"""``python -m training.export_material checkpoint=CKPT [out_dir=DIR] [key=value ...]``
(conf/export_material.yaml; the older ``--checkpoint CKPT [--out DIR] [--opset N] [--atol X] [--exporter NAME]``
still work): the material classifier as ONNX (dynamic batch) + safetensors + metadata (the I/O contract of
core.contracts.material: class names in logit order, input sizes, normalisation, crop margin; plus
provenance), then a PyTorch-vs-ONNX-Runtime parity check (exit 1 on failure).

Graph inputs follow the variant: fused ``visual, tactile, has_tactile`` (has_tactile = 0 zeroes the tactile
features, so the missing-tactile fallback runs in the same ONNX file); visual ``visual``; tactile
``tactile``. Output: ``logits`` (N, C); probabilities = softmax. ``training.infer.material_onnx`` runs it.
"""
from __future__ import annotations

import json
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torch import nn

from core.cli import fail
from training import fileio
from training.errors import TransFragInputError
from training.export import check_opset, check_parity, run_export_cli, set_onnx_metadata
from training.infer.material_onnx import MATERIAL_FORMAT

INPUTS = {"fused": ("visual", "tactile", "has_tactile"), "visual": ("visual",), "tactile": ("tactile",)}


class _Fused(nn.Module):
    """Explicit signatures per variant: torch.export maps dynamic_shapes onto argument names."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, visual: torch.Tensor, tactile: torch.Tensor, has_tactile: torch.Tensor) -> torch.Tensor:
        return self.net(visual=visual, tactile=tactile, has_tactile=has_tactile)


class _Visual(_Fused):
    def forward(self, visual: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        return self.net(visual=visual)


class _Tactile(_Fused):
    def forward(self, tactile: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        return self.net(tactile=tactile)


GRAPHS: dict[str, type[nn.Module]] = {"fused": _Fused, "visual": _Visual, "tactile": _Tactile}


def _example(variant: str, batch: int, vs: int, ts: int, seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    arrays = {"visual": rng.normal(0, 1, (batch, 3, vs, vs)), "tactile": rng.normal(0, 1, (batch, 3, ts, ts)),
              "has_tactile": (np.arange(batch) % 2 == 0)}  # both paths in one batch
    return tuple(arrays[k].astype(np.float32) for k in INPUTS[variant])


def _softmax(x: np.ndarray) -> np.ndarray:
    e = np.exp(x - x.max(1, keepdims=True))
    return e / e.sum(1, keepdims=True)


def parity_check(graph: nn.Module, onnx_path: Path, variant: str, vs: int, ts: int, batch: int = 3,
                 seed: int = 0, atol: float = 1e-4) -> dict[str, Any]:
    """Max |p_torch - p_onnx| and argmax agreement on a seeded batch mixing has_tactile 1 and 0."""
    import onnxruntime as ort

    xs = _example(variant, batch, vs, ts, seed)
    with torch.no_grad():
        ref = _softmax(graph(*(torch.from_numpy(x) for x in xs)).numpy())
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    got = _softmax(sess.run(["logits"], dict(zip(INPUTS[variant], xs, strict=True)))[0])
    diff = float(np.abs(ref - got).max())
    agree = bool((ref.argmax(1) == got.argmax(1)).all())
    return {"batch": batch, "seed": seed, "max_abs_prob_diff": diff, "argmax_agree": agree, "atol": atol,
            "passed": bool(diff <= atol and agree)}


def export_material(checkpoint: str | Path, out_dir: str | Path | None = None, opset: int = 18,
                    parity: dict[str, Any] | None = None, exporter: str = "dynamo") -> dict[str, Any]:
    """Export a MaterialModule checkpoint (or our safetensors); returns the metadata (also ``model.json``).

    ``exporter``: ``dynamo`` (torch's default, as training.export uses) or ``legacy`` (TorchScript; about 5x
    faster to export, same graph for this network: plain convs, no custom ops)."""
    if exporter not in ("dynamo", "legacy"):
        raise TransFragInputError(f"exporter={exporter!r} must be dynamo or legacy")
    check_opset(opset, "opset")
    check_parity(parity, "parity", known=("batch", "seed", "atol"))
    from training.checkpoint_io import model_from_checkpoint

    ckpt = Path(checkpoint).expanduser()
    net, hp = model_from_checkpoint(ckpt)
    variant = str(hp["model"].get("variant", ""))
    if hp["model"].get("name") != "material_fusion" or variant not in INPUTS:
        raise TransFragInputError(f"checkpoint={ckpt}: not a material_fusion model (model {hp['model'].get('name')})")
    dm = hp.get("data_meta") or {}
    vs, ts = int(dm.get("visual_size", 224)), int(dm.get("tactile_size", 128))
    if len(hp.get("class_names") or []) != int(hp["model"].get("num_classes", 0)):
        raise TransFragInputError(f"checkpoint={ckpt}: class_names do not match the model's output width")
    out, created = fileio.ensure_dir(Path(out_dir) if out_dir else ckpt.parent / "export" / ckpt.stem, "out_dir")
    # Built in a hidden staging folder and moved in only when complete (model.json last).
    with fileio.staging_dir(out, created) as stage:
        meta = _export_into(stage, net, hp, ckpt, variant, vs, ts, opset, exporter, parity)
        fileio.publish(stage, out, ["model.onnx", "model.safetensors", "model.json"])
    return meta


def _export_into(out: Path, net: nn.Module, hp: dict[str, Any], ckpt: Path, variant: str, vs: int, ts: int,
                 opset: int, exporter: str, parity: dict[str, Any] | None) -> dict[str, Any]:
    """Write model.onnx, model.safetensors and model.json into ``out`` (a staging folder)."""
    from safetensors.torch import save_file

    from training.checkpoint_io import sha256_file
    from training.infer.contracts import material_contract

    dm = hp.get("data_meta") or {}
    onnx_path, st_path, meta_path = out / "model.onnx", out / "model.safetensors", out / "model.json"
    names = list(INPUTS[variant])
    shapes = {"visual": ["batch", 3, vs, vs], "tactile": ["batch", 3, ts, ts], "has_tactile": ["batch"]}
    # The I/O parameters (crop margin included) come from the contract (core.contracts.material): what the
    # rig reads back and what training cropped with.  Provenance fields follow.
    contract = material_contract(hp, f"checkpoint={ckpt}")
    meta: dict[str, Any] = {
        "format": MATERIAL_FORMAT,
        "model": hp["model"],
        "input_shapes": {k: shapes[k] for k in names},
        "source_checkpoint": str(ckpt),
        "source_checkpoint_sha256": sha256_file(ckpt),
        "seed": hp.get("seed"),
        "split_seed": dm.get("split_seed"),
        "opset": opset,
        "exporter": exporter,
        **contract.to_metadata(),
    }

    graph = GRAPHS[variant](net).eval()
    xs = tuple(torch.from_numpy(x) for x in _example(variant, 2, vs, ts, 0))  # batch 2: 0/1 would specialise
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if exporter == "dynamo":
            batch = torch.export.Dim("batch", min=1, max=4096)
            prog = torch.onnx.export(graph, xs, dynamo=True, opset_version=opset, input_names=names,
                                     output_names=["logits"], dynamic_shapes={k: {0: batch} for k in names},
                                     external_data=False, verbose=False)
            prog.save(str(onnx_path))
        else:
            torch.onnx.export(graph, xs, str(onnx_path), dynamo=False, opset_version=opset, input_names=names,
                              output_names=["logits"], dynamic_axes={k: {0: "batch"} for k in [*names, "logits"]})
    set_onnx_metadata(onnx_path, meta)

    hp_json = json.dumps({k: hp.get(k) for k in ("model", "class_names", "data_meta", "seed")})
    save_file({k: v.contiguous() for k, v in net.state_dict().items()}, str(st_path),
              metadata={"hyper_parameters": hp_json, "source_checkpoint_sha256": meta["source_checkpoint_sha256"]})
    meta["parity"] = parity_check(graph, onnx_path, variant, vs, ts, **(parity or {}))
    meta["files"] = {"onnx": onnx_path.name, "safetensors": st_path.name}
    fileio.write_json(meta_path, meta, indent=2)
    return meta


# The flags of the argparse command this was before it became a Hydra command like training.export.
LEGACY_FLAGS = {"--checkpoint": "checkpoint", "--out": "out_dir", "--opset": "opset", "--atol": "parity.atol",
                "--exporter": "exporter"}
_PATH_KEYS = ("checkpoint", "out_dir")


def overrides_from_argv(argv: Sequence[str]) -> list[str]:
    """Hydra overrides from a command line: ``key=value`` as is, the legacy ``--flag VALUE`` (or
    ``--flag=VALUE``) turned into the override of the same option."""
    out: list[str] = []
    args = iter(argv)
    for arg in args:
        flag, eq, value = arg.partition("=")
        if flag not in LEGACY_FLAGS:
            out.append(arg)
            continue
        if not eq:
            value = next(args, None)
            if value is None:
                fail(f"{flag}: expected a value")
        key = LEGACY_FLAGS[flag]
        # A path is quoted so that Hydra's override grammar takes any character in it literally.
        quoted = "'" + value.replace("'", "\\'") + "'"
        out.append(f"{key}={quoted}" if key in _PATH_KEYS else f"{key}={value}")
    return out


def _export_from_config(cfg: DictConfig) -> dict[str, Any]:
    parity = OmegaConf.to_container(cfg.parity) if isinstance(cfg.parity, DictConfig) else cfg.parity
    return export_material(cfg.checkpoint, cfg.out_dir, cfg.opset, parity, str(cfg.exporter))


# Absolute: main() is also called in-process (tests), where Hydra would look for a ``conf`` package.
@hydra.main(version_base="1.3", config_path=str(Path(__file__).resolve().parents[1] / "conf"),
            config_name="export_material")
def _hydra_main(cfg: DictConfig) -> None:
    run_export_cli(cfg, _export_from_config, lambda meta: f"{meta['variant']} {meta['files']}")


def main(argv: Sequence[str] | None = None) -> None:
    """The command line (``argv`` defaults to ``sys.argv[1:]``), legacy flags translated."""
    given = sys.argv[1:] if argv is None else list(argv)
    prog, saved = sys.argv[0], sys.argv
    sys.argv = [prog, *overrides_from_argv(given)]
    try:
        _hydra_main()
    finally:
        sys.argv = saved


if __name__ == "__main__":
    main()
