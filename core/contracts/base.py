"""Shared pieces of the I/O contracts: the error type, the metadata encoding and the field readers.

A contract's parameters travel in the ONNX file's ``metadata_props`` (string -> string): every value is
JSON-encoded except plain strings.  :data:`CONTRACT_KEY` names the contract and its version, e.g.
``"segmenter/1"``; it is what marks an export as carrying a complete contract.
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

CONTRACT_KEY = "io_contract"


class ContractError(ValueError):
    """A contract parameter is missing or malformed, or an input does not fit the contract (one line)."""


def encode_metadata(meta: Mapping[str, Any]) -> dict[str, str]:
    """``metadata_props`` entries: strings as they are, everything else as JSON."""
    return {str(k): v if isinstance(v, str) else json.dumps(v) for k, v in meta.items()}


def decode_metadata(props: Mapping[str, str]) -> dict[str, Any]:
    """The inverse of :func:`encode_metadata` (a value that is not JSON stays a string)."""
    out: dict[str, Any] = {}
    for k, v in props.items():
        try:
            out[k] = json.loads(v)
        except (json.JSONDecodeError, TypeError):
            out[k] = v
    return out


class Reader:
    """Typed reads of one metadata dict; every failure is a one-line ContractError naming the key."""

    def __init__(self, meta: Mapping[str, Any], where: str) -> None:
        self.meta, self.where = meta, where

    def fail(self, key: str, want: str) -> ContractError:
        return ContractError(f"{self.where}: metadata '{key}' must be {want}, got {self.meta.get(key)!r}")

    def has(self, key: str) -> bool:
        return self.meta.get(key) is not None

    def require(self, key: str, hint: str) -> Any:
        if not self.has(key):
            raise ContractError(f"{self.where}: metadata has no '{key}' ({hint})")
        return self.meta[key]

    def floats(self, key: str, n: int, positive: bool = False) -> tuple[float, ...]:
        v = self.meta.get(key)
        want = f"{n} finite{' positive' if positive else ''} numbers"
        if not isinstance(v, Sequence) or isinstance(v, str) or len(v) != n:
            raise self.fail(key, want)
        if not all(_is_number(x) and math.isfinite(x) and (x > 0 or not positive) for x in v):
            raise self.fail(key, want)
        return tuple(float(x) for x in v)

    def size_hw(self, key: str) -> tuple[int, int]:
        v = self.meta.get(key)
        if not isinstance(v, Sequence) or isinstance(v, str) or len(v) != 2 or \
                not all(_is_int(x) and x > 0 for x in v):
            raise self.fail(key, "[H, W] positive integers")
        return int(v[0]), int(v[1])

    def positive_int(self, key: str) -> int:
        v = self.meta.get(key)
        if not (_is_int(v) and v > 0):
            raise self.fail(key, "a positive integer")
        return int(v)

    def number(self, key: str, lo: float, hi: float, lo_open: bool = False) -> float:
        v = self.meta.get(key)
        ok = _is_number(v) and math.isfinite(v) and (lo < v if lo_open else lo <= v) and v <= hi
        if not ok:
            raise self.fail(key, f"a number in {'(' if lo_open else '['}{lo}, {hi}]")
        return float(v)

    def flag(self, key: str) -> bool:
        v = self.meta.get(key)
        if not isinstance(v, bool):
            raise self.fail(key, "true or false")
        return v

    def choice(self, key: str, allowed: Sequence[str]) -> str:
        v = self.meta.get(key)
        if v not in allowed:
            raise self.fail(key, f"one of {list(allowed)}")
        return str(v)

    def strings(self, key: str, min_len: int = 1) -> tuple[str, ...]:
        v = self.meta.get(key)
        if not isinstance(v, Sequence) or isinstance(v, str) or len(v) < min_len or \
                not all(isinstance(x, str) and x for x in v):
            raise self.fail(key, f"a list of at least {min_len} non-empty strings")
        return tuple(v)

    def text(self, key: str) -> str:
        v = self.meta.get(key)
        if not isinstance(v, str) or not v:
            raise self.fail(key, "a non-empty string")
        return v


def check_contract_kind(meta: Mapping[str, Any], kind: str, version: int, where: str) -> bool:
    """True when ``meta`` carries the ``kind`` contract, False when it carries none (an older export).

    A different contract (a classifier given as the segmenter) or a newer version is an error: reading it
    with this contract's defaults would feed the network wrongly without a word.
    """
    tag = meta.get(CONTRACT_KEY)
    if tag is None:
        return False
    want = f"{kind}/{version}"
    if tag != want:
        raise ContractError(f"{where}: metadata {CONTRACT_KEY}={tag!r}, expected {want!r} (a different model or "
                            "a newer export)")
    return True


def check_image(img: Any, name: str, channels: int = 3) -> Any:
    """An (H, W, channels) uint8 array, or a one-line ContractError naming ``name``."""
    import numpy as np

    if not isinstance(img, np.ndarray):
        raise ContractError(f"{name}: expected a numpy uint8 (H, W, {channels}) array, got {type(img).__name__}")
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != channels:
        raise ContractError(f"{name}: expected uint8 (H, W, {channels}), got {img.dtype} {img.shape}")
    return img


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _is_int(x: Any) -> bool:
    return _is_number(x) and float(x) == int(x)
