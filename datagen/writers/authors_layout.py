"""The layout of the authors' TransFrag27K release: ``rgb/<stem>.png`` + ``anno_mask/<stem>.npy``.

``anno_mask`` holds the binary union mask of all fragments, (H, W) uint8 with values 0/1. Reading
also accepts bool and 0/255 masks, since such files circulate too.
"""
from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from datagen.writers.atomic import atomic_link_or_copy, atomic_save_npy
from datagen.writers.layout import DatasetFileError, sample_paths
from datagen.writers.readers import read_gray_png, read_npy, read_png
from datagen.writers.sample import list_complete_stems

RGB_DIR = "rgb"
ANNO_MASK_DIR = "anno_mask"
_RGB_EXTS = (".png", ".jpg", ".jpeg")


def export_authors_layout(root: str | Path, out_dir: str | Path) -> Path:
    """Export every complete sample of ``root`` to the authors' layout under ``out_dir``; returns it.

    RGB PNGs are hard-linked when possible (same bytes), masks are re-encoded as 0/1 uint8 .npy.
    """
    root, out_dir = Path(root), Path(out_dir)
    stems = list_complete_stems(root)
    if not stems:
        raise ValueError(f"export_authors_layout: no complete samples under {root}")
    for stem in stems:
        paths = sample_paths(root, stem)
        mask = read_gray_png(paths.mask, np.uint8, "mask")
        atomic_link_or_copy(paths.image, out_dir / RGB_DIR / f"{stem}.png")
        atomic_save_npy(out_dir / ANNO_MASK_DIR / f"{stem}.npy", (mask > 0).astype(np.uint8))
    return out_dir


def _normalise_mask(mask: np.ndarray, path: Path) -> np.ndarray:
    if mask.ndim == 3 and mask.shape[2] == 1:
        mask = mask[:, :, 0]
    if mask.ndim != 2:
        raise DatasetFileError(f"{path}: mask must be (H, W), got shape {mask.shape}")
    if mask.dtype == bool:
        return mask.astype(np.uint8)
    if not np.issubdtype(mask.dtype, np.integer):
        raise DatasetFileError(f"{path}: mask dtype {mask.dtype} is not bool or integer")
    values = set(np.unique(mask).tolist())
    if values <= {0, 1}:
        return mask.astype(np.uint8)
    if values <= {0, 255}:
        return (mask > 0).astype(np.uint8)
    raise DatasetFileError(f"{path}: mask values {sorted(values)[:6]} are neither 0/1 nor 0/255")


def read_authors_layout(directory: str | Path) -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
    """Yield (stem, rgb (H, W, 3) uint8 RGB, mask (H, W) uint8 0/1) in stem order.

    Pairing is checked up front, so a missing partner fails before anything is yielded.
    """
    directory = Path(directory)
    rgb_dir, mask_dir = directory / RGB_DIR, directory / ANNO_MASK_DIR
    for d in (rgb_dir, mask_dir):
        if not d.is_dir():
            raise DatasetFileError(f"read_authors_layout: missing directory {d}")
    # Hidden names are temp files of an interrupted export.
    rgbs = {p.stem: p for p in rgb_dir.iterdir() if p.suffix.lower() in _RGB_EXTS and p.name[0] != "."}
    masks = {p.stem: p for p in mask_dir.iterdir() if p.suffix == ".npy" and not p.name.startswith(".")}
    no_mask, no_rgb = sorted(set(rgbs) - set(masks)), sorted(set(masks) - set(rgbs))
    if no_mask or no_rgb:
        raise DatasetFileError(
            f"read_authors_layout: unpaired files in {directory}: {len(no_mask)} rgb without mask "
            f"(e.g. {no_mask[:3]}), {len(no_rgb)} masks without rgb (e.g. {no_rgb[:3]})"
        )
    if not rgbs:
        raise DatasetFileError(f"read_authors_layout: no samples in {directory}")

    def gen() -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
        for stem in sorted(rgbs, key=lambda s: (len(s), s)):
            rgb = read_png(rgbs[stem], color=True)
            mask = _normalise_mask(read_npy(masks[stem]), masks[stem])
            if mask.shape != rgb.shape[:2]:
                raise DatasetFileError(
                    f"{masks[stem]}: mask shape {mask.shape} does not match rgb shape {rgb.shape[:2]}"
                )
            yield stem, rgb, mask

    return gen()
