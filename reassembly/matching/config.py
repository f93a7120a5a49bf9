"""Configuration of pairwise contour matching (weights, sigmas, search parameters)."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace

from reassembly import _validate as v


@dataclass
class MatchConfig:
    """Weights and sigmas of the paper's score S(T) = w_e s_edge + w_g S_grad + w_h S_height, plus search knobs.

    Lengths are in millimetres, angles in radians unless the name says deg.
    """

    # --- score (paper eqs. for s_edge, s_grad, S_height, S) ---
    w_edge: float = 0.4
    w_grad: float = 0.3
    w_height: float = 0.3
    # Registered score terms beyond the paper's three (matching/terms.py: register_term), name -> weight.
    # All weights together (w_edge + w_grad + w_height + these) sum to 1.
    extra_terms: dict[str, float] = field(default_factory=dict)
    edge_scale_mm: float = 1.0  # s_edge = exp(-mean NN distance / edge_scale_mm); 1 mm = the paper's form
    sigma_phi: float = 0.5  # rad, dominant-angle term of s_grad
    sigma_h: float = 0.5  # histogram L2 term of s_grad
    n_bins: int = 16  # orientation histogram bins
    window_mm: float = 1.5  # radius of the window around an edge point for its histogram
    gradient_one_sided_as_mismatch: bool = True  # False: S_grad over windows with touch on both sides only
    alpha: float = 0.5  # S_height = alpha / (1 + d / delta) + (1 - alpha) * rho
    delta: float = 1.0  # mm
    extrema_k: int = 3  # strongest local maxima / minima used per side
    extrema_prominence: float = 0.2  # minimum prominence, as a fraction of the height range
    complementary: bool = True  # mating fracture surfaces: peaks meet troughs, gradients oppose
    # --- transform search ---
    contact_tol_mm: float = 0.6  # an edge point within this of the other edge is "in contact"
    window_len_mm: float = 10.0  # contour-segment length for correspondence hypotheses
    window_stride_mm: float = 2.0
    window_points: int = 20
    max_window_rms_mm: float = 1.5  # segment pairs fitting worse than this give no hypothesis
    angle_bin_deg: float = 4.0  # hypotheses closer than this (and translation_bin_mm) are merged
    translation_bin_mm: float = 2.0
    max_hypotheses: int = 60
    refine_top: int = 10  # hypotheses refined with ICP and fully scored
    icp_max_dist_mm: float = 1.0
    icp_max_iter: int = 40
    max_overlap: float = 0.05  # area overlap / smaller area allowed for a valid placement
    overlap_raster_mm: float = 0.5
    min_coverage: float = 0.1  # contact points / smaller edge set needed to accept a match
    min_contact_mm: float = 5.0  # contact length needed to accept a match
    # --- intact-outline constraint (junctions, rim circle; see matching/rim.py) ---
    use_junctions: bool = True
    junction_tol_mm: float = 4.0  # junctions this close (and tangents within junction_angle_deg) coincide
    junction_angle_deg: float = 8.0
    rim_radius_tol: float = 0.05  # rim circles of mates: radii within this fraction
    rim_max_rms_mm: float = 1.0  # each fragment's intact points around the pair's common-radius rim circle
    rim_icp_rotation: bool = True  # shared rim: pose = fracture ICP's rotation about the rim centres
    rim_slide_sigma_mm: float = 1.0  # ICP's slide error along the rim, against the centres' (rim.rim_centred)
    rim_sweep: bool = True  # add rotations about the shared rim centre to the junction candidates
    rim_centre_tol_mm: float = 10.0  # a candidate whose rim centres are farther apart does not use them
    rim_centre_weight: float = 2.0  # weight of the centre pair against each junction pair in the re-fit
    band_mm: float = 2.5  # silhouettes of slanted breaks overlap by up to ~2 mm: the band of band_coverage
    min_band_coverage: float = 0.15  # a junction candidate needs this share of its fracture points in the band
    # --- straight-side constraint for panes (matching/line.py; used where no rim circle is shared) ---
    use_lines: bool = True
    line_top: int = 4  # line hypotheses kept per pair
    line_angle_deg: float = 4.0  # a candidate whose sides differ more than this in direction is not on them
    line_offset_mm: float = 2.5  # ... or whose sides lie farther apart across the side
    line_gap_mm: float = 6.0  # ... or whose sides leave a gap (or overlap) longer than this along it
    # --- fracture-face relief from side presses (matching/face.py; used only when face patches are given) ---
    face_weight: float = 0.5  # S = (1 - face_weight) S_paper + face_weight S_face where faces were touched
    face_refine: bool = True  # the winner takes the slide along the faces that lines their reliefs up
    # ... when its face score drops by no more than 0.02 (default), or with this on, when it lowers the
    # agreements' own misfit (slides and gaps, FaceEvidence.misfit). The score rule threw away a refinement
    # that moved a pose 1.4 mm / 2.1 deg off to 0.2 mm / 0.3 deg (demo tuning seed 102, noisy masks), but the
    # misfit rule placed no more pieces on the tuning sets: demo seeds 100-109 31 / 16 of 33 (clean / noisy)
    # against 29 / 18, exp5 seed-5 objects 0-11 51 / 49 of 58 against 52 / 50 (docs/reassembly.md, session 11).
    face_refine_by_misfit: bool = False
    face_propose: bool = True  # the faces propose candidate poses too (FaceEvidence.hypotheses)
    # ... each patch pair slid along the edge by up to this to its best agreement: half the Mini's 18.6 mm
    # pad, so two presses of one shared face whose centres lie that far apart (still overlapping by half a
    # pad) propose it. 6 mm before session 13: on a 14.5 mm shared edge the mates' patch centres lay
    # 6.2-7.1 mm apart, the search stopped at its bound and the pair was matched 21 deg off. Re-matching the
    # record pairs of demo tuning seeds 100-109: mates matched right 78 -> 79 of 89, none lost (12 mm: 78).
    face_propose_slide_mm: float = 9.0
    # > 0: the faces choose among candidates (those within this of the best face score, if that is at
    # least face_choose_min) and the outline terms pick the pose among them (pairwise._pick); 0: one
    # mixed score decides. 0.1 set on the seed-5 tuning objects: panes' right pairs 0.54 -> 0.57, AUC
    # 0.81 -> 0.83, placed 18 of 25 either way; dishes unchanged.
    face_choose_margin: float = 0.1
    face_choose_min: float = 0.5
    face_keep_pose: bool = True  # a face proposal is a candidate as ICP leaves it too, not only re-fitted
    # A pose that puts two touched stretches of break together while no pressed face of one even faces a
    # pressed face of the other (normals turned away, or too far apart) contradicts the touch: a mate's
    # faces meet wherever both were pressed. Such a pose gets face score 0 when at least this share of
    # the contact lies within face_touched_tol_mm of touched columns on both fragments (0: off, the
    # missing face term is then ignored as before). Pairs whose faces face but overlap too little to
    # compare (short breaks across a thin wall) are not penalised.
    face_turned_away_min_touched: float = 0.0
    face_touched_tol_mm: float = 1.0

    def term_weights(self) -> tuple[tuple[str, float], ...]:
        """(term name, weight) of every term S(T) averages: the paper's three, then the extra terms."""
        return (("edge", self.w_edge), ("grad", self.w_grad), ("height", self.w_height),
                *((str(n), float(w)) for n, w in self.extra_terms.items()))

    def _check_term_weights(self) -> None:
        if not self.extra_terms:
            v.weights_sum_to_one(self, "w_edge", "w_grad", "w_height")
            return
        v.unit_interval(self, "w_edge", "w_grad", "w_height")
        if not isinstance(self.extra_terms, dict):
            v.fail(self, "extra_terms", "must be a mapping of term name -> weight", self.extra_terms)
        for name, w in self.extra_terms.items():
            if name in ("edge", "grad", "height"):
                v.fail(self, "extra_terms", f"{name!r} is one of the paper's terms: set w_{name} instead", name)
            if isinstance(w, bool) or not isinstance(w, (int, float)) or not 0.0 <= float(w) <= 1.0:
                v.fail(self, "extra_terms", f"weight of {name!r} must be a number in [0, 1]", w)
        total = sum(w for _, w in self.term_weights())
        if abs(total - 1.0) > 1e-6:
            v.fail(self, "extra_terms", f"weights w_edge + w_grad + w_height + extra_terms must sum to 1 "
                   f"(sum is {total:.6g})", self.extra_terms)

    def __post_init__(self) -> None:
        self._check_term_weights()
        v.positive(self, "edge_scale_mm", "sigma_phi", "sigma_h", "window_mm", "delta", "contact_tol_mm",
                   "window_len_mm", "window_stride_mm", "max_window_rms_mm", "angle_bin_deg", "translation_bin_mm",
                   "icp_max_dist_mm", "overlap_raster_mm", "junction_tol_mm", "junction_angle_deg",
                   "rim_radius_tol", "rim_max_rms_mm", "rim_slide_sigma_mm", "rim_centre_tol_mm", "rim_centre_weight",
                   "band_mm", "line_angle_deg", "line_offset_mm", "line_gap_mm", "face_touched_tol_mm",
                   "face_propose_slide_mm")
        v.unit_interval(self, "alpha", "extrema_prominence", "max_overlap", "min_coverage", "min_band_coverage",
                        "face_weight", "face_choose_margin", "face_choose_min", "face_turned_away_min_touched")
        v.non_negative(self, "min_contact_mm")
        v.positive_int(self, "n_bins", "extrema_k", "window_points", "max_hypotheses", "refine_top", "icp_max_iter",
                       "line_top")
        if self.window_points < 3:
            v.fail(self, "window_points", "must be >= 3", self.window_points)


def with_overrides(base: MatchConfig, items: Sequence[str]) -> MatchConfig:
    """``base`` with ``FIELD=VALUE`` items applied (command-line overrides for screening a setting). A field
    MatchConfig lacks, a value of the wrong kind, or one the config refuses raises ValueError in one line."""
    known = {f.name for f in fields(MatchConfig)}
    kw: dict = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or name not in known:
            raise ValueError(f"{item!r} is not FIELD=VALUE with a MatchConfig field")
        cur = getattr(base, name)
        try:
            if isinstance(cur, bool):
                if text.lower() not in ("true", "false"):
                    raise ValueError(text)
                kw[name] = text.lower() == "true"
            elif isinstance(cur, int | float):
                kw[name] = type(cur)(text)
            else:
                raise ValueError(text)
        except ValueError:
            raise ValueError(f"{name} takes a {type(cur).__name__}, got {text!r}") from None
    return replace(base, **kw)
