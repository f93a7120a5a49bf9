"""Material-dependent contact geometry: what a GelSight sees of a fracture edge beyond its macro shape.

The base simulator presses an ideal rigid, perfectly smooth mesh, so every material gives the same
frame.  Real shards differ in three ways the gel can resolve (it images slopes of ~0.01 at ~0.06 mm/px
and low-passes at its skin's bending length, 0.1-0.2 mm):

* **Edge rounding.**  Glass and lead crystal break brittlely and leave edges sharp far below the
  sensor resolution; PMMA (acrylic) edges are slightly crazed/blunted; moulded or torn consumer
  plastic yields before it breaks and leaves visibly rounded lips.  Modelled as a grey-scale
  morphological *opening* of the penetration map with a ball of radius ``edge_radius_mm`` (a ball
  rolled under the surface cannot enter convex corners tighter than itself: exactly a fillet).
* **Fracture-surface texture.**  Conchoidal fracture of glass leaves concentric ripple (Wallner /
  arrest) lines around the fracture origin, tens of micrometres high and sub-mm to mm apart; crystal
  (lead glass, fewer inclusions, often cut) shows weaker, finer ripples; plastics show almost none
  but carry mould / tool-mark micro-texture, elongated along one direction.  Modelled as concentric
  sinusoidal ripples around an origin outside the field of view plus band-limited (optionally
  anisotropic) Gaussian micro-roughness, added to the touched surface only.
* **Compliance.**  The fragment itself is not rigid against the gel for plastics: thin walls flex
  and the surface yields locally, so the same press travel leaves a shallower imprint whose load is
  spread wider.  Modelled as a penetration factor ``stiffness`` (1 = rigid) and an extra Gaussian
  spread ``compliance_sigma_mm`` of the penetration before the gel kernel.  Glass and crystal
  (E ~ 60-70 GPa against a gel of ~0.1-1 MPa) are rigid.

The numbers in :data:`MATERIAL_TACTILE` are order-of-magnitude values chosen from the fracture
literature's descriptions and the Mini's resolution, **not measurements** of the rig's fragments;
every one is a (lo, hi) range drawn per frame so a classifier has to learn the class, not a constant.
Coloured and colourless crystal share one entry on purpose: colour has no tactile signature.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np
from scipy.ndimage import gaussian_filter, grey_opening

Range = tuple[float, float]


@dataclass(frozen=True)
class MaterialTactile:
    """Per-material ranges (lo, hi), each drawn uniformly per frame; lengths in mm."""

    edge_radius_mm: Range = (0.0, 0.0)  # fillet radius of convex edges
    ripple_amplitude_mm: Range = (0.0, 0.0)  # half peak-to-peak height of conchoidal ripples
    ripple_wavelength_mm: Range = (1.0, 1.0)  # spacing of the ripple lines
    ripple_origin_mm: Range = (12.0, 30.0)  # distance of the fracture origin from the frame centre
    roughness_rms_mm: Range = (0.0, 0.0)  # RMS height of the micro-texture
    roughness_corr_mm: Range = (0.05, 0.05)  # correlation length of the micro-texture (across its grain)
    roughness_anisotropy: Range = (1.0, 1.0)  # grain length / width (mould and tool marks > 1)
    stiffness: Range = (1.0, 1.0)  # effective penetration factor, 1 = rigid
    compliance_sigma_mm: Range = (0.0, 0.0)  # extra lateral spread of the load in a compliant fragment


_CRYSTAL = MaterialTactile(
    edge_radius_mm=(0.0, 0.015),
    ripple_amplitude_mm=(0.001, 0.003),
    ripple_wavelength_mm=(0.35, 0.7),
    roughness_rms_mm=(0.0002, 0.0006),
    roughness_corr_mm=(0.03, 0.06),
)

# Keys are core.materials.MATERIALS (tests check the two agree).
MATERIAL_TACTILE: dict[str, MaterialTactile] = {
    "glass": MaterialTactile(
        edge_radius_mm=(0.0, 0.02),
        ripple_amplitude_mm=(0.004, 0.010),
        ripple_wavelength_mm=(0.6, 1.4),
        roughness_rms_mm=(0.0004, 0.001),
        roughness_corr_mm=(0.03, 0.08),
    ),
    "colored_crystal": _CRYSTAL,
    "colorless_crystal": _CRYSTAL,
    "acrylic": MaterialTactile(
        edge_radius_mm=(0.05, 0.15),
        ripple_amplitude_mm=(0.0015, 0.004),
        ripple_wavelength_mm=(0.9, 2.0),
        roughness_rms_mm=(0.0008, 0.0018),
        roughness_corr_mm=(0.05, 0.10),
        roughness_anisotropy=(1.0, 2.0),
        stiffness=(0.88, 0.97),
        compliance_sigma_mm=(0.02, 0.05),
    ),
    "plastic": MaterialTactile(
        edge_radius_mm=(0.15, 0.4),
        ripple_amplitude_mm=(0.0, 0.001),
        ripple_wavelength_mm=(1.0, 2.5),
        roughness_rms_mm=(0.0015, 0.004),
        roughness_corr_mm=(0.06, 0.15),
        roughness_anisotropy=(2.0, 5.0),
        stiffness=(0.6, 0.85),
        compliance_sigma_mm=(0.05, 0.12),
    ),
}


def material_params(
    material: str | None, table: Mapping[str, MaterialTactile] | None = None
) -> MaterialTactile | None:
    """The table entry of ``material`` (None for None: the geometry-only simulator); unknown names raise."""
    if material is None:
        return None
    table = MATERIAL_TACTILE if table is None else table
    if material not in table:
        raise ValueError(f"material: unknown {material!r}; expected one of {', '.join(sorted(table))} or None")
    return table[material]


def _draw(rng: np.random.Generator, lo_hi: Range) -> float:
    lo, hi = lo_hi
    return float(lo) if hi <= lo else float(rng.uniform(lo, hi))


def _ball(radius_px: float) -> np.ndarray:
    """Dome heights (px units) of a ball of the given radius on its square footprint (-inf outside)."""
    n = int(np.ceil(radius_px))
    yy, xx = np.mgrid[-n : n + 1, -n : n + 1]
    r2 = radius_px**2 - (xx**2 + yy**2)
    return np.where(r2 >= 0, np.sqrt(np.maximum(r2, 0.0)), -np.inf)


def round_edges(pen_mm: np.ndarray, radius_mm: float, mm_per_px: float) -> np.ndarray:
    """Fillet convex edges of the penetration map: grey opening with a ball of ``radius_mm``."""
    radius_px = radius_mm / mm_per_px
    if radius_px < 0.5:  # a fillet below half a pixel is invisible at this sampling
        return pen_mm
    # Work in pixel units on both axes so the ball is round, not a flattened ellipsoid.
    dome = _ball(radius_px)
    footprint = np.isfinite(dome)
    opened = grey_opening(pen_mm / mm_per_px, footprint=footprint, structure=np.where(footprint, dome, 0.0))
    return np.minimum(opened * mm_per_px, pen_mm)  # opening never adds material; guard the float round-off


def ripple_field(
    shape: tuple[int, int], mm_per_px: float, amplitude_mm: float, wavelength_mm: float, origin_mm: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Concentric conchoidal ripples around an origin ``origin_mm`` from the centre (random bearing/phase)."""
    h, w = shape
    x = (np.arange(w) - (w - 1) / 2.0) * mm_per_px
    y = (np.arange(h) - (h - 1) / 2.0) * mm_per_px
    xx, yy = np.meshgrid(x, y)
    bearing = rng.uniform(0, 2 * np.pi)
    ox, oy = origin_mm * np.cos(bearing), origin_mm * np.sin(bearing)
    r = np.hypot(xx - ox, yy - oy)
    # Real arrest lines are not perfectly periodic: a slow random phase wobble breaks the single spectral line.
    wobble = 0.6 * np.sin(2 * np.pi * r / (wavelength_mm * rng.uniform(5, 9)) + rng.uniform(0, 2 * np.pi))
    return amplitude_mm * np.sin(2 * np.pi * r / wavelength_mm + wobble + rng.uniform(0, 2 * np.pi))


def roughness_field(
    shape: tuple[int, int], mm_per_px: float, rms_mm: float, corr_mm: float, anisotropy: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Band-limited Gaussian micro-texture, elongated ``anisotropy`` x along a random grain direction."""
    h, w = shape
    noise = rng.standard_normal(shape)
    if rms_mm <= 0:
        return np.zeros(shape)
    ky = np.fft.fftfreq(h, d=mm_per_px)[:, None]
    kx = np.fft.fftfreq(w, d=mm_per_px)[None, :]
    theta = rng.uniform(0, np.pi)
    k_along = kx * np.cos(theta) + ky * np.sin(theta)
    k_across = -kx * np.sin(theta) + ky * np.cos(theta)
    # Gaussian spectrum: correlation length corr across the grain, corr * anisotropy along it.
    filt = np.exp(-2 * np.pi**2 * ((k_along * corr_mm * anisotropy) ** 2 + (k_across * corr_mm) ** 2))
    field = np.real(np.fft.ifft2(np.fft.fft2(noise) * filt))
    std = field.std()
    return field * (rms_mm / std) if std > 0 else field


def apply_material(
    pen_mm: np.ndarray, params: MaterialTactile, mm_per_px: float, rng: np.random.Generator
) -> tuple[np.ndarray, dict]:
    """Material-modified penetration map and the values drawn (for the frame's meta).

    Order follows the physics: the macro edge is filleted first, the fracture texture sits on that
    surface, and the fragment's compliance then scales and spreads the whole imprint.
    """
    pen = np.asarray(pen_mm, dtype=np.float64)
    drawn = {k: _draw(rng, v) for k, v in asdict(params).items()}
    press = float(pen.max())
    out = round_edges(pen, drawn["edge_radius_mm"], mm_per_px)
    texture = ripple_field(pen.shape, mm_per_px, drawn["ripple_amplitude_mm"], drawn["ripple_wavelength_mm"],
                           drawn["ripple_origin_mm"], rng)
    texture += roughness_field(pen.shape, mm_per_px, drawn["roughness_rms_mm"], drawn["roughness_corr_mm"],
                               drawn["roughness_anisotropy"], rng)
    touched = out > 0
    # Texture only where the surface is known (touching); below the gel plane its height is unknown and
    # irrelevant.  The gel then stops at the new first touch, so the deepest point stays at the press depth.
    textured = np.where(touched, out + texture, 0.0)
    if touched.any():
        textured = np.clip(textured - max(float(textured.max()) - press, 0.0), 0.0, None)
    out = textured * drawn["stiffness"]
    sigma_px = drawn["compliance_sigma_mm"] / mm_per_px
    if sigma_px > 0:
        out = gaussian_filter(out, sigma=sigma_px, mode="nearest")
    return out, drawn
