"""Fracture-face relief from side presses: the face patches that ``reassembly.face_agreement`` compares.

A side press (the gripper's vertical gel against a fragment's broken edge, ``reassembly.side_press``)
images the fracture *face*: its relief across the thickness and along the edge. Mates share that face,
so where one protrudes the other recedes by the same amount: their reliefs are complementary,
r_A(P) = -r_B(P) at every shared point P. This module turns a reconstructed press into a *face patch*
(the relief high-passed to the scale of hackle and rib marks, on a regular grid in face coordinates);
``reassembly.face_agreement`` scores a pair transform by how two fragments' patches interlock under it.
Building patches is part of building a benchmark object, whose cache is keyed by the sources building
loads (benchmarks/screen_exp5_match.py): this module must not import the comparison.

Face coordinates of a patch: ``s`` along the edge (mm, increasing along ``axis`` in the fragment frame,
zero at ``centre_mm``), ``z`` up from the fragment's mid-thickness (table frame, mm). A pair transform
``T_ab`` (3x3, fragment B mm -> fragment A mm) carries B's patch into A's frame; a reflection in
``T_ab`` means B lies the other way up, which also turns z over.

Only numpy and OpenCV; no torch, no data generator.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from reassembly import _validate as v


@dataclass(frozen=True)
class FaceConfig:
    """How patches are made and compared (the comparison is ``reassembly.face_agreement``'s).

    ``step_mm``: grid of the patch (the Mini's 0.063 mm/px, halved). ``highpass_mm``: Gaussian scale
    removed from the height (the press's tilt, the outline's bow and the mm-scale sheet are pose, not
    relief). ``erode_mm``: the contact boundary is dropped (the gel's skirt and its wrap over the face's
    edges smear it). Defaults set on the tuning dish (seed 5 of the diagnostic), not on benchmark seeds.
    ``search_s_mm`` / ``search_z_mm``: slide searched along the edge / across the thickness (the
    robot's pose error, 0.3 mm / 1 deg, and the fusion's residual). ``min_overlap_mm2``: a pair of
    patches overlapping less than this is not compared. ``max_axis_deg``: two patches whose edge
    directions differ more than this under the transform do not face each other.
    """

    step_mm: float = 0.125
    highpass_mm: float = 0.5
    erode_mm: float = 0.7
    search_s_mm: float = 1.5
    search_z_mm: float = 0.5
    min_overlap_mm2: float = 15.0
    max_axis_deg: float = 25.0
    max_gap_mm: float = 3.0
    # Subtract a fit in (1, z, z^2, s, s z) before the high-pass: removes the slant and the gel's wrap
    # across the thickness, which the normalised blur leaves at the band's edges and which is the same
    # (complementary) for any two faces of opposite slant. With it (and the 0.7 mm erosion that drops the
    # wrap at the face's top and bottom edges) what is compared is the fine relief; without it, mostly the
    # face's shape across the thickness (docs/reassembly.md, "Touch on the fracture face").
    detrend: bool = True
    # Two presses whose centres land this close under a transform touched the same spot: if their
    # faces do not meet there, that counts as an agreement of 0 (``face_agreement.face_score``). Off (0)
    # by default: on exp5's tuning dishes (seed 5) it lowered the AUC of S(T) from 0.86 to 0.79, because
    # mates whose shared wall is a few mm long (triple points) have co-located presses whose faces do not
    # meet.
    contradiction_mm: float = 0.0

    def __post_init__(self) -> None:
        v.positive(self, "step_mm", "highpass_mm", "min_overlap_mm2", "max_gap_mm")
        v.non_negative(self, "erode_mm", "search_s_mm", "search_z_mm", "contradiction_mm")
        if not (isinstance(self.max_axis_deg, int | float) and 0 < self.max_axis_deg < 90):
            v.fail(self, "max_axis_deg", "must be in (0, 90)", self.max_axis_deg)


@dataclass
class FacePatch:
    """High-passed relief of one side press on a regular (z, s) grid; NaN where nothing was touched.

    ``relief`` rows run up (z increasing from ``z0_mm``), columns along ``axis`` (s from ``s0_mm``).
    ``centre_mm``: the press centre in fragment mm (as the robot believes it), ``axis``: unit
    along-edge direction, ``normal``: unit press direction (into the fragment), both in fragment mm.
    """

    relief: np.ndarray
    step_mm: float
    s0_mm: float
    z0_mm: float
    centre_mm: np.ndarray
    axis: np.ndarray
    normal: np.ndarray
    meta: dict = field(default_factory=dict)
    # Where the face lies behind the press centre: per grid cell, mm along ``normal`` (into the fragment)
    # from the line through ``centre_mm`` along ``axis``; the first-touched cell is 0. The relief is
    # high-passed and says nothing about that position; the recess does, and it fixes the pose across
    # the face (``face_agreement.patch_agreement``'s gap). None: not measured (patches stored before it
    # existed).
    recess: np.ndarray | None = None
    # FFTs of this patch as the "A" side of ``face_agreement.patch_agreement``, per search shape (and, as
    # a "B" side, its negated relief in float32): a patch is compared under hundreds of candidate
    # transforms, and its own transforms never change.
    _fft_cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def valid(self) -> np.ndarray:
        return np.isfinite(self.relief)

    def area_mm2(self) -> float:
        return float(self.valid.sum()) * self.step_mm**2

    def touched_points_mm(self) -> np.ndarray:
        """Top-view points (fragment mm) of the patch's touched columns: where the press met the edge."""
        cols = np.flatnonzero(self.valid.any(axis=0))
        s = self.s0_mm + cols * self.step_mm
        return self.centre_mm[None, :] + s[:, None] * self.axis[None, :]


def _normalised_blur(img: np.ndarray, valid: np.ndarray, sigma_px: float) -> np.ndarray:
    w = valid.astype(np.float64)
    num = cv2.GaussianBlur(np.where(valid, img, 0.0), (0, 0), sigma_px)
    den = cv2.GaussianBlur(w, (0, 0), sigma_px)
    return num / np.maximum(den, 1e-9)


def face_patch(height_mm: np.ndarray, contact_mask: np.ndarray, mm_per_px: float, centre_mm: np.ndarray,
               axis: np.ndarray, normal: np.ndarray, z_centre_mm: float, rows_up: bool = True,
               config: FaceConfig | None = None) -> FacePatch:
    """A side press's reconstructed height (positive into the gel) -> its face patch.

    The image's columns must run along ``axis`` (the sensor's x axis projected on the table) and its
    rows up (``rows_up``) or down the thickness; ``z_centre_mm`` is the height of the image centre
    above the fragment's mid-thickness.
    """
    cfg = config or FaceConfig()
    h = np.asarray(height_mm, dtype=np.float64)
    m = np.asarray(contact_mask, dtype=bool)
    if h.ndim != 2 or m.shape != h.shape:
        raise ValueError(f"face_patch: height {h.shape} and contact_mask {m.shape} must be the same 2D shape")
    if not (np.isfinite(mm_per_px) and mm_per_px > 0):
        raise ValueError(f"face_patch.mm_per_px: must be a finite number > 0, got {mm_per_px!r}")
    if not rows_up:
        h, m = h[::-1], m[::-1]
    # Resample to the patch grid first (area average), then work at that scale.
    f = mm_per_px / cfg.step_mm
    size = (max(int(round(h.shape[1] * f)), 1), max(int(round(h.shape[0] * f)), 1))
    hs = cv2.resize(np.where(m, h, 0.0), size, interpolation=cv2.INTER_AREA)
    ms = cv2.resize(m.astype(np.float64), size, interpolation=cv2.INTER_AREA)
    inside = ms > 0.999
    hs = np.where(inside, hs / np.maximum(ms, 1e-9), 0.0)
    # The press's deepest indentation is where the gel first touched the face: the recess of every other
    # cell is how much less it was indented. Taken before the erosion (on a slanted face the first touch
    # is at the band's edge) and unsmoothed: a smoothed maximum sits below a one-sided peak, which put B's
    # face 0.11 mm into A's at the true pose on the test pane (0.03 mm unsmoothed, true heights; 0.07 mm
    # reconstructed, tests/reassembly_bench/test_rbench_face_presses.py's pane, no pose error).
    recess_ref = float(hs[inside].max()) if inside.any() else 0.0
    er = int(round(cfg.erode_mm / cfg.step_mm))
    if er > 0:
        inside = cv2.erode(inside.astype(np.uint8), np.ones((2 * er + 1,) * 2, np.uint8)).astype(bool)
    recess = np.where(inside, recess_ref - hs, np.nan) if inside.any() else None  # before the detrend
    if cfg.detrend and inside.sum() >= 10:
        rr, cc = np.nonzero(inside)
        z, s_ = rr.astype(float), cc.astype(float)
        z, s_ = (z - z.mean()) / max(z.std(), 1.0), (s_ - s_.mean()) / max(s_.std(), 1.0)
        basis = np.column_stack([np.ones_like(z), z, z * z, s_, s_ * z])
        coef, *_ = np.linalg.lstsq(basis, hs[rr, cc], rcond=None)
        hs = hs.copy()
        hs[rr, cc] -= basis @ coef
    low = _normalised_blur(hs, inside, cfg.highpass_mm / cfg.step_mm)
    relief = np.where(inside, hs - low, np.nan)
    rows, cols = relief.shape
    return FacePatch(relief, cfg.step_mm, -(cols - 1) / 2.0 * cfg.step_mm, z_centre_mm - (rows - 1) / 2.0 * cfg.step_mm,
                     np.asarray(centre_mm, dtype=np.float64), _unit(axis), _unit(normal), recess=recess)


def _unit(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    n = float(np.linalg.norm(x))
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError(f"face_match: direction {x.tolist()} has no length")
    return x / n


def touched_outline(contour_mm: np.ndarray, patches: Sequence[FacePatch], tol_mm: float = 0.5) -> np.ndarray:
    """Flags of the outline points within ``tol_mm`` of a column some press actually touched."""
    from scipy.spatial import cKDTree

    pts = [p.touched_points_mm() for p in patches]
    pts = [q for q in pts if len(q)]
    if not pts:
        return np.zeros(len(contour_mm), dtype=bool)
    d, _ = cKDTree(np.vstack(pts)).query(np.asarray(contour_mm, dtype=np.float64), k=1)
    return d < tol_mm
