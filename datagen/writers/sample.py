"""Writing and reading one rendered sample (RGB, mask, instance map, depth, meta).

The meta JSON is written last and atomically: its presence is the "sample complete" marker that a
resumed run and every reader rely on.
"""
from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from datagen.writers.atomic import atomic_save_npy, atomic_save_png, atomic_write_json
from datagen.writers.layout import META_DIR, DatasetFileError, check_stem, sample_paths
from datagen.writers.meta import MAX_INSTANCE_ID, MetaError, instance_stats, validate_meta
from datagen.writers.readers import read_gray_png, read_json, read_npy, read_png


@dataclass
class Sample:
    """One decoded sample. ``rgb`` is (H, W, 3) uint8 in RGB order."""

    stem: str
    rgb: np.ndarray
    mask: np.ndarray
    instances: np.ndarray
    depth: np.ndarray
    meta: dict[str, Any]


def _check_arrays(
    meta: Mapping[str, Any], rgb: np.ndarray, instances: np.ndarray, depth: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate and normalise dtypes; errors name the field and the expected value."""
    hw = (int(meta["height"]), int(meta["width"]))
    for name, arr in (("rgb", rgb), ("instances", instances), ("depth", depth)):
        if not isinstance(arr, np.ndarray):
            raise TypeError(f"write_sample: {name} must be a numpy array, got {type(arr).__name__}")
        if arr.shape[:2] != hw:
            want = (*hw, 3) if name == "rgb" else hw
            raise ValueError(
                f"write_sample: {name} has shape {arr.shape}, expected {want} from meta width/height"
            )
    if rgb.shape != (*hw, 3):
        raise ValueError(f"write_sample: rgb has shape {rgb.shape}, expected {(*hw, 3)} (RGB, no alpha)")
    if rgb.dtype != np.uint8:
        raise ValueError(f"write_sample: rgb has dtype {rgb.dtype}, expected uint8")
    if instances.ndim != 2:
        raise ValueError(f"write_sample: instances has shape {instances.shape}, expected {hw}")
    # Any integer dtype is fine as long as the ids fit the uint16 PNG; floats would hide EXR rounding bugs.
    if not np.issubdtype(instances.dtype, np.integer):
        raise ValueError(
            f"write_sample: instances has dtype {instances.dtype}, expected an integer dtype (uint16)"
        )
    if instances.size and (int(instances.min()) < 0 or int(instances.max()) > MAX_INSTANCE_ID):
        raise ValueError(
            f"write_sample: instances values span {int(instances.min())}..{int(instances.max())}, "
            f"expected 0..{MAX_INSTANCE_ID}"
        )
    if depth.ndim != 2:
        raise ValueError(f"write_sample: depth has shape {depth.shape}, expected {hw}")
    if not np.issubdtype(depth.dtype, np.floating):
        raise ValueError(f"write_sample: depth has dtype {depth.dtype}, expected float32 (metres)")
    depth32 = depth.astype(np.float32, copy=False)
    bad = ~np.isfinite(depth32)
    if bad.any():
        raise ValueError(
            f"write_sample: depth has {int(bad.sum())} non-finite values; store 0 where there is no surface"
        )
    if (depth32 < 0).any():
        raise ValueError(f"write_sample: depth has {int((depth32 < 0).sum())} negative values (metres, >= 0)")
    return rgb, instances.astype(np.uint16, copy=False), depth32


def write_sample(
    root: str | Path, meta: Mapping[str, Any], rgb: np.ndarray, instances: np.ndarray, depth: np.ndarray
) -> dict[str, Any]:
    """Write all files of one sample, meta last; returns the meta as written.

    ``meta`` follows docs/dataset_format.md. Each fragment gets ``pixel_count`` and ``bbox``
    ([x, y, w, h], zeros when not visible) computed from ``instances``; the caller's dict is not changed.
    Every non-zero id in ``instances`` must be declared by a fragment.
    """
    try:
        validate_meta(meta, where="write_sample: meta")
    except MetaError as exc:
        raise ValueError(str(exc)) from None
    rgb, inst16, depth32 = _check_arrays(meta, rgb, instances, depth)

    stats = instance_stats(inst16)
    declared = {int(f["instance_id"]) for f in meta["fragments"]}
    undeclared = sorted(set(stats) - declared)
    if undeclared:
        raise ValueError(
            f"write_sample: instances contains ids {undeclared[:10]} not declared in meta fragments "
            f"(declared: {sorted(declared)[:10]})"
        )
    out = copy.deepcopy(dict(meta))
    for frag in out["fragments"]:
        count, bbox = stats.get(int(frag["instance_id"]), (0, [0, 0, 0, 0]))
        frag["pixel_count"] = count
        frag["bbox"] = bbox

    paths = sample_paths(root, meta["stem"])
    # Rewriting an existing sample: drop the completion marker first so a crash in between can't leave
    # an old meta describing new (or mixed) arrays.
    paths.meta.unlink(missing_ok=True)
    atomic_save_png(paths.image, rgb)
    atomic_save_png(paths.mask, np.where(inst16 > 0, 255, 0).astype(np.uint8))
    atomic_save_png(paths.instances, inst16)
    atomic_save_npy(paths.depth, depth32)
    atomic_write_json(paths.meta, out)
    return out


def is_sample_complete(root: str | Path, stem: str) -> bool:
    """True when the meta marker and all four data files of ``stem`` exist."""
    paths = sample_paths(root, stem)
    return paths.meta.is_file() and all(p.is_file() for p in paths.data_files())


def list_complete_stems(root: str | Path) -> list[str]:
    """Sorted stems of all complete samples under ``root`` (incomplete and temp files are ignored)."""
    meta_dir = Path(root) / META_DIR
    if not meta_dir.is_dir():
        return []
    stems = []
    for p in meta_dir.glob("*.json"):
        try:
            check_stem(p.stem)
        except ValueError:
            continue
        if is_sample_complete(root, p.stem):
            stems.append(p.stem)
    # Numeric order first so "1000" sorts after "999" if stems ever have different widths.
    return sorted(stems, key=lambda s: (int(s), s))


def read_meta(root: str | Path, stem: str) -> dict[str, Any]:
    path = sample_paths(root, stem).meta
    meta = read_json(path)
    if not isinstance(meta, dict):
        raise DatasetFileError(f"{path}: expected a JSON object, got {type(meta).__name__}")
    return meta


def read_instances(root: str | Path, stem: str) -> np.ndarray:
    return read_gray_png(sample_paths(root, stem).instances, np.uint16, "instance map")


def read_sample(root: str | Path, stem: str, *, validate: bool = True) -> Sample:
    """Decode one sample; raises :class:`DatasetFileError` naming the file that is missing or bad."""
    paths = sample_paths(root, stem)
    meta = read_meta(root, stem)
    if validate:
        try:
            validate_meta(meta, where=str(paths.meta))
        except MetaError as exc:
            raise DatasetFileError(str(exc)) from None
    rgb = read_png(paths.image, color=True)
    mask = read_gray_png(paths.mask, np.uint8, "mask")
    instances = read_instances(root, stem)
    depth = read_npy(paths.depth)
    hw = (int(meta.get("height", -1)), int(meta.get("width", -1)))
    for path, arr, want in (
        (paths.image, rgb, (*hw, 3)), (paths.mask, mask, hw), (paths.instances, instances, hw),
        (paths.depth, depth, hw),
    ):
        if arr.shape != want:
            raise DatasetFileError(f"{path}: shape {arr.shape}, expected {want} from meta width/height")
    if depth.dtype != np.float32:
        raise DatasetFileError(f"{paths.depth}: dtype {depth.dtype}, expected float32")
    return Sample(stem=stem, rgb=rgb, mask=mask, instances=instances, depth=depth, meta=meta)
