"""Sample discovery and loading for both dataset layouts. No torch here (pure numpy / cv2 / json).

(a) ours (``make dataset``): <root>/images/<stem>.png, <root>/masks/<stem>.png (0/255),
    <root>/meta/<stem>.json; a sample exists only once its meta file was written.
(b) TransFrag27K (authors' release): <dir>/rgb/<stem>.png with <dir>/anno_mask/<stem>.npy, possibly
    several such <dir>s below the root (one per scene/category).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from training.datamodules.discovery import (
    SPLITS,
    check_fractions,
    cut_permuted,
    discover_layout,
    image_files,
    read_split_file,
    val_test_counts,
)
from training.errors import TransFragInputError


@dataclass(frozen=True)
class Sample:
    image: Path
    mask: Path
    meta: dict[str, Any] = field(default_factory=dict, compare=False, hash=False)

    @property
    def stem(self) -> str:
        return self.image.stem


def detect_layout(root: Path) -> str:
    if (root / "images").is_dir() and (root / "masks").is_dir():
        return "ours"
    if (root / "rgb").is_dir() or any(root.rglob("anno_mask")):
        return "transfrag27k"
    raise TransFragInputError(
        f"data.root={root}: neither images/+masks/ (ours) nor rgb/+anno_mask/ (TransFrag27K) found"
    )


def discover(root: str | Path, layout: str = "auto") -> list[Sample]:
    """All complete samples under ``root``, sorted by stem for a reproducible order."""
    return discover_layout(root, layout, detect_layout, {"ours": _discover_ours, "transfrag27k": _discover_27k},
                           "samples")


def _discover_ours(root: Path) -> list[Sample]:
    out = []
    meta_dir = root / "meta"
    for meta_path in sorted(meta_dir.glob("*.json")) if meta_dir.is_dir() else []:
        stem = meta_path.stem
        img, msk = root / "images" / f"{stem}.png", root / "masks" / f"{stem}.png"
        if not (img.is_file() and msk.is_file()):
            continue  # meta written but files missing: treat as incomplete
        try:
            meta = json.loads(meta_path.read_text())
        except json.JSONDecodeError as e:
            raise TransFragInputError(f"{meta_path}: invalid JSON ({e.msg} at line {e.lineno})") from None
        out.append(Sample(img, msk, meta))
    return out


def _discover_27k(root: Path) -> list[Sample]:
    out = []
    rgb_dirs = [root / "rgb"] if (root / "rgb").is_dir() else sorted(p for p in root.rglob("rgb") if p.is_dir())
    for rgb in rgb_dirs:
        ann = rgb.parent / "anno_mask"
        if not ann.is_dir():
            raise TransFragInputError(f"{rgb}: sibling anno_mask/ directory is missing")
        for img in image_files(rgb):
            msk = ann / f"{img.stem}.npy"
            if msk.is_file():
                out.append(Sample(img, msk, {"source": str(rgb.parent.relative_to(root))}))
    return out


def read_image(path: Path) -> np.ndarray:
    """RGB uint8 (H, W, 3)."""
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise TransFragInputError(f"{path}: cannot be read as an image")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def read_mask(path: Path, expected_hw: tuple[int, int] | None = None) -> np.ndarray:
    """Boolean (H, W) mask from a PNG (0/255 or 0/1) or a .npy (bool, 0/1 or 0/255)."""
    if path.suffix == ".npy":
        try:
            m = np.load(path, allow_pickle=False)
        except ValueError as e:
            raise TransFragInputError(f"{path}: not a plain numpy array ({e})") from None
        if m.ndim == 3 and m.shape[-1] == 1:
            m = m[..., 0]
    else:
        m = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if m is None:
            raise TransFragInputError(f"{path}: cannot be read as a mask image")
        if m.ndim == 3:
            m = m[..., 0]
    if m.ndim != 2:
        raise TransFragInputError(f"{path}: mask must be 2-D (H, W), got shape {tuple(m.shape)}")
    if expected_hw is not None and tuple(m.shape) != tuple(expected_hw):
        raise TransFragInputError(
            f"{path}: mask shape {tuple(m.shape)} does not match its image {tuple(expected_hw)}"
        )
    vals = np.unique(m)
    if not (set(vals.tolist()) <= {0, 1} or set(vals.tolist()) <= {0, 255}):
        raise TransFragInputError(f"{path}: mask is not binary (values {vals[:6].tolist()}...)")
    return m > 0


def load_sample(s: Sample) -> tuple[np.ndarray, np.ndarray]:
    img = read_image(s.image)
    return img, read_mask(s.mask, img.shape[:2])


def split_samples(
    samples: list[Sample],
    fractions: tuple[float, float, float] = (0.8, 0.1, 0.1),
    seed: int = 0,
    split_file: str | Path | None = None,
) -> dict[str, list[Sample]]:
    """Train/val/test split, either from a JSON split file ``{"train": [stems], ...}`` or a seeded
    permutation of the sorted stems (so the same seed gives the same split on every machine)."""
    if split_file:
        ids = read_split_file(split_file, {s.stem for s in samples}, "stem")
        by_stem = {s.stem: s for s in samples}
        return {name: [by_stem[st] for st in ids[name]] for name in SPLITS}
    check_fractions(fractions)
    n_val, n_test = val_test_counts(len(samples), fractions, test_at_least_one=False)
    parts = cut_permuted(samples, np.random.default_rng(seed), {"val": n_val, "test": n_test}, rest="train")
    return {name: parts[name] for name in SPLITS}
