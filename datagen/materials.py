"""Sampling of the five material classes' parameters (pure Python; the Blender side builds nodes)."""
from __future__ import annotations

import colorsys
from collections.abc import Mapping
from typing import Any

import numpy as np

from core.materials import MATERIALS
from datagen.ranges import uniform


def _tint(rng: np.random.Generator, strength: float, hue: float | None = None) -> list[float]:
    """A pale colour: white moved towards a random hue by ``strength``."""
    h = rng.uniform(0, 1) if hue is None else hue
    r, g, b = colorsys.hsv_to_rgb(h, 1.0, 1.0)
    return [float(1 - strength * (1 - c)) for c in (r, g, b)]


def sample_material(name: str, params: Mapping[str, Any], rng: np.random.Generator) -> dict:
    """Draw one material of class ``name`` from its config ranges.

    The returned dict holds only plain numbers and lists, so it goes into image metadata as is.
    """
    if name not in MATERIALS:
        raise ValueError(f"material: unknown class {name!r} (known: {', '.join(MATERIALS)})")
    m: dict[str, Any] = {"class": name, "ior": uniform(rng, params["ior"]),
                         "roughness": uniform(rng, params["roughness"]),
                         "absorption_density": uniform(rng, params["absorption_density"])}
    if name == "glass":
        frosted = bool(rng.uniform() < float(params.get("frosted_probability", 0.0)))
        m.update(frosted=frosted, color=[1.0, 1.0, 1.0],
                 # faint green of soda-lime glass, seen through thick edges
                 absorption_color=_tint(rng, 0.15, hue=float(rng.uniform(0.25, 0.45))),
                 noise_scale=float(rng.uniform(40, 200)), noise_strength=float(rng.uniform(0.1, 0.4)))
        if frosted:
            m["roughness"] = uniform(rng, params["frosted_roughness"])
    elif name in ("colorless_crystal", "colored_crystal"):
        colored = name == "colored_crystal"
        absorption = (_tint(rng, uniform(rng, params["saturation"])) if colored
                      else _tint(rng, 0.03))
        m.update(dispersion=uniform(rng, params["dispersion"]), color=[1.0, 1.0, 1.0],
                 absorption_color=absorption)
    elif name == "acrylic":
        tint = _tint(rng, uniform(rng, params["tint_strength"]))
        m.update(color=tint, absorption_color=tint)
    elif name == "plastic":
        tint = _tint(rng, uniform(rng, params["tint_strength"]))
        m.update(color=tint, absorption_color=tint, haze=uniform(rng, params["haze"]))
    return m
