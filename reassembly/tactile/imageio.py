"""Reading frames and checking shapes, with one-line errors that name the file or field."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from reassembly.tactile.errors import TactileInputError


def read_rgb(path: str | Path) -> np.ndarray:
    """An 8-bit RGB image (H, W, 3) from disk (OpenCV reads BGR; we flip)."""
    path = Path(path)
    if not path.is_file():
        raise TactileInputError(f"{path}: no such file")
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise TactileInputError(f"{path}: not a readable image")
    return img[..., ::-1].copy()


def read_mask(path: str | Path) -> np.ndarray:
    path = Path(path)
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) if path.is_file() else None
    if img is None:
        raise TactileInputError(f"{path}: not a readable mask image")
    return img > 127


def as_rgb_float(img: np.ndarray, name: str) -> np.ndarray:
    """(H, W, 3) uint8 or float in [0, 1] -> float64 in [0, 1]."""
    arr = np.asarray(img)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise TactileInputError(f"{name}: expected an (H, W, 3) RGB image, got shape {arr.shape}")
    if arr.dtype == np.uint8:
        return arr.astype(np.float64) / 255.0
    if not np.issubdtype(arr.dtype, np.floating):
        raise TactileInputError(f"{name}: expected uint8 or float, got {arr.dtype}")
    if not np.isfinite(arr).all():
        raise TactileInputError(f"{name}: contains NaN or inf")
    return arr.astype(np.float64)
