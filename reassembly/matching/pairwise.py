"""Pairwise contour matching: search, refine and score the transform that mates two fragments.

For a complete fracture the two fragments' fracture edges are complementary boundaries. The
search takes the hypotheses of ``candidates.hypotheses``, refines the best few by trimmed ICP of
edge B onto edge A, rejects placements whose outlines interpenetrate, and scores each with the
paper's S(T) over the edge points in contact. The winner maximises S(T) x coverage: a perfect
fit over a few millimetres must not beat a good fit over the whole shared edge.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np
from scipy.spatial import cKDTree

from reassembly.contour import FusedContour
from reassembly.geometry import apply_transform, outline_overlap, rotation_part
from reassembly.icp import icp_2d
from reassembly.matching.candidates import hypotheses
from reassembly.matching.config import MatchConfig
from reassembly.matching.edgeset import EdgeSet, edge_set_from_contour, edge_set_from_profile
from reassembly.matching.face import FaceEvidence
from reassembly.matching.flip import complement_gradients, flip_profile
from reassembly.matching.line import line_centred, line_hypotheses
from reassembly.matching.rim import (
    _circles_compatible,
    band_coverage,
    junction_hypotheses,
    matched_junctions,
    pair_rim,
    rim_centred,
    rim_refine,
    rim_sweep_hypotheses,
)
from reassembly.matching.terms import BUILTIN_TERMS, Contact, evaluate_terms, weighted_total
from reassembly.types import TactileProfile


@dataclass
class ScoreBreakdown:
    edge: float
    grad: float | None  # None: no tactile gradients on the contact
    height: float | None  # None: no tactile heights on the contact
    total: float  # weighted sum over the available terms (weights renormalised if one is missing)
    coverage: float  # contact points / size of the smaller edge set
    contact_mm: float  # length of edge A in contact
    overlap: float  # outline overlap area / smaller outline area (0 if outlines are unknown)
    n_contact: int
    face: float | None = None  # fracture-face relief interlock (matching/face.py); None: no facing side presses
    extra: dict[str, float | None] = field(default_factory=dict)  # registered terms beyond the paper's three

    def as_dict(self) -> dict:
        d = asdict(self)
        if not self.extra:  # the paper's terms only: the record keeps the shape it always had
            d.pop("extra")
        return d


@dataclass
class PairMatch:
    transform: np.ndarray  # 3x3: fragment B frame -> fragment A frame
    scores: ScoreBreakdown
    accepted: bool
    reason: str
    n_hypotheses: int
    method: str = "segments"  # "junctions": proposed and re-fitted by the intact outline (matching/rim.py)
    junction_pairs: list[tuple[int, int]] = field(default_factory=list)  # (index in A, in B) of those junctions

    @property
    def confidence(self) -> float:
        """Ranking weight for assembly: S(T) scaled by how much edge the match explains."""
        return self.scores.total * self.scores.coverage


def _overlap(A: EdgeSet, B: EdgeSet, T: np.ndarray, raster_mm: float) -> float:
    if A.outline is None or B.outline is None:
        return 0.0
    return outline_overlap(A.outline, apply_transform(T, B.outline), raster_mm)


def score_transform(A: EdgeSet, B: EdgeSet, T: np.ndarray, cfg: MatchConfig) -> ScoreBreakdown:
    """The paper's S(T) for edge set B moved by T onto edge set A, over the points in contact.

    S(T) is the weighted mean of the registered terms (``matching/terms.py``) that ``cfg`` weights.
    """
    Bp = apply_transform(T, B.points)
    Bg = B.gradient @ rotation_part(T).T
    d, j = cKDTree(Bp).query(A.points, k=1)
    contact = d < cfg.contact_tol_mm
    n_contact = int(contact.sum())
    overlap = _overlap(A, B, T, cfg.overlap_raster_mm)
    if n_contact == 0:
        return ScoreBreakdown(0.0, None, None, 0.0, 0.0, 0.0, overlap, 0)
    values = evaluate_terms(Contact(A, B, T, Bp, Bg, d, j, contact, cfg))
    total = weighted_total(values, cfg.term_weights())
    # Contact length: arc length of A's contact points, run by run.
    contact_mm = 0.0
    for run in A.runs:
        r = run[contact[run]]
        if len(r) > 1:
            seg = np.linalg.norm(np.diff(A.points[r], axis=0), axis=1)
            contact_mm += float(seg[seg < 3 * cfg.contact_tol_mm].sum())
    coverage = n_contact / min(len(A.points), len(B.points))
    extra = {n: values[n] for n in values if n not in BUILTIN_TERMS}
    return ScoreBreakdown(values["edge"], values["grad"], values["height"], float(total), float(min(coverage, 1.0)),
                          contact_mm, overlap, n_contact, extra=extra)


def _with_face(sb: ScoreBreakdown, T: np.ndarray, faces: FaceEvidence | None, cfg: MatchConfig,
               A: EdgeSet | None = None, B: EdgeSet | None = None) -> ScoreBreakdown:
    """S(T) with the face term mixed in where both fragments' touched faces meet under T (and, with
    ``cfg.face_turned_away_min_touched`` and the edge sets given, 0 where touched faces turn away)."""
    if not faces:
        return sb
    fs = faces.score(T)
    if fs.n_pairs == 0 or not np.isfinite(fs.score):
        if cfg.face_turned_away_min_touched > 0 and A is not None and sb.n_contact > 0:
            d, j = cKDTree(apply_transform(T, B.points)).query(A.points, k=1)
            contact = d < cfg.contact_tol_mm
            if faces.turned_away(T, A.points[contact], B.points[j[contact]], cfg.face_turned_away_min_touched,
                                 cfg.face_touched_tol_mm):
                return replace(sb, total=float((1.0 - cfg.face_weight) * sb.total), face=0.0)
        return sb
    return replace(sb, total=float((1.0 - cfg.face_weight) * sb.total + cfg.face_weight * fs.score), face=fs.score)


def _face_refined(A: EdgeSet, B: EdgeSet, T: np.ndarray, sb: ScoreBreakdown, faces: FaceEvidence | None,
                  cfg: MatchConfig) -> tuple[np.ndarray, ScoreBreakdown]:
    """The winner slid along the touched faces until their reliefs line up (kept if it stays valid)."""
    if not faces or not cfg.face_refine or sb.face is None:
        return T, sb
    T2 = faces.refine(T)
    sb2 = _with_face(score_transform(A, B, T2, cfg), T2, faces, cfg, A, B)
    if sb2.overlap > cfg.max_overlap or sb2.face is None:
        return T, sb
    if cfg.face_refine_by_misfit:
        before, after = faces.misfit(T), faces.misfit(T2)
        if before is None or after is None or after >= before:
            return T, sb
    elif sb2.face < sb.face - 0.02:
        return T, sb
    return T2, replace(sb2, coverage=sb.coverage)


@dataclass
class _Candidate:
    key: float  # S(T) with the face term, times coverage: what the matcher maximises by default
    outline_key: float  # the same without the face term
    face: float | None
    payload: tuple


def _pick(cands: list[_Candidate], cfg: MatchConfig) -> _Candidate:
    """The winning candidate.

    By default the one with the largest mixed key. With ``cfg.face_choose_margin`` > 0 and a
    candidate whose faces interlock (face >= ``face_choose_min``), the faces choose *where* (the
    candidates within the margin of the best face score) and the outline terms the pose among them:
    the face score is nearly flat over a few mm and degrees around the right pose (its search
    absorbs the slide), so mixed into one score it picked near-right poses over right ones
    (exp6's panes, exp5's right-pair share).
    """
    faced = [c for c in cands if c.face is not None]
    if cfg.face_choose_margin > 0 and faced:
        top = max(c.face for c in faced)
        if top >= cfg.face_choose_min:
            near = [c for c in faced if c.face >= top - cfg.face_choose_margin]
            return max(near, key=lambda c: c.outline_key)
    return max(cands, key=lambda c: c.key)


def _face_hypotheses(faces: FaceEvidence | None, cfg: MatchConfig) -> list[np.ndarray]:
    """Poses the touched faces propose on their own (``FaceEvidence.hypotheses``), if enabled."""
    return faces.hypotheses() if faces and cfg.face_propose else []


def _junction_match(A: EdgeSet, B: EdgeSet, cfg: MatchConfig, tree: cKDTree,
                    faces: FaceEvidence | None = None) -> PairMatch | None:
    """Best candidate proposed by junction pairs and re-fitted to the intact outline, or None.

    Each junction transform is fine-tuned by ICP on the fracture points (gate = the slant band), then
    re-fitted to the junctions (and rim centre) that coincide after it: the ICP fixes which junctions
    belong together, the intact outline fixes the pose, because pushing slanted silhouettes into
    contact would bias the pose by the projected face width. With a shared rim circle the pose is
    the ICP's rotation about the rim centres instead (``rim_icp_rotation``, ``rim.rim_centred``).
    Ranked by S(T) x band coverage.
    """
    cands: list[_Candidate] = []
    shared_rim = _circles_compatible(A, B, cfg)
    lines = cfg.use_lines and not shared_rim
    H_outline = (junction_hypotheses(A, B) + (rim_sweep_hypotheses(A, B, cfg) if cfg.rim_sweep else [])
                 + (line_hypotheses(A, B, cfg) if lines else []))
    H_face = _face_hypotheses(faces, cfg)
    H = H_outline + H_face

    def consider(T: np.ndarray, jp: list) -> None:
        sb = score_transform(A, B, T, cfg)
        if sb.overlap > cfg.max_overlap:
            return
        bc = band_coverage(A, B, T, cfg.band_mm)
        if bc < cfg.min_band_coverage:
            return
        outline_key = sb.total * bc
        sb = _with_face(sb, T, faces, cfg, A, B)
        # Coverage reports the band share here: the contact share of slanted silhouettes is not
        # a measure of how much edge the match explains.
        cands.append(_Candidate(sb.total * bc, outline_key, sb.face, (T, replace(sb, coverage=bc), jp)))

    for h, T0 in enumerate(H):
        res = icp_2d(B.points, A.points, init=T0, max_iter=cfg.icp_max_iter, max_dist=cfg.band_mm, target_tree=tree,
                     trim_fraction=0.2)
        T1 = res.transform if res.n_inliers >= 3 else T0
        if h >= len(H_outline) and cfg.face_keep_pose:
            # A pose the faces proposed is also kept as the ICP left it: the junction and rim re-fits
            # below re-pair junctions, which on a noisy outline can carry it far from where the faces
            # interlock (exp5's tuning dishes: faces 0.75 at the proposal, 0.2 after the re-fit).
            consider(T1, matched_junctions(A, B, T1, cfg))
        # A pane's shared side: rotation and offset from the side, the slide from the fracture fit. It
        # comes before the junction re-fit, whose tangents are fitted on a few mm next to a corner.
        Tl = line_centred(A, B, T1, cfg) if lines else None
        if Tl is not None:
            T, jp = Tl, matched_junctions(A, B, Tl, cfg)
        else:
            T, jp, _ = rim_refine(A, B, T1, cfg)
            if not jp:  # the ICP slid away from the junction: keep the junction's own pose
                T, jp, _ = rim_refine(A, B, T0, cfg)
            if cfg.rim_icp_rotation and res.n_inliers >= 3:
                Tc = rim_centred(A, B, T1, cfg)
                T = T if Tc is None else Tc
            if lines:
                Tl = line_centred(A, B, T, cfg)
                T = T if Tl is None else Tl
        consider(T, jp)
    if not cands:
        return None
    T, sb, jp = _pick(cands, cfg).payload
    T, sb = _face_refined(A, B, T, sb, faces, cfg)
    # The contact-length floor of the segment search holds here too: junction poses that meet over 1-4 mm
    # were all strangers on the demo's tuning seeds (7 of 7, none with facing patches), while junction
    # mates met over 19 mm or more (exp5 tuning seed 5) and 5 mm or more (demo tuning seeds).
    reasons = [] if sb.n_contact > 0 else ["no contact"]
    if sb.n_contact > 0 and sb.contact_mm < cfg.min_contact_mm:
        reasons.append(f"contact {sb.contact_mm:.1f} mm < {cfg.min_contact_mm} mm")
    return PairMatch(T, sb, not reasons, "; ".join(reasons), len(H), "junctions", jp)


def match_edge_sets(A: EdgeSet, B: EdgeSet, config: MatchConfig | None = None,
                    faces: FaceEvidence | None = None) -> PairMatch:
    """Search the transform taking edge set B onto A; returns the best, with its score breakdown.

    When both edge sets carry intact-outline junctions, candidates proposed by junction pairs are
    tried first (``_junction_match``); the segment-window search is the fallback (interior pieces
    with no intact outline, open tactile edges). ``faces``: both fragments' side-press face patches;
    where given, every candidate's S(T) takes the face term and the winner the faces' slide.
    """
    cfg = config or MatchConfig()
    tree = cKDTree(A.points)
    if cfg.use_junctions and A.junctions and B.junctions:
        jm = _junction_match(*pair_rim(A, B, cfg), cfg, tree, faces)
        if jm is not None:
            return jm
    H = hypotheses(A, B, cfg)
    H_face = _face_hypotheses(faces, cfg)
    if len(H) == 0 and not H_face:
        return PairMatch(np.eye(3), ScoreBreakdown(0.0, None, None, 0.0, 0.0, 0.0, 0.0, 0), False,
                         "no segment correspondence hypotheses", 0)
    cands: list[_Candidate] = []
    rejected_overlap = 0
    for T0 in list(H[: cfg.refine_top]) + H_face:
        res = icp_2d(B.points, A.points, init=T0, max_iter=cfg.icp_max_iter, max_dist=cfg.icp_max_dist_mm,
                     target_tree=tree)
        T = res.transform if res.n_inliers >= 3 else T0
        sb = score_transform(A, B, T, cfg)
        if sb.overlap > cfg.max_overlap:
            rejected_overlap += 1
            continue
        outline_key = sb.total * sb.coverage
        sb = _with_face(sb, T, faces, cfg, A, B)
        cands.append(_Candidate(sb.total * sb.coverage, outline_key, sb.face, (T, sb)))
    if not cands:
        return PairMatch(np.eye(3), ScoreBreakdown(0.0, None, None, 0.0, 0.0, 0.0, 1.0, 0), False,
                         f"all {rejected_overlap} refined hypotheses interpenetrate", len(H) + len(H_face))
    T, sb = _pick(cands, cfg).payload
    # Final polish with a tight correspondence gate: only the points really in contact steer it.
    res = icp_2d(B.points, A.points, init=T, max_iter=cfg.icp_max_iter, max_dist=0.5 * cfg.contact_tol_mm,
                 target_tree=tree)
    if res.n_inliers >= 3:
        sb2 = _with_face(score_transform(A, B, res.transform, cfg), res.transform, faces, cfg, A, B)
        if sb2.overlap <= cfg.max_overlap and sb2.total * sb2.coverage >= 0.98 * sb.total * sb.coverage:
            T, sb = res.transform, sb2
    T, sb = _face_refined(A, B, T, sb, faces, cfg)
    reasons = []
    if sb.coverage < cfg.min_coverage:
        reasons.append(f"coverage {sb.coverage:.2f} < {cfg.min_coverage}")
    if sb.contact_mm < cfg.min_contact_mm:
        reasons.append(f"contact {sb.contact_mm:.1f} mm < {cfg.min_contact_mm} mm")
    return PairMatch(T, sb, not reasons, "; ".join(reasons), len(H) + len(H_face))


def match_pair(a: FusedContour, b: FusedContour, config: MatchConfig | None = None,
               a_use: np.ndarray | None = None, b_use: np.ndarray | None = None,
               faces: FaceEvidence | None = None) -> PairMatch:
    """Match two fragments' fracture contours; the transform maps b's frame into a's.

    ``a_use``/``b_use`` select the fracture points (default: touch points, else all). With
    ``config.complementary`` the first contour's gradients are negated (the fragment-frame form of
    the paper's midline flip) so mating surfaces compare like with like.
    """
    cfg = config or MatchConfig()
    if cfg.complementary:
        a = complement_gradients(a)
    return match_edge_sets(edge_set_from_contour(a, a_use), edge_set_from_contour(b, b_use), cfg, faces)


def match_profiles(p1: TactileProfile, p2: TactileProfile, config: MatchConfig | None = None,
                   flip_axis: str = "vertical") -> PairMatch:
    """Match two tactile frames in sensor space, the paper's way: flip the first along its midline,
    then search the rigid transform (sensor-2 mm -> flipped sensor-1 mm) with the same scores."""
    cfg = config or MatchConfig()
    A = edge_set_from_profile(flip_profile(p1, flip_axis))
    B = edge_set_from_profile(p2)
    return match_edge_sets(A, B, cfg)


__all__ = ["PairMatch", "ScoreBreakdown", "match_edge_sets", "match_pair", "match_profiles",
           "score_transform"]
