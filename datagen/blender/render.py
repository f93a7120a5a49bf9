"""Cycles rendering of one SceneSpec: RGB, object-ID pass (instance map) and depth.

Headless, the compositor's Viewer image is never filled, so the passes (linear RGB, object ID,
depth) go through a File Output node into a 32-bit float multilayer EXR that we read back with
OpenEXR. The display transform and the exposure for the target brightness are applied in numpy
(datagen.tonemap), so no second render is needed to meet a brightness target.
"""
from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import bpy
import numpy as np
import OpenEXR

from datagen.blender.scene import build_scene
from datagen.ranges import ConfigError
from datagen.scene import SceneSpec
from datagen.tonemap import exposure_for_mean, to_display

GPU_BACKENDS = ("OPTIX", "CUDA", "HIP", "METAL", "ONEAPI")

# Optional render keys (set with ``+render.<key>=...``): absent or null leaves Blender's factory value,
# so configs without them render exactly as before. key -> (Cycles property, allowed values or a type).
OPTIONAL_CYCLES = {
    "denoise_prefilter": ("denoising_prefilter", ("NONE", "FAST", "ACCURATE")),      # factory ACCURATE
    "denoise_passes": ("denoising_input_passes", ("RGB", "RGB_ALBEDO", "RGB_ALBEDO_NORMAL")),  # ..._NORMAL
    "denoise_quality": ("denoising_quality", ("HIGH", "BALANCED", "FAST")),          # factory HIGH
    "light_tree": ("use_light_tree", bool),                                           # factory on
    "path_guiding": ("use_guiding", bool),                                            # factory off (CPU only)
    "clamp_direct": ("sample_clamp_direct", float),                                   # factory 0 = off
    "clamp_indirect": ("sample_clamp_indirect", float),                               # factory 10
    "filter_glossy": ("blur_glossy", float),                                          # factory 1.0
}


def _apply_optional(c: Any, render_cfg: Mapping[str, Any]) -> dict:
    """Set the optional Cycles keys that ``render_cfg`` holds; a ConfigError names a bad one."""
    applied: dict[str, Any] = {}
    for key, (prop, kind) in OPTIONAL_CYCLES.items():
        value = render_cfg.get(key)
        if value is None:
            continue
        if isinstance(kind, tuple):
            value = str(value).upper()
            if value not in kind:
                raise ConfigError(f"render.{key}: expected one of {', '.join(kind)}, got {value!r}")
        elif kind is bool:
            if not isinstance(value, bool):
                raise ConfigError(f"render.{key}: expected true or false, got {value!r}")
        elif isinstance(value, bool) or not isinstance(value, int | float) or value < 0:
            raise ConfigError(f"render.{key}: expected a number >= 0, got {value!r}")
        setattr(c, prop, kind(value) if kind in (bool, float) else value)
        applied[key] = value
    return applied


@dataclass
class RenderResult:
    rgb: np.ndarray          # HxWx3 uint8, RGB
    instances: np.ndarray    # HxW uint16, 0 = background
    depth: np.ndarray        # HxW float32 metres along the optical axis, 0 = no surface
    render_seconds: float    # Cycles' own time for the final frame (pre-pass excluded)
    info: dict


def reset_blender() -> None:
    """Start from an empty file (no default cube, light or camera)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)


def clear_scene() -> None:
    """Remove every data-block of the previous frame and purge orphans, so memory stays bounded."""
    for collection in (bpy.data.objects, bpy.data.meshes, bpy.data.materials, bpy.data.lights,
                       bpy.data.cameras, bpy.data.worlds, bpy.data.images, bpy.data.node_groups,
                       bpy.data.textures):
        for block in list(collection):
            if collection is bpy.data.images and block.name in ("Render Result", "Viewer Node"):
                continue
            collection.remove(block, do_unlink=True)
    bpy.data.orphans_purge(do_local_ids=True, do_linked_ids=True, do_recursive=True)


def _enable_gpu() -> str:
    prefs = bpy.context.preferences.addons["cycles"].preferences
    for backend in GPU_BACKENDS:
        try:
            prefs.compute_device_type = backend
        except TypeError:
            continue
        prefs.get_devices()
        devices = [d for d in prefs.devices if d.type == backend]
        if devices:
            for d in prefs.devices:
                d.use = d.type == backend
            return backend
    raise ConfigError("render.device: GPU was asked for but Cycles found no GPU (tried "
                      + ", ".join(GPU_BACKENDS) + "); use render.device=CPU")


def check_device(render_cfg: Mapping[str, Any]) -> str:
    """The Cycles backend ``render.device`` will use ("CPU", "CUDA", ...); a ConfigError if there is none.

    The dataset job calls this before it writes anything, so a GPU run on a machine without one
    stops with a one-line error instead of failing at its first frame.
    """
    return _enable_gpu() if str(render_cfg["device"]).upper() == "GPU" else "CPU"


def configure(render_cfg: Mapping[str, Any], width: int, height: int) -> dict:
    """Set up Cycles and the compositor passes once per process."""
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    device = str(render_cfg["device"]).upper()
    backend = _enable_gpu() if device == "GPU" else "CPU"
    scene.cycles.device = "GPU" if device == "GPU" else "CPU"
    scene.render.resolution_x, scene.render.resolution_y = int(width), int(height)
    scene.render.resolution_percentage = 100
    scene.render.threads_mode = "AUTO" if int(render_cfg["threads"]) == 0 else "FIXED"
    if int(render_cfg["threads"]) > 0:
        scene.render.threads = int(render_cfg["threads"])
    c = scene.cycles
    c.samples = int(render_cfg["samples"])
    c.use_adaptive_sampling = float(render_cfg["adaptive_threshold"]) > 0
    c.adaptive_threshold = float(render_cfg["adaptive_threshold"])
    denoiser = str(render_cfg["denoiser"]).upper()
    c.use_denoising = denoiser != "NONE"
    if denoiser != "NONE":
        c.denoiser = denoiser
    c.max_bounces = int(render_cfg["max_bounces"])
    c.transmission_bounces = int(render_cfg["transmission_bounces"])
    c.glossy_bounces = int(render_cfg["glossy_bounces"])
    c.diffuse_bounces = int(render_cfg["diffuse_bounces"])
    c.transparent_max_bounces = int(render_cfg["transparent_max_bounces"])
    c.volume_bounces = 2
    c.caustics_refractive = c.caustics_reflective = bool(render_cfg["caustics"])
    c.seed = 0
    optional = _apply_optional(c, render_cfg)
    # the EXR we read is scene-linear; Standard keeps Blender's own preview consistent with ours
    scene.view_settings.view_transform = "Standard"
    scene.render.film_transparent = False

    layer = scene.view_layers[0]
    layer.use_pass_object_index = True
    layer.use_pass_z = True
    scene.use_nodes = True
    tree = scene.node_tree
    tree.nodes.clear()
    layers = tree.nodes.new("CompositorNodeRLayers")
    out = tree.nodes.new("CompositorNodeOutputFile")
    out.name = "passes"
    out.format.file_format = "OPEN_EXR_MULTILAYER"
    out.format.color_depth = "32"
    out.format.exr_codec = "ZIP"
    # A new File Output node has one slot. Removing slots (file_slots.clear() / remove()) leaks a
    # block in Blender 4.5 that its exit-time leak checker reports on every run as "Error: Not freed
    # memory blocks: 1"; so the first slot is renamed rather than removed, and the others added.
    names = ("Image", "IndexOB", "Depth")
    out.file_slots[0].path = names[0]
    out.layer_slots[0].name = names[0]
    for name in names[1:]:
        out.file_slots.new(name)
    if [s.name for s in out.inputs] != list(names):
        raise RuntimeError(f"File Output node has inputs {[s.name for s in out.inputs]}, expected {list(names)}")
    for name in names:
        tree.links.new(layers.outputs[name], out.inputs[name])
    composite = tree.nodes.new("CompositorNodeComposite")
    tree.links.new(layers.outputs["Image"], composite.inputs["Image"])
    setup = {"engine": "CYCLES", "device": backend, "samples": c.samples,
             "adaptive_threshold": c.adaptive_threshold, "denoiser": denoiser,
             "bounces": {"max": c.max_bounces, "transmission": c.transmission_bounces,
                         "glossy": c.glossy_bounces, "transparent": c.transparent_max_bounces},
             "blender": bpy.app.version_string}
    if optional:  # only when set, so the meta of a config without them is unchanged
        setup["cycles_options"] = optional
    return setup


def read_passes(path: Path, width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear RGB, instance ids and depth from the multilayer EXR of the File Output node."""
    with OpenEXR.File(str(path)) as exr:
        channels = {name: ch.pixels for part in exr.parts for name, ch in part.channels.items()}
    try:
        index = next(v for k, v in channels.items() if k.startswith("IndexOB"))
        depth = next(v for k, v in channels.items() if k.startswith("Depth"))
        linear = next(v for k, v in channels.items() if k.startswith("Image"))
    except StopIteration:
        raise RuntimeError(f"{path}: missing pass (have {', '.join(sorted(channels))})") from None
    if index.shape != (height, width):
        raise RuntimeError(f"{path}: pass has shape {index.shape}, expected {(height, width)}")
    instances = np.rint(index).astype(np.uint16)
    depth = depth.astype(np.float32)
    depth[(depth > 1e3) | ~np.isfinite(depth)] = 0.0  # world background: no surface
    return linear[..., :3].astype(np.float32), instances, depth


@contextlib.contextmanager
def _blender_output_to(log_path: Path | None):
    """Send Blender's per-tile C-level chatter on fd 1 to a log file instead of the progress bar."""
    if log_path is None:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    with open(log_path, "ab") as log:
        os.dup2(log.fileno(), 1)
        try:
            yield
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)


def _render_to(directory: Path, log_path: Path | None) -> float:
    scene = bpy.context.scene
    scene.node_tree.nodes["passes"].base_path = str(directory / "frame_passes")
    with _blender_output_to(log_path):
        start = time.perf_counter()
        bpy.ops.render.render(write_still=False)
        return time.perf_counter() - start


def render(spec: SceneSpec, render_cfg: Mapping[str, Any], log_path: Path | None = None) -> RenderResult:
    """Build, render and read back one scene, then clear it. Blender's log goes to ``log_path``."""
    clear_scene()
    build_scene(spec)
    with tempfile.TemporaryDirectory(prefix="transfrag_render_") as tmp:
        seconds = _render_to(Path(tmp), log_path)
        exr = sorted(Path(tmp).glob("frame_passes*.exr"))
        if not exr:
            raise RuntimeError(f"image {spec.stem}: Blender wrote no pass EXR")
        linear, instances, depth = read_passes(exr[0], spec.width, spec.height)
    info: dict[str, Any] = {"exposure": 0.0, "view_transform": "sRGB (numpy, clipped)"}
    if spec.brightness_target is not None:
        info["exposure"] = exposure_for_mean(linear, spec.brightness_target)
        info["brightness_target"] = spec.brightness_target
    rgb = to_display(linear, info["exposure"])
    info["mean_brightness"] = float(rgb.mean() / 255.0)
    clear_scene()
    return RenderResult(rgb=rgb, instances=instances, depth=depth, render_seconds=seconds, info=info)
