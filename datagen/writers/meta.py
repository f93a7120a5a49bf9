"""Validation of the per-image meta JSON and the instance-map statistics stored in it.

Kept apart from the file writing so that verify, merge and COCO building can apply the same rules.
"""
from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from core.materials import MATERIALS
from datagen.writers.layout import check_stem

CAMERA_MODES: tuple[str, ...] = ("overhead", "oblique")
SHAPE_CLASSES: tuple[str, ...] = ("planar", "curved", "irregular")  # paper section III-A
FRACTURE_MODES: tuple[str, ...] = ("complete", "partial")
MAX_INSTANCE_ID = 65535  # the instance map is a uint16 PNG

_TOP_KEYS = ("image_id", "stem", "index", "seed", "global_seed", "width", "height", "camera", "fragments")
_FRAGMENT_KEYS = (
    "instance_id", "fragment_id", "object_id", "object_kind", "material", "shape_class",
    "fracture_mode", "is_body", "pose_world", "to_parent", "mesh_file",
)


class MetaError(ValueError):
    """The meta dict breaks the dataset contract (docs/dataset_format.md)."""


def _is_int(v: Any) -> bool:
    return isinstance(v, int | np.integer) and not isinstance(v, bool | np.bool_)


def _matrix(value: Any, shape: tuple[int, int], where: str) -> np.ndarray:
    try:
        m = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MetaError(f"{where} must be a {shape[0]}x{shape[1]} list of numbers ({exc})") from None
    if m.shape != shape:
        raise MetaError(f"{where} has shape {m.shape}, expected {shape}")
    if not np.all(np.isfinite(m)):
        raise MetaError(f"{where} contains NaN or inf")
    return m


# Fragment ids name files (meshes/<id>.ply): letters, digits, "_", "-" and "." only, not starting with
# a dot (hidden names are the atomic writers' temp files), so no id can point outside meshes/.
_FRAGMENT_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,199}$")


def check_fragment_id(fid: Any, where: str = "fragment_id") -> str:
    """Return ``fid`` if it is a safe file name, else raise a one-line MetaError naming ``where``."""
    if not isinstance(fid, str) or not _FRAGMENT_ID_RE.match(fid):
        raise MetaError(f"{where} must be 1-200 of A-Z a-z 0-9 _ . - (no slashes, not starting with a dot), "
                        f"got {fid!r}")
    return fid


def validate_meta(meta: Mapping[str, Any], *, where: str = "meta") -> None:
    """Raise :class:`MetaError` (one line, naming the field) if ``meta`` breaks the contract."""
    if not isinstance(meta, Mapping):
        raise MetaError(f"{where} must be a dict, got {type(meta).__name__}")
    for key in _TOP_KEYS:
        if key not in meta:
            raise MetaError(f"{where} is missing required key {key!r}")
    stem = meta["stem"]
    try:
        check_stem(stem)
    except ValueError as exc:
        raise MetaError(f"{where}.stem: {exc}") from None
    for key in ("image_id", "index", "seed", "global_seed", "width", "height"):
        if not _is_int(meta[key]):
            raise MetaError(f"{where}.{key} must be an int, got {meta[key]!r}")
    if meta["image_id"] != int(stem) or meta["index"] != int(stem):
        raise MetaError(
            f"{where}: image_id ({meta['image_id']}) and index ({meta['index']}) must equal int(stem) "
            f"({int(stem)}) for stem {stem!r}"
        )
    if meta["width"] <= 0 or meta["height"] <= 0:
        raise MetaError(f"{where}: width/height must be positive, got {meta['width']}x{meta['height']}")

    cam = meta["camera"]
    if not isinstance(cam, Mapping):
        raise MetaError(f"{where}.camera must be a dict")
    for key in ("K", "world_to_cam", "cam_to_world", "mode"):
        if key not in cam:
            raise MetaError(f"{where}.camera is missing required key {key!r}")
    _matrix(cam["K"], (3, 3), f"{where}.camera.K")
    w2c = _matrix(cam["world_to_cam"], (4, 4), f"{where}.camera.world_to_cam")
    c2w = _matrix(cam["cam_to_world"], (4, 4), f"{where}.camera.cam_to_world")
    # A transposed or stale matrix is the classic camera-convention bug; catch it at write time.
    if not np.allclose(w2c @ c2w, np.eye(4), atol=1e-4):
        raise MetaError(f"{where}.camera: world_to_cam and cam_to_world are not inverses of each other")
    if cam["mode"] not in CAMERA_MODES:
        raise MetaError(f"{where}.camera.mode must be one of {CAMERA_MODES}, got {cam['mode']!r}")

    frags = meta["fragments"]
    if not isinstance(frags, list):
        raise MetaError(f"{where}.fragments must be a list, got {type(frags).__name__}")
    seen_iid: set[int] = set()
    seen_fid: set[str] = set()
    for i, frag in enumerate(frags):
        fw = f"{where}.fragments[{i}]"
        if not isinstance(frag, Mapping):
            raise MetaError(f"{fw} must be a dict")
        for key in _FRAGMENT_KEYS:
            if key not in frag:
                raise MetaError(f"{fw} is missing required key {key!r}")
        iid = frag["instance_id"]
        if not _is_int(iid) or not 1 <= iid <= MAX_INSTANCE_ID:
            raise MetaError(f"{fw}.instance_id must be an int in 1..{MAX_INSTANCE_ID}, got {iid!r}")
        if iid in seen_iid:
            raise MetaError(f"{fw}.instance_id {iid} is used by two fragments")
        seen_iid.add(int(iid))
        fid = frag["fragment_id"]
        check_fragment_id(fid, f"{fw}.fragment_id")
        if fid in seen_fid:
            raise MetaError(f"{fw}.fragment_id {fid!r} is used by two fragments")
        seen_fid.add(fid)
        if frag["material"] not in MATERIALS:
            raise MetaError(f"{fw}.material must be one of {MATERIALS}, got {frag['material']!r}")
        if frag["shape_class"] not in SHAPE_CLASSES:
            raise MetaError(f"{fw}.shape_class must be one of {SHAPE_CLASSES}, got {frag['shape_class']!r}")
        if frag["fracture_mode"] not in FRACTURE_MODES:
            raise MetaError(
                f"{fw}.fracture_mode must be one of {FRACTURE_MODES}, got {frag['fracture_mode']!r}"
            )
        if not isinstance(frag["is_body"], bool | np.bool_):
            raise MetaError(f"{fw}.is_body must be a bool, got {frag['is_body']!r}")
        for key in ("object_id", "object_kind", "mesh_file"):
            if not isinstance(frag[key], str) or not frag[key]:
                raise MetaError(f"{fw}.{key} must be a non-empty string, got {frag[key]!r}")
        _matrix(frag["pose_world"], (4, 4), f"{fw}.pose_world")
        _matrix(frag["to_parent"], (4, 4), f"{fw}.to_parent")


def instance_stats(instances: np.ndarray) -> dict[int, tuple[int, list[int]]]:
    """Pixel count and tight bbox [x, y, w, h] (pixels, inclusive extents) of every id > 0 in the map."""
    out: dict[int, tuple[int, list[int]]] = {}
    ids, counts = np.unique(instances, return_counts=True)
    for iid, count in zip(ids.tolist(), counts.tolist(), strict=True):
        if iid == 0:
            continue
        ys, xs = np.nonzero(instances == iid)
        x0, y0 = int(xs.min()), int(ys.min())
        out[int(iid)] = (int(count), [x0, y0, int(xs.max()) - x0 + 1, int(ys.max()) - y0 + 1])
    return out
