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

``reassemble_partial`` is the whole exp4 pipeline, in steps that each answer one failure of the
plain sweep (measured in docs/reassembly.md, "exp. 4, session 5"):
* a slanted break lays an overhang band of the piece over the body's silhouette, so the body
  mask's gap is smaller than the piece: ``widen_gap`` grows the gap into the body to the pieces' area;
* two neighbouring pieces leave one gap: ``_best_fill`` tries each piece first, ``_place_leftovers``
  places what no gap took, and ``_joint_refine`` re-fits each piece against its gap less the others,
  both mirror states (``_sweep_each_side``) at full resolution (``refine_alignment``);
* on noisy masks the hull's primitive rides on the noise's bulges: ``refit_primitive`` re-fits it by
  least squares.
``gap_fit`` scores any placement exactly as the sweep does, so the IoU / Chamfer of a refined
placement is the same figure the paper's table reports.

Why one module of ~500 lines: gap finding, assignment, refinement and the pipeline share the gap
masks, ``GapMatch`` and the scoring (``gap_fit``) and are only ever used together by exp4 and the
partial-fracture tests; split, each part would import the private helpers of the others.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Protocol

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from reassembly import _validate as v
from reassembly.geometry import apply_transform, chamfer, make_transform, mask_to_contour, rasterize
from reassembly.shape_align import AlignConfig, Alignment, RotationSweep, ShapeTemplate, combined_score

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


# --------------------------------------------------------------------------- overhang band, metrics, joint fill


def gap_fit(fragment_mask: np.ndarray, gap_mask: np.ndarray, transform: np.ndarray,
            config: AlignConfig | None = None) -> Alignment:
    """IoU / Chamfer / score of a fragment placed by ``transform`` (fragment px -> gap px) in a gap.

    The figures are defined exactly as ``RotationSweep.align`` reports them (IoU on the sweep's grid
    around the gap centroid, Chamfer between the ``n_points``-resampled contours), so a placement
    found some other way is scored on the same footing as the sweep's own.
    """
    cfg = config or AlignConfig(chamfer_scale=3.0)
    q = ShapeTemplate.from_contour(mask_to_contour(fragment_mask), cfg.n_points)
    t = ShapeTemplate.from_contour(mask_to_contour(gap_mask), cfg.n_points)
    # The sweep's grid (RotationSweep.__init__): side grid_size, half-extent grid_margin x the query's
    # radius, centred on the gap centroid; a test pins these figures to the sweep's own.
    g = cfg.grid_size
    px = 2.0 * cfg.grid_margin * q.radius / g
    origin = np.full(2, -(g - 1) / 2.0 * px)
    T = np.asarray(transform, dtype=float)
    Tc = _translation(-t.centroid) @ T @ _translation(q.centroid)
    q_r = rasterize(apply_transform(Tc, q.points), (g, g), origin, px)
    t_r = rasterize(t.points, (g, g), origin, px)
    t_area = max(t.area / px**2, float(t_r.sum()))  # a gap larger than the grid counts whole, as in the sweep
    inter = float(np.logical_and(q_r, t_r).sum())
    union = float(q_r.sum()) + t_area - inter
    i = inter / union if union > 0 else 0.0
    ch = chamfer(apply_transform(Tc, q.points), t.points, tree_b=t.tree())
    s = combined_score(i, ch, cfg)
    return Alignment(s, i, ch, T, float(np.degrees(np.arctan2(T[1, 0], T[0, 0]))), bool(np.linalg.det(T[:2, :2]) < 0))


def _translation(t: np.ndarray) -> np.ndarray:
    T = np.eye(3)
    T[:2, 2] = t
    return T


def widen_gap(gap_mask: np.ndarray, body_mask: np.ndarray, target_area_px: float, max_px: float = 40.0) -> np.ndarray:
    """The gap grown into the body until its area is ``target_area_px`` (the fragments' total area).

    Why: a break is slanted, so seen from above the body's fracture face and the piece's overhang
    each other by a band ``thickness x tan(slant)`` wide. The body's silhouette covers that band, so
    the body mask's gap is smaller than the missing piece by exactly the band's area (a pane piece in
    exp4: 11 % of it), which caps the IoU of even the true placement at 1 - band / piece. The band
    follows the body's broken outline, so the gap is grown into the body (only there: beyond the
    expected outline is background) by the one distance that gives it the pieces' area. The width is
    found by bisection; nothing moves when the gap is already as large as the pieces.
    """
    gap = np.asarray(gap_mask, dtype=bool)
    body = np.asarray(body_mask, dtype=bool)
    if gap.shape != body.shape:
        raise ValueError(f"widen_gap: gap_mask shape {gap.shape} != body_mask shape {body.shape}")
    if gap.sum() >= target_area_px or not gap.any():
        return gap.copy()
    d = cv2.distanceTransform((~gap).astype(np.uint8), cv2.DIST_L2, 5)
    lo, hi = 0.0, float(max_px)
    for _ in range(20):
        mid = 0.5 * (lo + hi)
        if np.count_nonzero(gap | (body & (d <= mid))) < target_area_px:
            lo = mid
        else:
            hi = mid
    return gap | (body & (d <= hi))


def refine_alignment(fragment_mask: np.ndarray, gap_mask: np.ndarray, init: Alignment,
                     config: AlignConfig | None = None, step_deg: float = 0.5, step_px: float = 0.5,
                     max_rounds: int = 30) -> Alignment:
    """Local pattern search of (angle, tx, ty) about ``init`` on the full-resolution score.

    The sweep's IoU lives on a 64-cell grid (4-5 px cells on an exp4 piece), so its optimum is only
    as fine as that grid; here each candidate is the fragment mask warped into the gap image, scored
    by pixel IoU and the contour Chamfer with the sweep's weights. The result is reported with
    ``gap_fit`` (the sweep's own definition) and kept only if that score does not drop.
    """
    cfg = config or AlignConfig(chamfer_scale=3.0)
    frag = np.asarray(fragment_mask, dtype=bool)
    gap = np.asarray(gap_mask, dtype=bool)
    contour = mask_to_contour(frag)
    centre = contour.mean(axis=0)
    g_tree = cKDTree(mask_to_contour(gap))
    g_area = float(gap.sum())
    f_area = float(frag.sum())  # a rigid move keeps the area: the warp need only cover the gap's box
    ys, xs = np.nonzero(gap)
    x0, y0 = int(xs.min()), int(ys.min())
    box = gap[y0:int(ys.max()) + 1, x0:int(xs.max()) + 1]
    frag_u8 = frag.astype(np.uint8)

    def score(T: np.ndarray) -> float:
        Tb = _translation(np.array([-x0, -y0], dtype=float)) @ T
        placed = cv2.warpAffine(frag_u8, Tb[:2], (box.shape[1], box.shape[0]), flags=cv2.INTER_NEAREST)
        inter = float(np.count_nonzero(placed.astype(bool) & box))
        i = inter / max(f_area + g_area - inter, 1.0)
        pts = contour @ T[:2, :2].T + T[:2, 2]
        da = g_tree.query(pts, k=1)[0].mean()
        db = cKDTree(pts).query(g_tree.data, k=1)[0].mean()
        return combined_score(i, 0.5 * (da + db), cfg)

    def moved(T: np.ndarray, da: float, dx: float, dy: float) -> np.ndarray:
        # Rotate about the placed fragment's centre so angle and translation steps stay independent.
        c = T[:2, :2] @ centre + T[:2, 2]
        R = make_transform(np.radians(da))
        return _translation(c + (dx, dy)) @ R @ _translation(-c) @ T

    T = np.asarray(init.transform, dtype=float)
    best = score(T)
    steps = np.array([step_deg, step_px, step_px]) * 4.0
    for _ in range(max_rounds):
        improved = False
        for k in range(3):
            for sgn in (-1.0, 1.0):
                delta = np.zeros(3)
                delta[k] = sgn * steps[k]
                T2 = moved(T, *delta)
                s2 = score(T2)
                if s2 > best + 1e-9:
                    T, best, improved = T2, s2, True
        if not improved:
            if steps[0] <= step_deg + 1e-9:
                break
            steps /= 2.0
    out = gap_fit(frag, gap, T, cfg)
    return out if out.score >= init.score else init


def fill_gaps(fragment_masks: list[np.ndarray], gap_masks: list[np.ndarray], min_score: float = 0.3,
              open_px: int = 5, config: AlignConfig | None = None,
              first: int | None = None) -> tuple[list[GapMatch], list[int]]:
    """Sequential gap filling: place the best (fragment, gap) pair, remove it from the gap, repeat.

    Two neighbouring pieces leave one merged gap, which no single fragment fills (the one-to-one
    assignment of ``match_fragments_to_gaps`` then leaves one, often both, unassigned). Placing the
    best-fitting piece first and matching the rest against what is left of the gap handles that.
    ``match.gap`` indexes the original gaps (the one the residual came from); each match's IoU and
    Chamfer are against the residual it was placed in. ``first``: the fragment placed first
    (``reassemble_partial`` tries each: the best-scoring first piece is not always the right one).
    """
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (open_px, open_px))
    left = list(range(len(fragment_masks)))
    residual = [(i, np.asarray(g, dtype=bool).copy()) for i, g in enumerate(gap_masks)]
    out: list[GapMatch] = []
    while left and residual:
        pool = [first] if first is not None and not out else left
        # A forced first piece may be the small one of a shared gap: its IoU is capped by its area share.
        res = match_fragments_to_gaps([fragment_masks[i] for i in pool], [g for _, g in residual], config,
                                      min_score=0.0 if pool is not left else min_score)
        if not res.matches:
            break
        m = res.matches[0]
        m = GapMatch(left.index(pool[m.fragment]), m.gap, m.alignment)
        src, gap = residual[m.gap]
        out.append(GapMatch(left[m.fragment], src, m.alignment))
        placed = _warp(fragment_masks[left[m.fragment]], m.alignment.transform, gap.shape)
        rest = cv2.morphologyEx((gap & ~placed).astype(np.uint8), cv2.MORPH_OPEN, k)
        n, lab, stats, _ = cv2.connectedComponentsWithStats(rest, connectivity=8)
        residual.pop(m.gap)
        residual += [(src, lab == j) for j in range(1, n) if stats[j, cv2.CC_STAT_AREA] >= 50]
        left.pop(m.fragment)
    return out, left


def _warp(mask: np.ndarray, T: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    return cv2.warpAffine(np.asarray(mask).astype(np.uint8), np.asarray(T, dtype=float)[:2], (shape[1], shape[0]),
                          flags=cv2.INTER_NEAREST).astype(bool)


@dataclass
class PartialResult:
    """What ``reassemble_partial`` found: the gaps it matched against and one match per placed piece."""

    gaps: list[np.ndarray]  # the (widened, when asked) gaps, largest first
    body_gaps: list[np.ndarray]  # the gaps as the body mask gives them (before widening)
    matches: list[GapMatch]  # IoU / Chamfer of each against its gap less the other pieces placed there
    unassigned: list[int]


def _sweep_each_side(fragment_mask: np.ndarray, gap_mask: np.ndarray, cfg: AlignConfig) -> list[Alignment]:
    """The sweep's best placement face up and, if mirrors are allowed, face down, each on its own.

    Why: a sector-like piece and its mirror image differ only in the jag of the break, which the
    sweep's coarse grid hardly sees, so it can pick the wrong face (exp4: lids and dish pieces
    placed 20-170 deg off with the mirror wrong). Both go on to the full-resolution refinement,
    where the break's jag decides.
    """
    frag = np.asarray(fragment_mask, dtype=bool)
    side = replace(cfg, allow_mirror=False)
    out = [m.alignment for m in match_fragments_to_gaps([frag], [gap_mask], side, min_score=0.0).matches]
    if cfg.allow_mirror:
        flip = np.array([[-1.0, 0.0, frag.shape[1] - 1.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # x -> W-1-x
        for m in match_fragments_to_gaps([frag[:, ::-1]], [gap_mask], side, min_score=0.0).matches:
            out.append(gap_fit(frag, gap_mask, m.alignment.transform @ flip, cfg))
    return out


def _joint_refine(fragment_masks: list[np.ndarray], gaps: list[np.ndarray], matches: list[GapMatch],
                  cfg: AlignConfig, rounds: int = 2) -> list[GapMatch]:
    """Each piece re-fitted to its gap less the other pieces placed in that gap (block coordinate ascent).

    Why: in a gap two pieces share, the first piece was placed against the whole gap (the second
    one's room included), which pulls it off its place; once the second is placed, the first's own
    room is known. A re-fit (a new sweep, and a local search from the current pose) is kept only if
    it raises that piece's score against that room.
    """
    out = list(matches)
    open_k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
    for _ in range(rounds):
        for j, m in enumerate(out):
            others = [_warp(fragment_masks[o.fragment], o.alignment.transform, gaps[m.gap].shape)
                      for o in out if o is not m and o.gap == m.gap]
            room = gaps[m.gap] & ~np.logical_or.reduce(others) if others else gaps[m.gap]
            if others:  # the same opening as fill_gaps' residuals: slivers along the others' outlines go
                room = cv2.morphologyEx(room.astype(np.uint8), cv2.MORPH_OPEN, open_k).astype(bool)
            if np.count_nonzero(room) < 50:
                continue
            n, lab, stats, _ = cv2.connectedComponentsWithStats(room.astype(np.uint8), connectivity=8)
            room = lab == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))  # slivers beside the others are noise
            frag = fragment_masks[m.fragment]
            cur = gap_fit(frag, room, m.alignment.transform, cfg)
            cands = [cur, refine_alignment(frag, room, cur, cfg)]
            cands += [refine_alignment(frag, room, a, cfg) for a in _sweep_each_side(frag, room, cfg)]
            best = max(cands, key=lambda a: a.score)
            out[j] = GapMatch(m.fragment, m.gap, best)
    return out


def _place_leftovers(fragment_masks: list[np.ndarray], gaps: list[np.ndarray], matches: list[GapMatch],
                     left: list[int], cfg: AlignConfig) -> tuple[list[GapMatch], list[int]]:
    """Unassigned fragments placed (no minimum score) in what the placed ones leave of the gaps."""
    if not left or not gaps:
        return matches, left
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
    rooms, src = [], []
    for g, gap in enumerate(gaps):
        placed = [_warp(fragment_masks[m.fragment], m.alignment.transform, gap.shape) for m in matches if m.gap == g]
        room = gap & ~np.logical_or.reduce(placed) if placed else gap
        room = cv2.morphologyEx(room.astype(np.uint8), cv2.MORPH_OPEN, k).astype(bool)
        if np.count_nonzero(room) >= 50:
            rooms.append(room)
            src.append(g)
    if not rooms:
        return matches, left
    extra, rest = fill_gaps([fragment_masks[i] for i in left], rooms, min_score=0.0, config=cfg)
    out = list(matches) + [GapMatch(left[m.fragment], src[m.gap], m.alignment) for m in extra]
    return out, [left[i] for i in rest]


def _best_fill(fragment_masks: list[np.ndarray], gaps: list[np.ndarray], min_score: float,
               cfg: AlignConfig) -> tuple[list[GapMatch], list[int]]:
    """``fill_gaps`` with each fragment placed first; the fill with the highest total score wins.

    Why: in a gap two pieces share, the piece that fits the whole gap best is placed first and
    may be placed wrong (it spreads into its neighbour's room), which leaves the neighbour a
    residual it no longer fits (exp4 P4: the second piece was left unassigned). A fill that
    places every piece well scores more in total; unassigned pieces count 0.
    """
    best = fill_gaps(fragment_masks, gaps, min_score=min_score, config=cfg)
    if len(fragment_masks) < 2:
        return best
    total = sum(m.alignment.score for m in best[0])
    for f in range(len(fragment_masks)):
        cand = fill_gaps(fragment_masks, gaps, min_score=min_score, config=cfg, first=f)
        t = sum(m.alignment.score for m in cand[0])
        if t > total + 1e-9:
            best, total = cand, t
    return best


def reassemble_partial(body_mask: np.ndarray, fragment_masks: list[np.ndarray], expected_outline: np.ndarray,
                       config: AlignConfig | None = None, widen: bool = True, refine: bool = True,
                       gap_config: GapConfig | None = None, min_score: float = 0.3,
                       place_all: bool = False) -> PartialResult:
    """Gaps from the body and its expected outline, pieces filled in, gaps widened by the overhang band, re-filled.

    1. ``find_gaps`` against the expected outline, ``fill_gaps`` (sequential, best pair first).
    2. ``widen``: each gap grown into the body to the total area of the pieces placed in it
       (``widen_gap``: the slanted break's overhang band), then filled again from scratch.
    3. ``refine``: every piece re-fitted against its gap less the others (``_joint_refine``), at full
       resolution (``refine_alignment``).

    ``place_all``: every fragment is known to come out of this body (exp4's protocol), so a piece no
    gap takes at ``min_score`` is still placed in the largest room left (``_place_leftovers``): in a
    shared gap the first piece sits centred and leaves its neighbour two slivers it fits badly, and
    only with the neighbour placed does the re-fit move the first one over.
    """
    cfg = config or AlignConfig(chamfer_scale=3.0)
    body = np.asarray(body_mask, dtype=bool)
    body_gaps = find_gaps(body, gap_config or GapConfig(), expected_outline=expected_outline)
    matches, left = _best_fill(fragment_masks, body_gaps, min_score, cfg)
    if place_all:
        matches, left = _place_leftovers(fragment_masks, body_gaps, matches, left, cfg)
    gaps = body_gaps
    if widen and matches:
        areas = [float(sum(np.count_nonzero(fragment_masks[m.fragment]) for m in matches if m.gap == g))
                 for g in range(len(body_gaps))]
        gaps = [widen_gap(g, body, a) if a > 0 else g for g, a in zip(body_gaps, areas, strict=True)]
        matches, left = _best_fill(fragment_masks, gaps, min_score, cfg)
        if place_all:
            matches, left = _place_leftovers(fragment_masks, gaps, matches, left, cfg)
    if refine and matches:
        matches = _joint_refine(fragment_masks, gaps, matches, cfg, rounds=3 if place_all else 2)
    matches.sort(key=lambda m: -m.alignment.score)
    return PartialResult(gaps, body_gaps, matches, left)


def refit_primitive(body_mask: np.ndarray, kind: str, params: tuple, tol_px: float = 3.0) -> np.ndarray:
    """An ellipse or rectangle outline re-fitted by least squares to the body's outline points near it.

    Why: ``fitEllipse`` / ``minAreaRect`` on the convex hull ride on the outermost outline points, and
    on a segmentation-like mask those are the noise's outward bulges: the primitive comes out a pixel
    or two too large all round, and the excess shows up as slivers of false gap along the whole
    outline (exp4, a noisy pane: gap IoU against the true missing region 0.64). The outline points
    within ``tol_px`` of the first fit are the intact outline (the break lies well inside it); a
    least-squares fit to them averages the noise out instead. ``params``: the first fit, as
    ``cv2.fitEllipse`` (kind ``"ellipse"``) or ``cv2.minAreaRect`` (kind ``"rectangle"``) give it.
    """
    body = np.asarray(body_mask, dtype=bool)
    pts = mask_to_contour(body)
    out = np.zeros(body.shape, np.uint8)
    if kind == "ellipse":
        cv2.ellipse(out, params, 1, thickness=-1)
        edge = mask_to_contour(out.astype(bool))
        near = pts[cKDTree(edge).query(pts, k=1)[0] <= tol_px]
        if len(near) >= 20:
            out[:] = 0
            cv2.ellipse(out, cv2.fitEllipse(near.astype(np.float32)), 1, thickness=-1)
        return out.astype(bool)
    if kind != "rectangle":
        raise ValueError(f"refit_primitive: kind must be 'ellipse' or 'rectangle', got {kind!r}")
    corners = cv2.boxPoints(params).astype(float)
    lines = []
    for k in range(4):
        a, b = corners[k], corners[(k + 1) % 4]
        d = (b - a) / max(np.linalg.norm(b - a), 1e-9)
        n = np.array([-d[1], d[0]])
        s = (pts - a) @ d
        sel = (np.abs((pts - a) @ n) <= tol_px) & (s > 0.1 * np.linalg.norm(b - a)) & (s < 0.9 * np.linalg.norm(b - a))
        if sel.sum() < 10:  # too little of that side is left: keep the first fit's side
            lines.append((a, d))
            continue
        p = pts[sel]
        c = p.mean(axis=0)
        dd = np.linalg.svd(p - c, full_matrices=False)[2][0]
        lines.append((c, dd if dd @ d >= 0 else -dd))
    quad = []
    for k in range(4):  # corner k is where side k-1 meets side k
        (p1, d1), (p2, d2) = lines[k - 1], lines[k]
        A = np.column_stack([d1, -d2])
        if abs(np.linalg.det(A)) < 1e-9:
            quad.append(corners[k])
            continue
        t = np.linalg.solve(A, p2 - p1)
        quad.append(p1 + t[0] * d1)
    cv2.fillPoly(out, [np.round(np.array(quad)).astype(np.int32)], 1)
    return out.astype(bool)
