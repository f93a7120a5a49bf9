"""The layout of the authors' TransFrag27K release: ``rgb/<stem>.png`` + ``anno_mask/<stem>.npy``.

``anno_mask`` holds the binary union mask of all fragments, (H, W) uint8 with values 0/1. Reading
also accepts bool and 0/255 masks, since such files circulate too.
"""
from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from datagen.writers.atomic import atomic_link_or_copy, atomic_save_npy
from datagen.writers.layout import MANIFEST_JSON, DatasetFileError, sample_paths
from datagen.writers.manifest import ManifestEntry, load_manifest, sha256_file
from datagen.writers.readers import read_npy, read_png
from datagen.writers.sample import list_complete_stems, read_sample

RGB_DIR = "rgb"
ANNO_MASK_DIR = "anno_mask"
_RGB_EXTS = (".png", ".jpg", ".jpeg")


def _check_export_out(root: Path, out_dir: Path) -> None:
    """Refuse an output that is, or lies inside, the dataset, or that holds anything but an export."""
    src, out = root.resolve(), out_dir.resolve()
    if out == src or src in out.parents:
        raise ValueError(f"export_authors_layout: output {out_dir} is inside the dataset {root}; "
                         "choose a directory outside it")
    for parent in [out_dir.absolute(), *out_dir.absolute().parents]:
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"export_authors_layout: output {out_dir}: {parent} is not a directory")
            break
    if out_dir.is_dir():
        foreign = sorted(p.name for p in out_dir.iterdir() if p.name not in (RGB_DIR, ANNO_MASK_DIR))
        if foreign:
            raise ValueError(f"export_authors_layout: output {out_dir} already holds {foreign[:5]}; it must be "
                             f"absent, empty or an earlier export ({RGB_DIR}/ and {ANNO_MASK_DIR}/ only)")


def _check_rgb(path: Path, shape: tuple[int, int], certified: ManifestEntry | None, rel: str) -> None:
    """The exported RGB decodes to the sample's size and, when the dataset has a manifest, matches it."""
    if certified is not None and (path.stat().st_size != certified.size or sha256_file(path) != certified.sha256):
        raise DatasetFileError(f"{rel}: checksum differs from the dataset's manifest.json (corrupt or changed)")
    rgb = read_png(path, color=True)
    if rgb.shape[:2] != shape:
        raise DatasetFileError(f"{rel}: image is {rgb.shape[1]}x{rgb.shape[0]}, meta says {shape[1]}x{shape[0]}")


def export_authors_layout(root: str | Path, out_dir: str | Path) -> Path:
    """Export every complete sample of ``root`` to the authors' layout under ``out_dir``; returns it.

    RGB PNGs are hard-linked when possible (same bytes), masks are re-encoded as 0/1 uint8 .npy. Every
    sample is decoded first and every exported RGB is checked against the dataset's manifest (when it
    has one). The export is built in a hidden sibling directory and renamed into place, so an error
    leaves ``out_dir`` as it was (absent, or the earlier export).
    """
    root, out_dir = Path(root), Path(out_dir)
    if not root.is_dir():
        raise DatasetFileError(f"export_authors_layout: dataset directory does not exist: {root}")
    _check_export_out(root, out_dir)
    stems = list_complete_stems(root)
    if not stems:
        raise ValueError(f"export_authors_layout: no complete samples under {root}")
    manifest = load_manifest(root) if (root / MANIFEST_JSON).is_file() else None
    out_abs = out_dir.absolute()
    staging = out_abs.parent / f".{out_abs.name}.export-partial"
    old = out_abs.parent / f".{out_abs.name}.export-old"
    for leftover in (staging, old):  # left by a killed export; nothing else uses these names
        if leftover.is_symlink() or leftover.is_file():
            raise DatasetFileError(f"export_authors_layout: {leftover} is in the way")
        if leftover.exists():
            shutil.rmtree(leftover)
    created = [p for p in reversed(staging.parents) if not p.exists()]
    staging.mkdir(parents=True)
    try:
        for stem in stems:
            paths = sample_paths(root, stem)
            sample = read_sample(root, stem)  # decodes every file of the sample, names the bad one
            rel = paths.image.relative_to(root).as_posix()
            if manifest is not None and rel not in manifest:
                raise DatasetFileError(f"{root / rel}: not listed in the dataset's manifest.json")
            dst = staging / RGB_DIR / f"{stem}.png"
            atomic_link_or_copy(paths.image, dst)
            # Checked after linking: what is verified is the file that was exported.
            _check_rgb(dst, sample.mask.shape, manifest.get(rel) if manifest else None, str(root / rel))
            atomic_save_npy(staging / ANNO_MASK_DIR / f"{stem}.npy", (sample.mask > 0).astype(np.uint8))
        if out_abs.exists():
            os.rename(out_abs, old)
            try:
                os.rename(staging, out_abs)
            except BaseException:
                os.rename(old, out_abs)
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(staging, out_abs)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        for p in reversed(created):
            with contextlib.suppress(OSError):
                p.rmdir()
        raise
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
