"""Consistency check of a finished dataset: returns human-readable problems, empty when all is well."""
from __future__ import annotations

import os
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from datagen.writers.coco import CATEGORY_IDS, decode_rle
from datagen.writers.layout import (
    COCO_JSON,
    IMAGES_DIR,
    INSTANCES_DIR,
    MASKS_DIR,
    META_DIR,
    SKIPPED_TOP_DIRS,
    DatasetFileError,
    check_stem,
    is_temp_name,
    mesh_relpath,
)
from datagen.writers.manifest import check_manifest
from datagen.writers.meta import MetaError, instance_stats, validate_meta
from datagen.writers.readers import read_json
from datagen.writers.sample import Sample, read_sample

_PLY_MAGIC = b"ply"


def _temp_files(root: Path) -> list[str]:
    out = []
    for dirpath, dirnames, filenames in os.walk(root):
        if Path(dirpath) == root:  # shard and tactile datasets are verified on their own
            dirnames[:] = [d for d in dirnames if d not in SKIPPED_TOP_DIRS]
        out += [(Path(dirpath) / n).relative_to(root).as_posix() for n in filenames if is_temp_name(n)]
    return sorted(out)


def _check_sample(root: Path, sample: Sample, problems: list[str]) -> dict[int, tuple[int, list[int]]]:
    stem, meta = sample.stem, sample.meta
    stats = instance_stats(sample.instances)
    if not np.array_equal(sample.mask > 0, sample.instances > 0):
        n = int(np.count_nonzero((sample.mask > 0) != (sample.instances > 0)))
        problems.append(f"{stem}: mask disagrees with instances > 0 at {n} pixels")
    if not np.isin(sample.mask, (0, 255)).all():
        problems.append(f"{stem}: mask has values other than 0/255")
    frags = {int(f["instance_id"]): f for f in meta["fragments"]}
    undeclared = sorted(set(stats) - set(frags))
    if undeclared:
        problems.append(f"{stem}: instance ids {undeclared} in instances/{stem}.png are not declared in meta")
    for iid, frag in sorted(frags.items()):
        count, bbox = stats.get(iid, (0, [0, 0, 0, 0]))
        fid = frag["fragment_id"]
        if "pixel_count" in frag and frag["pixel_count"] != count:
            problems.append(f"{stem}: fragment {fid} pixel_count {frag['pixel_count']} != {count}")
        if "bbox" in frag and list(frag["bbox"]) != bbox:
            problems.append(f"{stem}: fragment {fid} bbox {frag['bbox']} != {bbox}")
        mesh = frag["mesh_file"]
        if mesh != mesh_relpath(fid):
            problems.append(f"{stem}: fragment {fid} mesh_file {mesh!r} != {mesh_relpath(fid)!r}")
        mp = root / mesh
        if not mp.is_file():
            problems.append(f"{stem}: mesh file missing: {mesh}")
        else:
            with open(mp, "rb") as fh:
                if fh.read(3) != _PLY_MAGIC:
                    problems.append(f"{stem}: mesh file is not a PLY: {mesh}")
    if (sample.depth < 0).any() or not np.isfinite(sample.depth).all():
        problems.append(f"{stem}: depth has negative or non-finite values")
    return stats


class _CocoIndex:
    """The COCO file indexed by image id, so each sample is checked as it is read (no 27K maps in RAM)."""

    def __init__(self, root: Path, problems: list[str]) -> None:
        self.ok = False
        self.images: dict[int, dict[str, Any]] = {}
        self.by_image: dict[int, dict[int, dict[str, Any]]] = defaultdict(dict)
        try:
            coco = read_json(root / COCO_JSON)
            self.images = {int(im["id"]): im for im in coco["images"]}
            anns = coco["annotations"]
            cats = {int(c["id"]): c["name"] for c in coco["categories"]}
        except DatasetFileError as exc:
            problems.append(str(exc))
            return
        except (KeyError, TypeError, ValueError) as exc:
            problems.append(f"{COCO_JSON}: malformed ({exc!r})")
            return
        self.ok = True
        if cats != {v: k for k, v in CATEGORY_IDS.items()}:
            problems.append(f"{COCO_JSON}: categories {cats} differ from the five materials")
        ann_ids: set[int] = set()
        for ann in anns:
            try:
                aid, image_id = int(ann["id"]), int(ann["image_id"])
                iid = int(ann["attributes"]["instance_id"])
            except (KeyError, TypeError, ValueError):
                problems.append(f"{COCO_JSON}: malformed annotation {str(ann)[:80]}")
                continue
            if aid in ann_ids:
                problems.append(f"{COCO_JSON}: duplicate annotation id {aid}")
            ann_ids.add(aid)
            if iid in self.by_image[image_id]:
                problems.append(f"{COCO_JSON}: image {image_id} has two annotations for instance {iid}")
            self.by_image[image_id][iid] = ann
        for image_id in sorted(set(self.by_image) - set(self.images)):
            problems.append(f"{COCO_JSON}: annotations reference unknown image id {image_id}")

    def check_sample(
        self, sample: Sample, stats: dict[int, tuple[int, list[int]]], problems: list[str]
    ) -> None:
        if not self.ok:
            return
        stem, meta, inst = sample.stem, sample.meta, sample.instances
        image_id = int(meta["image_id"])
        im = self.images.get(image_id)
        if im is None:
            problems.append(f"{COCO_JSON}: sample {stem} (image id {image_id}) is missing")
            return
        if im.get("file_name") != f"{IMAGES_DIR}/{stem}.png":
            problems.append(f"{COCO_JSON}: image {image_id} file_name {im.get('file_name')!r} is wrong")
        if (im.get("width"), im.get("height")) != (meta["width"], meta["height"]):
            problems.append(f"{COCO_JSON}: image {image_id} size differs from meta")
        got = self.by_image.get(image_id, {})
        for iid in sorted(set(stats) - set(got)):
            problems.append(f"{COCO_JSON}: {stem} instance {iid} is visible but has no annotation")
        for iid in sorted(set(got) - set(stats)):
            problems.append(f"{COCO_JSON}: {stem} annotation for instance {iid}, which is not in the map")
        frags = {int(f["instance_id"]): f for f in meta["fragments"]}
        for iid in sorted(set(got) & set(stats)):
            ann = got[iid]
            try:
                decoded = decode_rle(ann["segmentation"])
            except Exception as exc:  # pycocotools raises bare Exceptions on bad RLE strings
                problems.append(f"{COCO_JSON}: {stem} instance {iid}: undecodable RLE ({exc})")
                continue
            if decoded.shape != inst.shape or not np.array_equal(decoded, inst == iid):
                problems.append(f"{COCO_JSON}: {stem} instance {iid}: RLE mask differs from the instance map")
            if ann.get("area") != stats[iid][0] or list(ann.get("bbox", [])) != stats[iid][1]:
                problems.append(f"{COCO_JSON}: {stem} instance {iid}: area/bbox differ from the instance map")
            frag = frags.get(iid)
            if frag is not None:
                if ann.get("category_id") != CATEGORY_IDS.get(frag["material"]):
                    problems.append(f"{COCO_JSON}: {stem} instance {iid}: category differs from material")
                if ann.get("attributes", {}).get("fragment_id") != frag["fragment_id"]:
                    problems.append(f"{COCO_JSON}: {stem} instance {iid}: fragment_id differs from meta")

    def check_extra_images(self, image_ids: dict[int, str], problems: list[str]) -> None:
        for image_id in sorted(set(self.images) - set(image_ids)):
            problems.append(f"{COCO_JSON}: image id {image_id} has no complete, readable sample")


def verify_dataset(root: str | Path, *, checksums: bool = True) -> list[str]:
    """Every problem found under ``root`` as one line each; an empty list means the dataset is consistent.

    Checks: leftover temp files; every meta has its files, decodes and follows the contract; masks equal
    instances > 0; instance ids are declared; meshes exist; image/fragment ids are unique; COCO agrees
    with the instance maps; manifest entries exist with matching size and (``checksums``) sha256.
    """
    root = Path(root)
    if not root.is_dir():
        return [f"dataset directory does not exist: {root}"]
    problems: list[str] = [f"leftover temp file (killed writer?): {t}" for t in _temp_files(root)]

    meta_dir = root / META_DIR
    stems = []
    for p in sorted(meta_dir.glob("*.json")) if meta_dir.is_dir() else []:
        try:
            stems.append(check_stem(p.stem))
        except ValueError:
            problems.append(f"meta file with a non-numeric stem: meta/{p.name}")
    if not stems:
        problems.append("no samples: meta/ is empty or missing")
    # Data files without a meta are samples that a killed run never finished.
    for sub, ext in ((IMAGES_DIR, ".png"), (MASKS_DIR, ".png"), (INSTANCES_DIR, ".png")):
        d = root / sub
        if d.is_dir():
            for p in sorted(d.glob(f"*{ext}")):
                if p.stem not in stems:
                    problems.append(f"incomplete sample (no meta): {sub}/{p.name}")

    coco = _CocoIndex(root, problems)
    image_ids: dict[int, str] = {}
    fragment_ids: dict[str, str] = {}
    for stem in stems:
        try:
            sample = read_sample(root, stem, validate=False)
            validate_meta(sample.meta, where=f"meta/{stem}.json")
        except (DatasetFileError, MetaError) as exc:
            problems.append(f"{stem}: {exc}")
            continue
        stats = _check_sample(root, sample, problems)
        coco.check_sample(sample, stats, problems)
        iid = int(sample.meta["image_id"])
        if iid in image_ids:
            problems.append(f"{stem}: image_id {iid} also used by {image_ids[iid]}")
        image_ids[iid] = stem
        for frag in sample.meta["fragments"]:
            fid = frag["fragment_id"]
            if fid in fragment_ids:
                problems.append(f"{stem}: fragment_id {fid} also used by sample {fragment_ids[fid]}")
            fragment_ids[fid] = stem

    if coco.ok:
        coco.check_extra_images(image_ids, problems)
    problems += check_manifest(root, checksums=checksums)
    return problems
