"""Catalogues of procedural support-plane textures and environments.

Each entry is a plain dict derived deterministically from its id, so "texture 42" is the same
picture in every run and on every machine, and the Blender side only turns a dict into nodes.
The families mirror the paper's "common surfaces such as desktops and floors".
"""
from __future__ import annotations

import colorsys

import numpy as np

TEXTURE_FAMILIES: tuple[str, ...] = (
    "wood", "stone", "marble", "tiles", "checker", "brick", "fabric", "metal", "paper", "noise", "voronoi",
    "plain",
)
ENVIRONMENT_FAMILIES: tuple[str, ...] = ("sky", "studio", "gradient_room")


def _hsv(rng: np.random.Generator, h: tuple[float, float], s: tuple[float, float],
         v: tuple[float, float]) -> list[float]:
    r, g, b = colorsys.hsv_to_rgb(rng.uniform(*h) % 1.0, rng.uniform(*s), rng.uniform(*v))
    return [float(r), float(g), float(b)]


# Colour palettes per family (hue, saturation, value ranges) for the two colours each texture mixes.
_PALETTES: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    "wood": ((0.04, 0.11), (0.35, 0.75), (0.15, 0.7)),
    "stone": ((0.0, 1.0), (0.0, 0.15), (0.2, 0.75)),
    "marble": ((0.0, 1.0), (0.0, 0.1), (0.55, 0.95)),
    "tiles": ((0.0, 1.0), (0.0, 0.6), (0.2, 0.95)),
    "checker": ((0.0, 1.0), (0.0, 0.8), (0.05, 0.95)),
    "brick": ((0.0, 0.08), (0.3, 0.8), (0.2, 0.65)),
    "fabric": ((0.0, 1.0), (0.2, 0.8), (0.15, 0.8)),
    "metal": ((0.5, 0.7), (0.0, 0.1), (0.35, 0.8)),
    "paper": ((0.08, 0.16), (0.0, 0.15), (0.75, 0.98)),
    "noise": ((0.0, 1.0), (0.0, 0.9), (0.05, 0.95)),
    "voronoi": ((0.0, 1.0), (0.1, 0.8), (0.1, 0.9)),
    "plain": ((0.0, 1.0), (0.0, 0.7), (0.05, 0.95)),
}


def procedural_texture(texture_id: int) -> dict:
    """The support-plane texture with this id: family, two colours and pattern parameters."""
    if texture_id < 0:
        raise ValueError(f"texture_id: must be >= 0, got {texture_id}")
    family = TEXTURE_FAMILIES[texture_id % len(TEXTURE_FAMILIES)]
    rng = np.random.default_rng([0x7E47, texture_id])
    h, s, v = _PALETTES[family]
    color_a = _hsv(rng, h, s, v)
    color_b = _hsv(rng, h, s, (v[0] * 0.5, v[1] * 0.8))
    return {
        "id": int(texture_id),
        "family": family,
        "color_a": color_a,
        "color_b": color_b,
        "pattern_scale": float(rng.uniform(2.0, 30.0)),
        "detail": float(rng.uniform(1.0, 8.0)),
        "distortion": float(rng.uniform(0.0, 4.0)),
        "roughness": float(rng.uniform(0.2, 0.9) if family != "metal" else rng.uniform(0.15, 0.45)),
        "metallic": 1.0 if family == "metal" else 0.0,
        "mortar": float(rng.uniform(0.005, 0.04)),
    }


def procedural_environment(env_id: int) -> dict:
    """The environment with this id: a physical sky or a studio-style gradient."""
    if env_id < 0:
        raise ValueError(f"env_id: must be >= 0, got {env_id}")
    family = ENVIRONMENT_FAMILIES[env_id % len(ENVIRONMENT_FAMILIES)]
    rng = np.random.default_rng([0xE4F1, env_id])
    env = {"id": int(env_id), "family": family, "rotation_deg": float(rng.uniform(0, 360))}
    if family == "sky":
        env.update(sun_elevation_deg=float(rng.uniform(5, 80)), sun_rotation_deg=float(rng.uniform(0, 360)),
                   air_density=float(rng.uniform(0.5, 2.0)), dust_density=float(rng.uniform(0.0, 4.0)),
                   ozone_density=float(rng.uniform(0.5, 2.0)))
    else:
        env.update(top_color=_hsv(rng, (0, 1), (0, 0.25), (0.6, 1.0)),
                   bottom_color=_hsv(rng, (0, 1), (0, 0.4), (0.05, 0.5)),
                   horizon=float(rng.uniform(-0.3, 0.3)), softness=float(rng.uniform(0.1, 0.8)),
                   # studio: bright softboxes as a few hot bands in the gradient
                   bands=int(rng.integers(1, 4)) if family == "studio" else 0,
                   band_strength=float(rng.uniform(2.0, 8.0)))
    return env
