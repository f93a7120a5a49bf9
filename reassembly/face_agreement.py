"""How well two fracture-face patches interlock under a pair transform.

Mates share their fracture face, so where one protrudes the other recedes by the same amount: their
reliefs are complementary, r_A(P) = -r_B(P) at every shared point P. This module compares the face
patches that ``reassembly.face_match`` builds from side presses: it scores a pair transform by the
normalised cross-correlation of A's relief with B's negated relief, searched over the small slides the
robot's pose error leaves, and, where both patches carry their recess, measures how far B's face lies
from A's across it (``patch_agreement``); over all patches of two fragments it
gives the face score of a transform (``face_score``).

Face coordinates and the pair transform ``T_ab`` (B mm -> A mm) are ``reassembly.face_match``'s.
Kept apart from it because building patches is part of building a benchmark object, which is cached by
the sources building loads: comparing them is the matcher's, and an edit here must not rebuild objects.

Only numpy, scipy.fft and OpenCV; no torch, no data generator.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import fft as sfft

from reassembly.face_match import FaceConfig, FacePatch


@dataclass
class PatchAgreement:
    ncc: float  # best normalised cross-correlation of r_A with -r_B
    overlap_mm2: float
    shift_s_mm: float  # slide of B along A's edge that gives it
    shift_z_mm: float
    # With both patches' recess (``FacePatch.recess``), at that slide: how far B's face lies into A's
    # along A's normal (mean over the overlap, mm; > 0: B must back off by it), how that gap grows along
    # A's edge (mm per mm: a rotation left over), and the overlap's middle in A's s. None without recess.
    gap_mm: float | None = None
    gap_slope: float | None = None
    s_mid_mm: float | None = None


def patch_agreement(pa: FacePatch, pb: FacePatch, T_ab: np.ndarray, config: FaceConfig | None = None,
                    search_s_mm: float | None = None) -> PatchAgreement | None:
    """How well B's face (carried into A's frame by ``T_ab``) complements A's; None if they do not face."""
    cfg = config or FaceConfig()
    T = np.asarray(T_ab, dtype=np.float64)
    R, t = T[:2, :2], T[:2, 2]
    flip = float(np.linalg.det(R)) < 0
    axis_b = R @ pb.axis
    normal_b = R @ pb.normal
    cos_a = float(axis_b @ pa.axis)
    # Faces that meet are pressed from opposite sides: the normals oppose and the edges run parallel.
    if float(normal_b @ pa.normal) > -np.cos(np.radians(cfg.max_axis_deg)):
        return None
    centre_b = R @ pb.centre_mm + t
    gap = float(abs((centre_b - pa.centre_mm) @ pa.normal))
    if gap > cfg.max_gap_mm:  # the touched faces lie apart: not the same break here
        return None
    # A's grid point (s, z) -> B's grid coordinates (affine): s_b = a s + b, z_b = +/- z.
    a = float(np.sign(cos_a)) if abs(cos_a) > 1e-6 else 1.0
    b = float((pa.centre_mm - centre_b) @ axis_b)
    width_a = pa.relief.shape[1] * pa.step_mm
    width_b = pb.relief.shape[1] * pb.step_mm
    if abs(b) > 0.5 * (width_a + width_b) - 1.0:  # no overlap along the edge even after the search
        return None
    zsign = -1.0 if flip else 1.0
    min_n = int(cfg.min_overlap_mm2 / pa.step_mm**2)
    # A patch with fewer touched cells than the minimum overlap agrees at no slide: A's is the test
    # below (spec.n_valid); B resampled on A's grid (same step) keeps at most its own touched cells (a
    # bilinear sample next to a NaN is NaN). The same None, without A's FFTs or B's resampling (the
    # narrow frames the tilted retouch leaves beside its own are many).
    if _n_valid(pa) < min_n or (pb.step_mm == pa.step_mm and _n_valid(pb) < min_n):
        return None
    rng_s = cfg.search_s_mm if search_s_mm is None else search_s_mm
    k_max = int(np.ceil(rng_s / pa.step_mm))
    k_z = int(np.floor(cfg.search_z_mm / pa.step_mm + 1e-9))
    spec = _a_side(pa, flip, k_max, k_z)
    if spec is None or spec.n_valid < min_n:
        return None
    # B resampled once on A's grid widened by the s and z searches; every (z, s) slide is then one 2D
    # FFT correlation of the running sums (masked NCC at every integer slide at once).
    col_b = ((a * spec.s_ext + b) - pb.s0_mm) / pb.step_mm
    if col_b.max() < 0 or col_b.min() > pb.relief.shape[1] - 1:
        return None
    row_b = ((zsign * spec.z_ext) - pb.z0_mm) / pb.step_mm
    if row_b.max() < 0 or row_b.min() > pb.relief.shape[0] - 1:
        return None
    neg_b = (-pb.relief).astype(np.float32)  # NaN stays NaN off the contact
    # One pair of maps for the relief and, below, the recess.
    map_x = np.ascontiguousarray(np.broadcast_to(col_b[None, :].astype(np.float32), (len(row_b), len(col_b))))
    map_y = np.ascontiguousarray(np.broadcast_to(row_b[:, None].astype(np.float32), (len(row_b), len(col_b))))
    rb = cv2.remap(neg_b, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))
    m_b = np.isfinite(rb)
    y_b = np.where(m_b, rb, 0.0).astype(np.float64)
    fb = sfft.rfft2(np.stack([m_b.astype(np.float64), y_b, y_b * y_b]), spec.shape)
    nz, ns = 2 * k_z + 1, 2 * k_max + 1
    # The six running sums of the masked NCC in one inverse transform: n, sum x, sum y, sum xx, sum yy, sum xy.
    prods = np.stack([spec.fa[0] * fb[0], spec.fa[1] * fb[0], spec.fa[0] * fb[1], spec.fa[2] * fb[0],
                      spec.fa[0] * fb[2], spec.fa[1] * fb[1]])
    n, sx, sy, sxx, syy, sxy = sfft.irfft2(prods, spec.shape)[:, :nz, :ns]
    with np.errstate(invalid="ignore", divide="ignore"):
        cov = sxy - sx * sy / n
        var = (sxx - sx * sx / n) * (syy - sy * sy / n)
        ncc = np.where((n >= min_n - 0.5) & (var > 0), cov / np.sqrt(np.maximum(var, 1e-30)), -np.inf)
    kz, ks = np.unravel_index(int(np.argmax(ncc)), ncc.shape)
    if not np.isfinite(ncc[kz, ks]):
        return None
    ag = PatchAgreement(float(ncc[kz, ks]), float(round(n[kz, ks])) * pa.step_mm**2,
                        float((ks - k_max) * pa.step_mm), float((kz - k_z) * pa.step_mm))
    if spec.recess is not None and pb.recess is not None:
        rec_b = cv2.remap(pb.recess.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))
        _face_gap(ag, spec, rec_b, int(kz), int(ks), k_max, a, b, T, pa, pb)
    return ag


def _face_gap(ag: PatchAgreement, spec: _ASide, rec_b: np.ndarray, kz: int, ks: int, k_max: int, a: float, b: float,
              T: np.ndarray, pa: FacePatch, pb: FacePatch) -> None:
    """Fill ``ag``'s gap terms: B's face point against A's along A's normal, cell by cell of the overlap.

    A's face point at (s, z): c_A + s axis_A + r_A normal_A. B's, carried by T: T c_B + s_b R axis_B +
    r_B R normal_B. Their difference along normal_A is the gap; it is 0 over the whole overlap for mates
    at the right pose, because their faces are one surface.
    """
    n_rows, n_cols = spec.recess.shape
    rb = rec_b[kz:kz + n_rows, ks:ks + n_cols]
    ov = np.isfinite(spec.recess) & np.isfinite(rb)
    if ov.sum() < 10:
        return
    R, t = T[:2, :2], T[:2, 2]
    na = pa.normal
    g0 = float((R @ pb.centre_mm + t - pa.centre_mm) @ na)
    s_a = spec.s_ext[k_max:k_max + n_cols]
    s_b = a * spec.s_ext[ks:ks + n_cols] + b  # B's own s of the cells facing A's columns
    _, cols = np.nonzero(ov)
    e = (g0 + s_b[cols] * float((R @ pb.axis) @ na) + rb[ov] * float((R @ pb.normal) @ na) - spec.recess[ov])
    s = s_a[cols]
    s_mid = float(s.mean())
    ds = s - s_mid
    var = float((ds * ds).sum())
    ag.gap_mm = float(e.mean())
    ag.gap_slope = float((ds * (e - e.mean())).sum() / var) if var > 1e-6 else 0.0
    ag.s_mid_mm = s_mid


@dataclass
class _ASide:
    """A's touched crop, its slide grids and its FFTs, for one search shape (see ``patch_agreement``)."""

    s_ext: np.ndarray  # A's s samples widened by the s search
    z_ext: np.ndarray  # A-frame z of the rows widened by the z search; +/- z_ext (B's z) rises a step a row
    shape: tuple[int, int]
    fa: np.ndarray  # conj FFTs of A's mask, relief and relief squared
    n_valid: int
    recess: np.ndarray | None = None  # A's recess on the crop, rows as rel_a's


def _n_valid(p: FacePatch) -> int:
    n = p._fft_cache.get("n_valid")
    if n is None:
        n = p._fft_cache["n_valid"] = int(p.valid.sum())
    return n


def _a_side(pa: FacePatch, flip: bool, k_max: int, k_z: int) -> _ASide | None:
    key = (bool(flip), k_max, k_z)
    if key in pa._fft_cache:
        return pa._fft_cache[key]
    valid = pa.valid
    ra, ca = np.nonzero(valid)
    out = None
    if len(ra):
        # Only A's touched rows and columns matter: crop to them.
        r0, r1, c0, c1 = ra.min(), ra.max() + 1, ca.min(), ca.max() + 1
        rel_a = pa.relief[r0:r1, c0:c1]
        rec_a = None if pa.recess is None else np.where(valid, pa.recess, np.nan)[r0:r1, c0:c1]
        s_a = pa.s0_mm + np.arange(c0, c1) * pa.step_mm
        z_a = pa.z0_mm + np.arange(r0, r1) * pa.step_mm
        if flip:  # B's z runs against A's: reverse A's rows so that one z slide is one row shift of B
            rel_a, z_a = rel_a[::-1], z_a[::-1]
            rec_a = None if rec_a is None else rec_a[::-1]
        m_a = np.isfinite(rel_a)
        x_a = np.where(m_a, rel_a, 0.0)
        n_rows, n_cols = rel_a.shape
        zs = -1.0 if flip else 1.0
        s_ext = s_a[0] + (np.arange(n_cols + 2 * k_max) - k_max) * pa.step_mm
        # Row q of the widened grid: the z whose image in B (zs * z) is one step above row q - 1's, so a
        # z slide of k steps is a shift by k rows.
        z_ext = zs * (zs * z_a[0] + (np.arange(n_rows + 2 * k_z) - k_z) * pa.step_mm)
        # Any size at least the widened grid's avoids wrap-around; fast sizes keep the FFTs cheap.
        shape = (sfft.next_fast_len(n_rows + 2 * k_z, real=True), sfft.next_fast_len(n_cols + 2 * k_max, real=True))
        fa = np.conj(sfft.rfft2(np.stack([m_a.astype(np.float64), x_a, x_a * x_a]), shape))
        out = _ASide(s_ext, z_ext, shape, fa, int(m_a.sum()), rec_a)
    pa._fft_cache[key] = out
    return out


@dataclass
class FaceScore:
    """Face interlock of a pair under a transform: overlap-weighted mean of the patch agreements."""

    score: float  # in [0, 1]: max(0, weighted mean NCC); NaN when no patches face each other
    n_pairs: int
    overlap_mm2: float
    agreements: list[tuple[int, int, PatchAgreement]]


def face_score(patches_a: Sequence[FacePatch], patches_b: Sequence[FacePatch], T_ab: np.ndarray,
               config: FaceConfig | None = None) -> FaceScore:
    """Score ``T_ab`` by how the touched faces of A and B interlock where it brings them together."""
    cfg = config or FaceConfig()
    T = np.asarray(T_ab, dtype=np.float64)
    found: list[tuple[int, int, PatchAgreement]] = []
    # Most patch pairs do not face each other under T: patch_agreement's first three tests (opposed
    # normals, the gap across the face, overlap along it) run here on all pairs at once, and only the
    # pairs that pass them are compared. With contradictions on, every pair is visited as before.
    facing = None if cfg.contradiction_mm > 0 else _may_face(patches_a, patches_b, T, cfg)
    for i, pa in enumerate(patches_a):
        for j, pb in enumerate(patches_b):
            if facing is not None and not facing[i, j]:
                continue
            ag = patch_agreement(pa, pb, T, cfg)
            if ag is not None:
                found.append((i, j, ag))
            elif cfg.contradiction_mm > 0 and _colocated(pa, pb, T, cfg.contradiction_mm):
                # Both touched the same spot of the break, yet the faces do not meet there (turned away,
                # or too little overlap): a mate's faces always would, so this is evidence against T.
                w = 0.5 * min(pa.area_mm2(), pb.area_mm2())
                if w > 0:
                    found.append((i, j, PatchAgreement(0.0, w, 0.0, 0.0)))
    if not found:
        return FaceScore(float("nan"), 0, 0.0, [])
    w = np.array([ag.overlap_mm2 for _, _, ag in found])
    c = np.array([ag.ncc for _, _, ag in found])
    return FaceScore(float(max(0.0, (w * c).sum() / w.sum())), len(found), float(w.sum()), found)


def _may_face(patches_a: Sequence[FacePatch], patches_b: Sequence[FacePatch], T: np.ndarray,
              cfg: FaceConfig) -> np.ndarray:
    """(len A, len B) flags: the pairs that pass ``patch_agreement``'s geometric tests under T.

    Kept a little looser than those tests (1e-9), so that a pair on the boundary is still compared and
    decided by ``patch_agreement`` itself: the answers are the same as without this filter.
    """
    if not patches_a or not patches_b:
        return np.zeros((len(patches_a), len(patches_b)), dtype=bool)
    R, t = T[:2, :2], T[:2, 2]
    na = np.array([p.normal for p in patches_a])
    ca = np.array([p.centre_mm for p in patches_a])
    wa = np.array([p.relief.shape[1] * p.step_mm for p in patches_a])
    nb = np.array([p.normal for p in patches_b]) @ R.T
    ab = np.array([p.axis for p in patches_b]) @ R.T
    cb = np.array([p.centre_mm for p in patches_b]) @ R.T + t
    wb = np.array([p.relief.shape[1] * p.step_mm for p in patches_b])
    eps = 1e-9
    opposed = na @ nb.T <= -np.cos(np.radians(cfg.max_axis_deg)) + eps
    d = ca[:, None, :] - cb[None, :, :]  # A centre - B centre
    gap = np.abs(np.einsum("ijk,ik->ij", -d, na))
    along = np.abs(np.einsum("ijk,jk->ij", d, ab))
    return opposed & (gap <= cfg.max_gap_mm + eps) & (along <= 0.5 * (wa[:, None] + wb[None, :]) - 1.0 + eps)


def any_facing(patches_a: Sequence[FacePatch], patches_b: Sequence[FacePatch], T_ab: np.ndarray,
               config: FaceConfig | None = None) -> bool:
    """Whether any patch pair passes ``patch_agreement``'s geometric tests under ``T_ab`` (overlap aside)."""
    if not patches_a or not patches_b:
        return False
    return bool(_may_face(patches_a, patches_b, np.asarray(T_ab, dtype=np.float64), config or FaceConfig()).any())


def _colocated(pa: FacePatch, pb: FacePatch, T_ab: np.ndarray, within_mm: float) -> bool:
    """Whether B's press centre lands within ``within_mm`` of A's under ``T_ab`` (top view)."""
    cb = T_ab[:2, :2] @ pb.centre_mm + T_ab[:2, 2]
    return bool(np.linalg.norm(cb - pa.centre_mm) <= within_mm)


def facing_transform(pa: FacePatch, pb: FacePatch, reflect: bool = False) -> np.ndarray:
    """The pair transform (B mm -> A mm) that puts B's patch face to face with A's, centres together.

    ``reflect``: B lies the other way up (its transform carries a reflection). A free slide along the
    edge is left to ``patch_agreement``'s search: this is the best case a stranger's patch can reach.
    """
    F = np.diag([1.0, -1.0]) if reflect else np.eye(2)
    nb = F @ pb.normal
    ang = np.arctan2(-pa.normal[1], -pa.normal[0]) - np.arctan2(nb[1], nb[0])
    c, s = np.cos(ang), np.sin(ang)
    R = np.array([[c, -s], [s, c]]) @ F
    T = np.eye(3)
    T[:2, :2] = R
    T[:2, 2] = pa.centre_mm - R @ pb.centre_mm
    return T


def best_free_agreement(pa: FacePatch, pb: FacePatch, config: FaceConfig | None = None,
                        slide_mm: float = 8.0) -> PatchAgreement | None:
    """Best agreement of two patches over every face-to-face placement: both ways up, any slide up to
    ``slide_mm`` along the edge. What identification by touch alone must beat for a stranger."""
    best: PatchAgreement | None = None
    for reflect in (False, True):
        ag = patch_agreement(pa, pb, facing_transform(pa, pb, reflect), config, search_s_mm=slide_mm)
        if ag is not None and (best is None or ag.ncc > best.ncc):
            best = ag
    return best

