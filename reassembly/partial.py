"""Partial-fracture gap matching (paper section IV.E, experiment 4): vision only.

A nearly intact body with one or two missing pieces: the gap is found from the body's mask,
then each detached fragment's mask is aligned to each gap by centroid + rotation sweep and
scored with a weighted IoU / Chamfer combination (``shape_align``).

Gap finders (``find_gaps``):
* ``hull`` (default): convex hull of the body minus the body; right for convex objects (dishes,
  plates, the mouth of a tube) whose notch cuts into the outline;
* ``ellipse``: a least-squares ellipse fitted to the body's outline minus the body; right for round
  objects where the notch removes rim (the hull would cut the notch off at its chord);
* ``closing``: morphological closing minus the body, for non-convex bodies, with a kernel that
  must exceed the notch width;
* ``expected_outline``: a caller-supplied outline mask (a CAD silhouette, an earlier image);
* ``segmenter``: the Segment-Anything plug point. This module never imports segment_anything:
  give ``find_gaps`` any ``GapSegmenter``, e.g. one built by your own ``SamFactory`` from a
  checkpoint path.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

from reassembly import _validate as v
from reassembly.geometry import mask_to_contour
from reassembly.shape_align import AlignConfig, Alignment, RotationSweep, ShapeTemplate

GAP_METHODS: tuple[str, ...] = ("hull", "ellipse", "closing")


class GapSegmenter(Protocol):
    """Returns a bool mask of the missing region(s) given the scene image and the body mask."""

    def __call__(self, image: np.ndarray | None, body_mask: np.ndarray) -> np.ndarray: ...


SamFactory = Callable[[str], GapSegmenter]
"""Builds a GapSegmenter from a user checkpoint path (e.g. wrapping segment_anything's predictor)."""


def load_segmenter(factory: SamFactory, checkpoint_path: str) -> GapSegmenter:
    """The SAM hook: the caller's factory turns a checkpoint path into a segmenter."""
    return factory(checkpoint_path)


@dataclass
class GapConfig:
    method: str = "hull"
    closing_kernel_px: int = 41
    min_gap_area_px: int = 50  # smaller components are mask noise
    open_px: int = 3  # opening that strips the thin slivers a rasterised outline leaves along the body
    max_gaps: int = 4

    def __post_init__(self) -> None:
        v.one_of(self, "method", GAP_METHODS)
        v.positive_int(self, "closing_kernel_px", "min_gap_area_px", "open_px", "max_gaps")


def _expected_outline(body: np.ndarray, cfg: GapConfig) -> np.ndarray:
    out = np.zeros(body.shape, np.uint8)
    if cfg.method == "closing":
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (cfg.closing_kernel_px,) * 2)
        return cv2.morphologyEx(body.astype(np.uint8), cv2.MORPH_CLOSE, k).astype(bool)
    contour = mask_to_contour(body).astype(np.float32)
    if cfg.method == "hull":
        cv2.fillPoly(out, [cv2.convexHull(contour).astype(np.int32)], 1)
    else:  # ellipse: fit to the hull vertices so the notch itself does not pull the fit inwards
        hull = cv2.convexHull(contour)
        if len(hull) < 5:
            raise ValueError("find_gaps: ellipse fit needs at least 5 hull points")
        cv2.ellipse(out, cv2.fitEllipse(hull), 1, thickness=-1)
    return out.astype(bool)


def find_gaps(body_mask: np.ndarray, config: GapConfig | None = None, expected_outline: np.ndarray | None = None,
              segmenter: GapSegmenter | None = None, image: np.ndarray | None = None) -> list[np.ndarray]:
    """Gap masks (largest first) of a nearly intact body, from its mask alone by default."""
    cfg = config or GapConfig()
    body = np.asarray(body_mask) > 0
    if segmenter is not None:  # trust the segmenter's mask as is
        raw = (np.asarray(segmenter(image, body)) > 0).astype(np.uint8)
    else:
        outline = expected_outline > 0 if expected_outline is not None else _expected_outline(body, cfg)
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (cfg.open_px,) * 2)
        raw = cv2.morphologyEx((outline & ~body).astype(np.uint8), cv2.MORPH_OPEN, k)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(raw, connectivity=8)
    comps = [(stats[i, cv2.CC_STAT_AREA], i) for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= cfg.min_gap_area_px]
    comps.sort(reverse=True)
    return [labels == i for _, i in comps[: cfg.max_gaps]]


@dataclass
class GapMatch:
    fragment: int  # index into the fragment list
    gap: int  # index into the gap list
    alignment: Alignment  # transform: fragment pixels -> body-image pixels; chamfer in pixels


@dataclass
class GapAssignment:
    matches: list[GapMatch]  # one per assigned fragment, best first
    score_matrix: np.ndarray  # (n_fragments, n_gaps)
    unassigned: list[int] = field(default_factory=list)


def match_fragments_to_gaps(fragment_masks: list[np.ndarray], gap_masks: list[np.ndarray],
                            config: AlignConfig | None = None, min_score: float = 0.5) -> GapAssignment:
    """Align every fragment to every gap and assign one-to-one by total score (Hungarian).

    Fragment and body masks must share a pixel scale. Chamfer is in pixels, so the default
    ``chamfer_scale`` here is 3 px (the paper reports 2.4-5.2 px for good pairs).
    """
    cfg = config or AlignConfig(chamfer_scale=3.0)
    gaps = [ShapeTemplate.from_contour(mask_to_contour(g), cfg.n_points) for g in gap_masks]
    results: list[list[Alignment]] = []
    for fm in fragment_masks:
        sweep = RotationSweep(ShapeTemplate.from_contour(mask_to_contour(fm), cfg.n_points), cfg)
        results.append([sweep.align(g) for g in gaps])
    S = np.array([[a.score for a in row] for row in results]).reshape(len(fragment_masks), len(gaps))
    matches, assigned = [], set()
    if S.size:
        rows, cols = linear_sum_assignment(-S)
        for r, c in zip(rows, cols, strict=True):
            if S[r, c] >= min_score:
                matches.append(GapMatch(int(r), int(c), results[r][c]))
                assigned.add(int(r))
    matches.sort(key=lambda m: -m.alignment.score)
    return GapAssignment(matches, S, [i for i in range(len(fragment_masks)) if i not in assigned])
