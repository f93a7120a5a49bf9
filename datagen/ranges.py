"""Parameter ranges written ``[min, max]`` in config, validated once and sampled with an explicit rng."""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from core import validate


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
    return validate.min_max(path, value, integer=integer, low=low, high=high, error=ConfigError)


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
    return validate.weights(path, weights, known, error=ConfigError)


def image_seed(global_seed: int, index: int, attempt: int = 0) -> int:
    """Seed of one image, derived from the global seed and the image index only.

    Shards and resumed runs therefore render exactly the same image for the same index. ``attempt``
    counts deterministic retries of a scene that could not be built (e.g. nothing fitted on the table).
    """
    seq = np.random.SeedSequence([int(global_seed), int(index), int(attempt)])
    return int(seq.generate_state(1, dtype=np.uint64)[0] & np.uint64(2**63 - 1))
