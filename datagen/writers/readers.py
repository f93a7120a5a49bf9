"""Decoding of single dataset files with errors that name the file.

cv2.imread returns None for anything it cannot read, and np.load raises assorted exceptions; both are
turned into :class:`DatasetFileError` so that a corrupt file in a 27K-image dataset is easy to find.
"""
from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from datagen.writers.layout import DatasetFileError


def _read_bytes(path: Path) -> bytes:
    if not path.is_file():
        raise DatasetFileError(f"missing file: {path}")
    try:
        return path.read_bytes()
    except OSError as exc:
        raise DatasetFileError(f"cannot read {path}: {exc}") from exc


def read_png(path: str | Path, *, color: bool = False) -> np.ndarray:
    """Decode a PNG unchanged (bit depth kept). ``color=True`` returns RGB (H, W, 3) uint8."""
    path = Path(path)
    data = _read_bytes(path)
    flags = cv2.IMREAD_COLOR if color else cv2.IMREAD_UNCHANGED
    arr = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), flags) if data else None
    if arr is None:
        raise DatasetFileError(f"cannot decode image (corrupt or not an image): {path}")
    if color:
        arr = cv2.cvtColor(arr, cv2.COLOR_BGR2RGB)
    return arr


def read_gray_png(path: str | Path, dtype: type[np.generic], what: str) -> np.ndarray:
    """Decode a single-channel PNG and insist on its dtype (uint8 masks, uint16 instance maps)."""
    path = Path(path)
    arr = read_png(path)
    if arr.ndim != 2:
        raise DatasetFileError(f"{what} {path}: expected a single-channel PNG, got shape {arr.shape}")
    if arr.dtype != dtype:
        raise DatasetFileError(f"{what} {path}: expected {np.dtype(dtype)} PNG, got {arr.dtype}")
    return arr


def read_npy(path: str | Path) -> np.ndarray:
    """Load a .npy (never pickles)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetFileError(f"missing file: {path}")
    try:
        arr = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise DatasetFileError(f"cannot decode .npy (corrupt or truncated): {path}: {exc}") from exc
    if not isinstance(arr, np.ndarray):
        raise DatasetFileError(f"{path}: expected a single array in .npy, got {type(arr).__name__}")
    return arr


def read_json(path: str | Path) -> Any:
    """Load a JSON file."""
    path = Path(path)
    data = _read_bytes(path)
    try:
        return json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetFileError(f"cannot parse JSON {path}: {exc}") from exc
