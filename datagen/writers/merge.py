"""Merging shard datasets (rendered by separate jobs) into one dataset with unique ids.

Shards normally cover disjoint index ranges. When two shards share a stem, the later shard's sample is
re-keyed to a fresh index above every index in use: file names, image_id/index/stem, and the fragment /
object ids and mesh files that carry the stem as their prefix all change together.
"""
from __future__ import annotations

import contextlib
import copy
import os
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from datagen.writers.atomic import atomic_link_or_copy, atomic_write_json
from datagen.writers.finalize import check_dataset_dir, finalize_dataset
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
from datagen.writers.manifest import load_manifest
from datagen.writers.meta import MetaError, check_fragment_id, validate_meta
from datagen.writers.readers import read_json
from datagen.writers.sample import list_complete_stems, read_meta
from datagen.writers.verify import verify_dataset

_RUN_LOGS = "logs"  # the generator's Hydra run folder in an output root (conf/dataset.yaml)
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


def _content_hash(shard: Path) -> str | None:
    info = read_json(shard / DATASET_JSON) if (shard / DATASET_JSON).is_file() else None
    return info.get("content_hash") if isinstance(info, dict) else None


def _plan(shards: list[Path]) -> list[_Item]:
    # Shards passed verify_dataset, so every sample is complete (no incomplete ones to skip).
    per_shard = [list_complete_stems(s) for s in shards]
    hashes = [_content_hash(s) for s in shards]
    taken: dict[int, int] = {}  # image index -> shard that holds it
    items: list[_Item] = []
    collided: list[_Item] = []
    for i, (shard, stems) in enumerate(zip(shards, per_shard, strict=True)):
        for stem in stems:
            item = _Item(i, shard, stem, stem)
            if int(stem) in taken:
                first = taken[int(stem)]
                if hashes[i] is not None and hashes[i] == hashes[first]:
                    # Same config, same index: the very same image (overlapping shard.index ranges).
                    raise DatasetFileError(
                        f"merge_shards: shards {shards[first]} and {shard} both hold image {stem} of the same "
                        f"config (content_hash {hashes[i]}): the same image twice; merge each shard once"
                    )
                collided.append(item)
            else:
                taken[int(stem)] = i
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


@dataclass
class _Planned:
    """One merged sample, fully worked out before anything is written."""

    meta: dict[str, Any]
    dst_meta: Path
    links: list[tuple[Path, Path]]  # (source file in a shard, destination in staging)


def _under(base: Path, path: Path, what: str) -> Path:
    """``path`` resolved, if it lies inside ``base`` (resolved); else a one-line DatasetFileError."""
    resolved = path.resolve()
    if resolved != base and base not in resolved.parents:
        raise DatasetFileError(f"merge_shards: {what} {path} resolves outside {base}")
    return resolved


def _plan_files(items: list[_Item], staging: Path) -> list[_Planned]:
    """New metas and every (source, destination) pair; every name is checked before any write."""
    base = staging.resolve()
    fragment_ids: set[str] = set()
    renamed_frags: list[str] = []
    planned: list[_Planned] = []
    for item in items:
        shard = item.shard.resolve()
        where = f"{item.shard / META_DIR / item.old_stem}.json"
        meta = copy.deepcopy(read_meta(item.shard, item.old_stem))
        try:
            validate_meta(meta, where=where)
        except MetaError as exc:
            raise DatasetFileError(f"merge_shards: {exc}") from None
        new = item.new_stem
        meta["stem"], meta["image_id"], meta["index"] = new, int(new), int(new)
        meta["merged_from"] = {
            "shard": item.shard.name, "shard_index": item.shard_index, "stem": item.old_stem,
        }
        links: list[tuple[Path, Path]] = []
        for i, frag in enumerate(meta["fragments"]):
            old_fid = frag["fragment_id"]
            if frag["mesh_file"] != mesh_relpath(old_fid):
                raise DatasetFileError(f"merge_shards: {where}.fragments[{i}].mesh_file {frag['mesh_file']!r} "
                                       f"is not {mesh_relpath(old_fid)!r}")
            src_mesh = _under(shard, item.shard / frag["mesh_file"], "mesh")
            fid = _rekey_id(old_fid, item.old_stem, new)
            base_id, k = fid, 1
            while fid in fragment_ids:  # e.g. shards whose fragment ids do not start with the stem
                fid = f"{base_id}_m{k}"
                k += 1
            if fid != base_id:
                renamed_frags.append(f"{old_fid}->{fid}")
            check_fragment_id(fid, f"{where}.fragments[{i}].fragment_id (merged)")
            fragment_ids.add(fid)
            frag["fragment_id"] = fid
            frag["object_id"] = _rekey_id(frag["object_id"], item.old_stem, new)
            frag["mesh_file"] = mesh_relpath(fid)
            if not src_mesh.is_file():
                raise DatasetFileError(f"merge_shards: mesh missing in shard: {item.shard / mesh_relpath(old_fid)}")
            links.append((src_mesh, _under(base, staging / frag["mesh_file"], "merged mesh")))
        src, dst = sample_paths(item.shard, item.old_stem), sample_paths(staging, new)
        for s, d in zip(src.data_files(), dst.data_files(), strict=True):
            links.append((_under(shard, s, "sample file"), _under(base, d, "merged file")))
        planned.append(_Planned(meta, _under(base, dst.meta, "merged meta"), links))
    if renamed_frags:
        warnings.warn(
            f"merge_shards: {len(renamed_frags)} fragment ids collided and were renamed "
            f"({', '.join(renamed_frags[:5])}{', ...' if len(renamed_frags) > 5 else ''})",
            MergeCollisionWarning, stacklevel=4,
        )
    return planned


def _verify_shards(shards: list[Path]) -> dict[Path, dict[str, str]]:
    """Full verify of each shard (manifest checksums included); returns {resolved file: sha256}."""
    certified: dict[Path, dict[str, str]] = {}
    for shard in shards:
        check_dataset_dir(shard, "shard")
        if not (shard / MANIFEST_JSON).is_file():
            raise DatasetFileError(f"merge_shards: shard {shard} has no {MANIFEST_JSON}: it was never finalised "
                                   f"(let its job finish, or check it and run `datagen finalize {shard}`)")
        problems = verify_dataset(shard)
        if problems:
            raise DatasetFileError(
                f"merge_shards: shard {shard} fails verification ({len(problems)} problem(s), first: "
                f"{problems[0]}); run `datagen verify {shard}`"
            )
        root = shard.resolve()
        certified[root] = {rel: e.sha256 for rel, e in load_manifest(shard).items()}
    return certified


def _check_copies(planned: list[_Planned], staging: Path, certified: dict[Path, dict[str, str]]) -> None:
    """Every linked file in the merge has the bytes its shard's manifest certified.

    Closes the window between verifying a shard and linking its files: the merged manifest must never
    certify bytes that no shard manifest did.
    """
    merged = load_manifest(staging)
    base = staging.resolve()
    for item in planned:
        for src, dst in item.links:
            shard = next(s for s in certified if s in src.parents)
            want = certified[shard].get(src.relative_to(shard).as_posix())
            got = merged.get(dst.relative_to(base).as_posix())
            if want is None or got is None or got.sha256 != want:
                raise DatasetFileError(f"merge_shards: {src} changed during the merge (checksum differs from "
                                       "its shard manifest)")


def _merge_into(shards: list[Path], staging: Path, certified: dict[Path, dict[str, str]]) -> None:
    planned = _plan_files(_plan(shards), staging)
    for item in planned:
        for src, dst in item.links:
            atomic_link_or_copy(src, dst)
        atomic_write_json(item.dst_meta, item.meta)  # last: marks the merged sample complete
    atomic_write_json(staging / DATASET_JSON, _merged_dataset_json(shards))
    finalize_dataset(staging)
    _check_copies(planned, staging, certified)


def _blocking_entries(out_root: Path, shards: list[Path]) -> list[str]:
    """Entries of an existing ``out_root`` that a merge would clobber.

    Entries holding the shards themselves (the pipeline renders into ``<out>/shards/shard_NNN``) are
    fine as long as they do not use a name of the dataset layout, and so is ``logs/``: the generator's own
    Hydra run folder (``conf/dataset.yaml``: ``${output_dir}/logs/hydra``), which every sharded
    ``python -m datagen.generate ... shard.index=I`` leaves in the root it then merges into.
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
        if entry.name == _RUN_LOGS and entry.is_dir():
            continue
        if not holds_shard or entry.name in _LAYOUT_NAMES:
            blocking.append(entry.name)
    return blocking


def _move_into(staging: Path, out_root: Path) -> None:
    """Move the finished merge into place; the completion markers and the manifest go last.

    An absent or empty ``out_root`` is replaced in one rename. One that holds the shards gets the
    entries one by one; if a rename fails, the entries already moved go back, so ``out_root`` is never
    left half merged.
    """
    if not out_root.exists() or not any(out_root.iterdir()):
        if out_root.exists():
            out_root.rmdir()  # rename onto a directory is not portable
        staging.rename(out_root)  # one atomic step
        return
    last = [META_DIR, DATASET_JSON, ANNOTATIONS_DIR, MANIFEST_JSON]
    names = sorted(p.name for p in staging.iterdir())
    moved: list[str] = []
    try:
        for name in [n for n in names if n not in last] + [n for n in last if n in names]:
            os.rename(staging / name, out_root / name)
            moved.append(name)
    except BaseException:
        for name in reversed(moved):
            with contextlib.suppress(OSError):
                os.rename(out_root / name, staging / name)
        raise
    staging.rmdir()


def _check_out_root(out_root: Path) -> None:
    """Refuse an output whose path runs through a file or cannot be written, before any work."""
    for parent in [out_root, *out_root.parents]:
        if parent.exists() or parent.is_symlink():
            if not parent.is_dir():
                raise DatasetFileError(f"merge_shards: output {out_root}: {parent} is not a directory")
            if parent != out_root and not os.access(parent, os.W_OK | os.X_OK):
                raise DatasetFileError(f"merge_shards: output {out_root}: directory {parent} is not writable")
            if parent == out_root and not os.access(parent.parent, os.W_OK | os.X_OK):
                raise DatasetFileError(f"merge_shards: output {out_root}: directory {parent.parent} "
                                       "is not writable")
            return


def merge_shards(shard_roots: list[Path], out_root: Path) -> Path:
    """Merge shard datasets into ``out_root``, then write COCO, preview + manifest; returns ``out_root``.

    Every shard must pass :func:`verify_dataset` (its manifest checksums included) before anything is
    written, and every name and path of the merge is checked to lie under the output before the first
    write. ``out_root`` must not exist, be empty, or hold nothing but the shards themselves (e.g.
    ``out_root/shards/shard_000``). Files are hard-linked when the filesystem allows, else copied. The
    merge is built in a hidden sibling directory and moved into place at the end; on any error that
    directory is removed and ``out_root`` is left as it was.
    """
    shards = [Path(s) for s in shard_roots]
    given = Path(out_root)
    if not shards:
        raise ValueError("merge_shards: no shard directories given")
    _check_out_root(given.absolute())
    out_root = given.resolve()
    for s in shards:
        if not s.is_dir():
            raise DatasetFileError(f"merge_shards: shard directory does not exist: {s}")
        if out_root == s.resolve() or s.resolve() in out_root.parents:
            raise ValueError(f"merge_shards: out_root {given} must not be a shard or inside one ({s})")
    if len({s.resolve() for s in shards}) != len(shards):
        raise ValueError("merge_shards: the same shard is listed twice")
    blocking = _blocking_entries(out_root, shards)
    if blocking:
        raise ValueError(
            f"merge_shards: out_root {given} already holds {blocking[:5]}; it must be empty or hold "
            "only the shards"
        )
    certified = _verify_shards(shards)

    staging = out_root.parent / f".{out_root.name}.merge-partial"
    if staging.is_symlink() or staging.is_file():
        raise DatasetFileError(f"merge_shards: {staging} is in the way (not a directory left by a killed merge)")
    if staging.exists():  # left by a killed merge; nothing else uses this name
        shutil.rmtree(staging)
    created = [p for p in reversed(staging.parents) if not p.exists()]  # outermost first
    staging.mkdir(parents=True)
    try:
        _merge_into(shards, staging, certified)
        _move_into(staging, out_root)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)  # never leave a half merge behind
        for p in reversed(created):  # nor the parent directories this merge made
            with contextlib.suppress(OSError):
                p.rmdir()
        raise
    return given
