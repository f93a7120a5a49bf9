"""Finishing a dataset directory: COCO, preview and the checksum manifest, with checks first.

``finalize_dataset`` is what ``datagen finalize`` and ``merge_shards`` run. It refuses to certify a
directory that is not a dataset, whose samples do not decode, or whose files changed since an earlier
manifest was written (bit rot must be reported by ``verify``, not blessed by a fresh manifest).
"""
from __future__ import annotations

import os
from pathlib import Path

from datagen.writers.coco import build_coco
from datagen.writers.layout import COCO_JSON, MANIFEST_JSON, PREVIEW_PNG, DatasetFileError
from datagen.writers.manifest import load_manifest, sha256_file
from datagen.writers.preview import render_preview
from datagen.writers.sample import list_complete_stems, read_sample

# Files that finalize itself rebuilds: an earlier manifest may disagree with them.
DERIVED_FILES = frozenset({COCO_JSON, PREVIEW_PNG})


def check_dataset_dir(root: str | Path, what: str = "dataset") -> Path:
    """``root`` as a Path if it is a directory holding complete samples, else a one-line DatasetFileError."""
    root = Path(root)
    if not root.exists():
        raise DatasetFileError(f"{what} directory does not exist: {root}")
    if not root.is_dir():
        raise DatasetFileError(f"{what} is not a directory: {root}")
    if not list_complete_stems(root):
        raise DatasetFileError(f"{what} {root} holds no complete samples (meta/ empty or missing)")
    return root


def changed_since_manifest(root: Path) -> list[str]:
    """Files listed in an existing manifest (except derived ones) that are missing or changed."""
    if not (root / MANIFEST_JSON).is_file():
        return []
    problems = []
    for rel, entry in sorted(load_manifest(root).items()):
        if rel in DERIVED_FILES:
            continue
        p = root / rel
        if not p.is_file():
            problems.append(f"{rel} is missing")
        elif p.stat().st_size != entry.size or sha256_file(p) != entry.sha256:
            problems.append(f"{rel} changed (checksum mismatch)")
    return problems


def verify_leftovers(root: Path) -> list[str]:
    """Writer temp files and data files without a meta (samples a killed run never finished)."""
    from datagen.writers.layout import IMAGES_DIR, INSTANCES_DIR, MASKS_DIR, SKIPPED_TOP_DIRS, is_temp_name

    out = []
    for dirpath, dirnames, filenames in os.walk(root):
        if Path(dirpath) == root:
            dirnames[:] = [d for d in dirnames if d not in SKIPPED_TOP_DIRS]
        out += [f"temp file {(Path(dirpath) / n).relative_to(root).as_posix()}" for n in filenames if is_temp_name(n)]
    complete = set(list_complete_stems(root))
    for sub in (IMAGES_DIR, MASKS_DIR, INSTANCES_DIR):
        d = root / sub
        if d.is_dir():
            out += [f"incomplete sample {sub}/{p.name}" for p in sorted(d.glob("*.png")) if p.stem not in complete]
    return sorted(out)


def finalize_dataset(root: str | Path, max_preview: int = 24) -> Path:
    """Check every sample, then write COCO, preview and manifest (last, so it covers the others)."""
    from datagen.writers.atomic import atomic_save_png, atomic_write_json
    from datagen.writers.manifest import write_manifest

    root = check_dataset_dir(root)
    # Leftovers of a killed run are not data: certifying them would make `verify` fail on its own manifest.
    leftovers = verify_leftovers(root)
    if leftovers:
        raise DatasetFileError(f"{root}: {len(leftovers)} leftover(s) of an interrupted run (first: {leftovers[0]}); "
                               "rerun the job to finish it before finalising")
    changed = changed_since_manifest(root)
    if changed:
        raise DatasetFileError(
            f"{root / MANIFEST_JSON}: {len(changed)} file(s) changed since it was written (first: {changed[0]}); "
            f"refusing to certify them: run `datagen verify {root}`"
        )
    for stem in list_complete_stems(root):
        read_sample(root, stem)  # decodes every file and checks the meta: raises naming the file
    # Everything is computed before the first write, so a bad sample leaves the directory as it was.
    coco = build_coco(root)
    sheet = render_preview(root, max_images=max_preview)
    atomic_write_json(root / COCO_JSON, coco, sort_keys=True, indent=None)
    atomic_save_png(root / PREVIEW_PNG, sheet)
    return write_manifest(root)
