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
* ``IndexedSweep``: a ``RotationSweep`` whose rasters are filled in batches (``batch_rasterize``: the
  vertices in one array operation, then ``rasterize``'s own ``cv2.fillPoly`` call per tile), whose
  coarse IoU multiplies only the grid cells some query raster covers (the others add exact zeros to
  every intersection count), whose ``align`` reuses the coarse pass's rasters and a per-query cache
  of fine-angle rasters, and whose Chamfer distances and ICP correspondences come from one dense
  distance matrix (``sq_distances``: the floats cKDTree computes) instead of tree queries;
* ``single_threaded_blas``: the index path's queries run with numpy's OpenBLAS on one thread (why:
  see there).

Exact ties in descriptor distance (two fragments with identical descriptors) are ordered by id here
and by SQLite's scan order there; an exact tie between two distinct nearest contour points could
pick another ICP correspondence (see ``icp_refine``). Nothing else may differ, and the tests check
that nothing does.
"""
from __future__ import annotations

import contextlib
import ctypes
import functools
import math
import threading
import weakref
from collections import OrderedDict
from collections.abc import Callable, Iterator
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.distance import cdist

from reassembly.database import CandidateRow, FragmentDB
from reassembly.descriptors import ShapeDescriptor
from reassembly.geometry import apply_transform, make_transform, rotation_deg
from reassembly.icp import point_normals, point_to_line_step
from reassembly.shape_align import AlignConfig, Alignment, RotationSweep, ShapeTemplate, combined_score

_SHIFT = 8  # the fixed-point shift of reassembly.geometry.rasterize


def _find_openblas() -> tuple[Callable[[], int], Callable[[int], None]] | None:
    """(get, set) of the thread count of the OpenBLAS numpy links against, or None where there is none.

    Looked up in the libraries numpy's wheel bundles (``numpy.libs``) and, failing that, the process's
    global symbols; the 64-bit-integer builds suffix their symbols with ``64_``.
    """
    candidates = [str(p) for p in (Path(np.__file__).parent.parent / "numpy.libs").glob("libopenblas*")]
    for path in [*candidates, None]:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for suffix in ("64_", ""):
            get = getattr(lib, f"openblas_get_num_threads{suffix}", None)
            put = getattr(lib, f"openblas_set_num_threads{suffix}", None)
            if get is not None and put is not None:
                get.restype, put.argtypes = ctypes.c_int, [ctypes.c_int]
                return get, put
    return None


_BLAS: tuple[Callable[[], int], Callable[[int], None]] | None | bool = False  # False: not looked up yet
_BLAS_LOCK = threading.Lock()
_BLAS_DEPTH = 0
_BLAS_SAVED = 0


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run the block with numpy's OpenBLAS on one thread, restoring its count afterwards (nesting and
    threads allowed: the outermost block restores).

    Why: a query's only large product (the coarse IoU, ~3 ms) gains little from a second thread, and
    OpenBLAS's idle workers spin after each call: on a busy two-core machine they take the core the
    rest of the query needs (about twice the wall time per query measured under load, and twice the
    CPU time when idle). The counts are integers, so the thread count cannot change a result.
    """
    global _BLAS, _BLAS_DEPTH, _BLAS_SAVED
    with _BLAS_LOCK:
        if _BLAS is False:
            _BLAS = _find_openblas()
        blas = _BLAS
        if blas:
            if _BLAS_DEPTH == 0:
                _BLAS_SAVED = blas[0]()
                if _BLAS_SAVED > 1:
                    blas[1](1)
            _BLAS_DEPTH += 1
    try:
        yield
    finally:
        if blas:
            with _BLAS_LOCK:
                _BLAS_DEPTH -= 1
                if _BLAS_DEPTH == 0 and _BLAS_SAVED > 1:
                    blas[1](_BLAS_SAVED)


def _fill_stack(polygons: list[np.ndarray] | np.ndarray, size: int, origin: np.ndarray,
                px: float) -> tuple[np.ndarray, np.ndarray]:
    """``batch_rasterize`` as a (k, size, size) uint8 stack of 0/1, and each raster's cell count.

    uint8, not bool: the callers want counts and float32 products. ``polygons`` may be a (k, n, 2)
    array: equal-length polygons (every template and every posed query) need no concatenation.
    """
    k = len(polygons)
    out = np.zeros((k, size, size), np.uint8)
    if k == 0:
        return out, np.zeros(0, np.int64)
    if isinstance(polygons, np.ndarray):
        pts = polygons.reshape(-1, 2).astype(float, copy=False)
    else:
        pts = np.concatenate([np.asarray(p, dtype=float) for p in polygons])
    # rasterize's fixed-point vertices, for all polygons in one array operation (the same operations).
    pix = np.round((pts - np.asarray(origin, dtype=float)) / px * (1 << _SHIFT)).astype(np.int32)
    if isinstance(polygons, np.ndarray):
        parts = pix.reshape(k, -1, 1, 2)
    else:
        parts = np.split(pix.reshape(-1, 1, 2), np.cumsum([len(p) for p in polygons])[:-1])
    # One fillPoly per tile, as rasterize calls it on its own grid (so the same clipping): per-tile calls
    # cost less than one call over a tall canvas of all tiles, whose edge table grows with every polygon.
    counts = np.empty(k, np.int64)
    for i, (tile, p) in enumerate(zip(out, parts, strict=True)):
        cv2.fillPoly(tile, [p], 1, lineType=cv2.LINE_8, shift=_SHIFT)
        counts[i] = cv2.countNonZero(tile)
    return out, counts


def batch_rasterize(polygons: list[np.ndarray], size: int, origin: np.ndarray, px: float) -> np.ndarray:
    """``geometry.rasterize(p, (size, size), origin, px)`` for every polygon, as a (k, size, size) bool stack.

    The fixed-point vertices of all polygons are computed in one array operation (the same
    operations, in the same order, as ``rasterize``); each polygon is then filled on its own tile of
    the stack by the call ``rasterize`` makes.
    """
    return _fill_stack(polygons, size, origin, px)[0].astype(bool)


def pose_all(transforms: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``apply_transform(T, points)`` for every T of a (m, 3, 3) stack, as (m, n, 2).

    One stacked ``matmul``: numpy multiplies each slice with the same 2-D product ``apply_transform``
    uses, so the floats are the same (an einsum would not be: it sums in another order).
    """
    pts = np.asarray(points, dtype=float)
    return np.matmul(pts, transforms[:, :2, :2].transpose(0, 2, 1)) + transforms[:, None, :2, 2]


def sq_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Squared distances between the rows of ``a`` and of ``b``, (len(a), len(b)).

    ``cdist``'s squared Euclidean sums dx*dx + dy*dy as cKDTree does, so the square root of a row
    minimum is the float ``cKDTree.query`` returns (``test_reasm_retrieval_index`` checks it). For
    160-point contours one such matrix costs less than building a tree and querying it twice.
    """
    return cdist(a, b, "sqeuclidean")


def chamfer_dense(a: np.ndarray, b: np.ndarray) -> float:
    """``geometry.chamfer(a, b)``, the same float, from one distance matrix instead of two tree queries."""
    return _chamfer_d2(a, b)[0]


def _chamfer_d2(a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray]:
    """``chamfer_dense(a, b)`` and its distance matrix (an ICP started at ``a`` onto ``b`` needs it first)."""
    d2 = sq_distances(a, b)
    return float(0.5 * (np.sqrt(d2.min(axis=1)).mean() + np.sqrt(d2.min(axis=0)).mean())), d2


def _template_normals(target: ShapeTemplate) -> np.ndarray:
    """``icp.point_normals`` of a template's tree data, kept on the template (it depends on the template alone)."""
    normals = getattr(target, "_retrieval_normals", None)
    if normals is None:
        tree = target.tree()
        normals = point_normals(tree.data, tree)
        target._retrieval_normals = normals  # type: ignore[attr-defined]
    return normals


def icp_refine(src: np.ndarray, target: ShapeTemplate, init: np.ndarray, max_dist: float, max_iter: int = 30,
               tol: float = 1e-7, first: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The transform of ``icp.icp_2d(src, target.points, init, max_iter, tol, max_dist, target_tree=target.tree())``.

    The same point-to-line iterations on the same correspondences: a dense distance matrix replaces
    the bounded tree query (a point within ``max_dist`` has the same nearest neighbour and distance
    either way; those beyond are dropped by both). Only exact ties between two distinct nearest
    target points could pick another index; duplicated points carry the same position and normal,
    so they give the same step; the step is ``icp.point_to_line_step`` itself. ``first``: the
    first iteration's ``(apply_transform(init, src), sq_distances(that, target.points))``, when the
    caller has them already (the tree holds the same floats as ``target.points``).
    """
    tgt = target.tree().data
    normals = _template_normals(target)
    T = np.asarray(init, dtype=float).copy()
    n = len(src)
    rows = np.arange(n)
    prev = np.inf
    for it in range(max_iter):
        if it == 0 and first is not None:
            moved, d2 = first
        else:
            moved = src @ T[:2, :2].T + T[:2, 2]  # apply_transform's expression
            d2 = sq_distances(moved, tgt)
        idx = d2.argmin(axis=1)
        d = np.sqrt(d2[rows, idx])
        keep = d <= max_dist
        n_in = int(np.count_nonzero(keep))
        if n_in < 3:
            break
        if n_in == n:  # the common case: no masking copies (the same values either way)
            step = point_to_line_step(moved, np.take(tgt, idx, axis=0), np.take(normals, idx, axis=0))
        else:
            d = d[keep]
            k = idx[keep]
            step = point_to_line_step(moved[keep], tgt[k], normals[k])
        # np.mean(d ** 2) is this pairwise sum divided by the count; both square roots are IEEE sqrt.
        rmse = math.sqrt(float(np.add.reduce(d * d)) / n_in)
        T = step @ T
        if abs(prev - rmse) < tol and np.abs(step[:2, 2]).max() < 1e-6 and abs(step[1, 0]) < 1e-7:
            break
        prev = rmse
    return T


@functools.lru_cache(maxsize=8)
def _sweep_transforms(angle_step_deg: float, allow_mirror: bool) -> np.ndarray:
    """The coarse sweep's transforms, (m, 3, 3) in RotationSweep's order (they depend on the config alone)."""
    angles = np.radians(np.arange(0.0, 360.0, angle_step_deg))
    out = np.stack([make_transform(a, mirror=m) for m in ((False, True) if allow_mirror else (False,))
                    for a in angles])
    out.flags.writeable = False  # shared between queries
    return out


class IndexedSweep(RotationSweep):
    """``RotationSweep`` with batched rasterisation and a coarse IoU restricted to the query's support.

    ``coarse_iou`` keeps its target rasters and intersection counts; ``align`` of one of those targets
    reuses them, and the fine-angle query poses and rasters are shared between the targets of one
    query. The attributes set here are the parent's, with identical values, and every alignment is
    the parent's, bit for bit (``tests/reassembly/test_reasm_retrieval_index.py`` compares both).
    """

    def __init__(self, query: ShapeTemplate, cfg: AlignConfig) -> None:
        self._set_grid(query, cfg)
        g = cfg.grid_size
        posed = pose_all(_sweep_transforms(cfg.angle_step_deg, cfg.allow_mirror), query.points)
        rasters, counts = _fill_stack(posed, g, self.origin, self.px)
        self._q_rasters = rasters
        # Exact integer counts, as float32 like the parent's Q.sum(axis=1).
        self.q_area = counts.astype(np.float32)
        # Cells no query raster covers contribute exact zeros to every intersection: only the bounding
        # box of the covered cells enters the product (a slice, cheaper to take than the exact set).
        rows, cols = np.nonzero(rasters.max(axis=0))
        self._box = (slice(rows.min(), rows.max() + 1), slice(cols.min(), cols.max() + 1)) if len(rows) else \
            (slice(0, 0), slice(0, 0))
        self._Q_box = rasters[:, self._box[0], self._box[1]].astype(np.float32).reshape(len(rasters), -1)
        # Fine-angle poses and rasters, shared by the targets of this query (their peaks often coincide).
        # Keyed by (mirror, angle): a fine angle equal to a coarse one (every peak's centre) reuses its raster.
        self._fine_pose_cache: dict[tuple[bool, float], tuple[np.ndarray, np.ndarray]] = {}
        self._fine_raster: dict[tuple[bool, float], tuple[np.ndarray, float]] = {}
        self._coarse_at = {(m, float(a)): i for i, (m, a) in enumerate((m, a) for m in self.mirrors
                                                                        for a in self.angles)}
        self._q_counts = counts
        self._last: tuple[dict[int, int], list[ShapeTemplate], np.ndarray, np.ndarray, np.ndarray] | None = None
        self._offsets = np.radians(np.arange(-cfg.angle_step_deg, cfg.angle_step_deg + 1e-9, cfg.fine_step_deg))

    @property
    def Q(self) -> np.ndarray:  # noqa: N802 - the parent's name
        """The parent's (n_poses, g*g) float32 query rasters (built on demand: the sweep uses only their box)."""
        return self._q_rasters.reshape(len(self._q_rasters), -1).astype(np.float32)

    def coarse_iou(self, targets: list[ShapeTemplate]) -> np.ndarray:
        """Best coarse-sweep IoU per target; the same values as ``RotationSweep.coarse_iou``."""
        if not targets:
            return np.zeros(0)
        g = self.cfg.grid_size
        pts = [t.points for t in targets]
        same = all(len(p) == len(pts[0]) for p in pts)
        R, counts = _fill_stack(np.stack(pts) if same else pts, g, self.origin, self.px)
        # Intersections are integer counts below 2**24: exact in float32 whatever the summation order.
        box = R[:, self._box[0], self._box[1]].astype(np.float32).reshape(len(targets), -1)
        inter = self._Q_box @ box.T
        areas = np.maximum(np.array([t.area for t in targets]) / self.px**2, counts.astype(np.float32))
        ious = inter / np.maximum(self.q_area[:, None] + areas[None, :] - inter, 1e-9)
        # Kept for align(): the same target raster, cell count and coarse intersection counts.
        self._last = ({id(t): i for i, t in enumerate(targets)}, targets, R, counts, inter)
        return ious.max(axis=0)

    def _fine_pose(self, mirror: bool, angle: float) -> tuple[np.ndarray, np.ndarray]:
        """(T, posed query) at this fine angle, computed once per query."""
        key = (mirror, angle)
        hit = self._fine_pose_cache.get(key)
        if hit is None:
            T = make_transform(angle, mirror=mirror)
            hit = (T, apply_transform(T, self.query.points))
            self._fine_pose_cache[key] = hit
        return hit

    def align(self, target: ShapeTemplate) -> Alignment:
        """``RotationSweep.align`` and ``_finish``, step for step, with shared rasters and dense distances.

        The target raster and coarse intersections come from ``coarse_iou`` when it saw this target;
        the fine-angle rasters missing from this query's cache are filled by one ``batch_rasterize``
        call, and the IoU at the chosen fine angle is the one already computed for it (the parent
        rasterises that angle a second time). Chamfer distances come from one dense distance matrix
        (``chamfer_dense``) and the ICP polish from ``icp_refine``: the parent's floats, in the
        parent's order. ``test_reasm_retrieval_index.py`` compares both on every query it runs: a
        change to the parent's ``align``, ``_finish`` or to ``icp_2d`` must be mirrored here.
        """
        cfg = self.cfg
        g = cfg.grid_size
        last = self._last
        i_last = None if last is None else last[0].get(id(target))
        if i_last is not None and last[1][i_last] is target:
            t_raster, t_count, inter = last[2][i_last], last[3][i_last], last[4][:, i_last]
        else:
            rasters, counts = _fill_stack([target.points], g, self.origin, self.px)
            t_raster, t_count = rasters[0], counts[0]
            inter = self._Q_box @ t_raster[self._box[0], self._box[1]].ravel().astype(np.float32)
        t_area_px = max(target.area / self.px**2, float(t_count))
        ious = inter / np.maximum(self.q_area + t_area_px - inter, 1e-9)
        na = len(self.angles)
        peaks: list[list[tuple[bool, float]]] = []  # the fine angles of each peak, in the parent's order
        for mi, mirror in enumerate(self.mirrors):
            row = ious[mi * na:(mi + 1) * na]
            k = np.nonzero((row >= np.roll(row, 1)) & (row >= np.roll(row, -1)))[0]
            for kk in k[np.argsort(-row[k])][: cfg.refine_top]:
                # The parent's fine angles: the coarse angle plus each offset, one float addition each.
                peaks.append([(mirror, float(a)) for a in self.angles[kk] + self._offsets])
        keys = [key for peak in peaks for key in peak]
        for key in keys:
            i = self._coarse_at.get(key)
            if i is not None and key not in self._fine_raster:  # same angle, same transform, same raster
                self._fine_raster[key] = (self._q_rasters[i], float(self._q_counts[i]))
        todo = list(dict.fromkeys(key for key in keys if key not in self._fine_raster))
        if todo:
            filled, counts = _fill_stack(np.stack([self._fine_pose(*key)[1] for key in todo]), g, self.origin, self.px)
            for key, raster, c in zip(todo, filled, counts, strict=True):
                self._fine_raster[key] = (raster, float(c))
        q = [self._fine_raster[key][0] for key in keys]
        # The parent's _iou_at, as float64 array arithmetic on the same integer counts.
        inter_f = np.array([np.count_nonzero(r & t_raster) for r in q], dtype=np.float64)
        union = np.array([self._fine_raster[key][1] for key in keys]) + t_area_px - inter_f
        fine_iou = np.where(union > 0, inter_f / np.where(union > 0, union, 1.0), 0.0)
        best: tuple[float, float, float, np.ndarray] | None = None
        first: tuple[np.ndarray, np.ndarray] | None = None  # the best pose and its distance matrix
        start = 0
        for peak in peaks:
            j = int(np.argmax(fine_iou[start:start + len(peak)]))
            T, posed = self._fine_pose(*peak[j])
            i = float(fine_iou[start + j])
            start += len(peak)
            ch, d2 = _chamfer_d2(posed, target.points)
            sc = combined_score(i, ch, cfg)
            if best is None or sc > best[0]:
                best = (sc, i, ch, T)
                first = (posed, d2)  # the ICP's first iteration starts at this pose
        assert best is not None
        return self._finish_dense(best, target, t_raster, t_area_px, first)

    def _finish_dense(self, best: tuple[float, float, float, np.ndarray], target: ShapeTemplate,
                      t_raster: np.ndarray, t_area_px: float,
                      first: tuple[np.ndarray, np.ndarray] | None = None) -> Alignment:
        """``RotationSweep._finish`` with ``icp_refine`` and ``chamfer_dense`` (the same floats)."""
        s, i, ch, T = best
        if self.cfg.icp_refine:
            T2 = icp_refine(self.query.points, target, T, max(4.0 * ch, 1e-6), first=first)
            posed = apply_transform(T2, self.query.points)
            ch2 = chamfer_dense(posed, target.points)
            rasters, counts = _fill_stack([posed], self.cfg.grid_size, self.origin, self.px)
            inter = float(np.count_nonzero(rasters[0] & t_raster))
            union = float(counts[0]) + t_area_px - inter
            i2 = inter / union if union > 0 else 0.0
            s2 = combined_score(i2, ch2, self.cfg)
            if s2 >= s:
                s, i, ch, T = s2, i2, ch2, T2
        to_origin = make_transform(0.0, *(-self.query.centroid))
        from_origin = make_transform(0.0, *target.centroid)
        full = from_origin @ T @ to_origin
        return Alignment(score=s, iou=i, chamfer=ch, transform=full, angle_deg=rotation_deg(full),
                         mirrored=bool(np.linalg.det(T[:2, :2]) < 0))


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
        # The same values as Python objects, so a prefilter answer is built without per-row conversions.
        self._area_list = t.area_mm2.tolist()
        self._perimeter_list = t.perimeter_mm.tolist()
        self._hu_tuples = [tuple(h) for h in t.hu.tolist()]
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
                             ShapeDescriptor(self._area_list[i], self._perimeter_list[i], self._hu_tuples[i]))
                for i in order.tolist()]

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
