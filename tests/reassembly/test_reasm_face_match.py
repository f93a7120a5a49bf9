"""Face relief matching on constructed faces: complementary reliefs interlock, shifted or equal ones do not."""
from __future__ import annotations

import numpy as np
import pytest

from datagen.geometry.relief import FaceRelief
from reassembly.face_agreement import best_free_agreement, face_score, facing_transform
from reassembly.face_match import FaceConfig, FacePatch
from reassembly.geometry import make_transform

STEP = 0.125


def _relief(rng: np.random.Generator, s: np.ndarray, z: np.ndarray) -> np.ndarray:
    """A band-limited random relief r(s, z) (mm), wavelengths 0.6-3 mm."""
    out = np.zeros((len(z), len(s)))
    for _ in range(20):
        lam = rng.uniform(0.6, 3.0)
        th = rng.uniform(0, 2 * np.pi)
        out += np.sin(2 * np.pi * (np.cos(th) * s[None, :] + np.sin(th) * z[:, None]) / lam + rng.uniform(0, 6.3))
    return 0.005 * out


def _pair(rng: np.random.Generator, T_ab: np.ndarray, complement: float = -1.0, noise: float = 0.0005):
    """A's patch on the face y = 0 of A's frame and B's patch of the same face seen from the other side."""
    s = (np.arange(120) - 59.5) * STEP
    z = (np.arange(24) - 11.5) * STEP
    field = lambda ss, zz: _relief(np.random.default_rng(7), ss, zz)  # noqa: E731 - one shared face
    rel_a = field(s, z) + noise * rng.normal(size=(24, 120))
    pa = FacePatch(rel_a, STEP, s[0], z[0], np.zeros(2), np.array([1.0, 0.0]), np.array([0.0, 1.0]))
    R, t = T_ab[:2, :2], T_ab[:2, 2]
    Rinv = np.linalg.inv(R)
    # B's sensor presses from the other side: its columns run the other way along the face.
    rel_b = complement * field(-s, z) + noise * rng.normal(size=(24, 120))
    pb = FacePatch(rel_b, STEP, s[0], z[0], Rinv @ (np.zeros(2) - t), Rinv @ np.array([-1.0, 0.0]),
                   Rinv @ np.array([0.0, -1.0]))
    return pa, pb


def test_complementary_faces_score_above_shifted_and_equal_ones() -> None:
    rng = np.random.default_rng(0)
    T = make_transform(0.7, 12.0, -5.0)
    pa, pb = _pair(rng, T)
    right = face_score([pa], [pb], T)
    assert right.n_pairs == 1 and right.score > 0.9
    # The same pair slid 3 mm along the face: outside the pose-error search, the reliefs disagree.
    shift = make_transform(0.0, 3.0, 0.0) @ T
    assert face_score([pa], [pb], shift).score < 0.4
    # Negative control: B's relief equal to A's (not complementary) does not interlock.
    pa2, pb_same = _pair(rng, T, complement=+1.0)
    assert face_score([pa2], [pb_same], T).score < 0.45


def test_pose_error_inside_the_search_is_recovered() -> None:
    rng = np.random.default_rng(1)
    T = make_transform(-1.2, -4.0, 9.0)
    pa, pb = _pair(rng, T)
    off = make_transform(np.radians(0.5), 0.8, 0.1) @ T  # 0.8 mm along the edge, 0.5 deg
    fs = face_score([pa], [pb], off)
    assert fs.score > 0.8
    assert abs(abs(fs.agreements[0][2].shift_s_mm) - 0.8) < 0.3


def test_free_search_finds_a_mate_and_rejects_a_stranger() -> None:
    rng = np.random.default_rng(2)
    T = make_transform(0.3, 1.0, 2.0)
    pa, pb = _pair(rng, T)
    # A stranger: B's geometry with an unrelated relief.
    s = (np.arange(120) - 59.5) * STEP
    z = (np.arange(24) - 11.5) * STEP
    stranger = FacePatch(_relief(np.random.default_rng(99), s, z), STEP, s[0], z[0], pb.centre_mm, pb.axis,
                         pb.normal)
    mate = best_free_agreement(pa, pb)
    other = best_free_agreement(pa, stranger)
    assert mate is not None and other is not None
    assert mate.ncc > 0.9 > 0.5 > other.ncc


def test_facing_transform_puts_normals_against_each_other() -> None:
    rng = np.random.default_rng(3)
    pa, pb = _pair(rng, make_transform(2.0, 3.0, 4.0))
    for reflect in (False, True):
        T = facing_transform(pa, pb, reflect)
        assert np.isclose(np.linalg.det(T[:2, :2]), -1.0 if reflect else 1.0)
        assert np.allclose(T[:2, :2] @ pb.normal, -pa.normal)
        assert np.allclose(T[:2, :2] @ pb.centre_mm + T[:2, 2], pa.centre_mm)


def test_relief_field_is_complementary_across_a_shared_face() -> None:
    relief = FaceRelief.random(0.03, np.random.default_rng(4))
    pts = np.random.default_rng(5).uniform(-0.05, 0.05, (200, 3))
    n = np.random.default_rng(6).normal(size=(200, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    d = relief.displacement(pts, n)
    assert np.allclose(relief.displacement(pts, -n), -d)
    assert 0.003 < d.std() < 0.03  # tens of micrometres, as configured
    # Points a few millimetres apart are unrelated (the relief is a fine texture, not an offset).
    far = relief.displacement(pts + np.array([0.005, 0.0, 0.0]), n)
    assert abs(np.corrcoef(d, far)[0, 1]) < 0.4


@pytest.mark.parametrize("field,value", [("step_mm", 0.0), ("highpass_mm", float("nan")), ("max_axis_deg", 95.0),
                                         ("search_s_mm", -1.0)])
def test_face_config_rejects_bad_values(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=f"FaceConfig.{field}"):
        FaceConfig(**{field: value})


def test_refine_slides_along_the_face_only_and_within_the_search() -> None:
    from reassembly.matching.face import FaceEvidence

    rng = np.random.default_rng(5)
    T = make_transform(0.4, 3.0, -2.0)
    pa, pb = _pair(rng, T)
    ev = FaceEvidence([pa], [pb])
    for slide in (0.8, -1.2):
        off = make_transform(0.0, *(slide * pa.axis)) @ T
        refined = ev.refine(off)
        move = refined[:2, 2] - off[:2, 2]
        assert abs(move @ pa.normal) < 1e-9  # nothing across the face
        assert np.linalg.norm(move) <= ev.config.search_s_mm + 1e-9
        # It moves back towards the truth (by the gain of the touch slide against the outline's).
        err_before = abs((off[:2, 2] - T[:2, 2]) @ pa.axis)
        err_after = abs((refined[:2, 2] - T[:2, 2]) @ pa.axis)
        assert err_after < 0.6 * err_before


def _slanted_pair(T_ab: np.ndarray, slant: float = 0.4):
    """``_pair`` on a slanted face y = slant (z - z_min) of A's frame, both patches with their recess.

    A's gel first touches the face's lowest edge (recess 0 there), B's its top edge, so B's press centre
    lies ``slant * thickness`` into A's side: the outline cannot see that, the recess can.
    """
    pa, pb = _pair(np.random.default_rng(11), T_ab)
    z = pa.z0_mm + np.arange(pa.relief.shape[0]) * STEP
    y = slant * (z - z[0])
    pa.recess = np.broadcast_to(y[:, None], pa.relief.shape).copy()
    pb.recess = np.broadcast_to((y[-1] - y)[:, None], pb.relief.shape).copy()
    R, t = T_ab[:2, :2], T_ab[:2, 2]
    pb.centre_mm = np.linalg.inv(R) @ (np.array([0.0, y[-1]]) - t)  # B's first touch, in B's frame
    return pa, pb


def test_recess_gap_is_zero_for_mates_at_the_right_pose() -> None:
    T = make_transform(0.9, 6.0, -3.0)
    pa, pb = _slanted_pair(T)
    ag = face_score([pa], [pb], T).agreements[0][2]
    assert ag.gap_mm is not None and abs(ag.gap_mm) < 0.02 and abs(ag.gap_slope) < 0.01
    # B pushed 0.7 mm into A: the gap says so, with the sign that backs it off.
    into = make_transform(0.0, *(0.7 * pa.normal)) @ T
    ag2 = face_score([pa], [pb], into).agreements[0][2]
    assert abs(ag2.gap_mm - 0.7) < 0.05


def test_refine_fixes_the_pose_across_the_face_from_the_recess() -> None:
    from reassembly.matching.face import FaceEvidence

    T = make_transform(-0.5, 2.0, 7.0)
    pa, pb = _slanted_pair(T)
    off = make_transform(0.0, *(0.6 * pa.axis + 0.9 * pa.normal)) @ T  # 0.6 mm along, 0.9 mm across
    # A sure measurement (no press error, a loose outline prior) recovers both components.
    ev = FaceEvidence([pa], [pb], press_pose_sigma_mm=0.02, outline_slide_sigma_mm=5.0)
    err = ev.refine(off)[:2, 2] - T[:2, 2]
    assert abs(err @ pa.normal) < 0.1 and abs(err @ pa.axis) < 0.15
    # Negative control, the old behaviour: without the recess only the slide along the face is fixed.
    pa.recess = pb.recess = None
    pa._fft_cache.clear()
    old = FaceEvidence([pa], [pb], press_pose_sigma_mm=0.02, outline_slide_sigma_mm=5.0)
    err_old = old.refine(off)[:2, 2] - T[:2, 2]
    assert abs(err_old @ pa.normal) > 0.8 and abs(err_old @ pa.axis) < 0.15


def test_face_score_prefilter_keeps_every_facing_pair() -> None:
    """face_score skips pairs that cannot face (``_may_face``); the answers equal comparing every pair."""
    from reassembly.face_agreement import patch_agreement

    rng = np.random.default_rng(12)
    T = make_transform(0.3, 4.0, 1.0)
    pa, pb = _pair(rng, T)
    pa2, pb2 = _pair(rng, make_transform(-2.0, 8.0, 3.0))
    A, B = [pa, pa2], [pb, pb2, pb]
    for k in range(40):
        Tk = make_transform(np.radians(rng.normal(0, 20)), *rng.normal(0, 4, 2)) @ (T if k % 2 else np.eye(3))
        fs = face_score(A, B, Tk)
        brute = [(i, j, ag.ncc) for i, a in enumerate(A) for j, b in enumerate(B)
                 if (ag := patch_agreement(a, b, Tk)) is not None]
        assert [(i, j, ag.ncc) for i, j, ag in fs.agreements] == brute


def test_turned_away_flags_touched_faces_that_do_not_face() -> None:
    from reassembly.matching.face import FaceEvidence

    rng = np.random.default_rng(5)
    T = make_transform(0.4, 10.0, 3.0)
    pa, pb = _pair(rng, T)
    ev = FaceEvidence([pa], [pb])
    on_a, on_b = pa.touched_points_mm(), pb.touched_points_mm()
    # At the mates' pose the pressed faces face each other: no contradiction.
    assert not ev.turned_away(T, on_a, on_b, 0.5, 1.0)
    # B turned a quarter turn about A's patch: both touched stretches still meet there, the faces do not.
    turned = make_transform(np.pi / 2, 0.0, 0.0) @ T
    assert ev.turned_away(turned, on_a, on_b, 0.5, 1.0)
    # Negative control: the same pose, but the contact lies 20 mm off anything pressed: no evidence.
    assert not ev.turned_away(turned, on_a + np.array([0.0, 20.0]), on_b, 0.5, 1.0)
    # No contact, no contradiction.
    assert not ev.turned_away(turned, np.zeros((0, 2)), np.zeros((0, 2)), 0.5, 1.0)


def test_turned_away_faces_zero_the_face_term_only_when_enabled() -> None:
    from reassembly.contour import FusedContour
    from reassembly.matching.config import MatchConfig
    from reassembly.matching.edgeset import edge_set_from_contour
    from reassembly.matching.face import FaceEvidence
    from reassembly.matching.pairwise import ScoreBreakdown, _with_face

    rng = np.random.default_rng(6)
    T = make_transform(0.4, 10.0, 3.0)
    pa, pb = _pair(rng, T)
    # Each fragment's break: a straight run of outline along its pressed face.
    A = edge_set_from_contour(FusedContour.from_points(pa.touched_points_mm()))
    B = edge_set_from_contour(FusedContour.from_points(pb.touched_points_mm()))
    turned = make_transform(np.pi / 2, 0.0, 0.0) @ T  # the breaks cross where both were pressed
    sb = ScoreBreakdown(0.8, 0.8, 0.8, 0.8, 0.5, 10.0, 0.0, 20)
    off = _with_face(sb, turned, FaceEvidence([pa], [pb]), MatchConfig(), A, B)
    assert off.face is None and off.total == 0.8  # default: a missing face term is ignored
    cfg = MatchConfig(face_turned_away_min_touched=0.5)
    on = _with_face(sb, turned, FaceEvidence([pa], [pb]), cfg, A, B)
    assert on.face == 0.0 and abs(on.total - 0.4) < 1e-12
    # At the mates' pose the faces meet and score as before.
    right = _with_face(sb, T, FaceEvidence([pa], [pb]), cfg, A, B)
    assert right.face is not None and right.face > 0.8


def test_misfit_is_lower_at_the_truth_and_after_refine() -> None:
    from reassembly.matching.face import FaceEvidence

    T = make_transform(-0.5, 2.0, 7.0)
    pa, pb = _slanted_pair(T)
    off = make_transform(0.0, *(0.6 * pa.axis + 0.9 * pa.normal)) @ T
    ev = FaceEvidence([pa], [pb], press_pose_sigma_mm=0.02, outline_slide_sigma_mm=5.0)
    m_true, m_off, m_ref = ev.misfit(T), ev.misfit(off), ev.misfit(ev.refine(off))
    assert m_true < 0.01 and m_off > 0.5 and m_ref < 0.1 * m_off
    assert FaceEvidence([pa], []).misfit(T) is None  # nothing faces: no measure


@pytest.mark.parametrize("by_misfit", [True, False])
def test_the_winner_takes_a_refinement_that_lowers_the_misfit_even_if_the_face_score_drops(by_misfit: bool) -> None:
    # The face score is a mean NCC over whichever patch pairs face each other, and that set changes with the
    # pose: emulated here by a score 0.15 lower at the refined pose. The misfit rule takes the refinement;
    # the old rule (face score within 0.02) keeps the pose 0.6 mm / 0.9 mm off.
    from dataclasses import replace

    from reassembly.face_agreement import FaceScore
    from reassembly.matching.config import MatchConfig
    from reassembly.matching.edgeset import EdgeSet
    from reassembly.matching.face import FaceEvidence
    from reassembly.matching.pairwise import ScoreBreakdown, _face_refined

    T = make_transform(-0.5, 2.0, 7.0)
    pa, pb = _slanted_pair(T)
    off = make_transform(0.0, *(0.6 * pa.axis + 0.9 * pa.normal)) @ T

    class Shifting(FaceEvidence):
        def score(self, T_ab: np.ndarray) -> FaceScore:
            fs = super().score(T_ab)
            moved = np.abs(np.asarray(T_ab) - off).max() > 1e-9
            return replace(fs, score=fs.score - 0.15) if moved else fs

    ev = Shifting([pa], [pb], press_pose_sigma_mm=0.02, outline_slide_sigma_mm=5.0)
    line = np.column_stack([np.linspace(-5, 5, 41), np.zeros(41)])
    es = EdgeSet(points=line, gradient=np.zeros((41, 2)), height=np.zeros(41), runs=[np.arange(41)])
    sb = ScoreBreakdown(0.5, None, None, 0.5, 1.0, 10.0, 0.0, 41, face=ev.score(off).score)
    T_out, _ = _face_refined(es, es, off, sb, ev, MatchConfig(face_refine_by_misfit=by_misfit))
    err = np.linalg.norm(T_out[:2, 2] - T[:2, 2])
    assert (err < 0.2) if by_misfit else np.allclose(T_out, off)


def _offset_pair(offset_mm: float):
    """Mates' patches of one face whose centres lie ``offset_mm`` apart along it (two presses of a short
    shared edge), B's frame placed so that the pair transform is the identity."""
    s = (np.arange(120) - 59.5) * STEP
    z = (np.arange(24) - 11.5) * STEP
    field = lambda ss, zz: _relief(np.random.default_rng(7), ss, zz)  # noqa: E731 - one shared face
    pa = FacePatch(field(s, z), STEP, s[0], z[0], np.zeros(2), np.array([1.0, 0.0]), np.array([0.0, 1.0]))
    # B presses from the other side, its centre offset_mm further along the face; its column k at B's s
    # lies at A's s = offset_mm - s_b (its axis runs the other way).
    pb = FacePatch(-field(offset_mm - s, z), STEP, s[0], z[0], np.array([offset_mm, 0.0]), np.array([-1.0, 0.0]),
                   np.array([0.0, -1.0]))
    return pa, pb


def test_face_proposals_reach_mates_whose_presses_lie_half_a_pad_apart() -> None:
    from reassembly.geometry import transform_error
    from reassembly.matching.face import FaceEvidence

    pa, pb = _offset_pair(7.5)
    assert face_score([pa], [pb], np.eye(3)).score > 0.9  # they interlock at the truth
    from reassembly.matching.config import MatchConfig

    slide = MatchConfig().face_propose_slide_mm
    errs = [transform_error(T, np.eye(3), at=np.zeros(2))
            for T in FaceEvidence([pa], [pb], propose_slide_mm=slide).hypotheses()]
    assert errs and min(r + t for r, t in errs) < 0.3
    # Negative control: the session-12 search (6 mm) stops at its bound and proposes nothing near the truth.
    old = [transform_error(T, np.eye(3), at=np.zeros(2))
           for T in FaceEvidence([pa], [pb], propose_slide_mm=6.0).hypotheses()]
    assert all(r + t > 1.0 for r, t in old)


def _reference_agreement(pa: FacePatch, pb: FacePatch, T_ab: np.ndarray, cfg: FaceConfig,
                         search_s_mm: float | None = None):
    """``patch_agreement`` as it was before the batching: one pair, one rfft2 over B's stacked planes, one
    irfft2 over the six stacked products, B's recess resampled on the whole widened grid."""
    import cv2
    from scipy import fft as sfft

    from reassembly.face_agreement import PatchAgreement, _a_side, _face_gap, _n_valid

    T = np.asarray(T_ab, dtype=np.float64)
    R, t = T[:2, :2], T[:2, 2]
    flip = float(np.linalg.det(R)) < 0
    axis_b, normal_b = R @ pb.axis, R @ pb.normal
    cos_a = float(axis_b @ pa.axis)
    if float(normal_b @ pa.normal) > -np.cos(np.radians(cfg.max_axis_deg)):
        return None
    centre_b = R @ pb.centre_mm + t
    if float(abs((centre_b - pa.centre_mm) @ pa.normal)) > cfg.max_gap_mm:
        return None
    a = float(np.sign(cos_a)) if abs(cos_a) > 1e-6 else 1.0
    b = float((pa.centre_mm - centre_b) @ axis_b)
    if abs(b) > 0.5 * (pa.relief.shape[1] * pa.step_mm + pb.relief.shape[1] * pb.step_mm) - 1.0:
        return None
    min_n = int(cfg.min_overlap_mm2 / pa.step_mm**2)
    if _n_valid(pa) < min_n or (pb.step_mm == pa.step_mm and _n_valid(pb) < min_n):
        return None
    k_max = int(np.ceil((cfg.search_s_mm if search_s_mm is None else search_s_mm) / pa.step_mm))
    k_z = int(np.floor(cfg.search_z_mm / pa.step_mm + 1e-9))
    spec = _a_side(pa, flip, k_max, k_z)
    if spec is None or spec.n_valid < min_n:
        return None
    col_b = ((a * spec.s_ext + b) - pb.s0_mm) / pb.step_mm
    row_b = (((-1.0 if flip else 1.0) * spec.z_ext) - pb.z0_mm) / pb.step_mm
    if (col_b.max() < 0 or col_b.min() > pb.relief.shape[1] - 1 or row_b.max() < 0
            or row_b.min() > pb.relief.shape[0] - 1):
        return None
    shape = (len(row_b), len(col_b))
    map_x = np.ascontiguousarray(np.broadcast_to(col_b[None, :].astype(np.float32), shape))
    map_y = np.ascontiguousarray(np.broadcast_to(row_b[:, None].astype(np.float32), shape))
    remap = lambda img: cv2.remap(img.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR,  # noqa: E731
                                  borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))
    rb = remap(-pb.relief)
    m_b = np.isfinite(rb)
    y_b = np.where(m_b, rb, 0.0).astype(np.float64)
    fb = sfft.rfft2(np.stack([m_b.astype(np.float64), y_b, y_b * y_b]), spec.shape)
    fa = spec.fa
    prods = np.stack([fa[0] * fb[0], fa[1] * fb[0], fa[0] * fb[1], fa[2] * fb[0], fa[0] * fb[2], fa[1] * fb[1]])
    n, sx, sy, sxx, syy, sxy = sfft.irfft2(prods, spec.shape)[:, :2 * k_z + 1, :2 * k_max + 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        var = (sxx - sx * sx / n) * (syy - sy * sy / n)
        ncc = np.where((n >= min_n - 0.5) & (var > 0), (sxy - sx * sy / n) / np.sqrt(np.maximum(var, 1e-30)),
                       -np.inf)
    kz, ks = np.unravel_index(int(np.argmax(ncc)), ncc.shape)
    if not np.isfinite(ncc[kz, ks]):
        return None
    ag = PatchAgreement(float(ncc[kz, ks]), float(round(n[kz, ks])) * pa.step_mm**2,
                        float((ks - k_max) * pa.step_mm), float((kz - k_z) * pa.step_mm))
    if spec.recess is not None and pb.recess is not None:
        rows, cols = spec.recess.shape
        _face_gap(ag, spec, remap(pb.recess)[kz:kz + rows, ks:ks + cols], int(ks), k_max, a, b, T, pa, pb)
    return ag


_AG_FIELDS = ("ncc", "overlap_mm2", "shift_s_mm", "shift_z_mm", "gap_mm", "gap_slope", "s_mid_mm")


def _assert_same_agreement(got, want) -> None:
    assert (got is None) == (want is None)
    if want is None:
        return
    for name in _AG_FIELDS:
        g, w = getattr(got, name), getattr(want, name)
        assert (g is None) == (w is None), name
        assert w is None or abs(g - w) <= 1e-12, (name, g, w)


def _patch_zoo():
    """Constructed patches and partner transforms: mates with and without recess, slid, the other way up,
    turned away, too far across, too small to compare, and partners of another size and step."""
    rng = np.random.default_rng(21)
    T1 = make_transform(0.7, 12.0, -5.0)
    pa, pb = _pair(rng, T1)  # no recess
    T2 = make_transform(-0.5, 2.0, 7.0)
    qa, qb = _slanted_pair(T2)  # with recess
    ra, rb = _offset_pair(4.0)
    tiny = FacePatch(np.full((24, 120), np.nan), STEP, pb.s0_mm, pb.z0_mm, pb.centre_mm, pb.axis, pb.normal)
    tiny.relief[10:14, 50:60] = 0.01  # 40 cells < the minimum overlap
    narrow = FacePatch(qb.relief[:, 20:90].copy(), STEP, qb.s0_mm + 20 * STEP, qb.z0_mm, qb.centre_mm, qb.axis,
                       qb.normal, recess=qb.recess[:, 20:90].copy())
    coarse = FacePatch(pb.relief[::2, ::2].copy(), 2 * STEP, pb.s0_mm, pb.z0_mm, pb.centre_mm, pb.axis, pb.normal)

    def jitter(T: np.ndarray, k: int) -> np.ndarray:
        return make_transform(np.radians(rng.normal(0, 1.5)), *rng.normal(0, 0.6, 2)) @ T if k else T

    cases = []
    for A, mates, T in ((pa, [pb, coarse, tiny], T1), (qa, [qb, narrow, pb], T2), (ra, [rb, qb], np.eye(3))):
        partners = []
        for k in range(6):
            for B in mates:
                partners.append((B, jitter(T, k)))
                partners.append((B, facing_transform(A, B, reflect=bool(k % 2))))  # face to face, both ways up
        partners.append((mates[0], make_transform(np.pi / 2, 0.0, 0.0) @ T))  # turned away: normals not opposed
        partners.append((mates[0], make_transform(0.0, *(5.0 * A.normal)) @ T))  # 5 mm across the face
        partners.append((mates[0], make_transform(0.0, *(40.0 * A.axis)) @ T))  # past the end along it
        cases.append((A, partners))
    return cases


@pytest.mark.parametrize("batch", [None, 3])
@pytest.mark.parametrize("search_s_mm", [None, 9.0])
def test_batched_agreements_equal_pair_by_pair_ones(batch: int | None, search_s_mm: float | None,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """``patch_agreements`` gives each partner what comparing that pair alone gives, field by field, None
    included; and both equal the unbatched computation (``_reference_agreement``)."""
    import reassembly.face_agreement as fa
    from reassembly.face_agreement import patch_agreement, patch_agreements

    if batch is not None:  # batches that split the partners, and the flips within them
        monkeypatch.setattr(fa, "_BATCH", batch)
    cfg = FaceConfig()
    kinds = {"none": 0, "gap": 0, "flip": 0}
    for A, partners in _patch_zoo():
        batched = patch_agreements(A, partners, cfg, search_s_mm)
        assert len(batched) == len(partners)
        for (B, T), got in zip(partners, batched, strict=True):
            alone = patch_agreement(A, B, T, cfg, search_s_mm)
            _assert_same_agreement(got, alone)
            _assert_same_agreement(got, _reference_agreement(A, B, T, cfg, search_s_mm))
            kinds["none"] += got is None
            kinds["gap"] += got is not None and got.gap_mm is not None
            kinds["flip"] += got is not None and np.linalg.det(T[:2, :2]) < 0
    # The zoo reaches every branch: partners that do not compare, agreements with a gap, the other way up.
    assert all(v >= 3 for v in kinds.values()), kinds
    assert patch_agreements(A, [], cfg) == []


@pytest.mark.parametrize("contradiction_mm", [0.0, 3.0])
def test_face_score_equals_the_pair_by_pair_score(contradiction_mm: float) -> None:
    """``face_score`` (A's patches each batched against B's) equals scoring pair by pair with the unbatched
    agreement, the contradiction branch included."""
    from reassembly.face_agreement import PatchAgreement, _colocated

    rng = np.random.default_rng(22)
    T = make_transform(0.3, 4.0, 1.0)
    pa, pb = _pair(rng, T)
    qa, qb = _slanted_pair(T)
    A, B = [pa, qa, pa], [pb, qb, qb, pb]
    cfg = FaceConfig(contradiction_mm=contradiction_mm)
    seen = 0
    for k in range(24):
        Tk = make_transform(np.radians(rng.normal(0, 8)), *rng.normal(0, 1.5, 2)) @ T if k % 3 else T
        if k % 4 == 3:
            Tk = make_transform(np.pi / 2, 0.0, 0.0) @ Tk  # turned: the contradiction branch, if on
        want = []
        for i, a in enumerate(A):
            for j, b in enumerate(B):
                ag = _reference_agreement(a, b, Tk, cfg)
                if ag is not None:
                    want.append((i, j, ag))
                elif contradiction_mm > 0 and _colocated(a, b, Tk, contradiction_mm):
                    want.append((i, j, PatchAgreement(0.0, 0.5 * min(a.area_mm2(), b.area_mm2()), 0.0, 0.0)))
        fs = face_score(A, B, Tk, cfg)
        assert [(i, j) for i, j, _ in fs.agreements] == [(i, j) for i, j, _ in want]
        for (_, _, got), (_, _, ref) in zip(fs.agreements, want, strict=True):
            _assert_same_agreement(got, ref)
        if want:
            w = np.array([ag.overlap_mm2 for _, _, ag in want])
            c = np.array([ag.ncc for _, _, ag in want])
            assert abs(fs.score - max(0.0, (w * c).sum() / w.sum())) <= 1e-12
            assert fs.n_pairs == len(want) and abs(fs.overlap_mm2 - w.sum()) <= 1e-9
            seen += 1
        else:
            assert np.isnan(fs.score) and fs.n_pairs == 0
    assert seen >= 8
