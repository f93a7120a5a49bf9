"""Fine relief of fracture faces: the hackle and rib marks a fingertip sensor feels and a camera cannot see.

The Voronoi cutters give each wall a smooth sheet (wavelengths of several millimetres, sub-millimetre
amplitude): that is the shape the camera's outline shows. A real break adds finer marks on the face:
*rib marks* (Wallner lines, arrest lines of the crack front, curved ridges crossing the thickness) and
*hackle* (ridges along the direction the crack ran), spaced a fraction of a millimetre to a few
millimetres apart and tens of micrometres high. They are far below a camera's resolution at a table
view (0.25 mm/px and worse) but well inside a GelSight Mini's (0.06 mm/px, micrometre depth).

Model (an assumption, documented in docs/reassembly.md): the relief is a displacement of the fracture
surface along its normal, d(x) = V(x) . n_out(x), where V is a smooth random *vector* field over the
object's volume (object frame, metres) and n_out the face's outward normal on the fragment being
touched. The two mates of a break share the face and have opposite outward normals there, so they get
opposite displacements of the same surface: exactly complementary, without knowing which wall a face
belongs to. Faces of different breaks sample V at different places, so their relief is unrelated.

V's components are sums of random 3D plane waves with wavelengths drawn log-uniformly in
``wavelength_mm`` (default 0.6-4 mm). Rib marks run across the thickness and hackle along the crack:
a plane wave of V seen on a face is a ridge pattern whose orientation depends on the wave direction,
so a mixture of directions gives both. The amplitude per material is in ``RELIEF_AMPLITUDE_MM``:
brittle glass and crystal break with fine, low marks; acrylic and plastic tear with coarser ones.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Peak relief height (mm) per material: an assumption in the range reported for hackle on
# fractured soda-lime glass and PMMA (micrometres to tens of micrometres), not a measurement.
RELIEF_AMPLITUDE_MM: dict[str, float] = {
    "glass": 0.025,
    "colorless_crystal": 0.02,
    "colored_crystal": 0.02,
    "acrylic": 0.035,
    "plastic": 0.045,
}


@dataclass(frozen=True)
class FaceRelief:
    """Random vector field V over the object (object frame, metres in, millimetres out)."""

    amplitude_mm: float
    wave_vectors: np.ndarray  # (3, K, 3) cycles per metre, one set per component of V
    phases: np.ndarray  # (3, K)
    weights: np.ndarray  # (3, K), each row sums to 1 (so |V_i| <= amplitude)
    seed: int

    @staticmethod
    def random(amplitude_mm: float, rng: np.random.Generator, wavelength_mm: tuple[float, float] = (0.6, 4.0),
               terms: int = 24) -> FaceRelief:
        """Draw a field; ``rng`` is the object's generator (the seed is recorded for the metadata)."""
        lo, hi = wavelength_mm
        if not (np.isfinite(amplitude_mm) and amplitude_mm >= 0):
            raise ValueError(f"FaceRelief.amplitude_mm: must be finite and >= 0, got {amplitude_mm!r}")
        if not (0 < lo <= hi and np.isfinite(hi)):
            raise ValueError(f"FaceRelief.wavelength_mm: need 0 < min <= max, got {wavelength_mm!r}")
        seed = int(rng.integers(0, 2**31 - 1))
        g = np.random.default_rng(seed)
        lam_m = np.exp(g.uniform(np.log(lo), np.log(hi), (3, terms))) / 1000.0
        d = g.normal(size=(3, terms, 3))
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        k = d / lam_m[..., None]
        phases = g.uniform(0.0, 2.0 * np.pi, (3, terms))
        # Equal weights: every scale in the band contributes, so the pattern has both fine hackle
        # and coarser rib marks (a 1/f weighting would leave only the coarse end).
        weights = np.full((3, terms), 1.0 / terms)
        return FaceRelief(float(amplitude_mm), k, phases, weights, seed)

    def field(self, points_m: np.ndarray) -> np.ndarray:
        """V at ``points_m`` (N, 3), object frame: (N, 3) millimetres."""
        p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
        arg = 2.0 * np.pi * np.einsum("nd,ckd->nck", p, self.wave_vectors) + self.phases[None]
        # sqrt(terms) normalisation keeps the RMS of each component near amplitude / 2 whatever K is.
        scale = self.amplitude_mm * np.sqrt(self.weights.shape[1]) / 2.0
        return scale * np.einsum("nck,ck->nc", np.sin(arg), self.weights)

    def displacement(self, points_m: np.ndarray, outward_normals: np.ndarray) -> np.ndarray:
        """Outward displacement (mm) of a face at ``points_m`` with unit ``outward_normals`` (object frame)."""
        n = np.asarray(outward_normals, dtype=np.float64).reshape(-1, 3)
        return np.einsum("nc,nc->n", self.field(points_m), n)

    def to_json(self) -> dict:
        return {"amplitude_mm": self.amplitude_mm, "seed": self.seed, "terms": int(self.phases.shape[1])}
