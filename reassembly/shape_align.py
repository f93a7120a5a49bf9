"""Mask-shape alignment by centroid + rotation (and mirror) sweep, scored by IoU and Chamfer distance.

Shared by database retrieval (query mask vs stored fragments) and partial-fracture gap matching
(fragment vs gap). The sweep is cheap because the query is rasterised once per (mirror, angle) on
a grid centred on its centroid; the IoU against any target is then a single matrix-vector
product. Chamfer distance, the finer angle search and an optional ICP polish are only spent on
the best few angles per target.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree

from reassembly import _validate as v
from reassembly.geometry import (
    apply_transform,
    chamfer,
    make_transform,
    polygon_area,
    rasterize,
    resample_polyline,
    rotation_deg,
)
from reassembly.icp import icp_2d


@dataclass
class AlignConfig:
    angle_step_deg: float = 3.0  # coarse sweep step
    fine_step_deg: float = 1.0  # local refinement step around the best coarse angles
    allow_mirror: bool = True  # a fragment may lie upside down
    grid_size: int = 64  # raster side for the IoU sweep
    grid_margin: float = 1.6  # grid half-extent as a multiple of the query radius
    refine_top: int = 2  # coarse peaks refined per mirror state
    icp_refine: bool = True  # polish the best alignment with ICP on the contours
    n_points: int = 160  # contour resampling for Chamfer / ICP
    w_iou: float = 0.6
    w_chamfer: float = 0.4
    chamfer_scale: float = 0.5  # in shape units (mm for retrieval); score term = exp(-chamfer / scale)

    def __post_init__(self) -> None:
        v.positive(self, "angle_step_deg", "fine_step_deg", "grid_margin", "chamfer_scale")
        v.positive_int(self, "grid_size", "refine_top", "n_points")
        v.weights_sum_to_one(self, "w_iou", "w_chamfer")


@dataclass
class ShapeTemplate:
    """A closed contour centred on its area centroid, plus what the sweep needs from it."""

    points: np.ndarray  # (n, 2) centred at the centroid
    centroid: np.ndarray  # (2,) in the original frame
    area: float
    radius: float

    @classmethod
    def from_contour(cls, contour: np.ndarray, n_points: int = 160) -> ShapeTemplate:
        pts = np.asarray(contour, dtype=float)
        m = cv2.moments(pts.astype(np.float32).reshape(-1, 1, 2))
        if abs(m["m00"]) <= 1e-12:
            raise ValueError("ShapeTemplate: contour has zero area")
        c = np.array([m["m10"] / m["m00"], m["m01"] / m["m00"]])
        centred = resample_polyline(pts - c, n=n_points)
        return cls(points=centred, centroid=c, area=polygon_area(pts),
                   radius=float(np.max(np.linalg.norm(centred, axis=1))))

    def tree(self) -> cKDTree:
        if not hasattr(self, "_tree"):
            self._tree = cKDTree(self.points)
        return self._tree


@dataclass
class Alignment:
    """Best alignment of a query onto a target.

    ``transform`` maps query coordinates (original frame) into the target's original frame.
    """

    score: float
    iou: float
    chamfer: float
    transform: np.ndarray
    angle_deg: float
    mirrored: bool


def combined_score(iou_value: float, chamfer_value: float, cfg: AlignConfig) -> float:
    return float(cfg.w_iou * iou_value + cfg.w_chamfer * np.exp(-chamfer_value / cfg.chamfer_scale))


class RotationSweep:
    """Precomputed query rasters for aligning one query against many targets."""

    def __init__(self, query: ShapeTemplate, cfg: AlignConfig) -> None:
        self._set_grid(query, cfg)
        rasters = [self._raster(make_transform(a, mirror=m)) for m in self.mirrors for a in self.angles]
        self.Q = np.stack(rasters).reshape(len(rasters), -1).astype(np.float32)
        self.q_area = self.Q.sum(axis=1)

    def _set_grid(self, query: ShapeTemplate, cfg: AlignConfig) -> None:
        """The query, the raster grid (cell size, origin) and the sweep's angles and mirror states."""
        self.query = query
        self.cfg = cfg
        g = cfg.grid_size
        self.px = 2.0 * cfg.grid_margin * query.radius / g
        self.origin = np.full(2, -(g - 1) / 2.0 * self.px)
        self.angles = np.radians(np.arange(0.0, 360.0, cfg.angle_step_deg))
        self.mirrors = (False, True) if cfg.allow_mirror else (False,)

    def _raster(self, T: np.ndarray, pts: np.ndarray | None = None) -> np.ndarray:
        p = self.query.points if pts is None else pts
        return rasterize(apply_transform(T, p), (self.cfg.grid_size,) * 2, self.origin, self.px)

    def _target_raster(self, target: ShapeTemplate) -> np.ndarray:
        return rasterize(target.points, (self.cfg.grid_size,) * 2, self.origin, self.px)

    def _iou_at(self, T: np.ndarray, t_raster: np.ndarray, t_area_px: float) -> float:
        q = self._raster(T)
        inter = float(np.logical_and(q, t_raster).sum())
        union = float(q.sum()) + t_area_px - inter
        return inter / union if union > 0 else 0.0

    def _evaluate(self, T: np.ndarray, target: ShapeTemplate, t_raster: np.ndarray,
                  t_area_px: float) -> tuple[float, float, float]:
        ch = chamfer(apply_transform(T, self.query.points), target.points, tree_b=target.tree())
        i = self._iou_at(T, t_raster, t_area_px)
        return combined_score(i, ch, self.cfg), i, ch

    def coarse_iou(self, targets: list[ShapeTemplate]) -> np.ndarray:
        """Best coarse-sweep IoU per target, for all targets in one matrix product."""
        if not targets:
            return np.zeros(0)
        C = np.stack([self._target_raster(t).ravel() for t in targets], axis=1).astype(np.float32)
        inter = self.Q @ C
        areas = np.maximum(np.array([t.area for t in targets]) / self.px**2, C.sum(axis=0))
        ious = inter / np.maximum(self.q_area[:, None] + areas[None, :] - inter, 1e-9)
        return ious.max(axis=0)

    def align(self, target: ShapeTemplate) -> Alignment:
        cfg = self.cfg
        t_raster = self._target_raster(target)
        # A target larger than the grid is penalised, not clipped: its true area enters the union.
        # (max: when it fits, the raster count is the consistent figure, boundary pixels included.)
        t_area_px = max(target.area / self.px**2, float(t_raster.sum()))
        inter = self.Q @ t_raster.ravel().astype(np.float32)
        ious = inter / np.maximum(self.q_area + t_area_px - inter, 1e-9)
        na = len(self.angles)
        best: tuple[float, float, float, np.ndarray] | None = None
        for mi, mirror in enumerate(self.mirrors):
            row = ious[mi * na:(mi + 1) * na]
            # Local maxima on the circular angle axis, best first.
            peaks = np.nonzero((row >= np.roll(row, 1)) & (row >= np.roll(row, -1)))[0]
            peaks = peaks[np.argsort(-row[peaks])][: cfg.refine_top]
            for k in peaks:
                a0 = self.angles[k]
                fine = a0 + np.radians(np.arange(-cfg.angle_step_deg, cfg.angle_step_deg + 1e-9, cfg.fine_step_deg))
                # Fine angles by IoU alone (one raster each); Chamfer only at the best of them.
                fine_iou = [self._iou_at(make_transform(a, mirror=mirror), t_raster, t_area_px) for a in fine]
                T = make_transform(fine[int(np.argmax(fine_iou))], mirror=mirror)
                s, i, ch = self._evaluate(T, target, t_raster, t_area_px)
                if best is None or s > best[0]:
                    best = (s, i, ch, T)
        assert best is not None
        return self._finish(best, target, t_raster, t_area_px)

    def _finish(self, best: tuple[float, float, float, np.ndarray], target: ShapeTemplate, t_raster: np.ndarray,
                t_area_px: float) -> Alignment:
        """The sweep's best (score, IoU, Chamfer, centred T), ICP-refined if that scores no worse, as an
        Alignment between the original frames."""
        s, i, ch, T = best
        if self.cfg.icp_refine:
            res = icp_2d(self.query.points, target.points, init=T, max_iter=30,
                         max_dist=max(4.0 * ch, 1e-6), target_tree=target.tree())
            # ICP returns a proper rotation composed with the initial (possibly mirrored) transform.
            s2, i2, ch2 = self._evaluate(res.transform, target, t_raster, t_area_px)
            if s2 >= s:
                s, i, ch, T = s2, i2, ch2, res.transform
        # Back to original frames: query centroid -> origin, T, origin -> target centroid.
        to_origin = make_transform(0.0, *(-self.query.centroid))
        from_origin = make_transform(0.0, *target.centroid)
        full = from_origin @ T @ to_origin
        return Alignment(score=s, iou=i, chamfer=ch, transform=full, angle_deg=rotation_deg(full),
                         mirrored=bool(np.linalg.det(T[:2, :2]) < 0))


def align_shapes(query_contour: np.ndarray, target_contour: np.ndarray, cfg: AlignConfig | None = None) -> Alignment:
    """One-off alignment of a query contour onto a target contour."""
    cfg = cfg or AlignConfig()
    q = ShapeTemplate.from_contour(query_contour, cfg.n_points)
    t = ShapeTemplate.from_contour(target_contour, cfg.n_points)
    return RotationSweep(q, cfg).align(t)
