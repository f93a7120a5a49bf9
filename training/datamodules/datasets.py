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

from training.errors import TransFragInputError

IMAGE_EXTS = (".png", ".jpg", ".jpeg")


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
    root = Path(root).expanduser()
    if not root.is_dir():
        raise TransFragInputError(f"data.root={root}: directory does not exist")
    if layout == "auto":
        layout = detect_layout(root)
    if layout == "ours":
        samples = _discover_ours(root)
    elif layout == "transfrag27k":
        samples = _discover_27k(root)
    else:
        raise TransFragInputError(f"data.layout={layout!r} must be auto, ours or transfrag27k")
    if not samples:
        raise TransFragInputError(f"data.root={root}: no complete samples found (layout {layout})")
    return samples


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
        for img in sorted(p for p in rgb.iterdir() if p.suffix.lower() in IMAGE_EXTS):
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
        p = Path(split_file)
        if not p.is_file():
            raise TransFragInputError(f"data.split_file={p}: no such file")
        spec = json.loads(p.read_text())
        by_stem = {s.stem: s for s in samples}
        out = {}
        for name in ("train", "val", "test"):
            missing = [st for st in spec.get(name, []) if st not in by_stem]
            if missing:
                raise TransFragInputError(f"{p}: {name} lists unknown stem {missing[0]!r}")
            out[name] = [by_stem[st] for st in spec.get(name, [])]
        return out
    if abs(sum(fractions) - 1.0) > 1e-6:
        raise TransFragInputError(f"data.split={list(fractions)} must sum to 1")
    order = np.random.default_rng(seed).permutation(len(samples))
    n_val = int(round(fractions[1] * len(samples)))
    n_test = int(round(fractions[2] * len(samples)))
    if len(samples) >= 3:  # tiny datasets still get at least one val sample
        n_val = max(n_val, 1)
    val = [samples[i] for i in order[:n_val]]
    test = [samples[i] for i in order[n_val : n_val + n_test]]
    train = [samples[i] for i in order[n_val + n_test :]]
    return {"train": train, "val": val, "test": test}
