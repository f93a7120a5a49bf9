"""``make tactile-dataset``: simulated GelSight Mini frames for the fragments of a visual dataset.

``python -m datagen.tactile_dataset dataset_dir=DIR [overrides]`` (Hydra, conf/tactile_dataset.yaml).

Every fragment's contact plan depends only on (seed, fragment id) and every frame's sensor draw and
noise only on (seed, fragment id, contact index), both through ``np.random.SeedSequence``; every file is
written atomically and the per-frame meta last. So a killed run restarted with the same command
renders exactly the missing frames, and shards or resumes give the same frames as one clean run.
Layout and reader: ``datagen.tactile_io``; format: docs/dataset_format.md.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import multiprocessing
import sys
import time
from collections.abc import Callable, Mapping
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import trimesh
from tqdm import tqdm

from datagen.ranges import ConfigError, as_range, get_path, integer, uniform
from datagen.tactile_io import (
    DATASET_JSON,
    PREVIEW_PNG,
    detect_fracture_faces,
    format_frame_id,
    frame_paths,
    is_frame_complete,
    list_tactile_frames,
    load_fragment_mesh,
    read_tactile_frame,
)
from datagen.tactile_sim import (
    Contact,
    LambertianOptics,
    MarkerSpec,
    SensorSpec,
    SimConfig,
    TactileSample,
    fracture_patches,
    sample_edge_contacts,
    sample_lambertian_params,
    sensor_axes,
    simulate_press,
)
from datagen.writers.atomic import atomic_save_npy, atomic_save_png, atomic_write_json, cleanup_partial
from datagen.writers.layout import TACTILE_DIR, DatasetFileError
from datagen.writers.manifest import write_manifest
from datagen.writers.meta import MetaError, check_fragment_id
from datagen.writers.readers import read_json
from datagen.writers.sample import list_complete_stems

log = logging.getLogger("datagen.tactile")

FORMAT_VERSION = 1
OPTICS = ("lambertian", "taxim")
# Keys that may change between runs into the same output_dir without changing any frame.
_RUN_ONLY_KEYS = ("output_dir", "dataset_dir", "limit_fragments", "workers", "progress", "finalize", "preview",
                  "hydra")
_PLAN_STREAM, _FRAME_STREAM = 0, 1  # SeedSequence sub-streams: contact plan vs per-frame sensor draw


# --------------------------------------------------------------------------- config


@dataclass(frozen=True)
class TactileSettings:
    """The validated config (plain values, picklable for worker processes)."""

    dataset_dir: Path
    output_dir: Path
    seed: int
    contacts_per_edge: int
    depth_range_mm: tuple[float, float]
    max_frames_per_fragment: int | None
    tilt_deg: float
    rotation_jitter_deg: float
    fallback_detection: bool
    sensor: SensorSpec
    optics: str
    optics_variation: float
    led_gain: tuple[float, float]
    noise_dn: tuple[float, float]
    background_frames: tuple[int, int]
    gel_sigma_mm: tuple[float, float]
    shear_mm: float
    markers: bool
    marker_spacing_mm: tuple[float, float]
    marker_radius_mm: tuple[float, float]
    limit_fragments: int | None
    workers: int
    progress: bool
    finalize: bool
    preview_max_frames: int
    preview_cols: int
    # Material-dependent contact geometry (datagen.tactile_sim.material) from each fragment's material label.
    # Off unless asked for, so existing configs, content hashes and frames stay as they were.
    material_model: bool = False
    content: dict = field(default_factory=dict)  # the frame-changing part of the config, for the hash




def _int(cfg: Mapping[str, Any], path: str, low: int, optional: bool = False) -> int | None:
    v = get_path(cfg, path)
    if v is None and optional:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise ConfigError(f"{path}: expected an integer >= {low}{' or null' if optional else ''}, got {v!r}")
    return int(v)


def _num(cfg: Mapping[str, Any], path: str, low: float) -> float:
    v = get_path(cfg, path)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < low:
        raise ConfigError(f"{path}: expected a number >= {low}, got {v!r}")
    return float(v)


def _bool(cfg: Mapping[str, Any], path: str) -> bool:
    v = get_path(cfg, path)
    if not isinstance(v, bool):
        raise ConfigError(f"{path}: expected true or false, got {v!r}")
    return v


def _optional_bool(cfg: Mapping[str, Any], path: str) -> bool:
    """A top-level true/false key that may be missing (then false)."""
    # Absent from older configs (conf/tactile_dataset.yaml may not list it; `+material_model=true` on the CLI).
    return False if cfg.get(path) is None else _bool(cfg, path)


def validate_tactile_config(cfg: Mapping[str, Any]) -> TactileSettings:
    """Check the config and the source dataset; raise ConfigError (one line naming the field)."""
    raw_dir = get_path(cfg, "dataset_dir")
    if raw_dir in (None, "", "???"):
        raise ConfigError("dataset_dir: required (the root of a dataset made by `make dataset`)")
    dataset_dir = Path(str(raw_dir))
    if not dataset_dir.is_dir():
        raise ConfigError(f"dataset_dir: {'not a directory' if dataset_dir.exists() else 'directory does not exist'}: "
                          f"{dataset_dir}")
    if not (dataset_dir / "meta").is_dir() or not (dataset_dir / "meshes").is_dir():
        raise ConfigError(f"dataset_dir: {dataset_dir} is not a `make dataset` output (needs meta/ and meshes/)")
    out = get_path(cfg, "output_dir")
    if out in (None, ""):
        raise ConfigError("output_dir: required")
    from datagen.config import check_output_dir

    check_output_dir(str(out))  # a path through a file or a read-only folder: one line, before any work
    out_path = Path(str(out))
    if out_path.is_dir() and not (out_path / DATASET_JSON).is_file():
        # Not an earlier run (that always has dataset.json): do not mix frames into someone's folder.
        foreign = sorted(p.name for p in out_path.iterdir())
        if foreign:
            raise ConfigError(f"output_dir: {out_path} already holds {foreign[:3]} but no {DATASET_JSON}; use a new "
                              "or empty folder")
    out_abs, src_abs = out_path.resolve(), dataset_dir.resolve()
    tactile_abs = src_abs / TACTILE_DIR  # the one folder inside a dataset that its manifest skips
    if (out_abs == src_abs or src_abs in out_abs.parents) and not (
            out_abs == tactile_abs or tactile_abs in out_abs.parents):
        raise ConfigError(f"output_dir: {out} is inside the visual dataset, where its files would break that "
                          f"dataset's manifest; use {dataset_dir / TACTILE_DIR} or a folder outside it")
    optics = get_path(cfg, "optics")
    if optics not in OPTICS:
        raise ConfigError(f"optics: expected one of {', '.join(OPTICS)}, got {optics!r}")
    for key in ("sensor.width_px", "sensor.height_px"):  # 4096: far above any GelSight, far below an OOM
        if isinstance(get_path(cfg, key), int) and get_path(cfg, key) > 4096:
            raise ConfigError(f"{key}: expected an integer in 16..4096, got {get_path(cfg, key)!r}")
    sensor = SensorSpec(
        width_px=_int(cfg, "sensor.width_px", 16),
        height_px=_int(cfg, "sensor.height_px", 16),
        mm_per_px=_num(cfg, "sensor.mm_per_px", 1e-4),
    )
    depth = as_range("depth_range_mm", get_path(cfg, "depth_range_mm"), low=0.01, high=5.0)
    if depth[0] <= 0:
        raise ConfigError(f"depth_range_mm: min must be > 0, got {depth[0]}")
    settings = TactileSettings(
        dataset_dir=dataset_dir,
        output_dir=Path(str(out)),
        seed=_int(cfg, "seed", 0),
        contacts_per_edge=_int(cfg, "contacts_per_edge", 1),
        depth_range_mm=depth,
        max_frames_per_fragment=_int(cfg, "max_frames_per_fragment", 1, optional=True),
        tilt_deg=_num(cfg, "tilt_deg", 0.0),
        rotation_jitter_deg=_num(cfg, "rotation_jitter_deg", 0.0),
        fallback_detection=_bool(cfg, "fallback_detection"),
        sensor=sensor,
        optics=str(optics),
        optics_variation=_num(cfg, "variation.optics", 0.0),
        led_gain=as_range("variation.led_gain", get_path(cfg, "variation.led_gain"), low=0.1, high=3.0),
        noise_dn=as_range("variation.noise_dn", get_path(cfg, "variation.noise_dn"), low=0.0, high=50.0),
        background_frames=as_range("variation.background_frames", get_path(cfg, "variation.background_frames"),
                                   integer=True, low=1, high=256),
        gel_sigma_mm=as_range("variation.gel_sigma_mm", get_path(cfg, "variation.gel_sigma_mm"), low=0.0, high=2.0),
        shear_mm=_num(cfg, "variation.shear_mm", 0.0),
        markers=_bool(cfg, "markers.enabled"),
        marker_spacing_mm=as_range("markers.spacing_mm", get_path(cfg, "markers.spacing_mm"), low=0.2),
        marker_radius_mm=as_range("markers.radius_mm", get_path(cfg, "markers.radius_mm"), low=0.01),
        limit_fragments=_int(cfg, "limit_fragments", 1, optional=True),
        workers=_int(cfg, "workers", 1),
        progress=_bool(cfg, "progress"),
        finalize=_bool(cfg, "finalize"),
        preview_max_frames=_int(cfg, "preview.max_frames", 1),
        preview_cols=_int(cfg, "preview.cols", 1),
        material_model=_optional_bool(cfg, "material_model"),
        # An explicit material_model=false is the old behaviour: leave it out so the content hash is unchanged.
        content={k: v for k, v in cfg.items()
                 if k not in _RUN_ONLY_KEYS and not (k == "material_model" and v is False)},
    )
    if settings.marker_radius_mm[1] * 2 >= settings.marker_spacing_mm[0]:
        raise ConfigError("markers.radius_mm: dots would touch (2 x max radius >= min spacing_mm)")
    if optics == "taxim":
        from datagen.tactile_sim import find_taxim_calibration

        if find_taxim_calibration() is None:
            raise ConfigError("optics: taxim needs the taxim package (pip install taxim) or use lambertian")
    return settings


# --------------------------------------------------------------------------- seeds and plans


def _fragment_key(fragment_id: str) -> int:
    # Python's hash() is salted per process; a digest keeps seeds stable across runs and machines.
    return int.from_bytes(hashlib.sha256(fragment_id.encode("utf-8")).digest()[:8], "little")


def _seed_int(seq: np.random.SeedSequence) -> int:
    return int(seq.generate_state(1, dtype=np.uint64)[0] & np.uint64(2**63 - 1))


def plan_seed(global_seed: int, fragment_id: str) -> int:
    """Seed of a fragment's contact plan."""
    return _seed_int(np.random.SeedSequence([int(global_seed), _fragment_key(fragment_id), _PLAN_STREAM]))


def frame_seed(global_seed: int, fragment_id: str, contact_index: int) -> int:
    """Seed of one frame's sensor draw, gel and noise: global seed + fragment id + contact index only."""
    return _seed_int(np.random.SeedSequence(
        [int(global_seed), _fragment_key(fragment_id), _FRAME_STREAM, int(contact_index)]))


@dataclass
class FragmentJob:
    """One fragment of the visual dataset and the labels it carries over to its frames."""

    fragment_id: str
    mesh_path: Path
    labels: dict  # material, object_id, object_kind, shape_class, image_stem, mesh_file, ...
    to_parent: list | None = None


@dataclass
class ContactPlan:
    contacts: list[Contact]
    patch_of_contact: list[int]
    face_of_contact: list[int]
    fractured: np.ndarray  # per-face labels used
    label_source: str  # "ply" or "geometric"
    num_patches: int


def discover_fragments(dataset_dir: Path) -> list[FragmentJob]:
    """Every fragment of every complete image, sorted by fragment id (the processing order)."""
    jobs: dict[str, FragmentJob] = {}
    base = dataset_dir.resolve()
    for stem in list_complete_stems(dataset_dir):
        meta_path = dataset_dir / "meta" / f"{stem}.json"
        meta = read_json(meta_path)
        frags = meta.get("fragments", []) if isinstance(meta, dict) else None
        if not isinstance(frags, list) or not all(isinstance(f, dict) for f in frags):
            raise DatasetFileError(f"{meta_path}: expected an object whose 'fragments' is a list of objects")
        for i, frag in enumerate(frags):
            try:  # fragment ids become frame file names: an id like "../x" must never reach a writer
                fid = check_fragment_id(frag.get("fragment_id"), f"{meta_path}: fragments[{i}].fragment_id")
            except MetaError as exc:
                raise DatasetFileError(str(exc)) from None
            mesh_file = str(frag.get("mesh_file", f"meshes/{fid}.ply"))
            path = dataset_dir / mesh_file
            if base not in path.resolve().parents:
                raise DatasetFileError(f"{meta_path}: mesh_file {mesh_file!r} of fragment {fid} lies outside "
                                       f"{dataset_dir}")
            if not path.is_file():
                raise DatasetFileError(f"mesh file missing: {path} (fragment {fid} of meta/{stem}.json)")
            labels = {k: frag.get(k) for k in ("material", "object_id", "object_kind", "shape_class",
                                               "fracture_mode", "is_body", "fractured_face_fraction")}
            labels.update(image_stem=stem, mesh_file=mesh_file)
            jobs.setdefault(fid, FragmentJob(fid, path, labels, frag.get("to_parent")))
    return [jobs[k] for k in sorted(jobs)]


def _faces_of_points(mesh: trimesh.Trimesh, points: np.ndarray) -> list[int]:
    """Index of the triangle each point lies on (smallest plane distance among containing triangles)."""
    tri = mesh.triangles
    out = []
    for p in np.atleast_2d(points):
        bary = trimesh.triangles.points_to_barycentric(tri, np.broadcast_to(p, (len(tri), 3)))
        inside = (bary >= -1e-6).all(axis=1)
        dist = np.abs(np.einsum("ij,ij->i", p - tri[:, 0], mesh.face_normals))
        dist[~inside] = np.inf
        out.append(int(np.argmin(dist)))
    return out


def plan_contacts(mesh: trimesh.Trimesh, labels: np.ndarray | None, settings: TactileSettings,
                  fragment_id: str) -> ContactPlan:
    """The seeded contacts of one fragment (deterministic in (seed, fragment id, mesh, settings))."""
    source = "ply"
    if labels is None:
        if not settings.fallback_detection:
            raise DatasetFileError(f"fragment {fragment_id}: mesh has no per-face 'fractured' labels "
                                   "(fallback_detection=false)")
        labels, source = detect_fracture_faces(mesh), "geometric"
    rng = np.random.default_rng(plan_seed(settings.seed, fragment_id))
    if not labels.any():
        return ContactPlan([], [], [], labels, source, 0)
    patches = fracture_patches(mesh, labels)
    contacts = sample_edge_contacts(mesh, rng, labels, per_edge=settings.contacts_per_edge,
                                    depth_range_mm=settings.depth_range_mm, tilt_deg=settings.tilt_deg,
                                    rotation_jitter_deg=settings.rotation_jitter_deg)
    cap = settings.max_frames_per_fragment
    if cap is not None and len(contacts) > cap:
        # A seeded subset, kept in sampling order, so every edge is equally likely to be represented.
        keep = np.sort(rng.choice(len(contacts), size=cap, replace=False))
        contacts = [contacts[i] for i in keep]
    patch_id = np.full(len(mesh.faces), -1)
    for k, patch in enumerate(patches):
        patch_id[patch] = k
    faces = _faces_of_points(mesh, np.array([c.point for c in contacts])) if contacts else []
    return ContactPlan(contacts, [int(patch_id[f]) for f in faces], faces, labels, source, len(patches))


# --------------------------------------------------------------------------- one frame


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


# --------------------------------------------------------------------------- one fragment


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


def _process_in_worker(job: FragmentJob, settings: TactileSettings) -> FragmentResult:
    return process_fragment(job, settings)


# --------------------------------------------------------------------------- preview and run


def _pick(ids: list[str], n: int) -> list[str]:
    if len(ids) <= n:
        return ids
    return [ids[i] for i in np.linspace(0, len(ids) - 1, n).round().astype(int)]


def write_tactile_preview(root: Path, max_frames: int = 24, cols: int = 4, tile: tuple[int, int] = (200, 150)) -> Path:
    """Contact sheet: each cell is the frame next to the frame tinted by its ground-truth contact mask."""
    ids = _pick(list_tactile_frames(root), max_frames)
    if not ids:
        raise ValueError(f"write_tactile_preview: no complete frames under {root}")
    tw, th, label_h, gap = tile[0], tile[1], 16, 4
    rows = math.ceil(len(ids) / cols)
    c = min(cols, len(ids))
    sheet = np.full((rows * (th + label_h + gap) + gap, c * (2 * tw + gap) + gap, 3), 32, np.uint8)
    for n, fid in enumerate(ids):
        rgb, _bg, mask, _h, _g, meta = read_tactile_frame(root, fid)
        img = cv2.resize(rgb, (tw, th), interpolation=cv2.INTER_AREA)
        m = cv2.resize(mask.astype(np.uint8), (tw, th), interpolation=cv2.INTER_NEAREST)
        over = img.copy()
        over[m > 0] = (0.45 * over[m > 0] + 0.55 * np.array([255, 230, 0])).astype(np.uint8)
        contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(over, contours, -1, (255, 255, 255), 1, lineType=cv2.LINE_AA)
        r, col = divmod(n, cols)
        y, x = gap + r * (th + label_h + gap), gap + col * (2 * tw + gap)
        sheet[y:y + th, x:x + tw] = img
        sheet[y:y + th, x + tw:x + 2 * tw] = over
        label = f"{fid} {meta.get('material', '?')} {meta.get('press_depth_mm', 0):.2f}mm"
        cv2.putText(sheet, label, (x + 2, y + th + label_h - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (235, 235, 235),
                    1, cv2.LINE_AA)
    return atomic_save_png(root / PREVIEW_PNG, sheet)


def content_hash(settings: TactileSettings, source_hash: str | None) -> str:
    doc = {"config": settings.content, "source": source_hash}
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _source_hash(dataset_dir: Path) -> str | None:
    path = dataset_dir / "dataset.json"
    return read_json(path).get("content_hash") if path.is_file() else None


def _check_existing(root: Path, digest: str) -> None:
    path = root / DATASET_JSON
    if path.is_file() and read_json(path).get("content_hash") != digest:
        raise ConfigError(f"output_dir: {root} holds tactile frames made with a different config or source "
                          f"dataset (content hash {read_json(path).get('content_hash')} != {digest}); "
                          "use another output_dir or delete it")


def _dataset_info(settings: TactileSettings, digest: str, source_hash: str | None, extra: dict) -> dict:
    return {"name": "TransFrag simulated GelSight Mini frames", "format_version": FORMAT_VERSION,
            "global_seed": settings.seed, "content_hash": digest, "source_dataset": str(settings.dataset_dir),
            "source_content_hash": source_hash, "config": settings.content, **extra}


def run(cfg: Mapping[str, Any], after_frame: Callable[[str], None] | None = None) -> dict:
    """Render the missing frames, then (optionally) write preview, dataset.json and manifest.

    ``after_frame(frame_id)`` is called after each completed frame (inline mode only; tests use it to
    simulate a kill).
    """
    settings = validate_tactile_config(cfg)
    root = settings.output_dir
    source_hash = _source_hash(settings.dataset_dir)
    digest = content_hash(settings, source_hash)
    _check_existing(root, digest)
    # Every source meta is read before the output exists: a broken one must not leave a half-made root.
    jobs = discover_fragments(settings.dataset_dir)
    if settings.limit_fragments is not None:
        jobs = jobs[:settings.limit_fragments]
    if not jobs:
        raise DatasetFileError(f"dataset_dir: no complete images with fragments under {settings.dataset_dir}")
    root.mkdir(parents=True, exist_ok=True)
    cleanup_partial(root)
    atomic_write_json(root / DATASET_JSON, _dataset_info(settings, digest, source_hash, {"status": "running"}))
    results: list[FragmentResult] = []
    start = time.perf_counter()
    bar = tqdm(total=len(jobs), desc=f"tactile {root.name}", unit="frag", disable=not settings.progress)
    try:
        if settings.workers <= 1:
            for job in jobs:
                results.append(process_fragment(job, settings, after_frame))
                _advance(bar, results)
        else:
            # spawn: no inherited state; each fragment is independent, so order of completion is irrelevant.
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=settings.workers, mp_context=ctx) as pool:
                for res in pool.map(_process_in_worker, jobs, [settings] * len(jobs)):
                    results.append(res)
                    _advance(bar, results)
    finally:
        bar.close()
    summary = _summary(root, results, time.perf_counter() - start)
    if settings.finalize:
        extra = {k: summary[k] for k in ("fragments", "frames", "label_sources", "skipped_fragments",
                                         "failed_frames")}
        if summary["frames"]:
            write_tactile_preview(root, settings.preview_max_frames, settings.preview_cols)
        atomic_write_json(root / DATASET_JSON, _dataset_info(settings, digest, source_hash,
                                                             {"status": "complete", **extra}))
        write_manifest(root)  # last: it certifies everything above
    return summary


def _advance(bar: tqdm, results: list[FragmentResult]) -> None:
    bar.update(1)
    bar.set_postfix(frames=sum(r.rendered for r in results), done=sum(r.skipped for r in results))


def _summary(root: Path, results: list[FragmentResult], wall: float) -> dict:
    rendered = sum(r.rendered for r in results)
    sources: dict[str, int] = {}
    for r in results:
        sources[r.label_source] = sources.get(r.label_source, 0) + 1
    return {
        "root": str(root), "fragments": len(results), "planned": sum(r.planned for r in results),
        "rendered": rendered, "skipped": sum(r.skipped for r in results),
        "frames": len(list_tactile_frames(root)), "label_sources": sources,
        "skipped_fragments": {r.fragment_id: r.note for r in results if r.note},
        "failed_frames": [f for r in results for f in r.failed],
        "wall_seconds": wall, "sim_seconds": sum(r.sim_seconds for r in results),
    }


def main(argv: list[str] | None = None) -> None:
    import hydra
    from omegaconf import DictConfig, OmegaConf

    @hydra.main(version_base="1.3", config_path="../conf", config_name="tactile_dataset")
    def _app(cfg: DictConfig) -> None:
        try:
            plain = OmegaConf.to_container(cfg, resolve=True)
            summary = run(plain)
        except (ConfigError, DatasetFileError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            sys.exit(2)
        n = summary["rendered"]
        rate = (f"{summary['wall_seconds'] / n * 1e3:.0f} ms/frame wall, "
                f"{summary['sim_seconds'] / n * 1e3:.0f} ms/frame simulation" if n else
                f"{summary['wall_seconds']:.1f} s checking")
        print(f"{summary['root']}: {n} frames rendered, {summary['skipped']} already done, "
              f"{summary['frames']} in total from {summary['fragments']} fragments; {rate}")
        for line in summary["failed_frames"]:
            print(f"warning: frame not simulated: {line}", file=sys.stderr)

    from datagen.config import preflight

    args = sys.argv[1:] if argv is None else list(argv)
    # Before @hydra.main: it would print a multi-line error for an unknown key and make its run dir first.
    discovered: set[Path] = set()

    def validate(cfg: dict) -> None:
        settings = validate_tactile_config(cfg)
        if settings.dataset_dir not in discovered:  # every source meta, once per dataset of a sweep
            discover_fragments(settings.dataset_dir)
            discovered.add(settings.dataset_dir)

    message = preflight("tactile_dataset", args, validate)
    if message is not None:
        print(f"error: {message}", file=sys.stderr)
        sys.exit(2)
    if argv is not None:
        sys.argv = [sys.argv[0], *args]
    _app()


if __name__ == "__main__":
    main()
