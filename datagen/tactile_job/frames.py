"""One frame and one fragment: a freshly randomised sensor per press, the simulation, and the files.

Every file is written atomically and the per-frame meta last, so a frame with a meta is complete and
a killed run redoes exactly the frames without one.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from datagen.ranges import integer, uniform
from datagen.tactile_io import format_frame_id, frame_paths, is_frame_complete, load_fragment_mesh
from datagen.tactile_job.plan import ContactPlan, FragmentJob, frame_seed, plan_contacts
from datagen.tactile_job.settings import FORMAT_VERSION, TactileSettings
from datagen.tactile_sim import (
    Contact,
    LambertianOptics,
    MarkerSpec,
    SimConfig,
    TactileSample,
    sample_lambertian_params,
    sensor_axes,
    simulate_press,
)
from datagen.writers.atomic import atomic_save_npy, atomic_save_png, atomic_write_json
from datagen.writers.layout import DatasetFileError

_TAXIM_CACHE: dict[tuple, Any] = {}


def _optics_for_frame(settings: TactileSettings, rng: np.random.Generator) -> tuple[Any, dict]:
    """A freshly randomised sensor per frame: LED layout/intensity/crosstalk/vignetting and exposure."""
    if settings.optics == "taxim":
        from datagen.tactile_sim import TaximTableOptics

        key = (settings.sensor,)
        if key not in _TAXIM_CACHE:  # the measured tables are fixed; load them once per process
            _TAXIM_CACHE[key] = TaximTableOptics(sensor=settings.sensor)
        return _TAXIM_CACHE[key], {"optics": "taxim"}
    params = sample_lambertian_params(rng, settings.optics_variation)
    gain = uniform(rng, settings.led_gain)
    # A common factor on all LEDs changes brightness but not I/B - 1, so the light matrix stays valid.
    params = replace(params, intensity=tuple(float(v) * gain for v in params.intensity))
    optics = LambertianOptics(params, settings.sensor)
    return optics, {"optics": "lambertian", "led_gain": gain, "lambertian_params": asdict(params),
                    "light_matrix": optics.light_matrix.tolist()}


def simulate_frame(mesh: trimesh.Trimesh, contact: Contact, seed: int,
                   settings: TactileSettings, material: str | None = None) -> tuple[TactileSample, dict]:
    """Render one press with every per-frame variation drawn from ``seed``; returns the sample and
    the sensor part of its meta.  ``material`` (used only with ``settings.material_model``) selects the
    material-dependent contact geometry."""
    rng = np.random.default_rng(seed)
    optics, sensor_meta = _optics_for_frame(settings, rng)
    bg_frames = integer(rng, settings.background_frames)
    marker = MarkerSpec(spacing_mm=uniform(rng, settings.marker_spacing_mm),
                        radius_mm=uniform(rng, settings.marker_radius_mm))
    config = SimConfig(sensor=settings.sensor, gel_sigma_mm=settings.gel_sigma_mm, noise_dn=settings.noise_dn,
                       background_frames=bg_frames, optics_variation=settings.optics_variation,
                       markers=settings.markers, marker=marker, shear_mm=settings.shear_mm,
                       material=material if settings.material_model else None)
    sample = simulate_press(mesh, contact, rng, config, optics)
    m = sample.meta
    sensor_meta.update(
        model="GelSight Mini (simulated)", width_px=settings.sensor.width_px, height_px=settings.sensor.height_px,
        mm_per_px=settings.sensor.mm_per_px, gel_sigma_mm=m["gel_sigma_mm"], noise_dn=m["noise_dn"],
        background_frames=bg_frames, markers=settings.markers,
    )
    if "material_draw" in m:
        sensor_meta.update(material_model=m["material"], material_draw=m["material_draw"])
    if settings.markers:
        sensor_meta.update(marker_spacing_mm=marker.spacing_mm, marker_radius_mm=marker.radius_mm,
                           markers_rest_mm=m["markers_rest_mm"], markers_mm=m["markers_mm"], shear_mm=m["shear_mm"])
    return sample, sensor_meta


def _contact_meta(contact: Contact, plan: ContactPlan, k: int, to_parent: list | None) -> dict:
    face = plan.face_of_contact[k]
    out = {
        "point_m": np.asarray(contact.point).tolist(), "direction": np.asarray(contact.direction).tolist(),
        "rotation_rad": float(contact.rotation_rad),
        "sensor_axes": sensor_axes(contact.direction, contact.rotation_rad).tolist(),
        "depth_mm": float(contact.depth_mm), "face": face, "patch": plan.patch_of_contact[k],
        "on_fracture_face": bool(plan.fractured[face]), "frame": "fragment-local (meshes/<fragment_id>.ply)",
    }
    if to_parent is not None:
        tf = np.asarray(to_parent, dtype=np.float64)
        out["point_parent_m"] = (tf[:3, :3] @ np.asarray(contact.point) + tf[:3, 3]).tolist()
    return out


def write_frame(root: Path, frame_id: str, sample: TactileSample, meta: dict) -> None:
    """All data files first, the meta last (its presence marks the frame complete)."""
    paths = frame_paths(root, frame_id)
    paths.meta.unlink(missing_ok=True)  # rewriting: the frame is incomplete until the new meta lands
    atomic_save_png(paths.rgb, sample.rgb)
    atomic_save_png(paths.background, sample.background)
    atomic_save_npy(paths.height, sample.height_mm.astype(np.float32))
    atomic_save_npy(paths.gradient, sample.gradient.astype(np.float32))
    atomic_save_png(paths.contact, np.where(sample.contact_mask, 255, 0).astype(np.uint8))
    atomic_write_json(paths.meta, meta)


@dataclass
class FragmentResult:
    fragment_id: str
    planned: int = 0
    rendered: int = 0
    skipped: int = 0
    failed: list = field(default_factory=list)
    label_source: str = ""
    note: str = ""
    sim_seconds: float = 0.0


def process_fragment(job: FragmentJob, settings: TactileSettings,
                     after_frame: Callable[[str], None] | None = None) -> FragmentResult:
    """Plan the fragment's contacts and render those of its frames that are not complete yet."""
    res = FragmentResult(job.fragment_id)
    mesh, labels = load_fragment_mesh(job.mesh_path)
    plan = plan_contacts(mesh, labels, settings, job.fragment_id)
    res.planned, res.label_source = len(plan.contacts), plan.label_source
    if not plan.contacts:
        res.note = "no fracture faces" if not plan.fractured.any() else "fracture patches too small"
    for k, contact in enumerate(plan.contacts):
        fid = format_frame_id(job.fragment_id, k)
        if is_frame_complete(settings.output_dir, fid):
            res.skipped += 1
            continue
        seed = frame_seed(settings.seed, job.fragment_id, k)
        t0 = time.perf_counter()
        try:
            sample, sensor_meta = simulate_frame(mesh, contact, seed, settings, _sim_material(job, settings))
        except ValueError as exc:  # e.g. the mesh misses the field of view: deterministic, so record it
            res.failed.append(f"{fid}: {exc}")
            continue
        res.sim_seconds += time.perf_counter() - t0
        meta = {
            "frame_id": fid, "fragment_id": job.fragment_id, "contact_index": k, **job.labels,
            "seed": seed, "global_seed": settings.seed, "fracture_labels": plan.label_source,
            "contact": _contact_meta(contact, plan, k, job.to_parent), "press_depth_mm": float(contact.depth_mm),
            "sensor": sensor_meta, "contact_pixels": int(sample.contact_mask.sum()),
            # The gel stops at the first touch anywhere in view, which need not be the sampled point
            # (the image centre) on a curved shard: flag frames whose contact misses it.
            "centre_in_contact": bool(sample.contact_mask[settings.sensor.height_px // 2,
                                                          settings.sensor.width_px // 2]),
            "max_height_mm": float(sample.height_mm.max()), "format_version": FORMAT_VERSION,
        }
        write_frame(settings.output_dir, fid, sample, meta)
        res.rendered += 1
        if after_frame is not None:
            after_frame(fid)
    return res


def _sim_material(job: FragmentJob, settings: TactileSettings) -> str | None:
    """The fragment's material label for the simulator, when the material model is on."""
    if not settings.material_model:
        return None
    material = job.labels.get("material")
    if material is None:
        raise DatasetFileError(f"fragment {job.fragment_id}: no material label (material_model=true needs one)")
    return str(material)
