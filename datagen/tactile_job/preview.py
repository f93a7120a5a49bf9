"""The tactile dataset's contact sheet (preview.png): frames next to their ground-truth contact masks."""
from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from datagen.tactile_io import PREVIEW_PNG, list_tactile_frames, read_tactile_frame
from datagen.writers.atomic import atomic_save_png


def _pick(ids: list[str], n: int) -> list[str]:
    if len(ids) <= n:
        return ids
    return [ids[i] for i in np.linspace(0, len(ids) - 1, n).round().astype(int)]


def write_tactile_preview(root: Path, max_frames: int = 24, cols: int = 4, tile: tuple[int, int] = (200, 150)) -> Path:
    """Contact sheet: each cell is the frame next to the frame tinted by its ground-truth contact mask."""
    ids = _pick(list_tactile_frames(root), max_frames)
    if not ids:
        raise ValueError(f"write_tactile_preview: no complete frames under {root}")
    tw, th, label_h, gap = tile[0], tile[1], 16, 4
    rows = math.ceil(len(ids) / cols)
    c = min(cols, len(ids))
    sheet = np.full((rows * (th + label_h + gap) + gap, c * (2 * tw + gap) + gap, 3), 32, np.uint8)
    for n, fid in enumerate(ids):
        rgb, _bg, mask, _h, _g, meta = read_tactile_frame(root, fid)
        img = cv2.resize(rgb, (tw, th), interpolation=cv2.INTER_AREA)
        m = cv2.resize(mask.astype(np.uint8), (tw, th), interpolation=cv2.INTER_NEAREST)
        over = img.copy()
        over[m > 0] = (0.45 * over[m > 0] + 0.55 * np.array([255, 230, 0])).astype(np.uint8)
        contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(over, contours, -1, (255, 255, 255), 1, lineType=cv2.LINE_AA)
        r, col = divmod(n, cols)
        y, x = gap + r * (th + label_h + gap), gap + col * (2 * tw + gap)
        sheet[y:y + th, x:x + tw] = img
        sheet[y:y + th, x + tw:x + 2 * tw] = over
        label = f"{fid} {meta.get('material', '?')} {meta.get('press_depth_mm', 0):.2f}mm"
        cv2.putText(sheet, label, (x + 2, y + th + label_h - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (235, 235, 235),
                    1, cv2.LINE_AA)
    return atomic_save_png(root / PREVIEW_PNG, sheet)
