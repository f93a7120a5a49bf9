"""Parametric desktop transparent objects (dish, bowl, cup, beaker, bottle, ...).

Every object is a single closed solid in metres, z up, resting on z=0 and centred on the z axis.
Hollow vessels are revolved closed (r, z) profiles: the outer shape is offset inwards by the wall
thickness (Clipper offset, so the wall is a true normal offset even where the profile is nearly
horizontal, e.g. a bowl's bottom) and the resulting shell section -- outer wall, rim, inner wall
and bottom -- is revolved once. That gives one watertight shell with real wall thickness.

Sizes are drawn uniformly from per-kind ranges. Parameters whose name ends in ``_frac`` are
dimensionless shape fractions in (0, 1]; all others are lengths in metres.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import manifold3d
import numpy as np
import trimesh

from datagen.geometry.meshio import to_trimesh

# Curves are sampled with this many segments per quarter turn: smooth enough that adjacent
# facets meet at < 10 degrees (so shape labels see one smooth sheet) yet cheap to fracture.
_CURVE_SEGMENTS = 12
_CIRCULAR_SEGMENTS = 48

DEFAULT_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "dish": {
        "radius": (0.08, 0.13),
        "height": (0.015, 0.03),
        "wall": (0.003, 0.005),
        "base_frac": (0.5, 0.75),
    },
    "bowl": {
        "radius": (0.05, 0.09),
        "height": (0.04, 0.08),
        "wall": (0.0025, 0.004),
        "base_frac": (0.3, 0.5),
    },
    "cup": {
        "radius": (0.035, 0.045),
        "height": (0.08, 0.12),
        "wall": (0.002, 0.004),
        "base": (0.003, 0.006),
        "taper_frac": (0.75, 0.95),
    },
    "beaker": {
        "radius": (0.025, 0.045),
        "height": (0.06, 0.12),
        "wall": (0.0015, 0.003),
        "base": (0.002, 0.004),
        "flare": (0.001, 0.003),
    },
    "bottle": {
        "radius": (0.03, 0.045),
        "height": (0.15, 0.25),
        "wall": (0.002, 0.0035),
        "base": (0.003, 0.006),
        "neck_radius": (0.01, 0.016),
        "neck_frac": (0.15, 0.3),
        "shoulder_frac": (0.1, 0.2),
    },
    "test_tube": {
        # Narrower tubes exist, but their shards never pass the paper's 2 cm in-plane filter.
        "radius": (0.011, 0.016),
        "height": (0.1, 0.16),
        "wall": (0.0008, 0.0015),
    },
    "wine_glass": {
        "radius": (0.035, 0.045),
        "bowl_height": (0.07, 0.1),
        "wall": (0.0015, 0.0025),
        "stem_radius": (0.003, 0.005),
        "stem_height": (0.05, 0.08),
        "foot_radius": (0.03, 0.04),
        "foot_thickness": (0.003, 0.005),
    },
    "lid": {
        "radius": (0.04, 0.07),
        "thickness": (0.003, 0.005),
        "skirt_height": (0.005, 0.012),
        "knob_radius": (0.006, 0.012),
        "knob_height": (0.008, 0.015),
    },
    "pane": {
        "width": (0.06, 0.2),
        "depth": (0.06, 0.2),
        "thickness": (0.003, 0.006),
    },
}

OBJECT_KINDS: tuple[str, ...] = tuple(DEFAULT_RANGES)

# (thinner, larger): every value of `thinner` must be below every value of `larger`, otherwise
# some draw would give a wall thicker than the radius it hollows out.
_THINNER_THAN: dict[str, tuple[tuple[str, str], ...]] = {
    "dish": (("wall", "height"), ("wall", "radius")),
    "bowl": (("wall", "height"), ("wall", "radius")),
    "cup": (("wall", "radius"), ("base", "height")),
    "beaker": (("wall", "radius"), ("base", "height")),
    "bottle": (("wall", "neck_radius"), ("neck_radius", "radius"), ("base", "height")),
    "test_tube": (("wall", "radius"), ("radius", "height")),
    "wine_glass": (("wall", "radius"), ("stem_radius", "radius"), ("stem_radius", "foot_radius")),
    "lid": (("thickness", "radius"), ("knob_radius", "radius")),
    "pane": (("thickness", "width"), ("thickness", "depth")),
}


@dataclass
class ParametricObject:
    """An intact object: its closed mesh (metres) and the parameter values that built it."""

    kind: str
    mesh: trimesh.Trimesh
    params: dict[str, float] = field(default_factory=dict)


def _known() -> str:
    return ", ".join(OBJECT_KINDS)


def validate_ranges(ranges: Mapping[str, Mapping[str, Sequence[float]]]) -> None:
    """Check user ranges (partial overrides of DEFAULT_RANGES); raise a one-line ValueError.

    Cross-parameter checks (wall thinner than radius, ...) use the overrides merged onto the
    defaults, because that is what make_object will draw from.
    """
    for kind, params in ranges.items():
        if kind not in DEFAULT_RANGES:
            raise ValueError(f"objects: unknown kind {kind!r} (known: {_known()})")
        for name, bounds in params.items():
            where = f"objects.{kind}.{name}"
            if name not in DEFAULT_RANGES[kind]:
                known = ", ".join(DEFAULT_RANGES[kind])
                raise ValueError(f"{where}: unknown parameter (known: {known})")
            try:
                lo, hi = (float(v) for v in bounds)
            except (TypeError, ValueError):
                raise ValueError(f"{where}: expected [min, max], got {bounds!r}") from None
            if not (np.isfinite(lo) and np.isfinite(hi)):
                raise ValueError(f"{where}: bounds must be finite, got [{lo}, {hi}]")
            if lo > hi:
                raise ValueError(f"{where}: min {lo:g} > max {hi:g}")
            if lo <= 0.0:
                raise ValueError(f"{where}: sizes must be positive, got min {lo:g}")
            if name.endswith("_frac") and hi > 1.0:
                raise ValueError(f"{where}: fraction must be in (0, 1], got max {hi:g}")
        merged = _merged(kind, params)
        for thin, large in _THINNER_THAN[kind]:
            if merged[thin][1] >= merged[large][0]:
                raise ValueError(
                    f"objects.{kind}.{thin}: max {merged[thin][1]:g} >= min {large} "
                    f"{merged[large][0]:g} ({thin} must be smaller than {large})"
                )


def _merged(kind: str, overrides: Mapping[str, Sequence[float]] | None) -> dict[str, tuple[float, float]]:
    out = dict(DEFAULT_RANGES[kind])
    for name, bounds in (overrides or {}).items():
        lo, hi = (float(v) for v in bounds)
        out[name] = (lo, hi)
    return out


def make_object(
    kind: str,
    rng: np.random.Generator,
    ranges: Mapping[str, Mapping[str, Sequence[float]]] | None = None,
) -> ParametricObject:
    """Draw parameters for `kind` uniformly from its ranges and build the closed mesh.

    `ranges` maps kind -> param -> (min, max) and overrides DEFAULT_RANGES param by param;
    min == max fixes a value. Parameters are drawn in the declared order so a seed always
    gives the same object.
    """
    if kind not in DEFAULT_RANGES:
        raise ValueError(f"objects: unknown kind {kind!r} (known: {_known()})")
    overrides = (ranges or {}).get(kind, {})
    validate_ranges({kind: overrides})
    bounds = _merged(kind, overrides)
    params = {name: float(rng.uniform(lo, hi)) for name, (lo, hi) in bounds.items()}
    solid = _BUILDERS[kind](params)
    mesh = to_trimesh(solid)
    if not mesh.is_volume:
        raise RuntimeError(f"objects.{kind}: built mesh is not a closed volume (params {params})")
    return ParametricObject(kind=kind, mesh=mesh, params=params)


# --------------------------------------------------------------------------- profile helpers


def _quarter(n: int = _CURVE_SEGMENTS) -> np.ndarray:
    """Angles 0..pi/2 for sampling quarter-turn curves."""
    return np.linspace(0.0, np.pi / 2.0, n + 1)


def _region(right_path: np.ndarray) -> manifold3d.CrossSection:
    """Filled region under a profile, mirrored across the axis.

    `right_path` runs from the bottom point on the axis (r=0) outwards and up to the top of the
    profile. Mirroring makes the region symmetric so that a negative offset also keeps clear of
    the axis (offsetting a half-section would pull its r=0 edge off the axis).
    """
    path = np.asarray(right_path, dtype=np.float64)
    top = path[-1, 1]
    right = np.vstack([path, [[0.0, top]]])
    left = right[-2:0:-1] * np.array([-1.0, 1.0])
    poly = np.vstack([right[:-1], left])
    return manifold3d.CrossSection([poly])


def _half_plane_above(z: float, big: float = 10.0) -> manifold3d.CrossSection:
    return manifold3d.CrossSection([np.array([[-big, z], [big, z], [big, big], [-big, big]])])


def _right_half(big: float = 10.0) -> manifold3d.CrossSection:
    return manifold3d.CrossSection([np.array([[0.0, -big], [big, -big], [big, big], [0.0, big]])])


def _vessel(outer: np.ndarray, wall: float, base: float) -> manifold3d.Manifold:
    """Revolve a hollow vessel whose outer profile is `outer` (axis bottom -> rim).

    The cavity is the outer region (extended above the rim so it opens there) offset inwards by
    `wall`, then cut off below z=`base` so the bottom can be thicker than the wall.
    """
    outer = np.asarray(outer, dtype=np.float64)
    rim_r, rim_z = outer[-1]
    extended = np.vstack([outer, [[rim_r, rim_z + 4.0 * wall + 0.01]]])
    cavity = _region(extended).offset(-wall, manifold3d.JoinType.Miter) ^ _half_plane_above(base)
    section = (_region(outer) - cavity) ^ _right_half()
    return manifold3d.Manifold.revolve(section, _CIRCULAR_SEGMENTS)


def _revolve_polygon(poly: np.ndarray) -> manifold3d.Manifold:
    section = manifold3d.CrossSection([np.asarray(poly, dtype=np.float64)]) ^ _right_half()
    return manifold3d.Manifold.revolve(section, _CIRCULAR_SEGMENTS)


# --------------------------------------------------------------------------- builders


def _dish(p: dict[str, float]) -> manifold3d.Manifold:
    r, h = p["radius"], p["height"]
    rb = p["base_frac"] * r
    u = np.linspace(0.0, 1.0, _CURVE_SEGMENTS + 1)
    # Rim rises with zero slope at the flat base and steepens towards the edge, like a plate.
    rim = np.column_stack([rb + (r - rb) * u, h * (1.0 - np.cos(0.5 * np.pi * u))])
    outer = np.vstack([[[0.0, 0.0]], rim])
    return _vessel(outer, p["wall"], p["wall"])


def _bowl(p: dict[str, float]) -> manifold3d.Manifold:
    r, h = p["radius"], p["height"]
    rb = p["base_frac"] * r
    # Spherical zone through the base edge (rb, 0) and the rim (r, h): the circle's centre sits
    # on the axis at zc, so the wall is a true sphere (real bowls are close to one).
    zc = (r * r + h * h - rb * rb) / (2.0 * h)
    rho = float(np.hypot(rb, zc))
    a0, a1 = np.arctan2(-zc, rb), np.arctan2(h - zc, r)
    ang = np.linspace(a0, a1, _CURVE_SEGMENTS + 1)
    wall = np.column_stack([rho * np.cos(ang), zc + rho * np.sin(ang)])
    wall[0], wall[-1] = (rb, 0.0), (r, h)
    outer = np.vstack([[[0.0, 0.0]], wall])
    return _vessel(outer, p["wall"], p["wall"])


def _cup(p: dict[str, float]) -> manifold3d.Manifold:
    r, h = p["radius"], p["height"]
    outer = np.array([[0.0, 0.0], [p["taper_frac"] * r, 0.0], [r, h]])
    return _vessel(outer, p["wall"], max(p["base"], p["wall"]))


def _beaker(p: dict[str, float]) -> manifold3d.Manifold:
    r, h, f = p["radius"], p["height"], p["flare"]
    # Straight cylinder with a small outward flare at the rim (a pouring spout is not modelled).
    outer = np.array([[0.0, 0.0], [r, 0.0], [r, h - 3.0 * f], [r + f, h]])
    return _vessel(outer, p["wall"], max(p["base"], p["wall"]))


def _bottle(p: dict[str, float]) -> manifold3d.Manifold:
    r, h, rn = p["radius"], p["height"], p["neck_radius"]
    z_neck = h * (1.0 - p["neck_frac"])
    z_shoulder = max(z_neck - p["shoulder_frac"] * h, 2.0 * p["base"])
    u = np.linspace(0.0, 1.0, _CURVE_SEGMENTS + 1)
    # Cosine shoulder: tangent to both the body and the neck.
    shoulder = np.column_stack(
        [rn + (r - rn) * 0.5 * (1.0 + np.cos(np.pi * u)), z_shoulder + (z_neck - z_shoulder) * u]
    )
    outer = np.vstack([[[0.0, 0.0], [r, 0.0]], shoulder, [[rn, h]]])
    return _vessel(outer, p["wall"], max(p["base"], p["wall"]))


def _test_tube(p: dict[str, float]) -> manifold3d.Manifold:
    r, h = p["radius"], p["height"]
    th = _quarter()
    # Hemispherical bottom whose lowest point touches z=0.
    cap = np.column_stack([r * np.sin(th), r * (1.0 - np.cos(th))])
    outer = np.vstack([cap, [[r, h]]])
    return _vessel(outer, p["wall"], 0.0)


def _wine_glass(p: dict[str, float]) -> manifold3d.Manifold:
    r, hb, w = p["radius"], p["bowl_height"], p["wall"]
    rs, hs = p["stem_radius"], p["stem_height"]
    rf, tf = p["foot_radius"], p["foot_thickness"]
    z0 = 2.0 * tf + hs  # where the stem meets the bowl
    th = _quarter()
    bowl = np.column_stack([rs + (r - rs) * np.sin(th), z0 + hb * (1.0 - np.cos(th))])
    outer = np.vstack([[[0.0, 0.0], [rf, 0.0], [rf, tf], [rs, 2.0 * tf]], bowl])
    # Only the bowl is hollow: clip the cavity above the stem, leaving a solid bowl bottom.
    return _vessel(outer, w, z0 + 2.0 * w)


def _lid(p: dict[str, float]) -> manifold3d.Manifold:
    r, t, s = p["radius"], p["thickness"], p["skirt_height"]
    kr, kh = p["knob_radius"], p["knob_height"]
    # Flat disc with a downward skirt (the part resting on z=0) and a cylindrical knob on top.
    poly = np.array(
        [
            [0.0, s],
            [r - t, s],
            [r - t, 0.0],
            [r, 0.0],
            [r, s + t],
            [kr, s + t],
            [kr, s + t + kh],
            [0.0, s + t + kh],
        ]
    )
    return _revolve_polygon(poly)


def _pane(p: dict[str, float]) -> manifold3d.Manifold:
    w, d, t = p["width"], p["depth"], p["thickness"]
    return manifold3d.Manifold.cube([w, d, t], False).translate([-0.5 * w, -0.5 * d, 0.0])


_BUILDERS: dict[str, Callable[[dict[str, float]], manifold3d.Manifold]] = {
    "dish": _dish,
    "bowl": _bowl,
    "cup": _cup,
    "beaker": _beaker,
    "bottle": _bottle,
    "test_tube": _test_tube,
    "wine_glass": _wine_glass,
    "lid": _lid,
    "pane": _pane,
}
