"""Simulator on meshes: rasterised depth, contact sampling, masks, determinism, optics backends."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from datagen.tactile_sim import (
    MINI,
    Contact,
    SimConfig,
    TaximTableOptics,
    find_taxim_calibration,
    fracture_patches,
    sample_edge_contacts,
    shapes,
    simulate_from_penetration,
    simulate_press,
)
from datagen.tactile_sim.depth import penetration_from_mesh


def test_mesh_sphere_matches_analytic_cap() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.004)
    contact = Contact(point=np.array([0, 0, 0.004]), direction=np.array([0, 0, -1.0]), depth_mm=0.8)
    pen, _ = penetration_from_mesh(sphere, contact)
    truth = shapes.sphere_cap(4.0, 0.8)
    # Facets of the icosphere sit inside the true sphere by at most ~1e-3 mm at this resolution.
    assert np.abs(pen - truth).max() < 0.01


def test_slab_edge_gives_a_strip_contact(rng: np.random.Generator) -> None:
    slab, fractured = shapes.slab_mesh(thickness_m=0.004)
    patches = fracture_patches(slab, fractured)
    assert len(patches) == 4  # the four narrow sides, kept apart by the bend test
    contacts = sample_edge_contacts(slab, rng, fractured, per_edge=3)
    assert len(contacts) == 12
    for c in contacts:
        assert np.isclose(np.linalg.norm(c.direction), 1.0)
        assert 0.4 <= c.depth_mm <= 1.2
        assert abs(c.point[2]) <= 0.002 + 1e-9
    s = simulate_press(slab, contacts[0], rng)
    m = s.contact_mask
    assert m.dtype == bool and m.shape == MINI.shape
    # A 4 mm thick pane seen edge-on: a band ~4 mm (~63 px) wide, never the whole frame.
    area_px = m.sum()
    assert 0.05 * m.size < area_px < 0.45 * m.size
    assert s.height_mm.max() <= contacts[0].depth_mm + 1e-9
    assert s.rgb.dtype == np.uint8 and s.background.shape == (240, 320, 3)


def test_wedge_mesh_edge(rng: np.random.Generator) -> None:
    mesh = shapes.wedge_mesh(100.0)
    assert mesh.is_watertight
    c = Contact(point=np.zeros(3), direction=np.array([0, 0, -1.0]), rotation_rad=0.3, depth_mm=0.6)
    s = simulate_press(mesh, c, rng)
    assert s.contact_mask.any() and 0.4 < s.height_mm.max() <= 0.6


def test_determinism_with_seeded_rng() -> None:
    slab, fractured = shapes.slab_mesh()
    out = []
    for _ in range(2):
        rng = np.random.default_rng(99)
        contact = sample_edge_contacts(slab, rng, fractured, per_edge=1)[1]
        out.append(simulate_press(slab, contact, rng, SimConfig(markers=True)))
    assert np.array_equal(out[0].rgb, out[1].rgb)
    assert np.array_equal(out[0].background, out[1].background)
    other = simulate_press(slab, contact, np.random.default_rng(100), SimConfig(markers=True))
    assert not np.array_equal(other.rgb, out[0].rgb)


def test_variation_changes_the_sensor() -> None:
    pen = shapes.sphere_cap(4.0, 0.8)
    a = simulate_from_penetration(pen, np.random.default_rng(1))
    b = simulate_from_penetration(pen, np.random.default_rng(2))
    assert np.abs(a.background.astype(int) - b.background.astype(int)).mean() > 2
    assert not np.allclose(a.light_matrix, b.light_matrix)


def test_markers_move_with_indentation(rng: np.random.Generator) -> None:
    s = simulate_from_penetration(shapes.sphere_cap(4.0, 1.0), rng, SimConfig(markers=True, shear_mm=0.0))
    rest, moved = s.meta["markers_rest_mm"], s.meta["markers_mm"]
    shift = np.linalg.norm(moved - rest, axis=1)
    near = np.linalg.norm(rest, axis=1) < 3.0
    far = np.linalg.norm(rest, axis=1) > 8.0
    assert shift[near].max() > 0.05 and shift[far].max() < 0.02


def test_same_seed_same_frame() -> None:
    """A press is a pure function of its seed (the per-frame time is benchmarks/bench_tactile.py's job:
    tests assert behaviour, not wall-clock time)."""
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.004)
    contact = Contact(point=np.array([0, 0, 0.004]), direction=np.array([0, 0, -1.0]), depth_mm=0.8)
    a = simulate_press(sphere, contact, np.random.default_rng(3))
    b = simulate_press(sphere, contact, np.random.default_rng(3))
    c = simulate_press(sphere, contact, np.random.default_rng(4))
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.height_mm, b.height_mm)
    assert not np.array_equal(a.rgb, c.rgb)  # the noise and optics draws do depend on it


def test_bad_inputs(rng: np.random.Generator) -> None:
    slab, fractured = shapes.slab_mesh()
    with pytest.raises(ValueError, match="fractured_faces"):
        sample_edge_contacts(slab, rng, fractured[:3])
    with pytest.raises(ValueError, match="penetration_mm"):
        simulate_from_penetration(np.zeros((10, 10)), rng)
    far = Contact(point=np.array([1.0, 1.0, 1.0]), direction=np.array([0, 0, -1.0]))
    with pytest.raises(ValueError, match="field of view"):
        simulate_press(slab, far, rng)


@pytest.mark.skipif(find_taxim_calibration() is None, reason="taxim (optional, MIT) is not installed")
def test_taxim_table_backend(rng: np.random.Generator) -> None:
    optics = TaximTableOptics()
    flat = optics.render(np.zeros((240, 320, 2)))
    assert np.allclose(flat, optics.background())
    s = simulate_from_penetration(shapes.sphere_cap(4.0, 0.8), rng, optics=optics)
    diff = np.abs(s.rgb.astype(int) - s.background.astype(int)).sum(-1)
    assert diff[s.contact_mask].mean() > 5 * diff[~s.contact_mask].mean()
    assert s.light_matrix is None
