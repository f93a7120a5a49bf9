"""Merging shard datasets (rendered by separate jobs) into one dataset with unique ids.

Shards normally cover disjoint index ranges. When two shards share a stem, the later shard's sample is
re-keyed to a fresh index above every index in use: file names, image_id/index/stem, and the fragment /
object ids and mesh files that carry the stem as their prefix all change together.
"""
from __future__ import annotations

import copy
import os
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from datagen.writers.atomic import atomic_link_or_copy, atomic_write_json
from datagen.writers.coco import write_coco
from datagen.writers.layout import (
    ANNOTATIONS_DIR,
    DATASET_JSON,
    DEPTH_DIR,
    IMAGES_DIR,
    INSTANCES_DIR,
    MANIFEST_JSON,
    MASKS_DIR,
    MESHES_DIR,
    META_DIR,
    PREVIEW_PNG,
    DatasetFileError,
    mesh_relpath,
    sample_paths,
)
from datagen.writers.manifest import write_manifest
from datagen.writers.readers import read_json
from datagen.writers.sample import list_complete_stems, read_meta

_LAYOUT_NAMES = frozenset({
    IMAGES_DIR, MASKS_DIR, INSTANCES_DIR, DEPTH_DIR, META_DIR, MESHES_DIR, ANNOTATIONS_DIR, DATASET_JSON,
    MANIFEST_JSON, PREVIEW_PNG,
})


class MergeCollisionWarning(UserWarning):
    """Two shards used the same stem or fragment id; the later one was re-keyed."""


@dataclass
class _Item:
    shard_index: int
    shard: Path
    old_stem: str
    new_stem: str


def _rekey_id(value: str, old_stem: str, new_stem: str) -> str:
    # Ids follow "<stem>_o<k>_f<j>"; only a leading stem is rewritten, anything else is kept.
    if old_stem != new_stem and value.startswith(old_stem + "_"):
        return new_stem + value[len(old_stem):]
    return value


def _plan(shards: list[Path]) -> list[_Item]:
    per_shard = [list_complete_stems(s) for s in shards]
    for shard, stems in zip(shards, per_shard, strict=True):
        metas = list((shard / META_DIR).glob("*.json")) if (shard / META_DIR).is_dir() else []
        skipped = len(metas) - len(stems)
        if skipped:
            warnings.warn(f"merge_shards: {shard}: skipping {skipped} incomplete samples", stacklevel=4)
    taken: set[int] = set()
    items: list[_Item] = []
    collided: list[_Item] = []
    for i, (shard, stems) in enumerate(zip(shards, per_shard, strict=True)):
        for stem in stems:
            item = _Item(i, shard, stem, stem)
            if int(stem) in taken:
                collided.append(item)
            else:
                taken.add(int(stem))
            items.append(item)
    # Fresh ids start above everything any shard uses, so a re-keyed sample never steals a later id.
    next_id = max(taken, default=-1) + 1
    by_shard: dict[int, list[str]] = {}
    for item in collided:
        item.new_stem = str(next_id).zfill(len(item.old_stem))
        next_id += 1
        by_shard.setdefault(item.shard_index, []).append(f"{item.old_stem}->{item.new_stem}")
    for i, changes in by_shard.items():
        warnings.warn(
            f"merge_shards: {shards[i]}: {len(changes)} stems collide with earlier shards and were re-keyed "
            f"({', '.join(changes[:5])}{', ...' if len(changes) > 5 else ''})",
            MergeCollisionWarning, stacklevel=4,
        )
    return items


def _merged_dataset_json(shards: list[Path]) -> dict[str, Any]:
    infos = []
    for i, shard in enumerate(shards):
        p = shard / DATASET_JSON
        infos.append({"index": i, "name": shard.name, "dataset": read_json(p) if p.is_file() else None})
    merged: dict[str, Any] = {}
    first = infos[0]["dataset"]
    if isinstance(first, dict):
        merged.update({k: v for k, v in first.items() if k != "merged_from"})
    merged["merged_from"] = infos
    return merged


def _merge_into(shards: list[Path], staging: Path) -> None:
    items = _plan(shards)
    fragment_ids: set[str] = set()
    renamed_frags: list[str] = []
    for item in items:
        meta = copy.deepcopy(read_meta(item.shard, item.old_stem))
        new = item.new_stem
        meta["stem"], meta["image_id"], meta["index"] = new, int(new), int(new)
        meta["merged_from"] = {
            "shard": item.shard.name, "shard_index": item.shard_index, "stem": item.old_stem,
        }
        for frag in meta.get("fragments", []):
            src_mesh = item.shard / frag["mesh_file"]
            fid = _rekey_id(frag["fragment_id"], item.old_stem, new)
            base, k = fid, 1
            while fid in fragment_ids:  # e.g. shards whose fragment ids do not start with the stem
                fid = f"{base}_m{k}"
                k += 1
            if fid != base:
                renamed_frags.append(f"{frag['fragment_id']}->{fid}")
            fragment_ids.add(fid)
            frag["fragment_id"] = fid
            frag["object_id"] = _rekey_id(frag["object_id"], item.old_stem, new)
            frag["mesh_file"] = mesh_relpath(fid)
            if not src_mesh.is_file():
                raise DatasetFileError(f"merge_shards: mesh missing in shard: {src_mesh}")
            atomic_link_or_copy(src_mesh, staging / frag["mesh_file"])
        src, dst = sample_paths(item.shard, item.old_stem), sample_paths(staging, new)
        for s, d in zip(src.data_files(), dst.data_files(), strict=True):
            atomic_link_or_copy(s, d)
        atomic_write_json(dst.meta, meta)  # last: marks the merged sample complete
    if renamed_frags:
        warnings.warn(
            f"merge_shards: {len(renamed_frags)} fragment ids collided and were renamed "
            f"({', '.join(renamed_frags[:5])}{', ...' if len(renamed_frags) > 5 else ''})",
            MergeCollisionWarning, stacklevel=3,
        )
    atomic_write_json(staging / DATASET_JSON, _merged_dataset_json(shards))
    write_coco(staging)
    write_manifest(staging)


def _blocking_entries(out_root: Path, shards: list[Path]) -> list[str]:
    """Entries of an existing ``out_root`` that a merge would clobber.

    Entries holding the shards themselves (the pipeline renders into ``<out>/shards/shard_NNN``) are
    fine as long as they do not use a name of the dataset layout.
    """
    if not out_root.exists():
        return []
    if not out_root.is_dir():
        return [out_root.name]
    resolved = [s.resolve() for s in shards]
    blocking = []
    for entry in sorted(out_root.iterdir()):
        e = entry.resolve()
        holds_shard = any(e == s or e in s.parents for s in resolved)
        if not holds_shard or entry.name in _LAYOUT_NAMES:
            blocking.append(entry.name)
    return blocking


def _move_into(staging: Path, out_root: Path) -> None:
    """Move the finished merge into place; the completion markers and the manifest go last."""
    if not out_root.exists() or not any(out_root.iterdir()):
        if out_root.exists():
            out_root.rmdir()  # rename onto a directory is not portable
        staging.rename(out_root)  # one atomic step
        return
    last = [META_DIR, DATASET_JSON, ANNOTATIONS_DIR, MANIFEST_JSON]
    names = sorted(p.name for p in staging.iterdir())
    for name in [n for n in names if n not in last] + [n for n in last if n in names]:
        os.replace(staging / name, out_root / name)
    staging.rmdir()


def merge_shards(shard_roots: list[Path], out_root: Path) -> Path:
    """Merge shard datasets into ``out_root``, then write COCO + manifest; returns ``out_root``.

    ``out_root`` must not exist, be empty, or hold nothing but the shards themselves (e.g.
    ``out_root/shards/shard_000``). Files are hard-linked when the filesystem allows, else copied.
    The merge is built in a hidden sibling directory and moved into place at the end.
    """
    shards = [Path(s) for s in shard_roots]
    out_root = Path(out_root)
    if not shards:
        raise ValueError("merge_shards: no shard directories given")
    for s in shards:
        if not s.is_dir():
            raise DatasetFileError(f"merge_shards: shard directory does not exist: {s}")
        if out_root.resolve() == s.resolve() or s.resolve() in out_root.resolve().parents:
            raise ValueError(f"merge_shards: out_root {out_root} must not be a shard or inside one ({s})")
    if len({s.resolve() for s in shards}) != len(shards):
        raise ValueError("merge_shards: the same shard is listed twice")
    blocking = _blocking_entries(out_root, shards)
    if blocking:
        raise ValueError(
            f"merge_shards: out_root {out_root} already holds {blocking[:5]}; it must be empty or hold "
            "only the shards"
        )

    staging = out_root.parent / f".{out_root.name}.merge-partial"
    if staging.exists():  # left by a killed merge; nothing else uses this name
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    try:
        _merge_into(shards, staging)
        _move_into(staging, out_root)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)  # never leave a half merge behind
        raise
    return out_root
