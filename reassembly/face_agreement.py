"""How well two fracture-face patches interlock under a pair transform.

Mates share their fracture face, so where one protrudes the other recedes by the same amount: their
reliefs are complementary, r_A(P) = -r_B(P) at every shared point P. This module compares the face
patches that ``reassembly.face_match`` builds from side presses: it scores a pair transform by the
normalised cross-correlation of A's relief with B's negated relief, searched over the small slides the
robot's pose error leaves, and, where both patches carry their recess, measures how far B's face lies
from A's across it (``patch_agreement``, ``patch_agreements``); over all patches of two fragments it
gives the face score of a transform (``face_score``).

Face coordinates and the pair transform ``T_ab`` (B mm -> A mm) are ``reassembly.face_match``'s.
Kept apart from it because building patches is part of building a benchmark object, which is cached by
the sources building loads: comparing them is the matcher's, and an edit here must not rebuild objects.

Only numpy, scipy.fft and OpenCV; no torch, no data generator.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from scipy import fft as sfft

from reassembly.face_match import FaceConfig, FacePatch

# Partners correlated in one batch of FFTs: enough to amortise the per-call cost of scipy.fft, few enough
# that the batch's spectra (6 complex arrays of the search shape per partner) stay near 10 MB on exp5's
# patches with the proposals' 9 mm search. Any size gives the same answers.
_BATCH = 16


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
    return patch_agreements(pa, [(pb, T_ab)], config, search_s_mm)[0]


@dataclass
class _Partner:
    """One B patch that passed the tests before the FFTs, with what the correlation and the gap need."""

    index: int  # in the partners given to ``patch_agreements``
    pb: FacePatch
    T: np.ndarray
    a: float  # A's grid s -> B's s: s_b = a s + b
    b: float
    flip: bool  # B lies the other way up: A's FFTs are those of its rows reversed
    spec: _ASide
    map_x: np.ndarray  # B's grid coordinates of A's widened grid, for cv2.remap
    map_y: np.ndarray


def patch_agreements(pa: FacePatch, partners: Sequence[tuple[FacePatch, np.ndarray]],
                     config: FaceConfig | None = None, search_s_mm: float | None = None) -> list[PatchAgreement | None]:
    """``[patch_agreement(pa, pb, T, config, search_s_mm) for pb, T in partners]``, computed in batches.

    The correlation's FFT shape depends only on A's patch and the search, so every B partner of one A
    shares it: B's forward transforms and the inverse transforms of the products run once per batch of
    partners instead of once per pair. Each pair's arithmetic is the same as comparing it alone, so the
    answers are the same to the bit (tests/reassembly/test_reasm_face_match.py checks them against the
    unbatched computation).
    """
    cfg = config or FaceConfig()
    out: list[PatchAgreement | None] = [None] * len(partners)
    min_n = int(cfg.min_overlap_mm2 / pa.step_mm**2)
    # A patch with fewer touched cells than the minimum overlap agrees at no slide (see _prepare).
    if not partners or _n_valid(pa) < min_n:
        return out
    rng_s = cfg.search_s_mm if search_s_mm is None else search_s_mm
    k_max = int(np.ceil(rng_s / pa.step_mm))
    k_z = int(np.floor(cfg.search_z_mm / pa.step_mm + 1e-9))
    by_flip: dict[bool, list[_Partner]] = {}
    for index, (pb, T_ab) in enumerate(partners):
        part = _prepare(pa, pb, np.asarray(T_ab, dtype=np.float64), cfg, min_n, k_max, k_z, index)
        if part is not None:  # A's FFTs differ with B's way up; the shape does not
            by_flip.setdefault(part.flip, []).append(part)
    for group in by_flip.values():
        for start in range(0, len(group), _BATCH):
            _correlate(pa, group[start:start + _BATCH], k_max, k_z, min_n, out)
    return out


def _prepare(pa: FacePatch, pb: FacePatch, T: np.ndarray, cfg: FaceConfig, min_n: int, k_max: int, k_z: int,
             index: int) -> _Partner | None:
    """``patch_agreement``'s tests before the correlation, and B's sampling grid; None where one fails."""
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
    # A patch with fewer touched cells than the minimum overlap agrees at no slide: A's is the test
    # below (spec.n_valid); B resampled on A's grid (same step) keeps at most its own touched cells (a
    # bilinear sample next to a NaN is NaN). The same None, without A's FFTs or B's resampling (the
    # narrow frames the tilted retouch leaves beside its own are many).
    if pb.step_mm == pa.step_mm and _n_valid(pb) < min_n:
        return None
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
    # One pair of maps for the relief and, if it agrees, the recess (filled by broadcasting: the same
    # float32 values as a broadcast copy, without its overhead).
    map_x = np.empty((len(row_b), len(col_b)), dtype=np.float32)
    map_x[...] = col_b.astype(np.float32)[None, :]
    map_y = np.empty_like(map_x)
    map_y[...] = row_b.astype(np.float32)[:, None]
    return _Partner(index, pb, T, a, b, flip, spec, map_x, map_y)


def _correlate(pa: FacePatch, group: list[_Partner], k_max: int, k_z: int, min_n: int,
               out: list[PatchAgreement | None]) -> None:
    """The masked NCC of A against each B of ``group`` (one A spec) at every slide; fills ``out``."""
    spec = group[0].spec
    n_rows, n_cols = group[0].map_x.shape
    count = len(group)
    # B's relief (negated) on A's widened grid, one layer per partner; NaN off B's contact.
    rb = np.empty((count, n_rows, n_cols), dtype=np.float32)
    for k, part in enumerate(group):
        cv2.remap(_float32(part.pb, "relief", -1.0), part.map_x, part.map_y, cv2.INTER_LINEAR, dst=rb[k],
                  borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))
    m_b = np.isfinite(rb)
    # B's mask, relief and relief squared, written straight into the zero-padded FFT input (what
    # rfft2(..., s=shape) pads to itself, without the stack and the padded copy).
    planes = np.zeros((count, 3) + spec.shape, dtype=np.float64)
    planes[:, 0, :n_rows, :n_cols] = m_b
    y_b = planes[:, 1, :n_rows, :n_cols]
    np.copyto(y_b, rb, where=m_b)
    np.multiply(y_b, y_b, out=planes[:, 2, :n_rows, :n_cols])
    fb = sfft.rfft2(planes)
    # The six running sums of the masked NCC, as products of A's conj FFTs (mask, relief, relief squared)
    # with B's, in the order n, sum x, sum xx, sum y, sum xy, sum yy; A's factor first, as it always was
    # (a complex product's last bit can depend on the order). One partner at a time: broadcasting over
    # the partners as well made numpy's loops twice as slow.
    prods = np.empty((count, 6) + fb.shape[2:], dtype=fb.dtype)
    for k in range(count):
        np.multiply(spec.fa, fb[k, 0], out=prods[k, 0:3])
        np.multiply(spec.fa[0:2], fb[k, 1], out=prods[k, 3:5])
        np.multiply(spec.fa[0], fb[k, 2], out=prods[k, 5])
    nz, ns = 2 * k_z + 1, 2 * k_max + 1
    # irfft2 over (rows, columns) is a c2c along the rows, then a c2r along the columns whose output is
    # multiplied by 1 / size. Only the first nz rows are kept, so the two passes are run apart, the c2r
    # on those rows alone, and the same factor applied after: the same numbers for a fraction of the work.
    cols = sfft.ifft(prods, axis=-2, norm="forward")
    sums = sfft.irfft(cols[:, :, :nz], n=spec.shape[1], axis=-1, norm="forward")[:, :, :, :ns]
    sums *= _inverse_scale(spec.shape)
    n, sx, sxx, sy, sxy, syy = (sums[:, q] for q in range(6))
    with np.errstate(invalid="ignore", divide="ignore"):
        cov = sxy - sx * sy / n
        var = (sxx - sx * sx / n) * (syy - sy * sy / n)
        ncc = np.where((n >= min_n - 0.5) & (var > 0), cov / np.sqrt(np.maximum(var, 1e-30)), -np.inf)
    best = np.argmax(ncc.reshape(count, -1), axis=1)
    for k, part in enumerate(group):
        kz, ks = np.unravel_index(int(best[k]), (nz, ns))
        if not np.isfinite(ncc[k, kz, ks]):
            continue
        ag = PatchAgreement(float(ncc[k, kz, ks]), float(round(n[k, kz, ks])) * pa.step_mm**2,
                            float((ks - k_max) * pa.step_mm), float((kz - k_z) * pa.step_mm))
        if spec.recess is not None and part.pb.recess is not None:
            # Only the cells facing A's crop at the best slide are used: B's recess is resampled there
            # alone (cv2.remap's value at a cell depends on that cell's map entry only).
            win = (slice(int(kz), int(kz) + spec.recess.shape[0]), slice(int(ks), int(ks) + spec.recess.shape[1]))
            rec_b = cv2.remap(_float32(part.pb, "recess", 1.0), part.map_x[win], part.map_y[win], cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))
            _face_gap(ag, spec, rec_b, int(ks), k_max, part.a, part.b, part.T, pa, part.pb)
        out[part.index] = ag


@lru_cache(maxsize=64)
def _inverse_scale(shape: tuple[int, int]) -> float:
    """The factor irfft2 scales by for ``shape``, taken from irfft2 itself (a unit DC term comes back as
    exactly that factor everywhere): computing 1 / size here could round differently."""
    dc = np.zeros((shape[0], shape[1] // 2 + 1), dtype=np.complex128)
    dc[0, 0] = 1.0
    return float(sfft.irfft2(dc, shape)[0, 0])


def _float32(p: FacePatch, name: str, sign: float) -> np.ndarray:
    """``sign * p.<name>`` (relief or recess) as float32 for cv2.remap, kept with the patch: a B patch is
    resampled under every transform it is compared under. Renewed if the attribute is replaced.
    NaN stays NaN off the contact; B's relief is negated (its complement is what A's must match)."""
    arr = getattr(p, name)
    key = f"{name}32"
    hit = p._fft_cache.get(key)
    if hit is None or hit[0] is not arr:
        hit = p._fft_cache[key] = (arr, (-arr if sign < 0 else arr).astype(np.float32))
    return hit[1]


def _face_gap(ag: PatchAgreement, spec: _ASide, rb: np.ndarray, ks: int, k_max: int, a: float, b: float,
              T: np.ndarray, pa: FacePatch, pb: FacePatch) -> None:
    """Fill ``ag``'s gap terms: B's face point against A's along A's normal, cell by cell of the overlap.

    ``rb``: B's recess on the cells facing A's crop at the best slide (row shift kz, column shift ks).
    A's face point at (s, z): c_A + s axis_A + r_A normal_A. B's, carried by T: T c_B + s_b R axis_B +
    r_B R normal_B. Their difference along normal_A is the gap; it is 0 over the whole overlap for mates
    at the right pose, because their faces are one surface.
    """
    n_cols = spec.recess.shape[1]
    ov = spec.recess_ok & np.isfinite(rb)
    cols = np.flatnonzero(ov) % n_cols  # the overlap cells' columns, row by row (np.nonzero's, cheaper)
    if len(cols) < 10:
        return
    R, t = T[:2, :2], T[:2, 2]
    na = pa.normal
    g0 = float((R @ pb.centre_mm + t - pa.centre_mm) @ na)
    s_a = spec.s_ext[k_max:k_max + n_cols]
    s_b = a * spec.s_ext[ks:ks + n_cols] + b  # B's own s of the cells facing A's columns
    e = (g0 + s_b[cols] * float((R @ pb.axis) @ na) + rb[ov] * float((R @ pb.normal) @ na) - spec.recess[ov])
    s = s_a[cols]
    s_mid = float(s.mean())
    ds = s - s_mid
    var = float((ds * ds).sum())
    e_mean = e.mean()
    ag.gap_mm = float(e_mean)
    ag.gap_slope = float((ds * (e - e_mean)).sum() / var) if var > 1e-6 else 0.0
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
    recess_ok: np.ndarray | None = None  # where it is finite (every agreement's gap asks)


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
        out = _ASide(s_ext, z_ext, shape, fa, int(m_a.sum()), rec_a, None if rec_a is None else np.isfinite(rec_a))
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
        js = list(range(len(patches_b))) if facing is None else np.flatnonzero(facing[i]).tolist()
        # Each A patch against all its facing B patches in one batch (the same agreements, pair by pair).
        ags = patch_agreements(pa, [(patches_b[j], T) for j in js], cfg)
        for j, ag in zip(js, ags, strict=True):
            pb = patches_b[j]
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
