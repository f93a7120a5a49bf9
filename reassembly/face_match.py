"""Fracture-face relief from side presses, and how well two faces interlock under a pair transform.

A side press (the gripper's vertical gel against a fragment's broken edge, ``reassembly.side_press``)
images the fracture *face*: its relief across the thickness and along the edge. Mates share that face,
so where one protrudes the other recedes by the same amount: their reliefs are complementary,
r_A(P) = -r_B(P) at every shared point P. This module turns a reconstructed press into a *face patch*
(the relief high-passed to the scale of hackle and rib marks, on a regular grid in face coordinates)
and scores a pair transform by the normalised cross-correlation of A's relief with B's negated relief,
searched over the small slides the robot's pose error leaves.

Face coordinates of a patch: ``s`` along the edge (mm, increasing along ``axis`` in the fragment frame,
zero at ``centre_mm``), ``z`` up from the fragment's mid-thickness (table frame, mm). A pair transform
``T_ab`` (3x3, fragment B mm -> fragment A mm) carries B's patch into A's frame; a reflection in
``T_ab`` means B lies the other way up, which also turns z over.

Only numpy and OpenCV; no torch, no data generator.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy import fft as sfft

from reassembly import _validate as v


@dataclass(frozen=True)
class FaceConfig:
    """How patches are made and compared.

    ``step_mm``: grid of the patch (the Mini's 0.063 mm/px, halved). ``highpass_mm``: Gaussian scale
    removed from the height (the press's tilt, the outline's bow and the mm-scale sheet are pose, not
    relief). ``erode_mm``: the contact boundary is dropped (the gel's skirt and its wrap over the face's
    edges smear it). Defaults set on the tuning dish (seed 5 of the diagnostic), not on benchmark seeds.
    ``search_s_mm`` / ``search_z_mm``: slide searched along the edge / across the thickness (the
    robot's pose error, 0.3 mm / 1 deg, and the fusion's residual). ``min_overlap_mm2``: a pair of
    patches overlapping less than this is not compared. ``max_axis_deg``: two patches whose edge
    directions differ more than this under the transform do not face each other.
    """

    step_mm: float = 0.125
    highpass_mm: float = 0.5
    erode_mm: float = 0.7
    search_s_mm: float = 1.5
    search_z_mm: float = 0.5
    min_overlap_mm2: float = 15.0
    max_axis_deg: float = 25.0
    max_gap_mm: float = 3.0
    # Subtract a fit in (1, z, z^2, s, s z) before the high-pass: removes the slant and the gel's wrap
    # across the thickness, which the normalised blur leaves at the band's edges and which is the same
    # (complementary) for any two faces of opposite slant. With it (and the 0.7 mm erosion that drops the
    # wrap at the face's top and bottom edges) what is compared is the fine relief; without it, mostly the
    # face's shape across the thickness (docs/reassembly.md, "Touch on the fracture face").
    detrend: bool = True
    # Two presses whose centres land this close under a transform touched the same spot: if their
    # faces do not meet there, that counts as an agreement of 0 (``face_score``). Off (0) by default:
    # on exp5's tuning dishes (seed 5) it lowered the AUC of S(T) from 0.86 to 0.79, because mates whose
    # shared wall is a few mm long (triple points) have co-located presses whose faces do not meet.
    contradiction_mm: float = 0.0

    def __post_init__(self) -> None:
        v.positive(self, "step_mm", "highpass_mm", "min_overlap_mm2", "max_gap_mm")
        v.non_negative(self, "erode_mm", "search_s_mm", "search_z_mm", "contradiction_mm")
        if not (isinstance(self.max_axis_deg, int | float) and 0 < self.max_axis_deg < 90):
            v.fail(self, "max_axis_deg", "must be in (0, 90)", self.max_axis_deg)


@dataclass
class FacePatch:
    """High-passed relief of one side press on a regular (z, s) grid; NaN where nothing was touched.

    ``relief`` rows run up (z increasing from ``z0_mm``), columns along ``axis`` (s from ``s0_mm``).
    ``centre_mm``: the press centre in fragment mm (as the robot believes it), ``axis``: unit
    along-edge direction, ``normal``: unit press direction (into the fragment), both in fragment mm.
    """

    relief: np.ndarray
    step_mm: float
    s0_mm: float
    z0_mm: float
    centre_mm: np.ndarray
    axis: np.ndarray
    normal: np.ndarray
    meta: dict = field(default_factory=dict)
    # Where the face lies behind the press centre: per grid cell, mm along ``normal`` (into the fragment)
    # from the line through ``centre_mm`` along ``axis``; the first-touched cell is 0. The relief is
    # high-passed and says nothing about that position; the recess does, and it fixes the pose across
    # the face (``patch_agreement``'s gap). None: not measured (patches stored before it existed).
    recess: np.ndarray | None = None
    # FFTs of this patch as the "A" side of ``patch_agreement``, per search shape: a patch is compared
    # under hundreds of candidate transforms, and its own transforms never change.
    _fft_cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def valid(self) -> np.ndarray:
        return np.isfinite(self.relief)

    def area_mm2(self) -> float:
        return float(self.valid.sum()) * self.step_mm**2

    def touched_points_mm(self) -> np.ndarray:
        """Top-view points (fragment mm) of the patch's touched columns: where the press met the edge."""
        cols = np.flatnonzero(self.valid.any(axis=0))
        s = self.s0_mm + cols * self.step_mm
        return self.centre_mm[None, :] + s[:, None] * self.axis[None, :]


def _normalised_blur(img: np.ndarray, valid: np.ndarray, sigma_px: float) -> np.ndarray:
    w = valid.astype(np.float64)
    num = cv2.GaussianBlur(np.where(valid, img, 0.0), (0, 0), sigma_px)
    den = cv2.GaussianBlur(w, (0, 0), sigma_px)
    return num / np.maximum(den, 1e-9)


def face_patch(height_mm: np.ndarray, contact_mask: np.ndarray, mm_per_px: float, centre_mm: np.ndarray,
               axis: np.ndarray, normal: np.ndarray, z_centre_mm: float, rows_up: bool = True,
               config: FaceConfig | None = None) -> FacePatch:
    """A side press's reconstructed height (positive into the gel) -> its face patch.

    The image's columns must run along ``axis`` (the sensor's x axis projected on the table) and its
    rows up (``rows_up``) or down the thickness; ``z_centre_mm`` is the height of the image centre
    above the fragment's mid-thickness.
    """
    cfg = config or FaceConfig()
    h = np.asarray(height_mm, dtype=np.float64)
    m = np.asarray(contact_mask, dtype=bool)
    if h.ndim != 2 or m.shape != h.shape:
        raise ValueError(f"face_patch: height {h.shape} and contact_mask {m.shape} must be the same 2D shape")
    if not (np.isfinite(mm_per_px) and mm_per_px > 0):
        raise ValueError(f"face_patch.mm_per_px: must be a finite number > 0, got {mm_per_px!r}")
    if not rows_up:
        h, m = h[::-1], m[::-1]
    # Resample to the patch grid first (area average), then work at that scale.
    f = mm_per_px / cfg.step_mm
    size = (max(int(round(h.shape[1] * f)), 1), max(int(round(h.shape[0] * f)), 1))
    hs = cv2.resize(np.where(m, h, 0.0), size, interpolation=cv2.INTER_AREA)
    ms = cv2.resize(m.astype(np.float64), size, interpolation=cv2.INTER_AREA)
    inside = ms > 0.999
    hs = np.where(inside, hs / np.maximum(ms, 1e-9), 0.0)
    # The press's deepest indentation is where the gel first touched the face: the recess of every other
    # cell is how much less it was indented. Taken before the erosion (on a slanted face the first touch
    # is at the band's edge) and unsmoothed: a smoothed maximum sits below a one-sided peak, which put B's
    # face 0.11 mm into A's at the true pose on the test pane (0.03 mm unsmoothed, true heights; 0.07 mm
    # reconstructed, tests/reassembly_bench/test_rbench_face_presses.py's pane, no pose error).
    recess_ref = float(hs[inside].max()) if inside.any() else 0.0
    er = int(round(cfg.erode_mm / cfg.step_mm))
    if er > 0:
        inside = cv2.erode(inside.astype(np.uint8), np.ones((2 * er + 1,) * 2, np.uint8)).astype(bool)
    recess = np.where(inside, recess_ref - hs, np.nan) if inside.any() else None  # before the detrend
    if cfg.detrend and inside.sum() >= 10:
        rr, cc = np.nonzero(inside)
        z, s_ = rr.astype(float), cc.astype(float)
        z, s_ = (z - z.mean()) / max(z.std(), 1.0), (s_ - s_.mean()) / max(s_.std(), 1.0)
        basis = np.column_stack([np.ones_like(z), z, z * z, s_, s_ * z])
        coef, *_ = np.linalg.lstsq(basis, hs[rr, cc], rcond=None)
        hs = hs.copy()
        hs[rr, cc] -= basis @ coef
    low = _normalised_blur(hs, inside, cfg.highpass_mm / cfg.step_mm)
    relief = np.where(inside, hs - low, np.nan)
    rows, cols = relief.shape
    return FacePatch(relief, cfg.step_mm, -(cols - 1) / 2.0 * cfg.step_mm, z_centre_mm - (rows - 1) / 2.0 * cfg.step_mm,
                     np.asarray(centre_mm, dtype=np.float64), _unit(axis), _unit(normal), recess=recess)


def _unit(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    n = float(np.linalg.norm(x))
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError(f"face_match: direction {x.tolist()} has no length")
    return x / n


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


def touched_outline(contour_mm: np.ndarray, patches: Sequence[FacePatch], tol_mm: float = 0.5) -> np.ndarray:
    """Flags of the outline points within ``tol_mm`` of a column some press actually touched."""
    from scipy.spatial import cKDTree

    pts = [p.touched_points_mm() for p in patches]
    pts = [q for q in pts if len(q)]
    if not pts:
        return np.zeros(len(contour_mm), dtype=bool)
    d, _ = cKDTree(np.vstack(pts)).query(np.asarray(contour_mm, dtype=np.float64), k=1)
    return d < tol_mm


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

