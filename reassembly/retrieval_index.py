"""In-memory retrieval index: the same answers as the SQL path, computed with array operations.

``Retriever`` (``use_index=True``, the default) goes through this module; ``use_index=False`` keeps
the original path (SQL prefilter, one npz decode + resampling per candidate, one raster per target)
for comparison. Every step here returns bit-identical values to the step it replaces, so the Top-k,
the scores and the fallback decision do not change:

* ``RetrievalIndex.prefilter``: the descriptor columns of every fragment held as numpy arrays (one
  scan, built once per process per database and rebuilt when ``FragmentDB.change_token`` moves); the
  area / Hu1 windows, the descriptor distance and the closest-``limit`` cut are vectorised with the
  same floating-point operations as ``FragmentDB.prefilter`` + ``ShapeDescriptor.distance``;
* ``RetrievalIndex.templates``: stored templates (``retrieval_templates``, one SELECT per 500 ids),
  else built from the contour as before, held in a bounded LRU cache;
* ``IndexedSweep``: a ``RotationSweep`` whose query rasters and coarse target rasters are filled
  in one ``cv2.fillPoly`` call (``batch_rasterize``), and whose coarse IoU multiplies only the grid
  cells some query raster covers (the others add exact zeros to every intersection count).

Exact ties in descriptor distance (two fragments with identical descriptors) are ordered by id here
and by SQLite's scan order there; nothing else may differ, and the tests check that nothing does.
"""
from __future__ import annotations

import functools
import weakref
from collections import OrderedDict

import cv2
import numpy as np

from reassembly.database import CandidateRow, FragmentDB
from reassembly.descriptors import ShapeDescriptor
from reassembly.geometry import apply_transform, chamfer, make_transform
from reassembly.shape_align import AlignConfig, Alignment, RotationSweep, ShapeTemplate, combined_score

_SHIFT = 8  # the fixed-point shift of reassembly.geometry.rasterize


def batch_rasterize(polygons: list[np.ndarray], size: int, origin: np.ndarray, px: float) -> np.ndarray:
    """``geometry.rasterize(p, (size, size), origin, px)`` for every polygon, as a (k, size, size) bool stack.

    The fixed-point vertices of all polygons are computed in one array operation (the same
    operations, in the same order, as ``rasterize``), and the polygons, stacked vertically on one
    canvas ``size + 2`` rows apart, are filled by a single ``cv2.fillPoly``. A polygon whose rows
    leave its tile is filled on its own tile instead: on the canvas it would spill into its
    neighbour where the per-polygon call clips it.
    """
    k = len(polygons)
    out = np.zeros((k, size + 2, size), np.uint8)
    if k == 0:
        return out[:, :size].astype(bool)
    lengths = np.array([len(p) for p in polygons])
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    pts = np.concatenate([np.asarray(p, dtype=float) for p in polygons])
    pix = np.round((pts - np.asarray(origin, dtype=float)) / px * (1 << _SHIFT)).astype(np.int32)
    y_lo, y_hi = np.minimum.reduceat(pix[:, 1], starts), np.maximum.reduceat(pix[:, 1], starts)
    inside = (y_lo >= 0) & (y_hi <= (size - 1) << _SHIFT)
    shifted = pix.copy()
    # Whole pixels in fixed point: moving a polygon down by tile rows does not change its fill.
    shifted[:, 1] += np.repeat(np.arange(k, dtype=np.int32) * ((size + 2) << _SHIFT), lengths)
    parts = np.split(shifted, starts[1:])
    batch = [parts[i].reshape(-1, 1, 2) for i in np.flatnonzero(inside)]
    if batch:
        cv2.fillPoly(out.reshape(-1, size), batch, 1, lineType=cv2.LINE_8, shift=_SHIFT)
    for i in np.flatnonzero(~inside):
        tile = np.zeros((size, size), np.uint8)
        cv2.fillPoly(tile, [pix[starts[i]:starts[i] + lengths[i]].reshape(-1, 1, 2)], 1, lineType=cv2.LINE_8,
                     shift=_SHIFT)
        out[i, :size] = tile
    return out[:, :size].astype(bool)


@functools.lru_cache(maxsize=8)
def _sweep_transforms(angle_step_deg: float, allow_mirror: bool) -> tuple[np.ndarray, ...]:
    """The coarse sweep's transforms, in RotationSweep's order (they depend on the config alone)."""
    angles = np.radians(np.arange(0.0, 360.0, angle_step_deg))
    out = tuple(make_transform(a, mirror=m) for m in ((False, True) if allow_mirror else (False,)) for a in angles)
    for T in out:
        T.flags.writeable = False  # shared between queries
    return out


class IndexedSweep(RotationSweep):
    """``RotationSweep`` with batched rasterisation and a coarse IoU restricted to the query's support.

    ``align`` runs the parent's search with batched rasters and ends in the parent's ``_finish``. The
    attributes set here are the parent's, with identical values
    (``tests/reassembly/test_reasm_retrieval_index.py`` compares them).
    """

    def __init__(self, query: ShapeTemplate, cfg: AlignConfig) -> None:
        self._set_grid(query, cfg)
        g = cfg.grid_size
        posed = [apply_transform(T, query.points) for T in _sweep_transforms(cfg.angle_step_deg, cfg.allow_mirror)]
        self.Q = batch_rasterize(posed, g, self.origin, self.px).reshape(len(posed), -1).astype(np.float32)
        self.q_area = self.Q.sum(axis=1)
        # Cells no query raster covers contribute exact zeros to every intersection: only the bounding
        # box of the covered cells enters the product (a slice, cheaper to take than the exact set).
        rows, cols = np.nonzero(self.Q.reshape(-1, g, g).any(axis=0))
        self._box = (slice(rows.min(), rows.max() + 1), slice(cols.min(), cols.max() + 1)) if len(rows) else \
            (slice(0, 0), slice(0, 0))
        self._Q_box = np.ascontiguousarray(self.Q.reshape(-1, g, g)[:, self._box[0], self._box[1]]) \
            .reshape(len(self.Q), -1)

    def coarse_iou(self, targets: list[ShapeTemplate]) -> np.ndarray:
        """Best coarse-sweep IoU per target; the same values as ``RotationSweep.coarse_iou``."""
        if not targets:
            return np.zeros(0)
        g = self.cfg.grid_size
        R = batch_rasterize([t.points for t in targets], g, self.origin, self.px)
        # Intersections are integer counts below 2**24: exact in float32 whatever the summation order.
        box = R[:, self._box[0], self._box[1]].reshape(len(targets), -1)
        inter = self._Q_box @ box.T.astype(np.float32)
        counts = R.reshape(len(targets), -1).sum(axis=1).astype(np.float32)
        areas = np.maximum(np.array([t.area for t in targets]) / self.px**2, counts)
        ious = inter / np.maximum(self.q_area[:, None] + areas[None, :] - inter, 1e-9)
        return ious.max(axis=0)


    def align(self, target: ShapeTemplate) -> Alignment:
        """``RotationSweep.align``, step for step, with its query rasters filled in batches.

        The coarse product covers the support box only; the fine-angle rasters of all peaks are
        filled by one ``batch_rasterize`` call, and the IoU at the chosen fine angle is the one
        already computed for it (the parent rasterises that angle a second time). Chamfer, ICP and
        the choice rules are the parent's calls in the parent's order, so the result is the same
        Alignment, bit for bit (``test_reasm_retrieval_index.py`` compares both on every query it
        runs: a change to the parent's ``align`` must be mirrored here).
        """
        cfg = self.cfg
        g = cfg.grid_size
        t_raster = self._target_raster(target)
        t_area_px = max(target.area / self.px**2, float(t_raster.sum()))
        inter = self._Q_box @ t_raster[self._box[0], self._box[1]].ravel().astype(np.float32)
        ious = inter / np.maximum(self.q_area + t_area_px - inter, 1e-9)
        na = len(self.angles)
        offsets = np.radians(np.arange(-cfg.angle_step_deg, cfg.angle_step_deg + 1e-9, cfg.fine_step_deg))
        peaks: list[tuple[bool, np.ndarray]] = []  # (mirror, fine angles), in the parent's visiting order
        for mi, mirror in enumerate(self.mirrors):
            row = ious[mi * na:(mi + 1) * na]
            k = np.nonzero((row >= np.roll(row, 1)) & (row >= np.roll(row, -1)))[0]
            for kk in k[np.argsort(-row[k])][: cfg.refine_top]:
                peaks.append((mirror, self.angles[kk] + offsets))
        transforms = [make_transform(a, mirror=m) for m, fine in peaks for a in fine]
        q = batch_rasterize([apply_transform(T, self.query.points) for T in transforms], g, self.origin, self.px)
        # The parent's _iou_at, as float64 array arithmetic on the same integer counts.
        inter_f = np.logical_and(q, t_raster).sum(axis=(1, 2)).astype(np.float64)
        union = q.sum(axis=(1, 2)).astype(np.float64) + t_area_px - inter_f
        fine_iou = np.where(union > 0, inter_f / np.where(union > 0, union, 1.0), 0.0)
        best: tuple[float, float, float, np.ndarray] | None = None
        start = 0
        for mirror, fine in peaks:
            j = int(np.argmax(fine_iou[start:start + len(fine)]))
            T = make_transform(fine[j], mirror=mirror)
            i = float(fine_iou[start + j])
            start += len(fine)
            ch = chamfer(apply_transform(T, self.query.points), target.points, tree_b=target.tree())
            sc = combined_score(i, ch, cfg)
            if best is None or sc > best[0]:
                best = (sc, i, ch, T)
        assert best is not None
        return self._finish(best, target, t_raster, t_area_px)


class RetrievalIndex:
    """The prefilter columns of one database as arrays, plus a template cache (see the module doc)."""

    def __init__(self, db: FragmentDB, cache_size: int = 20000) -> None:
        self.db = db
        self.cache_size = cache_size
        self.token = db.change_token()
        t = db.descriptor_table()
        self.ids = t.ids
        self._ids = np.array(t.ids, dtype=object)
        self.material = t.material
        self.parent_object = t.parent_object
        self.area = t.area_mm2
        self.perimeter = t.perimeter_mm
        self.hu = t.hu
        self._templates: OrderedDict[tuple[str, int], ShapeTemplate] = OrderedDict()

    def __len__(self) -> int:
        return len(self.ids)

    def clear_cache(self) -> None:
        """Forget the cached templates (the descriptor arrays stay)."""
        self._templates.clear()

    def prefilter(self, desc: ShapeDescriptor, area_tol: float, hu1_tol: float, material: str | None = None,
                  limit: int | None = None) -> list[CandidateRow]:
        """``FragmentDB.prefilter`` on the arrays: the same rows, in the same order (ties aside)."""
        # The bounds as the SQL path computes them (Python floats), compared inclusively like BETWEEN.
        a_lo, a_hi = desc.area_mm2 / (1 + area_tol), desc.area_mm2 * (1 + area_tol)
        h_lo, h_hi = desc.hu[0] - hu1_tol, desc.hu[0] + hu1_tol
        hu1 = self.hu[:, 0]
        keep = (self.area >= a_lo) & (self.area <= a_hi) & (hu1 >= h_lo) & (hu1 <= h_hi)
        if material is not None:
            keep &= self.material == material
        idx = np.flatnonzero(keep)
        # ShapeDescriptor.distance, operation for operation: |log(a_q / a)| + ((|dh1| + |dh2|) + |dh3|).
        d_hu = np.abs(np.asarray(desc.hu[:3]) - self.hu[idx, :3])
        dist = np.abs(np.log(desc.area_mm2 / self.area[idx])) + ((d_hu[:, 0] + d_hu[:, 1]) + d_hu[:, 2])
        order = idx[np.argsort(dist, kind="stable")]
        if limit is not None:
            order = order[:limit]
        return [CandidateRow(self.ids[i], self.material[i], self.parent_object[i],
                             ShapeDescriptor(float(self.area[i]), float(self.perimeter[i]),
                                             tuple(float(h) for h in self.hu[i])))
                for i in order]

    def templates(self, fragment_ids: list[str], n_points: int) -> list[ShapeTemplate]:
        """Templates in the order asked: cached, else stored, else built from the stored contour."""
        cache = self._templates
        missing = [f for f in fragment_ids if (f, n_points) not in cache]
        if missing:
            stored = self.db.stored_templates(missing, n_points)
            for f in missing:
                t = stored.get(f)
                if t is None:  # a v1 fragment, or n_points other than the stored resampling
                    t = ShapeTemplate.from_contour(self.db.contour(f), n_points)
                cache[(f, n_points)] = t
        out = []
        for f in fragment_ids:
            cache.move_to_end((f, n_points))
            out.append(cache[(f, n_points)])
        while len(cache) > self.cache_size:
            cache.popitem(last=False)
        return out


_INDEXES: weakref.WeakKeyDictionary[FragmentDB, RetrievalIndex] = weakref.WeakKeyDictionary()


def index_for(db: FragmentDB) -> RetrievalIndex:
    """The process's index of ``db``: built on first use, rebuilt after any committed write."""
    index = _INDEXES.get(db)
    if index is None or index.token != db.change_token():
        # A write may have replaced a fragment under the same id: nothing of the old index is kept.
        index = RetrievalIndex(db)
        _INDEXES[db] = index
    return index
