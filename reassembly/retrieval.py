"""Database retrieval by visual mask (paper section IV.E) with the paper's fallback rule.

Pipeline per query: descriptor prefilter (area, Hu moments; an in-memory index, or SQL with
``use_index=False``) -> one batched coarse IoU sweep over the survivors -> full alignment (fine
angles, Chamfer, ICP polish) of the best few -> ranked Top-k by the combined IoU/Chamfer score -> decision:

* ``unknown``: the best score or IoU is below the rejection thresholds (fragment not in the DB);
* ``ambiguous``: Top-1 is within ``ambiguity_margin`` (relative) of Top-2 or Top-3, or the best
  IoU is below ``min_iou`` (paper: 5 % and 0.70) -> the caller's tactile resampling + material
  classifier is asked for a material and the query is repeated on that material only;
* ``match`` otherwise.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from reassembly import _validate as v
from reassembly.database import FragmentDB
from reassembly.descriptors import contour_descriptor
from reassembly.geometry import mask_to_contour
from reassembly.retrieval_index import IndexedSweep, index_for, single_threaded_blas
from reassembly.shape_align import AlignConfig, RotationSweep, ShapeTemplate
from reassembly.types import MATERIALS

STATUSES: tuple[str, ...] = ("match", "ambiguous", "unknown")


@dataclass
class RetrievalConfig:
    align: AlignConfig = field(default_factory=AlignConfig)
    top_k: int = 5
    area_tol: float = 0.3  # prefilter: relative area window
    hu1_tol: float = 0.2  # prefilter: window on log10 Hu1
    max_candidates: int = 300  # prefilter survivors kept (closest descriptors first)
    refine_candidates: int = 8  # survivors of the coarse IoU sweep that get the full alignment
    ambiguity_margin: float = 0.05  # relative Top-1 vs Top-2/3 gap that triggers the fallback
    min_iou: float = 0.70  # best IoU below this triggers the fallback
    # Rejection: with clean masks a true match scores ~0.85-0.95 and a different shape of the same
    # size ~0.6-0.7 (IoU alone is ~0.9 for both: the Chamfer term discriminates). Recalibrate on
    # real masks, e.g. by re-querying stored fragments with perturbed masks.
    reject_score: float = 0.75  # best combined score below this: not in the database
    reject_iou: float = 0.5  # best IoU below this: not in the database

    def __post_init__(self) -> None:
        v.positive_int(self, "top_k", "max_candidates", "refine_candidates")
        v.positive(self, "area_tol", "hu1_tol")
        v.unit_interval(self, "ambiguity_margin", "min_iou", "reject_score", "reject_iou")


@dataclass
class Candidate:
    id: str
    material: str | None
    parent_object: str | None
    score: float
    iou: float
    chamfer_mm: float
    transform: np.ndarray  # query mm -> stored fragment mm
    angle_deg: float
    mirrored: bool


@dataclass
class RetrievalResult:
    status: str
    candidates: list[Candidate]
    reason: str = ""
    fallback_used: bool = False
    material: str | None = None  # the material the search was restricted to, if any
    n_prefiltered: int = 0
    n_aligned: int = 0

    @property
    def best(self) -> Candidate | None:
        return self.candidates[0] if self.candidates and self.status == "match" else None


class Retriever:
    """Retrieval against a FragmentDB.

    ``use_index=True`` (default): the process-wide in-memory index of ``reassembly.retrieval_index``
    (built on first use, rebuilt after writes); the same answers as ``use_index=False``, the original
    SQL path kept for comparison, which caches stored contours as templates after first use.
    """

    def __init__(self, db: FragmentDB, config: RetrievalConfig | None = None, use_index: bool = True) -> None:
        self.db = db
        self.cfg = config or RetrievalConfig()
        self.use_index = bool(use_index)
        self._templates: dict[str, ShapeTemplate] = {}

    def _template(self, fragment_id: str) -> ShapeTemplate:
        t = self._templates.get(fragment_id)
        if t is None:
            t = ShapeTemplate.from_contour(self.db.contour(fragment_id), self.cfg.align.n_points)
            self._templates[fragment_id] = t
        return t

    def query(self, mask: np.ndarray, mm_per_px: float, material: str | None = None) -> RetrievalResult:
        """Rank database fragments against a visual mask (pixels at ``mm_per_px``)."""
        # A negative scale mirrors the contour through the origin and still matched; refuse it here.
        mm_per_px = v.finite_positive("Retriever.query mm_per_px", mm_per_px)
        mask = v.mask_2d("Retriever.query mask", mask if mask is None else np.asarray(mask))
        try:
            outline = mask_to_contour(mask)
        except ValueError as e:  # e.g. a single-pixel mask
            raise ValueError(f"Retriever.query mask: {e}") from None
        return self.query_contour(outline * mm_per_px, material)

    def query_contour(self, contour_mm: np.ndarray, material: str | None = None) -> RetrievalResult:
        if not self.use_index:
            return self._query_contour(contour_mm, material)
        with single_threaded_blas():  # see there: spinning BLAS workers cost more than they save here
            return self._query_contour(contour_mm, material)

    def _query_contour(self, contour_mm: np.ndarray, material: str | None) -> RetrievalResult:
        cfg = self.cfg
        if material is not None and material not in MATERIALS:
            raise ValueError(f"Retriever.query: material must be one of {MATERIALS}, got {material!r}")
        contour_mm = v.points_2d("Retriever.query contour_mm", contour_mm)
        desc = contour_descriptor(contour_mm)
        index = index_for(self.db) if self.use_index else None
        if index is not None:
            rows = index.prefilter(desc, cfg.area_tol, cfg.hu1_tol, material, cfg.max_candidates)
        else:
            rows = self.db.prefilter(desc, cfg.area_tol, cfg.hu1_tol, material, cfg.max_candidates)
        if not rows:
            return RetrievalResult("unknown", [], "no database fragment passes the prefilter", material=material)
        query = ShapeTemplate.from_contour(contour_mm, cfg.align.n_points)
        if index is not None:
            sweep: RotationSweep = IndexedSweep(query, cfg.align)
            templates = index.templates([r.id for r in rows], cfg.align.n_points)
        else:
            sweep = RotationSweep(query, cfg.align)
            templates = [self._template(r.id) for r in rows]
        coarse = sweep.coarse_iou(templates)
        order = np.argsort(-coarse)[: cfg.refine_candidates]
        cands = []
        for i in order:
            a = sweep.align(templates[i])
            r = rows[i]
            cands.append(Candidate(r.id, r.material, r.parent_object, a.score, a.iou, a.chamfer, a.transform,
                                   a.angle_deg, a.mirrored))
        cands.sort(key=lambda c: -c.score)
        status, reason = self._decide(cands)
        return RetrievalResult(status, cands[: cfg.top_k], reason, material=material, n_prefiltered=len(rows),
                               n_aligned=len(cands))

    def _decide(self, cands: list[Candidate]) -> tuple[str, str]:
        cfg = self.cfg
        top = cands[0]
        if top.score < cfg.reject_score or top.iou < cfg.reject_iou:
            return "unknown", f"best score {top.score:.3f} / IoU {top.iou:.3f} below rejection thresholds"
        for rank, other in enumerate(cands[1:3], start=2):
            if top.score - other.score < cfg.ambiguity_margin * top.score:
                return "ambiguous", f"Top-1 {top.score:.3f} within {cfg.ambiguity_margin:.0%} of Top-{rank} " \
                                    f"{other.score:.3f}"
        if top.iou < cfg.min_iou:
            return "ambiguous", f"best IoU {top.iou:.3f} < {cfg.min_iou}"
        return "match", ""

    def identify(self, mask: np.ndarray, mm_per_px: float,
                 classify_material: Callable[[], str] | None = None) -> RetrievalResult:
        """Query with the paper's fallback.

        ``classify_material`` is the caller's fallback action: resample tactile profiles of the
        physical fragment, run the material classifier and return a label from MATERIALS. It is
        only called when the visual result is ambiguous; the query is then repeated on fragments
        of that material only.
        """
        first = self.query(mask, mm_per_px)
        if first.status != "ambiguous" or classify_material is None:
            return first
        material = classify_material()
        second = self.query(mask, mm_per_px, material=material)
        second.fallback_used = True
        if second.status != "match":
            second.reason = f"after restricting to {material!r}: {second.reason}"
        return second
