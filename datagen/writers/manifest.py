"""Checksummed list of every file in a finished dataset (sha256 + size).

Written last, so it certifies the dataset as a whole; verify uses it to find bit rot, truncated copies
and files that went missing in transfer.
"""
from __future__ import annotations

import hashlib
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from datagen.writers.atomic import atomic_write_json
from datagen.writers.layout import MANIFEST_JSON, SKIPPED_TOP_DIRS, DatasetFileError, is_temp_name
from datagen.writers.readers import read_json

MANIFEST_FORMAT = "transfrag-manifest"
MANIFEST_VERSION = 1
_CHUNK = 1 << 20


@dataclass(frozen=True)
class ManifestEntry:
    sha256: str
    size: int


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


def list_data_files(root: str | Path) -> list[str]:
    """Dataset-relative POSIX paths of all files except manifest.json, writer temp files and the
    ``shards/`` sub-datasets, sorted."""
    root = Path(root)
    rels: list[str] = []
    for dirpath, dirnames, filenames in os.walk(root):
        if Path(dirpath) == root:
            dirnames[:] = [d for d in dirnames if d not in SKIPPED_TOP_DIRS]
        for name in filenames:
            if is_temp_name(name):
                continue
            rel = (Path(dirpath) / name).relative_to(root).as_posix()
            if rel != MANIFEST_JSON:
                rels.append(rel)
    return sorted(rels)


def _hash_all(root: Path, rels: list[str], workers: int) -> list[ManifestEntry]:
    def one(rel: str) -> ManifestEntry:
        p = root / rel
        return ManifestEntry(sha256=sha256_file(p), size=p.stat().st_size)

    # hashlib releases the GIL on large buffers, so threads give real speed-up on 100K files.
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        return list(pool.map(one, rels))


def write_manifest(root: str | Path, *, workers: int = 8) -> Path:
    """Hash every data file under ``root`` and atomically write ``manifest.json``; returns its path."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetFileError(f"write_manifest: dataset directory does not exist: {root}")
    rels = list_data_files(root)
    entries = _hash_all(root, rels, workers)
    files = {rel: {"sha256": e.sha256, "size": e.size} for rel, e in zip(rels, entries, strict=True)}
    doc = {
        "format": MANIFEST_FORMAT, "version": MANIFEST_VERSION, "hash": "sha256", "file_count": len(files),
        "total_bytes": sum(e.size for e in entries), "files": files,
    }
    return atomic_write_json(root / MANIFEST_JSON, doc, sort_keys=True, indent=1)


def load_manifest(root: str | Path) -> dict[str, ManifestEntry]:
    """Read ``manifest.json`` into {relative path: entry}; raises DatasetFileError when absent/malformed."""
    path = Path(root) / MANIFEST_JSON
    doc = read_json(path)
    files = doc.get("files") if isinstance(doc, dict) else None
    if not isinstance(files, dict) or doc.get("format") != MANIFEST_FORMAT:
        raise DatasetFileError(f"{path}: not a {MANIFEST_FORMAT} file")
    if doc.get("version") != MANIFEST_VERSION:
        raise DatasetFileError(f"{path}: unsupported manifest version {doc.get('version')!r}")
    out: dict[str, ManifestEntry] = {}
    for rel, entry in doc["files"].items():
        parts = Path(rel).parts
        if not parts or Path(rel).is_absolute() or ".." in parts or "\\" in rel:
            # verify would otherwise hash (read) a file outside the dataset and call it a mismatch
            raise DatasetFileError(f"{path}: entry {rel!r} is not a path inside the dataset")
        try:
            out[rel] = ManifestEntry(sha256=str(entry["sha256"]), size=int(entry["size"]))
        except (KeyError, TypeError, ValueError):
            raise DatasetFileError(f"{path}: malformed entry for {rel!r}") from None
    return out


def check_manifest(root: str | Path, *, checksums: bool = True, workers: int = 8) -> list[str]:
    """Problems between ``manifest.json`` and the files on disk (empty list = all match)."""
    root = Path(root)
    try:
        manifest = load_manifest(root)
    except DatasetFileError as exc:
        return [str(exc)]
    problems: list[str] = []
    present: list[str] = []
    for rel, entry in sorted(manifest.items()):
        p = root / rel
        if not p.is_file():
            problems.append(f"manifest: file missing: {rel}")
        elif p.stat().st_size != entry.size:
            size = p.stat().st_size
            problems.append(f"manifest: size mismatch for {rel}: {size} bytes, manifest says {entry.size}")
        else:
            present.append(rel)
    if checksums:
        for rel, got in zip(present, _hash_all(root, present, workers), strict=True):
            if got.sha256 != manifest[rel].sha256:
                problems.append(f"manifest: checksum mismatch for {rel} (file changed or corrupt)")
    for rel in sorted(set(list_data_files(root)) - set(manifest)):
        problems.append(f"manifest: file not listed (written after the manifest?): {rel}")
    return problems
