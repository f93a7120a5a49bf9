"""Press a fragment into a simulated GelSight Mini: gel height, RGB frame and ground truth."""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

import numpy as np
import trimesh

from core.tactile import TactileProfile, edge_mask
from datagen.tactile_sim.contact import Contact
from datagen.tactile_sim.depth import penetration_from_mesh
from datagen.tactile_sim.gel import (
    CONTACT_THRESHOLD_MM,
    DEFAULT_GEL_SIGMA_MM,
    contact_mask,
    gel_height,
    height_gradient,
)
from datagen.tactile_sim.markers import MarkerSpec, displaced_markers, marker_attenuation, marker_grid_mm
from datagen.tactile_sim.material import MaterialTactile, apply_material, material_params
from datagen.tactile_sim.optics import LambertianOptics, Optics, sample_lambertian_params
from datagen.tactile_sim.sensor import MINI, SensorSpec


@dataclass(frozen=True)
class SimConfig:
    """Ranges the simulator draws from per frame (a tuple (lo, hi) means uniform in it)."""

    sensor: SensorSpec = MINI
    gel_sigma_mm: tuple[float, float] = (DEFAULT_GEL_SIGMA_MM, DEFAULT_GEL_SIGMA_MM)
    noise_dn: tuple[float, float] = (0.8, 2.0)  # read noise, 8-bit digital numbers
    background_frames: int = 4  # the reference frame is an average of this many captures
    optics_variation: float = 1.0  # 0 = the nominal sensor every frame
    markers: bool = False
    marker: MarkerSpec = field(default_factory=MarkerSpec)
    shear_mm: float = 0.25  # maximum in-plane shear of the touched region
    contact_threshold_mm: float = CONTACT_THRESHOLD_MM
    # None = the geometry-only simulator (bit-identical to before materials existed); otherwise a key of
    # material_table (default datagen.tactile_sim.material.MATERIAL_TACTILE), see docs/tactile.md.
    material: str | None = None
    material_table: Mapping[str, MaterialTactile] | None = None


@dataclass
class TactileSample:
    """One simulated frame with its reference frame and ground truth (maps are (H, W[, C]))."""

    rgb: np.ndarray  # uint8 frame during the press
    background: np.ndarray  # uint8 reference frame of the untouched gel
    height_mm: np.ndarray
    gradient: np.ndarray  # (dH/dx, dH/dy), mm/mm
    contact_mask: np.ndarray
    penetration_mm: np.ndarray
    light_matrix: np.ndarray | None  # I/B - 1 = S (n - e_z) for this sensor draw, when known
    mm_per_px: float
    meta: dict = field(default_factory=dict)

    def to_profile(self) -> TactileProfile:
        """Ground truth as the reconstruction's output type."""
        return TactileProfile(
            contact_mask=self.contact_mask.copy(),
            edge_mask=edge_mask(self.contact_mask),
            gradient=self.gradient.copy(),
            height_mm=self.height_mm.copy(),
            mm_per_px=self.mm_per_px,
            rgb=self.rgb,
            meta={"ground_truth": True, **self.meta},
        )


def _draw(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    lo, hi = lo_hi
    return float(lo) if hi <= lo else float(rng.uniform(lo, hi))


def _expose(linear: np.ndarray, noise_dn: float, frames: int, rng: np.random.Generator) -> np.ndarray:
    """Linear 0..1 image to an 8-bit capture with Gaussian read noise (averaged over ``frames``)."""
    dn = linear * 255.0 + rng.normal(0.0, noise_dn / np.sqrt(max(frames, 1)), linear.shape)
    return np.clip(np.rint(dn), 0, 255).astype(np.uint8)


def simulate_from_penetration(
    penetration_mm: np.ndarray,
    rng: np.random.Generator,
    config: SimConfig = SimConfig(),  # noqa: B008 - frozen dataclass, safe as a default
    optics: Optics | None = None,
) -> TactileSample:
    """Render a frame from an object penetration map (mm) in the sensor frame."""
    sensor = config.sensor
    pen = np.asarray(penetration_mm, dtype=np.float64)
    if pen.shape != sensor.shape:
        raise ValueError(
            f"simulate_from_penetration.penetration_mm: shape {pen.shape} != sensor {sensor.shape}"
        )
    t0 = time.perf_counter()
    material = material_params(config.material, config.material_table)
    material_draw = None
    if material is not None:
        # A spawned child stream: the material draws do not shift the gel/optics/noise draws, so the same
        # seed gives the same sensor for every material and frames differ by material only.
        pen, material_draw = apply_material(pen, material, sensor.mm_per_px, rng.spawn(1)[0])
    sigma = _draw(rng, config.gel_sigma_mm)
    height = gel_height(pen, sensor.mm_per_px, sigma)
    grad = height_gradient(height, sensor.mm_per_px)
    mask = contact_mask(height, config.contact_threshold_mm)
    params = None
    if optics is None:
        params = sample_lambertian_params(rng, config.optics_variation)
        optics = LambertianOptics(params, sensor)
    light_matrix = getattr(optics, "light_matrix", None)
    frame = optics.render(grad)
    background = optics.background()
    meta: dict = {"gel_sigma_mm": sigma, "optics": type(optics).__name__}
    if config.markers:
        grid = marker_grid_mm(sensor, config.marker, rng)
        shear = rng.uniform(-1, 1, 2) * config.shear_mm
        moved = displaced_markers(grid, height, mask, shear, sensor, config.marker)
        background = background * marker_attenuation(grid, sensor, config.marker)[..., None]
        frame = frame * marker_attenuation(moved, sensor, config.marker)[..., None]
        meta.update(markers_rest_mm=grid, markers_mm=moved, shear_mm=shear)
    noise = _draw(rng, config.noise_dn)
    rgb = _expose(frame, noise, 1, rng)
    bg = _expose(background, noise, config.background_frames, rng)
    meta.update(noise_dn=noise, sim_ms=(time.perf_counter() - t0) * 1e3)
    if params is not None:
        meta["lambertian_params"] = asdict(params)
    if material_draw is not None:
        meta.update(material=config.material, material_draw=material_draw)
    return TactileSample(rgb, bg, height, grad, mask, pen, light_matrix, sensor.mm_per_px, meta)


def simulate_press(
    mesh: trimesh.Trimesh,
    contact: Contact,
    rng: np.random.Generator,
    config: SimConfig = SimConfig(),  # noqa: B008 - frozen dataclass, safe as a default
    optics: Optics | None = None,
) -> TactileSample:
    """Press ``mesh`` (metres, watertight) at ``contact`` and render the Mini frame."""
    t0 = time.perf_counter()
    pen, _ = penetration_from_mesh(mesh, contact, config.sensor)
    sample = simulate_from_penetration(pen, rng, config, optics)
    sample.meta.update(
        contact_point_m=np.asarray(contact.point).tolist(),
        contact_direction=np.asarray(contact.direction).tolist(),
        rotation_rad=float(contact.rotation_rad),
        depth_mm=float(contact.depth_mm),
        sim_ms=(time.perf_counter() - t0) * 1e3,
    )
    return sample
