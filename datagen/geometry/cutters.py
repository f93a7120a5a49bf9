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


def halfspace(bis: Bisector, points: np.ndarray, offset: float = 0.0) -> str | manifold3d.Manifold:
    """Solid for the side of `bis` facing away from its normal, covering the hull of `points`.

    The sheet is moved by `offset` along the normal (negative shrinks the solid; used for the
    fracture margin). Returns "all" if the points lie wholly inside the half-space (nothing to
    cut), "none" if wholly outside, else a closed manifold (a prism whose top is the sheet,
    just large enough to cover the points' footprint, so booleans with it stay cheap).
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
    verts_uvw, faces, n_top = _prism(np.linspace(u0, u1, nu + 1), np.linspace(v0, v1, nv + 1), bottom)
    top = verts_uvw[:n_top]
    if bis.noise is not None:
        top[:, 2] = bis.noise(top[:, 0], top[:, 1])
    top[:, 2] += offset
    basis = np.vstack([bis.e1, bis.e2, bis.normal])
    verts = bis.point + verts_uvw @ basis
    return to_manifold_arrays(verts, faces).as_original()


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
