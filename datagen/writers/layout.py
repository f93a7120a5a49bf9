"""Where each file of a TransFrag dataset lives (see docs/dataset_format.md).

Every other writer module asks this one for paths so the layout is defined exactly once.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

IMAGES_DIR = "images"
MASKS_DIR = "masks"
INSTANCES_DIR = "instances"
DEPTH_DIR = "depth"
META_DIR = "meta"
MESHES_DIR = "meshes"
ANNOTATIONS_DIR = "annotations"
DATASET_JSON = "dataset.json"
COCO_JSON = f"{ANNOTATIONS_DIR}/coco_instances.json"
MANIFEST_JSON = "manifest.json"
PREVIEW_PNG = "preview.png"
SHARDS_DIR = "shards"
"""Optional ``<root>/shards/``: the shard datasets a merged root was built from. Each is a dataset of its
own (own manifest), so the parent's manifest and verify skip this directory."""
TACTILE_DIR = "tactile"
"""Optional ``<root>/tactile/``: simulated GelSight frames of the fragments, a dataset with its own manifest."""
LOGS_DIR = "logs"
"""Run logs (Hydra, Blender): they change on every rerun and are not data."""
SKIPPED_TOP_DIRS = (SHARDS_DIR, TACTILE_DIR, LOGS_DIR)
"""Top-level directories that the dataset's manifest and verify do not cover."""

STEM_WIDTH = 6
"""Default zero padding of stems: 27,000 images need 5 digits; 6 leaves room for larger variants."""

_STEM_RE = re.compile(r"^[0-9]+$")

# Temp files are hidden, carry a fixed marker and end in ".tmp" so that cleanup_partial can find
# them without any risk of matching a real data file (real files never start with a dot).
TEMP_MARKER = ".tmp-"
TEMP_SUFFIX = ".tmp"


class DatasetFileError(ValueError):
    """A dataset file is missing, unreadable or does not decode to what the layout promises."""


def format_stem(index: int, width: int = STEM_WIDTH) -> str:
    """Zero-padded stem of a global image index, e.g. 17 -> "000017"."""
    if isinstance(index, bool) or not isinstance(index, int) or index < 0:
        raise ValueError(f"format_stem: index must be a non-negative int, got {index!r}")
    return str(index).zfill(width)


def check_stem(stem: str) -> str:
    """Return ``stem`` if it is a string of digits, else raise a one-line ValueError."""
    if not isinstance(stem, str) or not _STEM_RE.match(stem):
        raise ValueError(f"stem must be a non-empty string of digits like '000017', got {stem!r}")
    return stem


def is_temp_name(name: str) -> bool:
    """True for names produced by the atomic writers' temporary files."""
    return name.startswith(".") and TEMP_MARKER in name and name.endswith(TEMP_SUFFIX)


@dataclass(frozen=True)
class SamplePaths:
    """The five per-image files of one sample."""

    image: Path
    mask: Path
    instances: Path
    depth: Path
    meta: Path

    def data_files(self) -> tuple[Path, ...]:
        """The files that must exist before the meta JSON may be written."""
        return (self.image, self.mask, self.instances, self.depth)


def sample_paths(root: str | Path, stem: str) -> SamplePaths:
    root = Path(root)
    check_stem(stem)
    return SamplePaths(
        image=root / IMAGES_DIR / f"{stem}.png",
        mask=root / MASKS_DIR / f"{stem}.png",
        instances=root / INSTANCES_DIR / f"{stem}.png",
        depth=root / DEPTH_DIR / f"{stem}.npy",
        meta=root / META_DIR / f"{stem}.json",
    )


def mesh_relpath(fragment_id: str) -> str:
    """Dataset-relative path of a fragment mesh, as stored in meta ``mesh_file``."""
    return f"{MESHES_DIR}/{fragment_id}.ply"
