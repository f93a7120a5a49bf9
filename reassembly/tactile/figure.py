"""Figure-9-style panel: RGB frame | edge mask | gradient field | height map, side by side."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from reassembly.types import TactileProfile


def _label(img: np.ndarray, text: str) -> np.ndarray:
    out = img.copy()
    cv2.putText(out, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 2, cv2.LINE_AA)
    cv2.putText(out, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return out


def gradient_image(gradient: np.ndarray, scale: float | None = None) -> np.ndarray:
    """BGR rendering of (gx, gy): hue = direction, brightness = magnitude (normal-map style)."""
    gx, gy = gradient[..., 0], gradient[..., 1]
    mag = np.hypot(gx, gy)
    scale = scale or float(np.percentile(mag, 99.5)) or 1.0
    hsv = np.zeros(gradient.shape[:2] + (3,), np.uint8)
    hsv[..., 0] = ((np.arctan2(gy, gx) + np.pi) / (2 * np.pi) * 179).astype(np.uint8)
    hsv[..., 1] = 255
    hsv[..., 2] = np.clip(mag / scale * 255, 0, 255).astype(np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)


def height_image(height_mm: np.ndarray) -> np.ndarray:
    lo, hi = 0.0, max(float(height_mm.max()), 1e-6)
    u8 = np.clip((height_mm - lo) / (hi - lo) * 255, 0, 255).astype(np.uint8)
    return cv2.applyColorMap(u8, cv2.COLORMAP_VIRIDIS)


def profile_figure(profile: TactileProfile) -> np.ndarray:
    """BGR uint8 image of the four panels."""
    h, w = profile.contact_mask.shape
    rgb = profile.rgb if profile.rgb is not None else np.zeros((h, w, 3), np.uint8)
    rgb = np.asarray(rgb)
    if rgb.dtype == np.uint16:
        rgb = (rgb >> 8).astype(np.uint8)
    elif rgb.dtype != np.uint8:
        rgb = np.clip(rgb * 255, 0, 255).astype(np.uint8)
    edge = np.zeros((h, w, 3), np.uint8)
    edge[profile.contact_mask] = (60, 60, 60)
    edge[profile.edge_mask] = (255, 255, 255)
    panels = [
        _label(np.ascontiguousarray(rgb[..., ::-1]), "RGB"),
        _label(edge, "edge mask"),
        _label(gradient_image(profile.gradient), "gradient"),
        _label(height_image(profile.height_mm), f"height (max {profile.height_mm.max():.2f} mm)"),
    ]
    return np.concatenate(panels, axis=1)


def write_profile_figure(profile: TactileProfile, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), profile_figure(profile)):
        raise OSError(f"{path}: could not write the figure")
    return path


def save_profile_npz(profile: TactileProfile, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        path,
        contact_mask=profile.contact_mask,
        edge_mask=profile.edge_mask,
        gradient=profile.gradient.astype(np.float32),
        height_mm=profile.height_mm.astype(np.float32),
        mm_per_px=np.float64(profile.mm_per_px),
    )
    return path
