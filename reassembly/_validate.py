"""Field-naming validation for reassembly's config dataclasses, on top of :mod:`core.validate`.

Every config in reassembly/ validates in ``__post_init__`` so a bad value fails where it is set,
with a message of the form ``"<Class>.<field>: <reason>, got <value>"``. The rules (what is a finite
positive number, an integer, a value in [0, 1]) are core's; reassembly keeps its ``must be ...``
wording, which its users and tests already read.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from core import validate as core
from core.validate import finite_positive, mask_2d, points_2d

__all__ = ["fail", "finite_positive", "mask_2d", "non_negative", "one_of", "points_2d", "positive",
           "positive_int", "unit_interval", "weights_sum_to_one"]


def _field(owner: object, name: str) -> str:
    return f"{type(owner).__name__}.{name}"


def fail(owner: object, name: str, reason: str, value: Any) -> None:
    core.reject(_field(owner, name), reason, value, error=ValueError)


def positive(owner: object, *names: str) -> None:
    for name in names:
        core.number(_field(owner, name), getattr(owner, name), low=0, low_open=True,
                    reason="must be a finite number > 0", error=ValueError)


def non_negative(owner: object, *names: str) -> None:
    for name in names:
        core.number(_field(owner, name), getattr(owner, name), low=0, reason="must be a finite number >= 0",
                    error=ValueError)


def unit_interval(owner: object, *names: str) -> None:
    for name in names:
        core.unit_interval(_field(owner, name), getattr(owner, name), reason="must lie in [0, 1]", error=ValueError)


def positive_int(owner: object, *names: str) -> None:
    for name in names:
        core.number(_field(owner, name), getattr(owner, name), low=1, integer=True,
                    reason="must be an integer >= 1", error=ValueError)


def weights_sum_to_one(owner: object, *names: str, tol: float = 1e-6) -> None:
    """Weights must be >= 0 and sum to 1; the error names the last field so the user sees the set."""
    unit_interval(owner, *names)
    total = sum(float(getattr(owner, n)) for n in names)
    if abs(total - 1.0) > tol:
        fail(owner, names[-1], f"weights {' + '.join(names)} must sum to 1 (sum is {total:.6g})",
             getattr(owner, names[-1]))


def one_of(owner: object, name: str, allowed: tuple[str, ...]) -> None:
    core.one_of(_field(owner, name), getattr(owner, name), allowed, reason=f"must be one of {allowed}",
                error=ValueError)


def outline_with_flags(where: str, contour: Any, flags: Any, min_points: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """A closed outline (N >= ``min_points``, 2) and one bool flag per point, or a one-line ValueError
    naming ``where.contour_mm`` / ``where.broken``."""
    pts = np.asarray(contour, dtype=np.float64)
    marks = np.asarray(flags, dtype=bool)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < min_points:
        raise ValueError(f"{where}.contour_mm: expected (N >= {min_points}, 2), got {pts.shape}")
    if marks.shape != (len(pts),):
        raise ValueError(f"{where}.broken: shape {marks.shape} != ({len(pts)},)")
    return pts, marks
