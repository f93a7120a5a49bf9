"""Parametric objects: closed, metre-scale, resting on z=0, validated ranges, deterministic."""

from __future__ import annotations

import numpy as np
import pytest

from datagen.geometry.objects import DEFAULT_RANGES, OBJECT_KINDS, make_object, validate_ranges

REQUIRED = {"dish", "bowl", "cup", "beaker", "bottle", "test_tube", "wine_glass", "lid", "pane"}


def test_required_kinds_present() -> None:
    assert set(OBJECT_KINDS) >= REQUIRED
    assert set(DEFAULT_RANGES) == set(OBJECT_KINDS)


@pytest.mark.parametrize("kind", OBJECT_KINDS)
@pytest.mark.parametrize("seed", [0, 7])
def test_every_kind_is_a_closed_metre_scale_solid(kind: str, seed: int) -> None:
    obj = make_object(kind, np.random.default_rng(seed))
    mesh = obj.mesh
    assert obj.kind == kind
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.is_volume
    assert mesh.volume > 0.0  # positive volume = outward normals
    lo, hi = mesh.bounds
    assert abs(lo[2]) < 1e-9, "base must rest on z=0"
    np.testing.assert_allclose(lo[:2], -hi[:2], atol=1e-9)  # centred on the z axis
    extent = hi - lo
    assert extent.min() >= 0.003 and extent.max() <= 0.5, extent
    assert len(mesh.faces) < 8000
    assert len(mesh.split(only_watertight=False)) == 1
    assert set(obj.params) == set(DEFAULT_RANGES[kind])


@pytest.mark.parametrize("kind", OBJECT_KINDS)
def test_params_drawn_within_ranges(kind: str) -> None:
    obj = make_object(kind, np.random.default_rng(3))
    for name, (lo, hi) in DEFAULT_RANGES[kind].items():
        assert lo <= obj.params[name] <= hi


def test_cup_has_real_wall_thickness() -> None:
    # Straight cylinder (taper 1): volume = outer cylinder minus cavity, for a 48-gon.
    fixed = {"radius": (0.04, 0.04), "height": (0.1, 0.1), "wall": (0.003, 0.003),
             "base": (0.005, 0.005), "taper_frac": (1.0, 1.0)}
    obj = make_object("cup", np.random.default_rng(0), {"cup": fixed})
    polygon = 48 / (2 * np.pi) * np.sin(2 * np.pi / 48)  # area ratio of inscribed 48-gon
    expected = np.pi * polygon * (0.04**2 * 0.1 - 0.037**2 * 0.095)
    assert obj.mesh.volume == pytest.approx(expected, rel=1e-3)
    assert obj.params["height"] == 0.1


def test_overrides_and_fixed_values() -> None:
    obj = make_object("cup", np.random.default_rng(1), {"cup": {"height": [0.09, 0.09]}})
    assert obj.params["height"] == 0.09
    assert obj.mesh.bounds[1, 2] == pytest.approx(0.09)


def test_same_seed_same_object_different_seed_different() -> None:
    a = make_object("bottle", np.random.default_rng(5))
    b = make_object("bottle", np.random.default_rng(5))
    c = make_object("bottle", np.random.default_rng(6))
    assert a.params == b.params
    np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)
    assert a.params != c.params


@pytest.mark.parametrize(
    ("ranges", "message"),
    [
        ({"cup": {"height": (0.12, 0.08)}}, "objects.cup.height: min 0.12 > max 0.08"),
        ({"teapot": {}}, "objects: unknown kind 'teapot' (known: dish,"),
        ({"cup": {"spout": (0.01, 0.02)}}, "objects.cup.spout: unknown parameter"),
        ({"cup": {"wall": (0.0, 0.002)}}, "objects.cup.wall: sizes must be positive"),
        ({"cup": {"wall": (0.002, 0.05)}}, "objects.cup.wall: max 0.05 >= min radius"),
        ({"bottle": {"wall": (0.002, 0.012)}}, "objects.bottle.wall: max 0.012 >= min neck_radius"),
        ({"bowl": {"base_frac": (0.5, 1.5)}}, "objects.bowl.base_frac: fraction must be in (0, 1]"),
        ({"pane": {"width": (0.1,)}}, "objects.pane.width: expected [min, max]"),
    ],
)
def test_validate_ranges_errors(ranges: dict, message: str) -> None:
    with pytest.raises(ValueError) as err:
        validate_ranges(ranges)
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(message), text


def test_validate_accepts_defaults_and_make_object_rejects_bad_kind() -> None:
    validate_ranges(DEFAULT_RANGES)
    with pytest.raises(ValueError, match="unknown kind"):
        make_object("teapot", np.random.default_rng(0))
