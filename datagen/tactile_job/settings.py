"""The tactile job's config: conf/tactile_dataset.yaml checked into :class:`TactileSettings`.

Every check raises :class:`ConfigError` with one line naming the field (the rules are
:mod:`core.validate`'s), before anything is written.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from core import validate
from datagen.config import check_output_dir
from datagen.ranges import ConfigError, as_range, get_path
from datagen.tactile_io import DATASET_JSON
from datagen.tactile_sim import SensorSpec
from datagen.writers.layout import TACTILE_DIR

FORMAT_VERSION = 1
OPTICS = ("lambertian", "taxim")
# Keys that may change between runs into the same output_dir without changing any frame.
_RUN_ONLY_KEYS = ("output_dir", "dataset_dir", "limit_fragments", "workers", "progress", "finalize", "preview",
                  "hydra")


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
    return validate.number(path, get_path(cfg, path), low=low, integer=True, optional=optional, error=ConfigError)


def _num(cfg: Mapping[str, Any], path: str, low: float) -> float:
    return validate.number(path, get_path(cfg, path), low=low, error=ConfigError)


def _bool(cfg: Mapping[str, Any], path: str) -> bool:
    return validate.boolean(path, get_path(cfg, path), error=ConfigError)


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
    optics = validate.one_of("optics", get_path(cfg, "optics"), OPTICS, error=ConfigError)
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
