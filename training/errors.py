"""Errors that the CLIs print as a single line (no traceback): bad user input, not bugs."""
from __future__ import annotations

import math


class TransFragInputError(ValueError):
    """A data directory, file or config field that cannot be used; the message names it."""


class UnsafeCheckpointError(TransFragInputError):
    """A checkpoint that would execute code (or needs arbitrary pickled objects) when loaded."""


def check_threshold(value: object, name: str) -> float:
    """A probability threshold strictly inside (0, 1); NaN, 0, 1 or 5 would give an all-or-nothing mask."""
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not (ok and math.isfinite(float(value)) and 0.0 < float(value) < 1.0):
        raise TransFragInputError(f"{name}={value!r}: must be a number strictly between 0 and 1")
    return float(value)


def check_device(device: object, name: str) -> str:
    """A torch device string that exists on this machine (``cpu``, ``cuda``, ``cuda:1``, ``mps``)."""
    import torch

    try:
        dev = torch.device(str(device))
    except (RuntimeError, ValueError):
        raise TransFragInputError(f"{name}={device!r}: not a torch device (e.g. cpu, cuda, cuda:0)") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise TransFragInputError(f"{name}={device!r}: CUDA is not available on this machine")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise TransFragInputError(f"{name}={device!r}: only {torch.cuda.device_count()} CUDA device(s)")
    elif dev.type == "mps" and not torch.backends.mps.is_available():
        raise TransFragInputError(f"{name}={device!r}: MPS is not available on this machine")
    elif dev.type not in ("cpu", "cuda", "mps"):
        raise TransFragInputError(f"{name}={device!r}: use cpu, cuda[:N] or mps")
    return str(device)


def check_postprocess(params: dict[str, object], name: str) -> None:
    """Post-processing fields as stored with a model: threshold in (0, 1), sigma and areas finite and >= 0.

    ``params`` is ``PostprocessParams.to_dict()`` (or a config mapping); ``name`` prefixes each field.
    """
    for key, value in params.items():
        if key == "threshold":
            check_threshold(value, f"{name}.threshold")
            continue
        numeric = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(float(value))
        if key == "smooth_sigma" and not (numeric and float(value) >= 0):
            raise TransFragInputError(f"{name}.smooth_sigma={value!r}: must be a finite number >= 0")
        if key in ("min_hole_area", "min_speck_area", "min_fragment_area", "max_fragments") and not (
                numeric and float(value) == int(value) and int(value) >= 0):
            raise TransFragInputError(f"{name}.{key}={value!r}: must be an integer >= 0")
