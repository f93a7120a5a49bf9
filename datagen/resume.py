"""Resuming into an output folder: the content hash of a job's config, and the refusal to mix two configs.

The image job (:mod:`datagen.pipeline`) and the tactile job (:mod:`datagen.tactile_job`) both write
``dataset.json`` with a ``content_hash`` first and render only what is missing on a rerun; a rerun
with a config that would change the files must not add them to the old ones.
"""
from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from datagen.ranges import ConfigError

DATASET_JSON = "dataset.json"


def content_hash(doc: Any, default: Callable[[Any], Any] | None = None) -> str:
    """16 hex digits of the SHA-256 of ``doc`` as sorted-key JSON (``default`` as in :func:`json.dumps`)."""
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=default).encode()).hexdigest()[:16]


def _read_json(path: Path) -> Any:
    return json.loads(path.read_text())


def check_resumable(root: Path, digest: str, holds: str, read: Callable[[Path], Any] = _read_json) -> None:
    """A ConfigError when ``root/dataset.json`` records another content hash than ``digest``.

    ``holds`` says what is there (``"a dataset made with a different config"``); ``read`` loads the file
    (a job may want its own one-line error for an unreadable one).
    """
    path = root / DATASET_JSON
    if not path.is_file():
        return
    previous = read(path).get("content_hash")
    if previous != digest:
        raise ConfigError(f"output_dir: {root} holds {holds} (content hash {previous} != {digest}); "
                          "use another output_dir or delete it")
