"""PNG of reassembled contours over the ground truth (OpenCV drawing)."""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import cv2
import numpy as np

from reassembly.assembly import AssemblyPlan
from reassembly.contour import FusedContour
from reassembly.geometry import apply_transform

_COLOURS = [(230, 25, 75), (60, 180, 75), (0, 130, 200), (245, 130, 48), (145, 30, 180), (70, 240, 240),
            (240, 50, 230), (210, 245, 60)]


def render_assembly(plan: AssemblyPlan, fragments: Mapping[str, FusedContour], path: str | Path,
                    gt_poses: Mapping[str, np.ndarray] | None = None, size_px: int = 900) -> np.ndarray:
    """Draw each assembly: ground truth filled grey (when ``gt_poses`` is given, the assembly is put
    in the world frame through its anchor), estimated contours in colour; write PNG, return BGR image."""
    layers: list[tuple[np.ndarray, tuple[int, int, int], bool]] = []
    offset = 0.0
    for a in plan.assemblies:
        world = gt_poses[a.anchor] if gt_poses is not None and a.anchor in gt_poses else np.eye(3)
        est = [(p.id, apply_transform(world @ p.transform, fragments[p.id].points_mm)) for p in a.placements]
        shift = np.array([offset, 0.0])
        if gt_poses is not None:
            for p in a.placements:
                if p.id in gt_poses:
                    layers.append((apply_transform(gt_poses[p.id], fragments[p.id].points_mm) + shift,
                                   (200, 200, 200), True))
        for k, (_, pts) in enumerate(est):
            layers.append((pts + shift, _COLOURS[k % len(_COLOURS)], False))
        span = np.vstack([pts for _, pts in est])
        offset += float(span[:, 0].max() - span[:, 0].min()) * 1.2 if gt_poses is None else 0.0
    img = np.full((size_px, size_px, 3), 255, np.uint8)
    if layers:
        allp = np.vstack([pts for pts, _, _ in layers])
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        scale = 0.9 * size_px / max(float(np.max(hi - lo)), 1e-9)
        centre = (lo + hi) / 2

        def to_px(p: np.ndarray) -> np.ndarray:
            return np.round((p - centre) * scale + size_px / 2).astype(np.int32).reshape(-1, 1, 2)

        for pts, colour, filled in layers:
            if filled:
                cv2.fillPoly(img, [to_px(pts)], colour)
        for pts, colour, filled in layers:
            if not filled:
                cv2.polylines(img, [to_px(pts)], True, colour, 2, cv2.LINE_AA)
    cv2.imwrite(str(path), img)
    return img
