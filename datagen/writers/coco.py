"""COCO instance annotations (RLE masks) built from the per-image instance maps and meta.

The COCO file is derived data: it is always rebuilt from the samples on disk, so ids are simply
assigned in sorted (image_id, instance_id) order and the same data gives byte-identical JSON.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from pycocotools import mask as mask_utils

from core.materials import MATERIALS
from datagen.writers.atomic import atomic_write_json
from datagen.writers.layout import COCO_JSON, DATASET_JSON, IMAGES_DIR, DatasetFileError
from datagen.writers.meta import MetaError, instance_stats, validate_meta
from datagen.writers.readers import read_json
from datagen.writers.sample import list_complete_stems, read_instances, read_meta

CATEGORY_IDS: dict[str, int] = {name: i + 1 for i, name in enumerate(MATERIALS)}
SUPERCATEGORY = "transparent_fragment"
ATTRIBUTE_KEYS = (
    "shape_class", "object_kind", "object_id", "fragment_id", "fracture_mode", "is_body", "pose_world",
    "to_parent",
)


def categories() -> list[dict[str, Any]]:
    return [{"id": CATEGORY_IDS[m], "name": m, "supercategory": SUPERCATEGORY} for m in MATERIALS]


def encode_rle(binary: np.ndarray) -> dict[str, Any]:
    """COCO compressed RLE of a 2-D boolean/0-1 mask, with ``counts`` as str for JSON."""
    rle = mask_utils.encode(np.asfortranarray(binary.astype(np.uint8)))
    return {"size": [int(rle["size"][0]), int(rle["size"][1])], "counts": rle["counts"].decode("ascii")}


def decode_rle(segmentation: dict[str, Any]) -> np.ndarray:
    """Inverse of :func:`encode_rle`: a (H, W) bool mask."""
    rle = {"size": segmentation["size"], "counts": segmentation["counts"]}
    if isinstance(rle["counts"], str):
        rle["counts"] = rle["counts"].encode("ascii")
    return mask_utils.decode(rle).astype(bool)


def _info(root: Path) -> dict[str, Any]:
    # No timestamps: they would break byte-identical rebuilds.
    info: dict[str, Any] = {"description": "TransFrag27K-style synthetic transparent fragments (transfrag)"}
    ds_path = root / DATASET_JSON
    if ds_path.is_file():
        ds = read_json(ds_path)
        if isinstance(ds, dict):
            for key in ("version", "format_version", "global_seed", "content_hash"):
                if key in ds:
                    info[key] = ds[key]
    return info


def build_coco(root: str | Path) -> dict[str, Any]:
    """COCO dict of every complete sample under ``root``; invisible fragments get no annotation."""
    root = Path(root)
    images: list[dict[str, Any]] = []
    annotations: list[dict[str, Any]] = []
    ann_id = 0
    seen_ids: set[int] = set()
    for stem in list_complete_stems(root):
        meta = read_meta(root, stem)
        try:
            validate_meta(meta, where=f"meta/{stem}.json")
        except MetaError as exc:
            raise DatasetFileError(f"build_coco: {exc}") from None
        inst = read_instances(root, stem)
        h, w = int(meta["height"]), int(meta["width"])
        if inst.shape != (h, w):
            raise DatasetFileError(f"build_coco: instances/{stem}.png has shape {inst.shape}, meta: {(h, w)}")
        image_id = int(meta["image_id"])
        if image_id in seen_ids:
            raise DatasetFileError(f"build_coco: image_id {image_id} of stem {stem!r} is used by two samples")
        seen_ids.add(image_id)
        images.append({
            "id": image_id, "file_name": f"{IMAGES_DIR}/{stem}.png", "width": w, "height": h,
            "seed": int(meta["seed"]), "stem": stem,
        })
        stats = instance_stats(inst)
        frags = {int(f["instance_id"]): f for f in meta["fragments"]}
        undeclared = sorted(set(stats) - set(frags))
        if undeclared:
            raise DatasetFileError(f"build_coco: instances/{stem}.png has undeclared ids {undeclared}")
        for iid in sorted(stats):
            frag = frags[iid]
            count, bbox = stats[iid]
            ann_id += 1
            attributes = {k: frag[k] for k in ATTRIBUTE_KEYS}
            attributes["instance_id"] = iid
            attributes["material"] = frag["material"]
            annotations.append({
                "id": ann_id, "image_id": image_id, "category_id": CATEGORY_IDS[frag["material"]],
                "segmentation": encode_rle(inst == iid), "area": count, "bbox": bbox, "iscrowd": 0,
                "attributes": attributes,
            })
    return {
        "info": _info(root), "licenses": [], "categories": categories(), "images": images,
        "annotations": annotations,
    }


def write_coco(root: str | Path) -> Path:
    """Build and atomically write ``annotations/coco_instances.json``; returns its path."""
    root = Path(root)
    coco = build_coco(root)
    # Compact and key-sorted: small for 27K images and byte-stable across rebuilds.
    return atomic_write_json(root / COCO_JSON, coco, sort_keys=True, indent=None)
