"""Visual-tactile contour estimation (paper section IV.D).

The visual mask gives a coarse but complete outline; each tactile profile gives a short, precise
piece of edge near an approximately known pose. Fusion follows the paper: register each tactile
edge to the visual contour by its centroid, refine with a local rigid ICP, then splice the
tactile points into the visual contour in place of the visual points they cover. The result
records, point by point, whether it came from vision or touch, and carries the tactile height and
gradient sampled along the touched parts.

Frame: the fragment frame is the visual image scaled to millimetres (pixel (c, r) -> (c, r) *
mm_per_px); a ``TactileProfile.pose`` maps sensor pixels into that frame.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.spatial import cKDTree

from reassembly import _validate as v
from reassembly.geometry import (
    apply_transform,
    arc_lengths,
    circular_interval,
    ensure_ccw,
    mask_to_contour,
    resample_polyline,
    rotation_part,
)
from reassembly.icp import IcpResult, icp_2d
from reassembly.types import TactileProfile

SOURCE_VISION = 0
SOURCE_TOUCH = 1


@dataclass
class FusedContour:
    """An ordered, closed contour in millimetres with per-point provenance and tactile samples.

    ``source[i]`` is SOURCE_VISION or SOURCE_TOUCH; ``height_mm`` and ``gradient`` (dH/dx, dH/dy in
    the fragment frame) are NaN at vision points; ``profile_index`` is -1 at vision points.
    """

    points_mm: np.ndarray
    source: np.ndarray
    height_mm: np.ndarray
    gradient: np.ndarray
    profile_index: np.ndarray
    alignments: list[ProfileAlignment] = field(default_factory=list)
    # Rigid shift the side-press fusion applied to the vision points (reassembly/side_press.py
    # ``anchor_vision``); zeros when nothing moved them.
    vision_shift_mm: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def __post_init__(self) -> None:
        n = len(self.points_mm)
        if self.points_mm.shape != (n, 2) or n < 3:
            raise ValueError(f"FusedContour.points_mm: expected (N>=3, 2), got {self.points_mm.shape}")
        for name, shape in (("source", (n,)), ("height_mm", (n,)), ("gradient", (n, 2)),
                            ("profile_index", (n,))):
            if getattr(self, name).shape != shape:
                raise ValueError(f"FusedContour.{name}: shape {getattr(self, name).shape} != {shape}")

    @classmethod
    def from_points(cls, points_mm: np.ndarray, height_mm: np.ndarray | None = None,
                    gradient: np.ndarray | None = None, touch: np.ndarray | None = None) -> FusedContour:
        """Wrap a plain polygon (e.g. a vision-only contour, or synthetic data) as a FusedContour."""
        pts = np.asarray(points_mm, dtype=float)
        n = len(pts)
        src = np.full(n, SOURCE_VISION, dtype=np.uint8)
        if touch is not None:
            src[np.asarray(touch, dtype=bool)] = SOURCE_TOUCH
        h = np.full(n, np.nan) if height_mm is None else np.asarray(height_mm, dtype=float)
        g = np.full((n, 2), np.nan) if gradient is None else np.asarray(gradient, dtype=float)
        return cls(pts, src, h, g, np.where(src == SOURCE_TOUCH, 0, -1).astype(np.int32))

    @property
    def touch(self) -> np.ndarray:
        return self.source == SOURCE_TOUCH

    def transformed(self, T: np.ndarray) -> FusedContour:
        """The same contour moved by a rigid transform (gradients rotated with it)."""
        R = rotation_part(T)
        return FusedContour(apply_transform(T, self.points_mm), self.source.copy(), self.height_mm.copy(),
                            self.gradient @ R.T, self.profile_index.copy(), list(self.alignments))


@dataclass
class ProfileAlignment:
    """How one tactile profile was registered: the correction applied on top of its pose."""

    index: int
    correction: np.ndarray  # 3x3 in fragment mm, applied after the profile pose
    rmse_mm: float
    n_points: int
    accepted: bool
    reason: str = ""


@dataclass
class FusionConfig:
    visual_spacing_mm: float = 0.5  # resampling of the visual contour
    touch_spacing_mm: float = 0.1  # binning of tactile points along the contour
    icp_max_dist_mm: float = 2.0  # correspondences farther than this are ignored by the ICP
    icp_max_iter: int = 60
    max_correction_mm: float = 3.0  # larger pose corrections mean a wrong pose: keep vision there
    max_correction_deg: float = 15.0
    max_residual_mm: float = 1.0  # tactile points farther than this from the visual contour are outliers
    sample_window_px: int = 5  # half-size of the window averaging height/gradient at an edge pixel
    min_edge_points: int = 10
    # How far the tactile pose may be wrong (robot + hand-eye). When set, the ICP correction is clamped
    # to this (translation at the profile's centroid, rotation about it): a slanted break's silhouette
    # lies 1-4 mm outside the top edge the sensor touches, and an unbounded ICP drags the precise
    # touched edge onto that biased outline. None for both: the unbounded paper fusion.
    pose_uncertainty_mm: float | None = 0.5
    pose_uncertainty_deg: float | None = 1.0
    # Bounded mode: touched points may sit off the silhouette by the wall's slant, so outliers are
    # judged against the profile's own median gap (``max_residual_mm``) and this absolute cap.
    max_silhouette_gap_mm: float = 5.0
    # A correct pose lays the whole touched edge along the outline at one gap; when fewer of its edge
    # points than this share the gap, the pose (or the press) is wrong and vision is kept there.
    min_inlier_fraction: float = 0.5

    def __post_init__(self) -> None:
        v.positive(self, "visual_spacing_mm", "touch_spacing_mm", "icp_max_dist_mm", "max_correction_mm",
                   "max_correction_deg", "max_residual_mm", "max_silhouette_gap_mm")
        v.positive_int(self, "icp_max_iter", "sample_window_px", "min_edge_points")
        if (self.pose_uncertainty_mm is None) != (self.pose_uncertainty_deg is None):
            v.fail(self, "pose_uncertainty_deg", "must be None exactly when pose_uncertainty_mm is None",
                   self.pose_uncertainty_deg)
        if self.pose_uncertainty_mm is not None:
            v.positive(self, "pose_uncertainty_mm", "pose_uncertainty_deg")
        v.unit_interval(self, "min_inlier_fraction")

    @property
    def bounded(self) -> bool:
        return self.pose_uncertainty_mm is not None


def visual_contour_mm(mask: np.ndarray, mm_per_px: float, spacing_mm: float = 0.5) -> np.ndarray:
    """The visual mask's outer boundary in mm, CCW, resampled uniformly."""
    if not mm_per_px > 0:
        raise ValueError(f"visual_contour_mm: mm_per_px must be > 0, got {mm_per_px}")
    pts = mask_to_contour(mask) * mm_per_px
    return ensure_ccw(resample_polyline(pts, spacing=spacing_mm))


def _window_mean(values: np.ndarray, weight: np.ndarray, half: int) -> np.ndarray:
    """Weighted box mean; NaN where the window holds no weight."""
    k = (2 * half + 1, 2 * half + 1)
    num = cv2.boxFilter((values * weight).astype(np.float64), -1, k, normalize=False,
                        borderType=cv2.BORDER_CONSTANT)
    den = cv2.boxFilter(weight.astype(np.float64), -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / den, np.nan)


def profile_edge_samples(p: TactileProfile, half: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edge pixels (x, y) of a profile with the window-averaged height and gradient there.

    Height is averaged over contact pixels only (the fragment side of the edge), so it reports the
    fracture surface and not the gel background; the gradient is averaged over all pixels, because
    its signal is the height step across the edge.
    """
    rows, cols = np.nonzero(p.edge_mask)
    contact = p.contact_mask.astype(bool)
    h = _window_mean(p.height_mm, contact, half)
    ones = np.ones(contact.shape, dtype=bool)
    gx = _window_mean(p.gradient[..., 0], ones, half)
    gy = _window_mean(p.gradient[..., 1], ones, half)
    px = np.column_stack([cols, rows]).astype(float)
    return px, h[rows, cols], np.column_stack([gx[rows, cols], gy[rows, cols]])


def project_to_contour(points: np.ndarray, contour: np.ndarray, cum: np.ndarray,
                        tree: cKDTree) -> np.ndarray:
    """Arc-length parameter of each point's projection onto the closed contour."""
    n = len(contour)
    _, idx = tree.query(points, k=1)
    best_s = np.empty(len(points))
    best_d = np.full(len(points), np.inf)
    # The projection lies on one of the two segments touching the nearest vertex.
    for offset in (-1, 0):
        i0 = (idx + offset) % n
        i1 = (i0 + 1) % n
        a, b = contour[i0], contour[i1]
        ab = b - a
        L2 = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
        t = np.clip(np.sum((points - a) * ab, axis=1) / L2, 0.0, 1.0)
        proj = a + t[:, None] * ab
        d = np.linalg.norm(points - proj, axis=1)
        s = cum[i0] + t * np.sqrt(L2)
        better = d < best_d
        best_d[better] = d[better]
        best_s[better] = s[better]
    return best_s


def _covered_mask(s_visual: np.ndarray, start: float, length: float, period: float) -> np.ndarray:
    return np.mod(s_visual - start, period) <= length


def clamp_correction(corr: np.ndarray, centre: np.ndarray, max_mm: float, max_deg: float) -> np.ndarray:
    """The rigid ``corr`` limited to ``max_deg`` rotation about ``centre`` and ``max_mm`` shift of ``centre``.

    Expressed about the profile's own centroid so the bound means what the rig's pose uncertainty
    means (error at the press), independent of where the fragment frame's origin happens to be.
    """
    theta = float(np.arctan2(corr[1, 0], corr[0, 0]))
    shift = apply_transform(corr, centre[None])[0] - centre
    theta = float(np.clip(theta, -np.radians(max_deg), np.radians(max_deg)))
    norm = float(np.linalg.norm(shift))
    if norm > max_mm:
        shift = shift * (max_mm / norm)
    c, s = np.cos(theta), np.sin(theta)
    out = np.eye(3)
    out[:2, :2] = [[c, -s], [s, c]]
    out[:2, 2] = centre + shift - out[:2, :2] @ centre
    return out


def fuse_contour(visual_mask: np.ndarray, mm_per_px: float, profiles: Sequence[TactileProfile],
                 config: FusionConfig | None = None) -> FusedContour:
    """Refine the visual contour with tactile edge profiles (each with an approximate pose).

    Per profile: edge pixels -> fragment mm through the pose, then either (default, ``pose_uncertainty_*``
    set) an ICP from that pose whose correction is clamped to the pose uncertainty, or (both None) the
    paper's centroid registration plus free ICP, rejected when the correction exceeds
    ``max_correction_*``. Either way a profile with too few edge points near the outline is rejected
    and vision kept there. Accepted tactile points from all profiles are binned along the visual
    contour's arc length and replace the visual points on the arcs they cover.
    """
    cfg = config or FusionConfig()
    visual = visual_contour_mm(visual_mask, mm_per_px, cfg.visual_spacing_mm)
    cum = arc_lengths(visual)
    period = float(cum[-1])
    s_visual = cum[:-1]
    tree = cKDTree(visual)

    alignments: list[ProfileAlignment] = []
    touch_s, touch_pts, touch_h, touch_g, touch_idx = [], [], [], [], []
    for k, prof in enumerate(profiles):
        if prof.pose is None:
            alignments.append(ProfileAlignment(k, np.eye(3), np.nan, 0, False, "profile has no pose"))
            continue
        px, h, g = profile_edge_samples(prof, cfg.sample_window_px)
        if len(px) < cfg.min_edge_points:
            alignments.append(ProfileAlignment(k, np.eye(3), np.nan, len(px), False, "too few edge pixels"))
            continue
        pts = apply_transform(prof.pose, px)
        found = (_bounded_alignment(k, pts, visual, tree, cfg) if cfg.bounded
                 else _unbounded_alignment(k, pts, visual, s_visual, period, tree, cfg))
        if isinstance(found, ProfileAlignment):  # rejected: vision stays on this arc
            alignments.append(found)
            continue
        corr, res, keep = found
        moved = apply_transform(corr, pts)
        R = rotation_part(corr) @ rotation_part(prof.pose)
        touch_s.append(project_to_contour(moved[keep], visual, cum, tree))
        touch_pts.append(moved[keep])
        touch_h.append(h[keep])
        touch_g.append(g[keep] @ R.T)  # sensor-frame gradient rotated into the fragment frame
        touch_idx.append(np.full(int(keep.sum()), k))
        alignments.append(ProfileAlignment(k, corr, res.rmse, int(keep.sum()), True))

    if not touch_pts:
        n = len(visual)
        return FusedContour(visual, np.zeros(n, np.uint8), np.full(n, np.nan), np.full((n, 2), np.nan),
                            np.full(n, -1, np.int32), alignments)

    s_all = np.concatenate(touch_s)
    pts_all = np.concatenate(touch_pts)
    h_all = np.concatenate(touch_h)
    g_all = np.concatenate(touch_g)
    i_all = np.concatenate(touch_idx)

    # Bin along arc length: merges the edge band's thickness and overlapping profiles into one line.
    nbins = max(int(np.ceil(period / cfg.touch_spacing_mm)), 1)
    b = np.minimum((s_all / period * nbins).astype(int), nbins - 1)
    used = np.unique(b)

    def bin_mean(x: np.ndarray) -> np.ndarray:
        out = np.empty(len(used))
        finite = np.isfinite(x)
        num = np.bincount(b[finite], weights=x[finite], minlength=nbins)[used]
        den = np.bincount(b[finite], minlength=nbins)[used]
        with np.errstate(invalid="ignore", divide="ignore"):
            out[:] = np.where(den > 0, num / den, np.nan)
        return out

    t_pts = np.column_stack([bin_mean(pts_all[:, 0]), bin_mean(pts_all[:, 1])])
    t_s = bin_mean(s_all)
    t_h = bin_mean(h_all)
    t_g = np.column_stack([bin_mean(g_all[:, 0]), bin_mean(g_all[:, 1])])
    t_i = np.array([np.bincount(i_all[b == u]).argmax() for u in used], dtype=np.int32)

    # Remove the visual points on each profile's covered arc, then merge by arc parameter.
    drop = np.zeros(len(visual), dtype=bool)
    for k in np.unique(t_i):
        start, length = circular_interval(t_s[t_i == k], period)
        drop |= _covered_mask(s_visual, start, length, period)
    return splice_touch(visual, s_visual, ~drop, t_s, t_pts, t_h, t_g, t_i, alignments)


def splice_touch(visual: np.ndarray, s_visual: np.ndarray, keep_visual: np.ndarray, s_touch: np.ndarray,
                 touch_pts: np.ndarray, touch_h: np.ndarray, touch_g: np.ndarray, touch_idx: np.ndarray,
                 alignments: list[ProfileAlignment]) -> FusedContour:
    """Merge the kept visual points and the touch points by arc parameter into one FusedContour."""
    order = np.argsort(np.concatenate([s_visual[keep_visual], s_touch]), kind="stable")
    nv = int(keep_visual.sum())
    pts = np.vstack([visual[keep_visual], touch_pts])[order]
    src = np.concatenate([np.full(nv, SOURCE_VISION), np.full(len(s_touch), SOURCE_TOUCH)]).astype(np.uint8)[order]
    hh = np.concatenate([np.full(nv, np.nan), touch_h])[order]
    gg = np.vstack([np.full((nv, 2), np.nan), touch_g])[order]
    ii = np.concatenate([np.full(nv, -1), touch_idx]).astype(np.int32)[order]
    return FusedContour(pts, src, hh, gg, ii, alignments)


def _unbounded_alignment(k: int, pts: np.ndarray, visual: np.ndarray, s_visual: np.ndarray, period: float,
                         tree: cKDTree, cfg: FusionConfig) -> ProfileAlignment | tuple[np.ndarray, IcpResult,
                                                                                        np.ndarray]:
    """The paper's registration: centroid shift onto the covered visual arc, then a free ICP.

    Returns the rejected alignment, or (correction, ICP result, inlier mask of ``pts``).
    """
    _, near = tree.query(pts, k=1)
    start, length = circular_interval(s_visual[near], period)
    arc = visual[_covered_mask(s_visual, start, length, period)]
    init = np.eye(3)
    init[:2, 2] = arc.mean(axis=0) - pts.mean(axis=0)
    res = icp_2d(pts, visual, init=init, max_iter=cfg.icp_max_iter, max_dist=cfg.icp_max_dist_mm,
                 target_tree=tree)
    corr = res.transform
    angle = abs(np.degrees(np.arctan2(corr[1, 0], corr[0, 0])))
    moved = apply_transform(corr, pts)
    move = float(np.max(np.linalg.norm(moved - pts, axis=1)))
    if move > cfg.max_correction_mm or angle > cfg.max_correction_deg or res.n_inliers < cfg.min_edge_points:
        return ProfileAlignment(k, corr, res.rmse, res.n_inliers, False,
                                f"correction {move:.2f} mm / {angle:.1f} deg too large")
    resid, _ = tree.query(moved, k=1)
    keep = resid <= cfg.max_residual_mm
    if keep.sum() < cfg.min_edge_points:
        return ProfileAlignment(k, corr, res.rmse, int(keep.sum()), False, "too few inliers")
    return corr, res, keep


def _bounded_alignment(k: int, pts: np.ndarray, visual: np.ndarray, tree: cKDTree,
                       cfg: FusionConfig) -> ProfileAlignment | tuple[np.ndarray, IcpResult, np.ndarray]:
    """Trust the tactile pose: ICP from the pose itself (no centroid shift), correction clamped.

    No centroid registration here: shifting the edge onto the visual arc's centroid is itself an
    unbounded pull onto the silhouette. When the ICP finds too few correspondences (silhouette
    farther than its gate) the pose is kept as is, because vision cannot tell us better there.
    """
    assert cfg.pose_uncertainty_mm is not None and cfg.pose_uncertainty_deg is not None
    res = icp_2d(pts, visual, max_iter=cfg.icp_max_iter, max_dist=cfg.icp_max_dist_mm, target_tree=tree)
    corr = np.eye(3)
    if res.n_inliers >= cfg.min_edge_points:
        corr = clamp_correction(res.transform, pts.mean(axis=0), cfg.pose_uncertainty_mm, cfg.pose_uncertainty_deg)
    moved = apply_transform(corr, pts)
    resid, _ = tree.query(moved, k=1)
    # A profile whose edge is nowhere near the outline has a wrong pose (or touched something else).
    near = resid <= cfg.max_silhouette_gap_mm
    if near.sum() < cfg.min_edge_points:
        return ProfileAlignment(k, corr, res.rmse, int(near.sum()), False,
                                f"edge {float(np.median(resid)):.2f} mm from the visual outline")
    # Outliers relative to the profile's own gap to the silhouette, which the slant makes non-zero.
    keep = near & (np.abs(resid - np.median(resid[near])) <= cfg.max_residual_mm)
    if keep.sum() < max(cfg.min_edge_points, cfg.min_inlier_fraction * len(pts)):
        return ProfileAlignment(k, corr, res.rmse, int(keep.sum()), False, "too few inliers")
    return corr, res, keep
