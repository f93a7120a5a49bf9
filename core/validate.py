"""The one set of value checks every layer validates its configs and inputs with.

Each check raises a ``ValueError`` subclass with one line that starts with the field at fault:
``"<field>: <reason>, got <value!r>"``. The layers keep their own exception classes (datagen's
``ConfigError``, hardware's ``RigConfigError``, ...): pass one as ``error=``. A layer whose users already
read a different phrasing of the same rule (``must be ...`` rather than ``expected ...``) passes its own
``reason=``; the rule itself (what passes) stays here, so two layers cannot drift apart on what a
"positive integer" is. Checks return the value normalised (``int``/``float``/``Path``/tuple) so a
caller can write ``n = validate.number("workers", cfg["workers"], low=1, integer=True)``.

Booleans are never numbers here: ``True`` as a scale or a count is a bug upstream (YAML ``yes``), and
``"0.25"`` (a string from JSON) is refused as well.
"""
from __future__ import annotations

import math
import os
from collections.abc import Collection, Mapping, Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

__all__ = [
    "ValidationError", "boolean", "finite_positive", "is_integer", "is_real", "mask_2d", "min_max", "number",
    "of_type", "one_of", "points_2d", "reject", "unit_interval", "vector", "weights", "writable_dir",
]

Error = type[ValueError]


class ValidationError(ValueError):
    """A value is wrong; the message is one line naming the field. The default ``error=`` of every check."""


_NO_VALUE = object()


def reject(field: str, reason: str, value: Any = _NO_VALUE, *, error: Error = ValidationError) -> NoReturn:
    """Raise ``error("<field>: <reason>, got <value!r>")`` (without the ``got`` part when no value is given)."""
    got = "" if value is _NO_VALUE else f", got {value!r}"
    raise error(f"{field}: {reason}{got}")


def is_real(value: Any) -> bool:
    """A real number (Python or numpy), not a bool and not a string."""
    return (isinstance(value, int | float | np.integer | np.floating)
            and not isinstance(value, bool | np.bool_))


def is_integer(value: Any) -> bool:
    """An integer (Python or numpy), not a bool; ``2.0`` is not an integer."""
    return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)


def _bound_text(integer: bool, low: float | None, high: float | None, low_open: bool) -> str:
    kind = "an integer" if integer else "a number"
    if low is not None and high is not None:
        return f"{kind} in {'(' if low_open else '['}{low}, {high}]"
    if low is not None:
        return f"{kind} {'>' if low_open else '>='} {low}"
    if high is not None:
        return f"{kind} <= {high}"
    return kind if integer else "a finite number"


def number(field: str, value: Any, *, low: float | None = None, high: float | None = None,
           low_open: bool = False, integer: bool = False, optional: bool = False, reason: str | None = None,
           error: Error = ValidationError) -> Any:
    """A finite number (an integer with ``integer=True``) within ``low``/``high``; returns int or float.

    ``low_open``: the value must be strictly above ``low``. ``optional``: None passes (and is returned).
    The default reason reads ``expected an integer >= 1`` (`` or null`` when optional).
    """
    if value is None and optional:
        return None
    ok = is_integer(value) if integer else is_real(value)
    # isfinite: NaN fails no comparison, and inf would reach JSON writers that refuse it.
    ok = ok and math.isfinite(value) and (low is None or (value > low if low_open else value >= low))
    ok = ok and (high is None or value <= high)
    if not ok:
        text = reason if reason is not None else (
            f"expected {_bound_text(integer, low, high, low_open)}{' or null' if optional else ''}")
        reject(field, text, value, error=error)
    return int(value) if integer else float(value)


def finite_positive(field: str, value: Any, *, error: Error = ValidationError) -> float:
    """``value`` as a float, or ``error("<field>: must be a finite number > 0, got ...")``."""
    return number(field, value, low=0, low_open=True, reason="must be a finite number > 0", error=error)


def unit_interval(field: str, value: Any, *, reason: str = "expected a probability in [0, 1]",
                  error: Error = ValidationError) -> float:
    """A number in [0, 1] (a probability, a fraction, a weight)."""
    if not (is_real(value) and 0 <= value <= 1):  # NaN fails 0 <= value
        reject(field, reason, value, error=error)
    return float(value)


def boolean(field: str, value: Any, *, error: Error = ValidationError) -> bool:
    """``True`` or ``False`` exactly (YAML's ``yes``/``1`` are refused: they are usually typos)."""
    if not isinstance(value, bool):
        reject(field, "expected true or false", value, error=error)
    return value


def one_of(field: str, value: Any, allowed: Collection[Any], *, reason: str | None = None,
           error: Error = ValidationError) -> Any:
    """``value`` if it is one of ``allowed``; the default reason lists them: ``expected one of a, b``."""
    try:
        ok = value in allowed
    except TypeError:  # an unhashable value (a list from YAML) against a set
        ok = False
    if not ok:
        reject(field, reason if reason is not None else f"expected one of {', '.join(map(str, allowed))}",
               value, error=error)
    return value


def of_type(field: str, value: Any, typ: type | tuple[type, ...], *, error: Error = ValidationError) -> Any:
    """``value`` if it is a ``typ`` (an int is accepted as a float; a bool is never an int or float)."""
    types = typ if isinstance(typ, tuple) else (typ,)
    if float in types and is_integer(value):
        return float(value)
    if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
        reject(field, f"expected {'/'.join(t.__name__ for t in types)}", value, error=error)
    return value


def vector(field: str, value: Any, n: int, *, error: Error = ValidationError) -> tuple[float, ...]:
    """``n`` finite numbers (a list, tuple or array, any shape with ``n`` elements) as a tuple of floats."""
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        reject(field, f"expected {n} numbers", value, error=error)
    if arr.size != n or not np.isfinite(arr).all():
        reject(field, f"expected {n} finite numbers", list(value) if isinstance(value, Sequence) else value,
               error=error)
    return tuple(float(x) for x in arr)


def min_max(field: str, value: Any, *, integer: bool = False, low: float | None = None,
            high: float | None = None, error: Error = ValidationError) -> tuple[Any, Any]:
    """A ``[min, max]`` pair (or one number, meaning a fixed value) with min <= max, within ``low``/``high``."""
    if is_real(value):
        lo = hi = value
    elif isinstance(value, Sequence) and not isinstance(value, str) and len(value) == 2:
        lo, hi = value
    else:
        reject(field, "expected [min, max]", value, error=error)
    for v in (lo, hi):
        if not is_real(v):
            reject(field, "range bounds must be numbers", value, error=error)
        if not math.isfinite(v):  # NaN compares False with every bound, so it would pass them all
            reject(field, "range bounds must be finite numbers", value, error=error)
        if integer and float(v) != int(v):
            reject(field, "range bounds must be integers", value, error=error)
    if lo > hi:
        reject(field, f"min {lo} > max {hi}", error=error)
    if low is not None and lo < low:
        reject(field, f"min {lo} is below the allowed {low}", error=error)
    if high is not None and hi > high:
        reject(field, f"max {hi} is above the allowed {high}", error=error)
    return (int(lo), int(hi)) if integer else (float(lo), float(hi))


def weights(field: str, value: Any, known: Collection[str] | None = None, *,
            error: Error = ValidationError) -> dict[str, float]:
    """A ``{name: weight}`` mapping: names known, weights finite and >= 0, at least one > 0."""
    if not isinstance(value, Mapping) or not value:
        reject(field, "expected a non-empty mapping of name: weight", value, error=error)
    out: dict[str, float] = {}
    for name, w in value.items():
        if known is not None and name not in known:
            reject(field, f"unknown name {name!r} (known: {', '.join(known)})", error=error)
        if not (is_real(w) and math.isfinite(w) and w >= 0):
            reject(f"{field}.{name}", "weight must be a number >= 0", w, error=error)
        out[str(name)] = float(w)
    if sum(out.values()) <= 0:
        reject(field, "at least one weight must be > 0", error=error)
    return out


def writable_dir(field: str, value: Any, *, error: Error = ValidationError) -> Path:
    """``value`` as an absolute Path if a directory can be made or written there.

    Checked before anything is created, so a path through a regular file, a dangling link or into a
    read-only directory fails in the first second with one line instead of a traceback later.
    """
    if not isinstance(value, str | os.PathLike) or not str(value).strip():
        reject(field, "expected a directory path", value, error=error)
    path = Path(value).absolute()
    for existing in [path, *path.parents]:
        if existing.exists():
            break
        if existing.is_symlink():
            reject(field, f"{existing} is a dangling symbolic link", error=error)
    if not existing.is_dir():
        reject(field, f"{existing} is not a directory" + ("" if existing == path else f" (in {value})"),
               error=error)
    if not os.access(existing, os.W_OK | os.X_OK):
        reject(field, f"directory {existing} is not writable", error=error)
    return path


# --- arrays ---------------------------------------------------------------------------------------

def mask_2d(field: str, mask: Any, *, error: Error = ValidationError) -> np.ndarray:
    """A binary (H, W) mask (bool, integer or finite float; > 0 is foreground) with foreground pixels."""
    if not isinstance(mask, np.ndarray):
        reject(field, f"expected a numpy (H, W) array, got {type(mask).__name__}", error=error)
    if mask.ndim != 2:
        reject(field, f"expected (H, W), got shape {mask.shape}", error=error)
    if not (mask.dtype == bool or np.issubdtype(mask.dtype, np.integer) or np.issubdtype(mask.dtype, np.floating)):
        reject(field, f"expected a bool, integer or float array, got dtype {mask.dtype}", error=error)
    if np.issubdtype(mask.dtype, np.floating) and not np.isfinite(mask).all():
        reject(field, "holds NaN or infinite values", error=error)
    if not (mask > 0).any():
        reject(field, "is empty (no pixel > 0)", error=error)
    return mask


def points_2d(field: str, points: Any, min_points: int = 3, *, error: Error = ValidationError) -> np.ndarray:
    """An (N, 2) float array of finite coordinates with N >= ``min_points``."""
    try:
        pts = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        reject(field, f"expected an (N, 2) array of numbers, got {type(points).__name__}", error=error)
    if pts.ndim != 2 or pts.shape[1] != 2:
        reject(field, f"expected shape (N, 2), got {pts.shape}", error=error)
    if len(pts) < min_points:
        reject(field, f"needs at least {min_points} points, got {len(pts)}", error=error)
    if not np.isfinite(pts).all():
        reject(field, "holds NaN or infinite coordinates", error=error)
    return pts
