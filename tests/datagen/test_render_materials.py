"""Each material renders as see-through glass, not black: bounce limits and watertight shards."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

pytestmark = pytest.mark.blender


def _scene(material: dict, render_cfg: dict, width: int = 48, height: int = 36):
    from datagen.camera import intrinsics, look_at
    from datagen.catalog import procedural_texture
    from datagen.scene import SceneFragment, SceneSpec

    # a thick slab: light crosses four surfaces (two per side) before reaching the camera via the plane
    slab = trimesh.creation.box((0.06, 0.06, 0.008))
    pose = np.eye(4)
    pose[2, 3] = 0.004 + 1e-4
    frag = SceneFragment(1, "f", "o", "pane", slab, np.zeros(len(slab.faces), bool), pose, np.eye(4),
                         material, "planar", "complete", False)
    bg = {"source": "procedural", **procedural_texture(11), "affine": {"scale": 1.0, "rotation_deg": 0.0,
          "shear": 0.0, "offset": [0.0, 0.0]}, "displacement": 0.0, "size": 1.0}
    bg.update(family="plain", color_a=[0.8, 0.8, 0.8], color_b=[0.8, 0.8, 0.8])
    env = {"source": "procedural", "family": "gradient_room", "rotation_deg": 0.0, "top_color": [1, 1, 1],
           "bottom_color": [0.8, 0.8, 0.8], "horizon": 0.0, "softness": 0.5, "bands": 0, "band_strength": 0.0,
           "strength": 1.0}
    cam_to_world = look_at(np.array([0.0, -0.05, 0.25]), np.zeros(3))
    camera = {"mode": "oblique", "focal_mm": 35.0, "sensor_width_mm": 36.0,
              "K": intrinsics(35.0, 36.0, width, height).tolist(), "cam_to_world": cam_to_world.tolist(),
              "world_to_cam": np.linalg.inv(cam_to_world).tolist()}
    return SceneSpec("000000", width, height, [frag], bg, env, [], camera, None)


def _render(material: dict, **render_overrides):
    from datagen.blender import render as blender_render

    cfg = {"device": "CPU", "samples": 8, "adaptive_threshold": 0.0, "denoiser": "NONE", "threads": 0,
           "max_bounces": 16, "transmission_bounces": 16, "glossy_bounces": 8, "diffuse_bounces": 3,
           "transparent_max_bounces": 16, "caustics": False, **render_overrides}
    blender_render.reset_blender()
    blender_render.configure(cfg, 48, 36)
    result = blender_render.render(_scene(material, cfg), cfg)
    inside = result.instances == 1
    assert inside.sum() > 50
    return result.rgb[inside].mean() / max(result.rgb[~inside].mean(), 1e-6)


@pytest.mark.parametrize("name", ["glass", "acrylic", "colored_crystal", "colorless_crystal", "plastic"])
def test_materials_transmit_light(name, rng):
    from pathlib import Path

    from omegaconf import OmegaConf

    from datagen.materials import sample_material

    cfg = OmegaConf.to_container(OmegaConf.load(Path(__file__).resolve().parents[2] / "conf" / "dataset.yaml"))
    params = dict(cfg["materials"][name])
    if name == "glass":
        params["frosted_probability"] = 0.0
    material = sample_material(name, params, rng)
    ratio = _render(material)
    # crystals reflect more (higher IOR) and coloured crystal absorbs on purpose; none is black
    floor = {"colored_crystal": 0.2, "colorless_crystal": 0.4}.get(name, 0.5)
    assert ratio > floor, f"{name} renders too dark: {ratio:.2f}"


def test_low_bounce_limits_would_render_glass_black(rng):
    """The check above can fail: with too few transmission bounces the same slab goes dark."""
    material = {"class": "glass", "ior": 1.5, "roughness": 0.0, "absorption_density": 0.0, "frosted": False,
                "color": [1.0, 1.0, 1.0], "absorption_color": [1.0, 1.0, 1.0]}
    bright = _render(material)
    dark = _render(material, max_bounces=1, transmission_bounces=1, transparent_max_bounces=1)
    assert dark < 0.5 * bright


def test_gpu_request_without_gpu_is_a_clear_error():
    from datagen.blender import render as blender_render
    from datagen.ranges import ConfigError

    blender_render.reset_blender()
    cfg = {"device": "GPU", "samples": 1, "adaptive_threshold": 0.0, "denoiser": "NONE", "threads": 0,
           "max_bounces": 8, "transmission_bounces": 8, "glossy_bounces": 4, "diffuse_bounces": 2,
           "transparent_max_bounces": 8, "caustics": False}
    try:
        info = blender_render.configure(cfg, 16, 16)
    except ConfigError as exc:  # the usual case here: no GPU (a config error since 28aeeb8: exit 2, one line)
        assert "render.device: GPU was asked for but Cycles found no GPU" in str(exc)
    else:
        assert info["device"] in blender_render.GPU_BACKENDS
