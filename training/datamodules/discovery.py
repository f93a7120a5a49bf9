"""Dataset discovery, layout detection and seeded splits: the parts the three data modules share.

Segmentation (``datasets``), the contact U-Net (``tactile``) and the material classifier (``material``)
each read their own layouts and split their own unit (an image, a fragment's frames, a fragment or an
object), but they find a root, pick a layout, read a split file and cut a seeded permutation the same
way. That way lives here once, so a fix or a stricter check reaches all three. No torch here.

Splits are reproducible across machines: a permutation drawn from ``numpy.random.default_rng(seed)``
over keys in a fixed order, cut into consecutive runs.
"""
from __future__ import annotations

import json
from collections.abc import Callable, Collection, Mapping, Sequence
from pathlib import Path
from typing import TypeVar

import numpy as np

from training.errors import TransFragInputError

IMAGE_EXTS = (".png", ".jpg", ".jpeg")
SPLITS = ("train", "val", "test")

T = TypeVar("T")
K = TypeVar("K")


# --------------------------------------------------------------------------- discovery


def image_files(folder: Path, skip_hidden: bool = False) -> list[Path]:
    """Image files directly in ``folder`` (by extension, any case), sorted; [] if it is not a folder."""
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_EXTS
                  and not (skip_hidden and p.name.startswith(".")))


def existing_root(root: str | Path) -> Path:
    """``data.root`` with ``~`` expanded; one line if it is not a directory."""
    path = Path(root).expanduser()
    if not path.is_dir():
        raise TransFragInputError(f"data.root={path}: directory does not exist")
    return path


def discover_layout(
    root: str | Path,
    layout: str,
    detect: Callable[[Path], str],
    finders: Mapping[str, Callable[[Path], list[T]]],
    what: str | None = None,
) -> list[T]:
    """The items of ``root`` read by the finder of ``layout`` (``auto``: the one ``detect`` names).

    ``what`` names the items for the error when a finder returns none (``None``: the finders raise
    their own)."""
    path = existing_root(root)
    if layout == "auto":
        layout = detect(path)
    finder = finders.get(layout)
    if finder is None:
        names = list(finders)
        choices = ", ".join(names[:-1]) + f" or {names[-1]}"
        raise TransFragInputError(f"data.layout={layout!r} must be auto, {choices}")
    items = finder(path)
    if not items and what is not None:
        raise TransFragInputError(f"data.root={path}: no complete {what} found (layout {layout})")
    return items


# --------------------------------------------------------------------------- splits


def read_split_file(split_file: str | Path, known: Collection[str], what: str) -> dict[str, list[str]]:
    """The ids listed per split in a JSON ``{"train": [ids], "val": [...], "test": [...]}``.

    Every id must be in ``known`` and in one split only (``what`` names the ids in the errors); a
    missing split is empty."""
    path = Path(split_file).expanduser()
    if not path.is_file():
        raise TransFragInputError(f"data.split_file={path}: no such file")
    try:
        spec = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise TransFragInputError(f"data.split_file={path}: cannot read JSON ({e})") from None
    if not isinstance(spec, dict):
        raise TransFragInputError(f"data.split_file={path}: must be a JSON object {{\"train\": [...], ...}}")
    seen: set[str] = set()
    out: dict[str, list[str]] = {}
    for name in SPLITS:
        ids = [str(i) for i in spec.get(name, [])]
        unknown = [i for i in ids if i not in known]
        if unknown:
            raise TransFragInputError(f"data.split_file={path}: {name} lists unknown {what} {unknown[0]!r}")
        twice = seen.intersection(ids)
        if twice:
            raise TransFragInputError(f"data.split_file={path}: {what}s in two splits: {sorted(twice)[:3]}")
        seen.update(ids)
        out[name] = ids
    return out


def check_fractions(fractions: Sequence[float]) -> tuple[float, float, float]:
    """``data.split``: three fractions >= 0 summing to 1."""
    if len(fractions) != 3 or min(fractions) < 0 or abs(sum(fractions) - 1.0) > 1e-6:
        raise TransFragInputError(f"data.split={list(fractions)} must be three non-negative fractions summing to 1")
    return float(fractions[0]), float(fractions[1]), float(fractions[2])


def val_test_counts(n: int, fractions: Sequence[float], test_at_least_one: bool) -> tuple[int, int]:
    """(n_val, n_test) of ``n`` keys by rounding; from 3 keys on, val gets at least one (and test too,
    when ``test_at_least_one`` and its fraction is > 0), so a tiny dataset still validates."""
    n_val, n_test = int(round(fractions[1] * n)), int(round(fractions[2] * n))
    if n >= 3:
        n_val = max(n_val, 1)
        if test_at_least_one:
            n_test = max(n_test, 1) if fractions[2] > 0 else 0
    return n_val, n_test


def cut_permuted(keys: Sequence[K], rng: np.random.Generator, counts: Mapping[str, int], rest: str
                 ) -> dict[str, list[K]]:
    """``keys`` in the order of one ``rng.permutation``, cut into consecutive runs of ``counts`` (in
    their order); ``rest`` takes what is left."""
    order = [keys[i] for i in rng.permutation(len(keys))]
    out: dict[str, list[K]] = {}
    start = 0
    for name, k in counts.items():
        out[name] = order[start:start + k]
        start += k
    out[rest] = order[start:]
    return out
