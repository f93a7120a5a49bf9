"""The broken outline redrawn where the side presses touched it (vision + touch, paper section IV.C).

A side press knows, per column of its frame, where the fracture face lies: the press centre (where the
gel first touched, from the finger's stroke), the column's offset along the edge and the face's recess
behind the first touch (``FacePatch.recess``). The outline a camera sees from above is the face's most
protruding point across the thickness, so each touched column gives one top-view edge point to the
robot's pose error (0.3 mm), where the index image's outline carries its own segmentation error (0.75 mm
in the noise model). ``fuse_touched_edge`` moves each broken-outline point along its normal towards the
median of the touched edge points beside it, by the inverse-variance weight of touch against vision;
untouched points and the intact outline stay as seen.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from reassembly import _validate as v
from reassembly.face_match import FacePatch
from reassembly.geometry import tangents_and_inward_normals


@dataclass(frozen=True)
class TouchOutlineConfig:
    """``search_mm``: how far off the seen outline a touched edge point may lie and still correct it (the
    mask's error plus the press's). ``along_mm``: the strip along the outline point's normal the points
    are taken from. ``smooth_points``: the correction is averaged over this many outline points either
    side (0.5 mm spacing), so that one column's error does not kink the outline. ``vision_sigma_mm`` /
    ``touch_sigma_mm``: the two sources' errors; a point moves by sv^2 / (sv^2 + st^2) of the offset (0.75 mm
    mask noise against the presses' 0.3 mm pose error: 0.86; an exact 0.25 mm/px silhouette: 0.15)."""

    search_mm: float = 2.5
    along_mm: float = 0.5
    min_points: int = 3
    smooth_points: int = 2
    vision_sigma_mm: float = 0.75
    touch_sigma_mm: float = 0.3

    def __post_init__(self) -> None:
        v.positive(self, "search_mm", "along_mm", "vision_sigma_mm", "touch_sigma_mm")

    @property
    def touch_weight(self) -> float:
        return self.vision_sigma_mm**2 / (self.vision_sigma_mm**2 + self.touch_sigma_mm**2)

    @property
    def fused_sigma_mm(self) -> float:
        """The error of a point moved by ``touch_weight``: the two sources' combined sd."""
        return 1.0 / np.sqrt(1.0 / self.vision_sigma_mm**2 + 1.0 / self.touch_sigma_mm**2)


def touched_edge_points(patches: Sequence[FacePatch]) -> np.ndarray:
    """(M, 2) top-view edge points, fragment mm: per touched column, the press line moved back by the
    column's smallest recess (the face's outermost point across the thickness)."""
    out = []
    for p in patches:
        if p.recess is None:
            continue
        cols = np.flatnonzero(np.isfinite(p.recess).any(axis=0))
        if not len(cols):
            continue
        r = np.nanmin(p.recess[:, cols], axis=0)  # NaN off the contact
        s = p.s0_mm + cols * p.step_mm
        out.append(p.centre_mm[None, :] + s[:, None] * p.axis[None, :] + r[:, None] * p.normal[None, :])
    return np.vstack(out) if out else np.zeros((0, 2))


def fuse_touched_edge(contour_mm: np.ndarray, broken: np.ndarray, patches: Sequence[FacePatch],
                      config: TouchOutlineConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The closed CCW outline with its broken points moved onto the touched edge; also the flags of the
    points that moved. Raises on mismatched shapes (one line, naming the argument)."""
    cfg = config or TouchOutlineConfig()
    pts, flags = v.outline_with_flags("fuse_touched_edge", contour_mm, broken, min_points=8)
    touch = touched_edge_points(patches)
    moved = np.zeros(len(pts), dtype=bool)
    if not len(touch):
        return pts.copy(), moved
    tangent, inward = tangents_and_inward_normals(pts)
    tree = cKDTree(touch)
    offset = np.zeros(len(pts))
    for i in np.flatnonzero(flags):
        near = tree.query_ball_point(pts[i], cfg.search_mm)
        if len(near) < cfg.min_points:
            continue
        d = touch[near] - pts[i]
        strip = np.abs(d @ tangent[i]) <= cfg.along_mm
        if strip.sum() < cfg.min_points:
            continue
        offset[i] = float(np.median(d[strip] @ inward[i]))
        moved[i] = True
    if cfg.smooth_points > 0 and moved.any():
        k = cfg.smooth_points
        idx = (np.arange(len(pts))[:, None] + np.arange(-k, k + 1)[None, :]) % len(pts)
        w = moved[idx].astype(float)
        smooth = (offset[idx] * w).sum(axis=1) / np.maximum(w.sum(axis=1), 1.0)
        offset = np.where(moved, smooth, 0.0)
    return pts + cfg.touch_weight * offset[:, None] * inward, moved
