"""One-line, field-naming validation errors shared by the config dataclasses.

Every config in reassembly/ validates in ``__post_init__`` so a bad value fails where it is set,
with a message of the form ``"<Class>.<field>: <reason>, got <value>"``.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np


def fail(owner: object, name: str, reason: str, value: Any) -> None:
    raise ValueError(f"{type(owner).__name__}.{name}: {reason}, got {value!r}")


def positive(owner: object, *names: str) -> None:
    for name in names:
        value = getattr(owner, name)
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            fail(owner, name, "must be a finite number > 0", value)


def non_negative(owner: object, *names: str) -> None:
    for name in names:
        value = getattr(owner, name)
        if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
            fail(owner, name, "must be a finite number >= 0", value)


def unit_interval(owner: object, *names: str) -> None:
    for name in names:
        value = getattr(owner, name)
        if not (isinstance(value, int | float) and 0.0 <= value <= 1.0):
            fail(owner, name, "must lie in [0, 1]", value)


def positive_int(owner: object, *names: str) -> None:
    for name in names:
        value = getattr(owner, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            fail(owner, name, "must be an integer >= 1", value)


def weights_sum_to_one(owner: object, *names: str, tol: float = 1e-6) -> None:
    """Weights must be >= 0 and sum to 1; the error names the last field so the user sees the set."""
    unit_interval(owner, *names)
    total = sum(float(getattr(owner, n)) for n in names)
    if abs(total - 1.0) > tol:
        fail(owner, names[-1], f"weights {' + '.join(names)} must sum to 1 (sum is {total:.6g})",
             getattr(owner, names[-1]))


def one_of(owner: object, name: str, allowed: tuple[str, ...]) -> None:
    value = getattr(owner, name)
    if value not in allowed:
        fail(owner, name, f"must be one of {allowed}", value)


# --- plain values and arrays (functions and records whose inputs are not config fields) ---------

def finite_positive(name: str, value: Any) -> float:
    """``value`` as a float, or ``ValueError("<name>: must be a finite number > 0, got ...")``.

    Booleans and strings are refused: ``True`` as a scale or ``"0.25"`` from a JSON file is a bug upstream.
    """
    ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool | np.bool_)
    if not (ok and math.isfinite(float(value)) and float(value) > 0):
        raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")
    return float(value)


def mask_2d(name: str, mask: Any) -> np.ndarray:
    """A binary (H, W) mask (bool, integer or finite float; > 0 is foreground) with foreground pixels."""
    if not isinstance(mask, np.ndarray):
        raise ValueError(f"{name}: expected a numpy (H, W) array, got {type(mask).__name__}")
    if mask.ndim != 2:
        raise ValueError(f"{name}: expected (H, W), got shape {mask.shape}")
    if not (mask.dtype == bool or np.issubdtype(mask.dtype, np.integer) or np.issubdtype(mask.dtype, np.floating)):
        raise ValueError(f"{name}: expected a bool, integer or float array, got dtype {mask.dtype}")
    if np.issubdtype(mask.dtype, np.floating) and not np.isfinite(mask).all():
        raise ValueError(f"{name}: holds NaN or infinite values")
    if not (mask > 0).any():
        raise ValueError(f"{name}: is empty (no pixel > 0)")
    return mask


def points_2d(name: str, points: Any, min_points: int = 3) -> np.ndarray:
    """An (N, 2) float array of finite coordinates with N >= ``min_points``."""
    try:
        pts = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected an (N, 2) array of numbers, got {type(points).__name__}") from None
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"{name}: expected shape (N, 2), got {pts.shape}")
    if len(pts) < min_points:
        raise ValueError(f"{name}: needs at least {min_points} points, got {len(pts)}")
    if not np.isfinite(pts).all():
        raise ValueError(f"{name}: holds NaN or infinite coordinates")
    return pts
