"""Reading frames and checking shapes, with one-line errors that name the file or field."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from reassembly.tactile.errors import TactileInputError


def read_rgb(path: str | Path) -> np.ndarray:
    """An RGB image (H, W, 3) from disk at its own bit depth: uint8, or uint16 for a 16-bit PNG/TIFF.

    Read unchanged (not ``IMREAD_COLOR``, which cuts 16-bit frames to 8 bits and silently turns a
    grey-level image into three equal channels); OpenCV reads BGR(A), we return RGB.  A grey-level
    frame is refused: photometric stereo needs the three colour channels of a GelSight frame.
    """
    path = Path(path)
    if not path.is_file():
        raise TactileInputError(f"{path}: no such file")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise TactileInputError(f"{path}: not a readable image")
    if img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 1):
        raise TactileInputError(f"{path}: grey-level image; a GelSight frame needs three colour channels (RGB)")
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise TactileInputError(f"{path}: expected an RGB image, got shape {img.shape}")
    if img.dtype not in (np.uint8, np.uint16):
        raise TactileInputError(f"{path}: expected 8- or 16-bit channels, got {img.dtype}")
    rgb = img[..., 2::-1].copy()  # drops an alpha channel too
    check_colour(rgb, str(path))
    return rgb


def check_colour(rgb: np.ndarray, name: str) -> None:
    """Refuse an image whose three channels are identical (a grey-level frame saved as RGB)."""
    if rgb[..., 0].size and np.array_equal(rgb[..., 0], rgb[..., 1]) and np.array_equal(rgb[..., 1], rgb[..., 2]):
        raise TactileInputError(f"{name}: grey-level image (R = G = B); a GelSight frame needs colour")


def read_mask(path: str | Path) -> np.ndarray:
    path = Path(path)
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) if path.is_file() else None
    if img is None:
        raise TactileInputError(f"{path}: not a readable mask image")
    return img > 127


def as_rgb_float(img: np.ndarray, name: str) -> np.ndarray:
    """(H, W, 3) uint8, uint16 or float in [0, 1] -> float64 in [0, 1]."""
    arr = np.asarray(img)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise TactileInputError(f"{name}: expected an (H, W, 3) RGB image, got shape {arr.shape}")
    if arr.dtype == np.uint8:
        return arr.astype(np.float64) / 255.0
    if arr.dtype == np.uint16:
        return arr.astype(np.float64) / 65535.0
    if not np.issubdtype(arr.dtype, np.floating):
        raise TactileInputError(f"{name}: expected uint8, uint16 or float, got {arr.dtype}")
    if not np.isfinite(arr).all():
        raise TactileInputError(f"{name}: contains NaN or inf")
    return arr.astype(np.float64)
