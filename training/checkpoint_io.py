"""Safe checkpoint loading and model reconstruction.

Checkpoints from elsewhere are untrusted: ``.safetensors`` cannot carry code, and ``.ckpt``/``.pt`` go
through ``torch.load(weights_only=True)``, whose restricted unpickler refuses any global that is not a
tensor/plain container. A refusal becomes one :class:`UnsafeCheckpointError` line.
"""
from __future__ import annotations

import hashlib
import json
import pickle
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import nn

from training.errors import TransFragInputError, UnsafeCheckpointError
from training.models import build_model


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _first_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0][:160] if text else type(e).__name__


def _load_safetensors(path: Path) -> dict[str, Any]:
    """Weights and hyper-parameters of our export; random bytes, a truncated file or foreign metadata are
    one line naming the file (safetensors raises its own, multi-line-prone error types)."""
    from safetensors import SafetensorError, safe_open
    from safetensors.torch import load_file

    try:
        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
        state = load_file(str(path))
    except (SafetensorError, OSError, ValueError, RuntimeError) as e:
        raise TransFragInputError(f"checkpoint={path}: not a readable .safetensors file ({_first_line(e)})") from None
    try:
        hp = json.loads(meta.get("hyper_parameters", "{}"))
    except json.JSONDecodeError as e:
        raise TransFragInputError(f"checkpoint={path}: metadata hyper_parameters is not JSON ({e.msg})") from None
    if not isinstance(hp, dict):
        raise TransFragInputError(f"checkpoint={path}: metadata hyper_parameters is not a JSON object")
    return {"state_dict": state, "hyper_parameters": hp, "prefixed": False}


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Return a checkpoint dict with at least ``state_dict`` and ``hyper_parameters``.

    A ``.safetensors`` file is read with its ``metadata`` JSON (written by our export) providing the
    hyper-parameters.
    """
    path = Path(path).expanduser()
    if not path.is_file():
        raise TransFragInputError(f"checkpoint={path}: no such file")
    if path.suffix == ".safetensors":
        return _load_safetensors(path)
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise UnsafeCheckpointError(
            f"refusing to load {path}: it needs arbitrary pickled objects or code, which weights_only "
            f"loading forbids ({first[:160]})"
        ) from None
    except (RuntimeError, EOFError, ValueError, OSError, zipfile.BadZipFile) as e:
        raise TransFragInputError(f"checkpoint={path}: not a readable torch checkpoint ({_first_line(e)})") from None
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt:
        raise TransFragInputError(f"checkpoint={path}: no 'state_dict' entry (not a Lightning checkpoint)")
    ckpt["prefixed"] = True
    return ckpt


def load_branch_inits(model_cfg: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of ``model_cfg`` in which the material classifier's ``visual_init`` / ``tactile_init``
    checkpoint paths (staged fusion) are replaced by the branch weights those checkpoints hold.

    The network's constructor takes weights, not paths, so that the models never read checkpoints (which
    would make this module and the model registry import each other). A path for a branch the variant
    lacks is left for the constructor to refuse, as before."""
    from training.models.material_fusion import VARIANTS, has_branch

    cfg = dict(model_cfg)
    variant = cfg.get("variant", "fused")
    if cfg.get("name") != "material_fusion" or variant not in VARIANTS:
        return cfg
    for part in ("visual", "tactile"):
        path = cfg.get(f"{part}_init")
        if not path or not has_branch(variant, part):
            continue
        sd = load_checkpoint(path)["state_dict"]
        prefix = next((p for p in (f"net.{part}.", f"{part}.") if any(k.startswith(p) for k in sd)), None)
        if prefix is None:
            raise ValueError(f"model.{part}_init: {path} holds no {part} branch weights")
        cfg[f"{part}_init"] = {k[len(prefix):]: v for k, v in sd.items() if k.startswith(prefix)}
    return cfg


def model_from_checkpoint(
    path: str | Path, model_overrides: dict[str, Any] | None = None
) -> tuple[nn.Module, dict[str, Any]]:
    """Rebuild the network (eval mode, random-init backbone then checkpoint weights) and return it with
    the checkpoint's hyper-parameters. ``model_overrides`` changes construction-only options such as
    ``deform_impl`` (weights are identical)."""
    ckpt = load_checkpoint(path)
    hp = dict(ckpt.get("hyper_parameters") or {})
    if "model" not in hp:
        raise TransFragInputError(f"checkpoint={path}: hyper_parameters has no 'model' field")
    if not isinstance(hp["model"], dict):
        raise TransFragInputError(f"checkpoint={path}: hyper_parameters.model is not a mapping")
    model_cfg = dict(hp["model"])
    model_cfg["weights"] = None  # the checkpoint already carries the trained backbone
    for key in ("visual_init", "tactile_init"):  # staged fusion: the branches are in the checkpoint too
        if key in model_cfg:
            model_cfg[key] = None
    # Only construction options the model already has (e.g. deform_impl) can be overridden.
    model_cfg.update({k: v for k, v in (model_overrides or {}).items() if k in model_cfg})
    try:
        net = build_model(model_cfg)
    except (ValueError, TypeError) as e:  # an unknown model name or constructor option stored in the file
        raise TransFragInputError(f"checkpoint={path}: cannot rebuild its model ({_first_line(e)})") from None
    sd = ckpt["state_dict"]
    if not isinstance(sd, dict):
        raise TransFragInputError(f"checkpoint={path}: state_dict is not a mapping of tensors")
    if ckpt.get("prefixed"):
        sd = {k[len("net.") :]: v for k, v in sd.items() if isinstance(k, str) and k.startswith("net.")}
    try:
        missing, unexpected = net.load_state_dict(sd, strict=False)
    except RuntimeError as e:  # same names, other shapes (e.g. a different width)
        raise TransFragInputError(f"checkpoint={path}: weights do not fit model {model_cfg.get('name')} "
                                  f"({_first_line(e)})") from None
    if missing or unexpected:
        raise TransFragInputError(
            f"checkpoint={path}: weights do not fit model {model_cfg.get('name')} "
            f"(missing {missing[:3]}, unexpected {unexpected[:3]})"
        )
    hp["model"] = model_cfg
    return net.eval(), hp
