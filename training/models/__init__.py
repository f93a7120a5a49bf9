"""The networks, one file each, behind a tiny registry (timm style): the segmenters (TransFragNet and the
baselines), the contact U-Net and the material classifier.

`build_model(cfg)` takes a plain mapping (a Hydra node converted to a dict) whose ``name`` picks the
registered constructor; the remaining keys are its keyword arguments.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from torch import nn

_REGISTRY: dict[str, Callable[..., nn.Module]] = {}


def register_model(name: str) -> Callable[[Callable[..., nn.Module]], Callable[..., nn.Module]]:
    """Decorator adding a model constructor to the registry under ``name``."""

    def deco(fn: Callable[..., nn.Module]) -> Callable[..., nn.Module]:
        if name in _REGISTRY:
            raise ValueError(f"model {name!r} registered twice")
        _REGISTRY[name] = fn
        return fn

    return deco


def list_models() -> list[str]:
    """Names accepted by :func:`build_model`."""
    return sorted(_REGISTRY)


def build_model(cfg: Mapping[str, Any]) -> nn.Module:
    """Build a model from a mapping with a ``name`` key and constructor kwargs."""
    kwargs = dict(cfg)
    name = kwargs.pop("name", None)
    if name not in _REGISTRY:
        raise ValueError(f"model.name={name!r} is not one of {list_models()}")
    return _REGISTRY[name](**kwargs)


# Import for the registration side effect; kept at the bottom so the decorator exists.
from training.models import material_fusion, plain_seg, reference_fpn, tactile_unet, transfragnet  # noqa: E402,F401
