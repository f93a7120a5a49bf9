"""One-line, field-naming validation errors shared by the config dataclasses.

Every config in reassembly/ validates in ``__post_init__`` so a bad value fails where it is set,
with a message of the form ``"<Class>.<field>: <reason>, got <value>"``.
"""
from __future__ import annotations

import math
from typing import Any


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
