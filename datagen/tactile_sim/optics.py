"""Optical models turning gel gradients into linear RGB intensities (0..1, before markers and noise).

``Optics`` is the plug-in point: anything with ``background()`` and ``render(gradient)`` works.
``LambertianOptics`` is the default, a physically based three-LED model; ``TaximTableOptics``
(``taxim_optics.py``) replays the measured GelSight Mini look-up tables shipped by the MIT
``taxim`` package when it is installed.

Lambertian model, per pixel p and camera channel c::

    I_c(p) = sum_k X[c, k] * L_k * v_k(p) * (a_k + max(0, s_k . n(p)))

with LED k at unit direction s_k (azimuth around the frame, low elevation as in a GelSight),
intensity L_k, spatial fall-off v_k(p) (vignetting and the LED being nearer one side), scattered
("ambient") light a_k proportional to the same LED because it comes from it, and colour
crosstalk X between LED spectra and camera filters.  Dividing by the flat-gel background frame
cancels v_k when X is diagonal, leaving I/B - 1 = S (n - e_z) with a constant 3 x 3 matrix S:
that is what ``reassembly.tactile`` calibrates and inverts.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
from scipy.ndimage import gaussian_filter

from datagen.tactile_sim.gel import normals_from_gradient
from datagen.tactile_sim.sensor import MINI, SensorSpec


class Optics(Protocol):
    """Renders linear RGB (H, W, 3) in [0, 1] from a gel gradient field (H, W, 2)."""

    def background(self) -> np.ndarray: ...

    def render(self, gradient: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class LambertianParams:
    """Parameters of the three-LED model; defaults are the nominal Mini-like sensor."""

    azimuth_deg: tuple[float, float, float] = (0.0, 120.0, 240.0)
    elevation_deg: tuple[float, float, float] = (40.0, 40.0, 40.0)
    intensity: tuple[float, float, float] = (0.55, 0.45, 0.57)
    ambient: tuple[float, float, float] = (0.35, 0.35, 0.35)
    # Rows: camera R, G, B; columns: red, green, blue LED.  Mild crosstalk, as with real filters.
    crosstalk: tuple[tuple[float, float, float], ...] = (
        (1.0, 0.08, 0.04),
        (0.06, 1.0, 0.08),
        (0.04, 0.10, 1.0),
    )
    side_falloff: float = 0.25  # relative brightness change across the frame towards each LED
    vignetting: float = 0.30  # radial darkening at the frame corners
    vignetting_centre: tuple[float, float] = (0.0, 0.0)  # offset of the optical centre, fraction of W/H
    texture: float = 0.02  # smooth gel/illumination non-uniformity (relative amplitude)
    texture_seed: int = 0

    def light_directions(self) -> np.ndarray:
        """(3, 3): unit vector towards each LED, in the image frame (x = columns, y = rows, z = e_z)."""
        az = np.deg2rad(np.asarray(self.azimuth_deg))
        el = np.deg2rad(np.asarray(self.elevation_deg))
        return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)


def sample_lambertian_params(rng: np.random.Generator, variation: float = 1.0) -> LambertianParams:
    """A randomised sensor: LED placement, intensity, crosstalk and vignetting vary between units.

    ``variation`` scales every perturbation (0 = nominal) so training data never sees one fixed
    illumination a network could memorise.
    """
    nom = LambertianParams()
    v = float(variation)
    az = np.asarray(nom.azimuth_deg) + v * rng.uniform(-6, 6, 3)
    el = np.asarray(nom.elevation_deg) + v * rng.uniform(-4, 4, 3)
    inten = np.asarray(nom.intensity) * (1 + v * rng.uniform(-0.15, 0.15, 3))
    amb = np.asarray(nom.ambient) * (1 + v * rng.uniform(-0.2, 0.2, 3))
    xt = np.asarray(nom.crosstalk)
    xt = np.where(np.eye(3) > 0, 1.0, xt * (1 + v * rng.uniform(-0.5, 0.5, (3, 3))))
    return replace(
        nom,
        azimuth_deg=tuple(az),
        elevation_deg=tuple(el),
        intensity=tuple(inten),
        ambient=tuple(amb),
        crosstalk=tuple(map(tuple, xt)),
        side_falloff=nom.side_falloff * (1 + v * rng.uniform(-0.4, 0.4)),
        vignetting=nom.vignetting * (1 + v * rng.uniform(-0.4, 0.4)),
        vignetting_centre=tuple(v * rng.uniform(-0.08, 0.08, 2)),
        texture=nom.texture * (1 + v * rng.uniform(-0.5, 1.0)),
        texture_seed=int(rng.integers(2**31)),
    )


def ratio_light_matrix(params: LambertianParams) -> np.ndarray:
    """The constant S of I/B - 1 = S (n - e_z) at the optical centre (exact when X is diagonal)."""
    s = params.light_directions()
    weights = np.asarray(params.crosstalk) * np.asarray(params.intensity)[None, :]  # (c, k)
    flat = np.asarray(params.ambient) + s[:, 2]  # response of each LED to the flat gel
    return (weights @ s) / (weights @ flat)[:, None]


@dataclass
class LambertianOptics:
    """Three coloured LEDs with Lambertian-plus-ambient shading and smooth per-LED fall-off fields."""

    params: LambertianParams = field(default_factory=LambertianParams)
    sensor: SensorSpec = MINI

    def __post_init__(self) -> None:
        self._fields = self._led_fields()
        self._background = self.render(np.zeros(self.sensor.shape + (2,)))

    def _led_fields(self) -> np.ndarray:
        """v_k(p), (3, H, W): radial vignetting x linear brightening towards LED k x smooth texture."""
        p = self.params
        h, w = self.sensor.shape
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
        u = (xx - (w - 1) / 2) / (w / 2) - p.vignetting_centre[0]
        v = (yy - (h - 1) / 2) / (h / 2) - p.vignetting_centre[1]
        radial = 1.0 - p.vignetting * 0.5 * (u**2 + v**2) / 1.0
        dirs = p.light_directions()[:, :2]
        dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
        tex_rng = np.random.default_rng(p.texture_seed)
        fields = np.empty((3, h, w))
        for k in range(3):
            side = 1.0 + p.side_falloff * 0.5 * (dirs[k, 0] * u + dirs[k, 1] * v)
            # Gel thickness and LED diffuser variations are smooth: low-pass white noise (~20 px).
            tex = gaussian_filter(tex_rng.normal(size=(h, w)), 20.0, mode="reflect")
            tex = tex / (tex.std() + 1e-12) * p.texture
            fields[k] = radial * side * (1.0 + tex)
        return fields

    @property
    def light_matrix(self) -> np.ndarray:
        return ratio_light_matrix(self.params)

    def background(self) -> np.ndarray:
        return self._background.copy()

    def render(self, gradient: np.ndarray) -> np.ndarray:
        p = self.params
        n = normals_from_gradient(np.asarray(gradient, dtype=np.float64))
        s = p.light_directions()
        shade = np.maximum(np.einsum("hwi,ki->khw", n, s), 0.0) + np.asarray(p.ambient)[:, None, None]
        led = shade * self._fields * np.asarray(p.intensity)[:, None, None]  # (k, H, W)
        img = np.einsum("ck,khw->hwc", np.asarray(p.crosstalk), led)
        return np.clip(img, 0.0, 1.0)
