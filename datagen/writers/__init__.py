"""Dataset writers and readers: per-image files, COCO, authors' layout, manifest, verify, preview.

Nothing here imports bpy: these functions take the arrays a render produced and own everything that
happens to them on disk. The layout is documented in docs/dataset_format.md.
"""
from __future__ import annotations

from datagen.writers.atomic import (
    atomic_save_npy,
    atomic_save_png,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
    cleanup_partial,
)
from datagen.writers.authors_layout import export_authors_layout, read_authors_layout
from datagen.writers.coco import build_coco, write_coco
from datagen.writers.finalize import finalize_dataset
from datagen.writers.layout import DatasetFileError, format_stem, sample_paths
from datagen.writers.manifest import load_manifest, write_manifest
from datagen.writers.merge import MergeCollisionWarning, merge_shards
from datagen.writers.meta import MetaError, validate_meta
from datagen.writers.preview import write_preview
from datagen.writers.sample import Sample, is_sample_complete, list_complete_stems, read_sample, write_sample
from datagen.writers.verify import verify_dataset

__all__ = [
    "DatasetFileError", "MergeCollisionWarning", "MetaError", "Sample", "atomic_save_npy", "atomic_save_png",
    "atomic_write_bytes", "atomic_write_json", "atomic_write_text", "build_coco", "cleanup_partial",
    "export_authors_layout", "finalize_dataset", "format_stem", "is_sample_complete", "list_complete_stems",
    "load_manifest",
    "merge_shards", "read_authors_layout", "read_sample", "sample_paths", "validate_meta", "verify_dataset",
    "write_coco", "write_manifest", "write_preview", "write_sample",
]
