"""Cutting solids for Voronoi fracture: (optionally jagged) half-spaces between two seeds.

A Voronoi cell wall between seeds a and b is their bisector plane. To make cut faces look like
broken glass instead of saw cuts, the plane is replaced by a height field w = h(u, v) over the
plane (smooth band-limited noise, sampled on a grid of `resolution`), and the half-space on a's
side becomes a closed prism whose top is that sheet. The fracture code uses one such solid for
both neighbours (intersect on one side, subtract on the other), so the two fragments share the
identical displaced surface and still fit together exactly.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import manifold3d
import numpy as np

from datagen.geometry.meshio import to_manifold_arrays

# Cap grid size per axis so a fine resolution on a large object cannot explode the boolean cost.
_MAX_GRID = 64
_NOISE_TERMS = 8


@dataclass(frozen=True)
class SmoothNoise:
    """Sum of random plane waves: smooth, band-limited, peak |h| <= amplitude."""

    amplitude: float
    freqs: np.ndarray  # (K, 2) cycles per metre
    phases: np.ndarray  # (K,)
    weights: np.ndarray  # (K,), sum to 1

    @staticmethod
    def random(amplitude: float, resolution: float, size: float, rng: np.random.Generator) -> SmoothNoise:
        # Wavelengths from 4 grid cells (finest the grid resolves) up to the object size;
        # longer waves get more weight so the surface undulates rather than crinkles.
        lo = 4.0 * resolution
        hi = max(size, 2.0 * lo)
        lam = np.exp(rng.uniform(np.log(lo), np.log(hi), _NOISE_TERMS))
        theta = rng.uniform(0.0, 2.0 * np.pi, _NOISE_TERMS)
        freqs = np.column_stack([np.cos(theta), np.sin(theta)]) / lam[:, None]
        phases = rng.uniform(0.0, 2.0 * np.pi, _NOISE_TERMS)
        weights = lam / lam.sum()
        return SmoothNoise(float(amplitude), freqs, phases, weights)

    def __call__(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        arg = 2.0 * np.pi * (np.multiply.outer(u, self.freqs[:, 0]) + np.multiply.outer(v, self.freqs[:, 1]))
        return self.amplitude * (np.sin(arg + self.phases) @ self.weights)


@dataclass(frozen=True)
class Bisector:
    """Wall between two seeds: point, unit normal towards the second seed, in-plane basis."""

    point: np.ndarray
    normal: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    noise: SmoothNoise | None
    resolution: float

    @property
    def amplitude(self) -> float:
        return 0.0 if self.noise is None else self.noise.amplitude


def make_bisector(
    a: np.ndarray,
    b: np.ndarray,
    amplitude: float,
    resolution: float,
    size: float,
    rng: np.random.Generator,
) -> Bisector:
    """Bisector of seeds a and b; jagged when amplitude > 0 (noise drawn from rng)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    n = b - a
    n /= np.linalg.norm(n)
    helper = (1.0, 0.0, 0.0) if abs(n[0]) < 0.9 else (0.0, 1.0, 0.0)
    e1 = _cross(n, helper)
    e1 /= np.linalg.norm(e1)
    e2 = _cross(n, e1)  # (e1, e2, n) is right-handed
    noise = SmoothNoise.random(amplitude, resolution, size, rng) if amplitude > 0.0 else None
    return Bisector(0.5 * (a + b), n, e1, e2, noise, float(resolution))


def _cross(p: np.ndarray, q: np.ndarray | tuple[float, float, float]) -> np.ndarray:
    """p x q for 3-vectors: the products and differences np.cross forms, without its
    per-call overhead (over half of make_bisector's time in the profile)."""
    p0, p1, p2 = float(p[0]), float(p[1]), float(p[2])
    q0, q1, q2 = float(q[0]), float(q[1]), float(q[2])
    return np.array([p1 * q2 - p2 * q1, p2 * q0 - p0 * q2, p0 * q1 - p1 * q0])


def halfspace(bis: Bisector, points: np.ndarray, offset: float = 0.0,
              faces: np.ndarray | None = None) -> str | manifold3d.Manifold:
    """Solid for the side of `bis` facing away from its normal, covering the hull of `points`.

    The sheet is moved by `offset` along the normal (negative shrinks the solid; used for the
    fracture margin). Returns "all" if the points lie wholly inside the half-space (nothing to
    cut), "none" if wholly outside, else a closed manifold (a prism whose top is the sheet,
    just large enough to cover the points' footprint, so booleans with it stay cheap).

    With `faces` (the triangles over `points`: the surface of the solid to be cut), a jagged
    sheet keeps only the grid cells over the part of that solid within the sheet's band
    (`_band_window`); the rest of the top is a fan from the kept grid's rim to the footprint's
    corners, inside the band where the solid has no material, so the solid cut is the same.
    """
    rel = np.asarray(points, dtype=np.float64) - bis.point
    u, v, w = rel @ bis.e1, rel @ bis.e2, rel @ bis.normal
    reach = bis.amplitude + 1e-9
    if w.max() < offset - reach:
        return "all"
    if w.min() > offset + reach:
        return "none"
    pad = 2.0 * bis.resolution + 1e-4
    u0, u1 = u.min() - pad, u.max() + pad
    v0, v1 = v.min() - pad, v.max() + pad
    bottom = min(w.min(), offset) - reach - pad
    if bis.noise is None:
        nu = nv = 1
    else:
        nu = int(np.clip(np.ceil((u1 - u0) / bis.resolution), 1, _MAX_GRID))
        nv = int(np.clip(np.ceil((v1 - v0) / bis.resolution), 1, _MAX_GRID))
    us, vs = np.linspace(u0, u1, nu + 1), np.linspace(v0, v1, nv + 1)
    verts_uvw, prism_faces, n_top = _prism(us, vs, bottom)
    top = verts_uvw[:n_top]
    if bis.noise is not None:
        top[:, 2] = bis.noise(top[:, 0], top[:, 1])
    top[:, 2] += offset
    basis = np.vstack([bis.e1, bis.e2, bis.normal])
    # The whole prism's vertices as always (the kept grid below takes its rows from these, so
    # every sheet vertex is bit for bit where the full prism has it).
    verts = bis.point + verts_uvw @ basis
    window = None
    if bis.noise is not None and faces is not None:
        window = _band_window(u, v, w, np.asarray(faces, dtype=np.int64).reshape(-1, 3), offset, reach, us, vs)
    if window is None:
        return to_manifold_arrays(verts, prism_faces).as_original()
    i0, i1, j0, j1 = window
    kept = (np.arange(i0, i1 + 1)[:, None] * (nv + 1) + np.arange(j0, j1 + 1)[None, :]).ravel()
    grid_faces, ring = _prism_topology(i1 - i0, j1 - j0)
    n_grid = len(kept)
    n_sheet = 2 * (i1 - i0) * (j1 - j0)
    # Corners of a rectangle `pad` outside the footprint, at the sheet's plane, then below them.
    cu = np.array([u0 - pad, u1 + pad, u1 + pad, u0 - pad])
    cv = np.array([v0 - pad, v0 - pad, v1 + pad, v1 + pad])
    corners = np.column_stack([np.concatenate([cu, cu]), np.concatenate([cv, cv]),
                               np.concatenate([np.full(4, offset), np.full(4, bottom)])])
    out_verts = np.vstack([verts[kept], bis.point + corners @ basis])
    c_top, c_bot = n_grid + np.arange(4), n_grid + 4 + np.arange(4)
    out_faces = np.vstack([grid_faces[:n_sheet], _fan(ring, i1 - i0, j1 - j0, c_top),
                           np.column_stack([c_top, c_bot, np.roll(c_bot, -1)]),
                           np.column_stack([c_top, np.roll(c_bot, -1), np.roll(c_top, -1)]),
                           [[c_bot[0], c_bot[2], c_bot[1]], [c_bot[0], c_bot[3], c_bot[2]]]])
    return to_manifold_arrays(out_verts, out_faces).as_original()


# Keep the full grid unless the window drops at least this share of its cells (the fan, walls
# and bookkeeping are not free).
_MIN_WINDOW_SAVING = 0.25


def _band_window(u: np.ndarray, v: np.ndarray, w: np.ndarray, faces: np.ndarray, offset: float, reach: float,
                 us: np.ndarray, vs: np.ndarray) -> tuple[int, int, int, int] | None:
    """Grid index range (i0, i1, j0, j1) covering, one cell to spare, every (u, v) where the solid
    (surface `faces` over vertices u, v, w) meets the band |w - offset| <= reach; None to keep
    the whole grid.

    The solid's part within the band projects inside the bounding box of its surface's part
    within the band (each cross-section is bounded by the surface), and that lies within the
    bounding box of the surface edges clipped to the band. Outside the window every column of
    the solid is wholly above or below the band, so any top surface inside the band separates
    the same material.
    """
    nu, nv = len(us) - 1, len(vs) - 1
    if nu < 4 or nv < 4 or len(faces) == 0:
        return None
    lo, hi = offset - reach, offset + reach
    # Only triangles with a vertex in or across the band have edges that can meet it.
    wt = w[faces]
    faces = faces[(wt.max(axis=1) >= lo) & (wt.min(axis=1) <= hi)]
    if len(faces) == 0:
        return None
    a = faces.ravel()
    b = faces[:, [1, 2, 0]].ravel()
    wa, wb = w[a], w[b]
    span = wb - wa
    flat = np.abs(span) < 1e-300
    with np.errstate(divide="ignore", invalid="ignore"):
        t_lo = np.where(flat, 0.0, (lo - wa) / span)
        t_hi = np.where(flat, 1.0, (hi - wa) / span)
    t0 = np.minimum(t_lo, t_hi)
    t1 = np.maximum(t_lo, t_hi)
    meets = np.where(flat, (wa >= lo) & (wa <= hi), (t1 >= 0.0) & (t0 <= 1.0))
    if not meets.any():
        return None
    t0 = np.clip(t0[meets], 0.0, 1.0)
    t1 = np.clip(t1[meets], 0.0, 1.0)
    ua, ub, va, vb = u[a[meets]], u[b[meets]], v[a[meets]], v[b[meets]]
    pu = np.concatenate([ua + t0 * (ub - ua), ua + t1 * (ub - ua)])
    pv = np.concatenate([va + t0 * (vb - va), va + t1 * (vb - va)])
    # One grid cell to spare on each side: rounding in the clipping stays far inside it.
    i0 = max(int(np.searchsorted(us, pu.min(), side="right")) - 2, 0)
    i1 = min(int(np.searchsorted(us, pu.max(), side="left")) + 1, nu)
    j0 = max(int(np.searchsorted(vs, pv.min(), side="right")) - 2, 0)
    j1 = min(int(np.searchsorted(vs, pv.max(), side="left")) + 1, nv)
    if i1 - i0 < 1 or j1 - j0 < 1:
        return None
    if (i1 - i0) * (j1 - j0) > (1.0 - _MIN_WINDOW_SAVING) * nu * nv:
        return None
    return i0, i1, j0, j1


def _fan(ring: np.ndarray, nu: int, nv: int, corners: np.ndarray) -> np.ndarray:
    """Triangles from the (nu x nv) grid's boundary ring out to the four corners around it.

    The ring runs counter-clockwise (seen from +w) along the sides v=0, u=max, v=max, u=0; side
    k's segments fan to corner k, and one triangle per side closes the gap to corner k+1.
    """
    sides = (nu, nv, nu, nv)
    tris = []
    start = 0
    for k, n in enumerate(sides):
        seg = ring[np.arange(start, start + n + 1) % len(ring)]
        tris.append(np.column_stack([seg[:-1], np.full(n, corners[k]), seg[1:]]))
        tris.append([[seg[-1], corners[k], corners[(k + 1) % 4]]])
        start += n
    return np.vstack(tris)


def _prism(us: np.ndarray, vs: np.ndarray, bottom: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Closed prism: top grid at w=0 over us x vs, flat bottom at w=bottom, outward winding.

    Returns (vertices, faces, number of top vertices); top vertices come first.

    The bottom is a fan around one centre vertex joined to the top's boundary ring, so only the
    top (the sheet that actually cuts) carries the grid's triangles. The faces and the ring
    depend on the grid's shape only and are built once per shape.
    """
    nu, nv = len(us) - 1, len(vs) - 1
    faces, ring = _prism_topology(nu, nv)
    gu, gv = np.meshgrid(us, vs, indexing="ij")
    top = np.column_stack([gu.ravel(), gv.ravel(), np.zeros(gu.size)])
    n_top = len(top)
    bottom_ring = np.column_stack([top[ring, :2], np.full(len(ring), bottom)])
    centre = np.array([[0.5 * (us[0] + us[-1]), 0.5 * (vs[0] + vs[-1]), bottom]])
    return np.vstack([top, bottom_ring, centre]), faces.copy(), n_top


@functools.lru_cache(maxsize=256)
def _prism_topology(nu: int, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """Faces of the (nu x nv) grid prism and its top boundary ring (read-only arrays)."""

    def t(i: np.ndarray | int, j: np.ndarray | int) -> np.ndarray:
        return np.asarray(i) * (nv + 1) + np.asarray(j)

    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    i, j = i.ravel(), j.ravel()
    a, b, c, d = t(i, j), t(i + 1, j), t(i + 1, j + 1), t(i, j + 1)
    top_faces = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    # Boundary ring counter-clockwise seen from +w.
    ring = np.concatenate(
        [
            t(np.arange(nu), 0),
            t(nu, np.arange(nv)),
            t(np.arange(nu, 0, -1), nv),
            t(0, np.arange(nv, 0, -1)),
        ]
    )
    n_top = (nu + 1) * (nv + 1)
    n_verts = n_top + len(ring) + 1
    p = ring
    q = np.roll(ring, -1)
    pb = n_top + np.arange(len(ring))
    qb = np.roll(pb, -1)
    walls = np.vstack([np.column_stack([p, pb, qb]), np.column_stack([p, qb, q])])
    cidx = np.full(len(ring), n_verts - 1)
    base = np.column_stack([cidx, qb, pb])
    faces = np.vstack([top_faces, walls, base])
    faces.flags.writeable = False
    ring.flags.writeable = False
    return faces, ring
