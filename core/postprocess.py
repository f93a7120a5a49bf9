"""Mask post-processing and interaction points. numpy + OpenCV only (no torch, no onnxruntime): the
segmenter contract (core.contracts.segmenter) decodes with it, so training's evaluation and the rig
post-process one way.  ``training.postprocess`` re-exports this module.

Pipeline (paper IV.A): smooth the probability map, threshold, fill small holes and drop specks by
connected-component area (area rules, unlike an opening, never erode thin boundaries), keep fragments
above an area threshold, then per fragment the contour and the endpoints of its longest chord.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import cv2
import numpy as np


@dataclass(frozen=True)
class PostprocessParams:
    """Parameters stored with exported models so the rig post-processes exactly like evaluation."""

    threshold: float = 0.5
    smooth_sigma: float = 1.0  # Gaussian sigma in px on the probability map; 0 disables
    min_hole_area: int = 64  # background holes smaller than this (px) are filled
    min_speck_area: int = 32  # foreground specks smaller than this (px) are removed
    min_fragment_area: int = 200  # area filter for multiple-fragment scenes (px)
    max_fragments: int = 0  # 0 = keep all, else the largest N

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> PostprocessParams:
        d = dict(d or {})
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"postprocess: unknown field(s) {sorted(unknown)}")
        return cls(**d)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class Fragment:
    """One detected fragment: its mask, outer contour (x, y pixel coords) and interaction points."""

    mask: np.ndarray
    contour: np.ndarray  # (K, 2) int, x/y
    points: np.ndarray  # (2, 2) float, endpoints of the longest chord, x/y
    area: int
    bbox: tuple[int, int, int, int]  # x, y, w, h
    centroid: tuple[float, float] = field(default=(0.0, 0.0))

    def to_json(self) -> dict[str, Any]:
        return {
            "area": int(self.area),
            "bbox": [int(v) for v in self.bbox],
            "centroid": [float(v) for v in self.centroid],
            "points": self.points.astype(float).tolist(),
            "chord_length": float(np.linalg.norm(self.points[0] - self.points[1])),
            "contour": self.contour.astype(int).tolist(),
        }


def smooth_probability(prob: np.ndarray, sigma: float) -> np.ndarray:
    prob = np.asarray(prob, dtype=np.float32)
    if sigma <= 0:
        return prob
    return cv2.GaussianBlur(prob, (0, 0), sigmaX=float(sigma), borderType=cv2.BORDER_REPLICATE)


def remove_small_components(mask: np.ndarray, min_area: int) -> np.ndarray:
    """Drop 8-connected foreground components smaller than ``min_area`` px."""
    mask = mask.astype(bool)
    if min_area <= 0 or not mask.any():
        return mask
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    keep = np.zeros(n, dtype=bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_area
    return keep[labels]


def fill_small_holes(mask: np.ndarray, max_area: int) -> np.ndarray:
    """Fill background components (4-connected) smaller than ``max_area`` px not touching the border."""
    mask = mask.astype(bool)
    if max_area <= 0:
        return mask
    bg = (~mask).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(bg, connectivity=4)
    h, w = mask.shape
    x, y, bw, bh, area = (stats[:, i] for i in range(5))
    touches = (x == 0) | (y == 0) | (x + bw >= w) | (y + bh >= h)
    fill = (area < max_area) & ~touches
    fill[0] = False  # label 0 is the foreground here
    return mask | fill[labels]


def clean_mask(prob: np.ndarray, params: PostprocessParams) -> np.ndarray:
    """Probability map (H, W) in [0, 1] -> cleaned boolean mask."""
    if prob.ndim != 2:
        raise ValueError(f"probability map must be 2-D (H, W), got shape {prob.shape}")
    m = smooth_probability(prob, params.smooth_sigma) >= params.threshold
    m = fill_small_holes(m, params.min_hole_area)
    return remove_small_components(m, params.min_speck_area)


def longest_chord(points: np.ndarray) -> np.ndarray:
    """Endpoints (2, 2) of the longest segment between any two of ``points`` (K, 2).

    The diameter of a point set is attained on its convex hull, so only hull vertices are compared
    (O(h^2) with h small for fragment contours). Ties resolve to the first pair found.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        raise ValueError("longest_chord: empty point set")
    if len(pts) == 1:
        return np.repeat(pts, 2, axis=0)
    hull = cv2.convexHull(pts.astype(np.float32)).reshape(-1, 2).astype(np.float64)
    if len(hull) < 2:
        hull = pts
    d = np.linalg.norm(hull[:, None, :] - hull[None, :, :], axis=-1)
    i, j = np.unravel_index(int(np.argmax(d)), d.shape)
    a, b = hull[i], hull[j]
    # Canonical order (smaller x, then y first) so outputs are stable across runs.
    return np.stack((a, b)) if (a[0], a[1]) <= (b[0], b[1]) else np.stack((b, a))


def extract_fragments(mask: np.ndarray, params: PostprocessParams | None = None) -> list[Fragment]:
    """Split a boolean mask into fragments (8-connected), area-filter them, and compute points."""
    params = params or PostprocessParams()
    mask = np.asarray(mask).astype(bool)
    n, labels, stats, cents = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    order = sorted(range(1, n), key=lambda k: -int(stats[k, cv2.CC_STAT_AREA]))
    frags: list[Fragment] = []
    for k in order:
        area = int(stats[k, cv2.CC_STAT_AREA])
        if area < params.min_fragment_area:
            continue
        comp = labels == k
        contours, _ = cv2.findContours(comp.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        contour = max(contours, key=cv2.contourArea).reshape(-1, 2)
        bbox = tuple(int(v) for v in stats[k, :4])
        frags.append(
            Fragment(comp, contour, longest_chord(contour), area, bbox, (float(cents[k][0]), float(cents[k][1])))
        )
        if params.max_fragments and len(frags) >= params.max_fragments:
            break
    return frags


def postprocess(prob: np.ndarray, params: PostprocessParams | None = None) -> tuple[np.ndarray, list[Fragment]]:
    """Probability map -> (final mask restricted to kept fragments, fragments)."""
    params = params or PostprocessParams()
    cleaned = clean_mask(prob, params)
    frags = extract_fragments(cleaned, params)
    final = np.zeros(cleaned.shape, dtype=bool)
    for f in frags:
        final |= f.mask
    return final, frags


def overlay(image_rgb: np.ndarray, mask: np.ndarray, frags: list[Fragment]) -> np.ndarray:
    """RGB uint8 visualisation: tinted mask, contours in green, chord endpoints in red."""
    img = np.ascontiguousarray(image_rgb[..., :3]).astype(np.uint8).copy()
    tint = img.copy()
    tint[mask.astype(bool)] = (0, 120, 255)
    img = cv2.addWeighted(img, 0.6, tint, 0.4, 0)
    for f in frags:
        cv2.drawContours(img, [f.contour.reshape(-1, 1, 2).astype(np.int32)], -1, (0, 255, 0), 1)
        p, q = (tuple(int(round(v)) for v in pt) for pt in f.points)
        cv2.line(img, p, q, (255, 255, 0), 1)
        for pt in (p, q):
            cv2.circle(img, pt, 3, (255, 0, 0), -1)
    return img
