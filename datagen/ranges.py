"""Parameter ranges written ``[min, max]`` in config, validated once and sampled with an explicit rng."""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np


class ConfigError(ValueError):
    """A configuration value is wrong; the message is one line naming the field."""


def get_path(cfg: Mapping[str, Any], path: str) -> Any:
    """``cfg["a"]["b"]`` for ``path="a.b"``, or a ConfigError naming the missing field."""
    node: Any = cfg
    for key in path.split("."):
        if not isinstance(node, Mapping) or key not in node:
            raise ConfigError(f"{path}: missing from the config")
        node = node[key]
    return node


def as_range(path: str, value: Any, *, integer: bool = False, low: float | None = None,
             high: float | None = None) -> tuple[float, float]:
    """Check that ``value`` is ``[min, max]`` (or a scalar, meaning a fixed value) and return it."""
    if isinstance(value, int | float) and not isinstance(value, bool):
        lo = hi = value
    elif isinstance(value, Sequence) and not isinstance(value, str) and len(value) == 2:
        lo, hi = value
    else:
        raise ConfigError(f"{path}: expected [min, max], got {value!r}")
    for v in (lo, hi):
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(f"{path}: range bounds must be numbers, got {value!r}")
        if not math.isfinite(v):  # NaN compares False with every bound, so it would pass them all
            raise ConfigError(f"{path}: range bounds must be finite numbers, got {value!r}")
        if integer and float(v) != int(v):
            raise ConfigError(f"{path}: range bounds must be integers, got {value!r}")
    if lo > hi:
        raise ConfigError(f"{path}: min {lo} > max {hi}")
    if low is not None and lo < low:
        raise ConfigError(f"{path}: min {lo} is below the allowed {low}")
    if high is not None and hi > high:
        raise ConfigError(f"{path}: max {hi} is above the allowed {high}")
    return (int(lo), int(hi)) if integer else (float(lo), float(hi))


def uniform(rng: np.random.Generator, bounds: Sequence[float]) -> float:
    lo, hi = bounds
    return float(lo) if lo == hi else float(rng.uniform(lo, hi))


def integer(rng: np.random.Generator, bounds: Sequence[int]) -> int:
    lo, hi = bounds
    return int(rng.integers(int(lo), int(hi) + 1))


def weighted_choice(rng: np.random.Generator, weights: Mapping[str, float]) -> str:
    names = sorted(weights)
    w = np.array([float(weights[n]) for n in names])
    return names[int(rng.choice(len(names), p=w / w.sum()))]


def check_weights(path: str, weights: Any, known: Sequence[str] | None = None) -> dict[str, float]:
    """Validate a ``{name: weight}`` mapping: non-negative, at least one positive, names known."""
    if not isinstance(weights, Mapping) or not weights:
        raise ConfigError(f"{path}: expected a non-empty mapping of name: weight, got {weights!r}")
    out: dict[str, float] = {}
    for name, w in weights.items():
        if known is not None and name not in known:
            raise ConfigError(f"{path}: unknown name {name!r} (known: {', '.join(known)})")
        if isinstance(w, bool) or not isinstance(w, int | float) or not math.isfinite(w) or w < 0:
            raise ConfigError(f"{path}.{name}: weight must be a number >= 0, got {w!r}")
        out[str(name)] = float(w)
    if sum(out.values()) <= 0:
        raise ConfigError(f"{path}: at least one weight must be > 0")
    return out


def image_seed(global_seed: int, index: int, attempt: int = 0) -> int:
    """Seed of one image, derived from the global seed and the image index only.

    Shards and resumed runs therefore render exactly the same image for the same index. ``attempt``
    counts deterministic retries of a scene that could not be built (e.g. nothing fitted on the table).
    """
    seq = np.random.SeedSequence([int(global_seed), int(index), int(attempt)])
    return int(seq.generate_state(1, dtype=np.uint64)[0] & np.uint64(2**63 - 1))
