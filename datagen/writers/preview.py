"""Contact sheet of a dataset: each cell shows the image with instance contours next to its coloured
instance mask (like the paper's fig. 5), labelled with the stem and the materials present."""
from __future__ import annotations

import colorsys
import math
from pathlib import Path

import cv2
import numpy as np

from datagen.writers.atomic import atomic_save_png
from datagen.writers.layout import PREVIEW_PNG, sample_paths
from datagen.writers.readers import read_png
from datagen.writers.sample import list_complete_stems, read_instances, read_meta

LABEL_HEIGHT = 18
_GAP = 4
_BG = (32, 32, 32)


def instance_color(instance_id: int) -> tuple[int, int, int]:
    """Stable, well-separated RGB colour per instance id (golden-ratio hue walk)."""
    hue = (instance_id * 0.618033988749895) % 1.0
    r, g, b = colorsys.hsv_to_rgb(hue, 0.85, 1.0)
    return int(r * 255), int(g * 255), int(b * 255)


def _fit(img: np.ndarray, size: tuple[int, int], interp: int) -> np.ndarray:
    """Letterbox ``img`` into (w, h) keeping its aspect ratio."""
    w, h = size
    scale = min(w / img.shape[1], h / img.shape[0])
    nw, nh = max(1, round(img.shape[1] * scale)), max(1, round(img.shape[0] * scale))
    resized = cv2.resize(img, (nw, nh), interpolation=interp)
    out = np.zeros((h, w, *img.shape[2:]), dtype=img.dtype)
    y0, x0 = (h - nh) // 2, (w - nw) // 2
    out[y0:y0 + nh, x0:x0 + nw] = resized
    return out


def _cell(rgb: np.ndarray, inst: np.ndarray, label: str, tile: tuple[int, int]) -> np.ndarray:
    tw, th = tile
    # Nearest-neighbour keeps instance ids intact when shrinking the map.
    inst_s = _fit(inst, tile, cv2.INTER_NEAREST)
    img_s = _fit(rgb, tile, cv2.INTER_AREA).copy()
    mask_rgb = np.zeros((th, tw, 3), np.uint8)
    for iid in np.unique(inst_s):
        if iid == 0:
            continue
        binary = (inst_s == iid).astype(np.uint8)
        color = instance_color(int(iid))
        mask_rgb[binary > 0] = color
        # Light tint plus a crisp contour: transparent shards are nearly invisible in the raw image.
        img_s[binary > 0] = (0.65 * img_s[binary > 0] + 0.35 * np.array(color)).astype(np.uint8)
        contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(img_s, contours, -1, color, 1, lineType=cv2.LINE_AA)
    cell = np.full((th + LABEL_HEIGHT, 2 * tw, 3), _BG, np.uint8)
    cell[:th, :tw] = img_s
    cell[:th, tw:] = mask_rgb
    cv2.putText(cell, label, (3, th + LABEL_HEIGHT - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (235, 235, 235), 1,
                cv2.LINE_AA)
    return cell


def _pick(stems: list[str], n: int) -> list[str]:
    """Evenly spread, deterministic subset so a big dataset's sheet shows its whole index range."""
    if len(stems) <= n:
        return stems
    idx = np.linspace(0, len(stems) - 1, n).round().astype(int)
    return [stems[i] for i in idx]


def preview_size(n_images: int, cols: int = 6, tile: tuple[int, int] = (256, 192)) -> tuple[int, int]:
    """(width, height) in pixels of the sheet for ``n_images`` cells."""
    c = min(cols, n_images)
    r = math.ceil(n_images / cols)
    return c * 2 * tile[0] + (c + 1) * _GAP, r * (tile[1] + LABEL_HEIGHT) + (r + 1) * _GAP


def render_preview(
    root: str | Path, max_images: int = 24, cols: int = 6, tile: tuple[int, int] = (256, 192),
) -> np.ndarray:
    """The contact sheet of up to ``max_images`` samples as an (H, W, 3) uint8 RGB array."""
    root = Path(root)
    for name, value in (("max_images", max_images), ("cols", cols)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"write_preview: {name} must be an integer >= 1, got {value!r}")
    stems = _pick(list_complete_stems(root), max_images)
    if not stems:
        raise ValueError(f"write_preview: no complete samples under {root}")
    w, h = preview_size(len(stems), cols, tile)
    sheet = np.full((h, w, 3), _BG, np.uint8)
    for k, stem in enumerate(stems):
        meta = read_meta(root, stem)
        materials = sorted({f.get("material", "?") for f in meta.get("fragments", [])})
        label = f"{stem}  {', '.join(materials) if materials else 'no fragments'}"
        rgb = read_png(sample_paths(root, stem).image, color=True)
        cell = _cell(rgb, read_instances(root, stem), label, tile)
        r, c = divmod(k, cols)
        y = _GAP + r * (tile[1] + LABEL_HEIGHT + _GAP)
        x = _GAP + c * (2 * tile[0] + _GAP)
        sheet[y:y + cell.shape[0], x:x + cell.shape[1]] = cell
    return sheet


def check_preview_out(out_png: str | Path) -> Path:
    """``out_png`` if a PNG can be written there, else a one-line ValueError naming it."""
    out = Path(out_png)
    if out.is_dir():
        raise ValueError(f"preview --out: {out} is a directory; give a file name like {out / PREVIEW_PNG}")
    if out.suffix.lower() != ".png":
        raise ValueError(f"preview --out: {out} must end in .png")
    parent = out.parent
    if not parent.exists():
        raise ValueError(f"preview --out: parent directory {parent} does not exist")
    if not parent.is_dir():
        raise ValueError(f"preview --out: {parent} is not a directory")
    return out


def write_preview(
    root: str | Path, out_png: str | Path | None = None, max_images: int = 24, cols: int = 6,
    tile: tuple[int, int] = (256, 192),
) -> Path:
    """Write a contact sheet of up to ``max_images`` samples (default ``<root>/preview.png``)."""
    root = Path(root)
    out = Path(out_png) if out_png is not None else root / PREVIEW_PNG
    if out.is_dir():  # checked before the work: os.replace onto a directory fails after it
        raise ValueError(f"write_preview: {out} is a directory, expected a .png file name")
    return atomic_save_png(out, render_preview(root, max_images, cols, tile))
