"""Shape classes and primitive fits on constructed fragments with known geometry."""

from __future__ import annotations

import manifold3d
import numpy as np
import pytest
import trimesh

from datagen.geometry.labels import (
    classify_shape,
    fit_cylinder,
    fit_plane,
    fit_sphere,
    obb_extents,
    planar_area_fraction,
)
from datagen.geometry.meshio import to_trimesh


def _revolved_piece(section: np.ndarray, degrees: float) -> tuple[trimesh.Trimesh, np.ndarray]:
    """Part of a revolved solid; the two end caps of the partial turn count as 'fractured'."""
    solid = manifold3d.Manifold.revolve(manifold3d.CrossSection([section]), 96, degrees)
    mesh = to_trimesh(solid)
    # End caps lie in the planes y=0 (start) and at angle `degrees` (end).
    n = mesh.face_normals
    end = np.array([-np.sin(np.radians(degrees)), np.cos(np.radians(degrees)), 0.0])
    start = np.array([0.0, -1.0, 0.0])
    cut = (n @ start > 0.999) | (n @ end > 0.999)
    return mesh, ~cut


def test_flat_pane_shard_is_planar() -> None:
    mesh = trimesh.creation.box(extents=(0.05, 0.04, 0.004))
    intact = np.abs(mesh.face_normals[:, 2]) > 0.99  # sides are the breaks
    assert planar_area_fraction(mesh, 0.001) == pytest.approx(0.004 / (0.004 + 0.18 * 0.004))
    assert classify_shape(mesh, intact) == "planar"
    assert classify_shape(mesh, intact, area_basis="total") == "planar"


def test_cup_wall_shard_is_curved() -> None:
    # Cylindrical shell, R = 40 mm, 3 mm wall, 60 degrees: sagitta 5 mm, far from planar.
    section = np.array([[0.037, 0.0], [0.040, 0.0], [0.040, 0.04], [0.037, 0.04]])
    mesh, intact = _revolved_piece(section, 60.0)
    # Top and bottom rims are breaks too.
    intact &= np.abs(mesh.face_normals[:, 2]) < 0.5
    assert classify_shape(mesh, intact) == "curved"


def test_bowl_shard_is_curved() -> None:
    ang = np.linspace(-1.2, -0.4, 20)
    outer = np.column_stack([0.06 * np.cos(ang), 0.06 * np.sin(ang)])
    inner = np.column_stack([0.057 * np.cos(ang[::-1]), 0.057 * np.sin(ang[::-1])])
    mesh, intact = _revolved_piece(np.vstack([outer, inner]), 50.0)
    angles = np.abs(mesh.face_normals @ np.array([0.0, 0.0, 1.0]))
    centroids = mesh.triangles_center
    radial = np.linalg.norm(centroids, axis=1)
    on_sphere = (np.abs(radial - 0.06) < 5e-4) | (np.abs(radial - 0.057) < 5e-4)
    intact &= on_sphere
    assert angles.size and intact.sum() > 10
    assert classify_shape(mesh, intact) == "curved"


def test_wall_plus_bottom_shard_is_irregular() -> None:
    # L-shaped section: cup bottom (flat) joined to the cup wall (cylinder).
    section = np.array([[0.01, 0.0], [0.040, 0.0], [0.040, 0.04], [0.037, 0.04], [0.037, 0.003], [0.01, 0.003]])
    mesh, intact = _revolved_piece(section, 60.0)
    radial = np.linalg.norm(mesh.triangles_center[:, :2], axis=1)
    intact &= radial > 0.0105  # inner edge of the ring is a break as well
    assert classify_shape(mesh, intact) == "irregular"


def test_no_intact_faces_is_irregular_and_bad_mask_rejected() -> None:
    mesh = trimesh.creation.box(extents=(0.05, 0.04, 0.01))
    assert classify_shape(mesh, np.zeros(len(mesh.faces), bool), area_basis="total") == "irregular"
    with pytest.raises(ValueError, match="intact_faces"):
        classify_shape(mesh, np.ones(3, bool))


def test_primitive_fits_recover_parameters() -> None:
    rng = np.random.default_rng(0)
    t = rng.uniform(0, 1.0, 300)
    z = rng.uniform(0, 0.05, 300)
    pts = np.column_stack([0.03 * np.cos(t), 0.03 * np.sin(t), z]) + [0.1, 0.2, 0.0]
    normals = np.column_stack([np.cos(t), np.sin(t), np.zeros_like(t)])
    c, axis, r, rmse = fit_cylinder(pts, normals)
    assert r == pytest.approx(0.03, rel=1e-6)
    assert abs(axis[2]) == pytest.approx(1.0, abs=1e-6)
    assert rmse < 1e-9

    u = rng.normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    centre, radius, srmse = fit_sphere(0.05 * u + [0.0, 0.0, 0.1])
    np.testing.assert_allclose(centre, [0, 0, 0.1], atol=1e-9)
    assert radius == pytest.approx(0.05) and srmse < 1e-9

    _, n, prmse = fit_plane(np.column_stack([rng.random(50), rng.random(50), np.full(50, 0.2)]))
    assert abs(n[2]) == pytest.approx(1.0) and prmse < 1e-12


def test_obb_extents_sorted() -> None:
    mesh = trimesh.creation.box(extents=(0.05, 0.003, 0.03))
    mesh.apply_transform(trimesh.transformations.random_rotation_matrix(np.random.default_rng(2).random(3)))
    np.testing.assert_allclose(obb_extents(mesh), [0.003, 0.03, 0.05], atol=1e-9)


def test_cylinder_fit_with_analytic_jacobian_matches_finite_differences() -> None:
    """fit_cylinder's Jacobian is analytic; the same model fitted with scipy's finite
    differences must land on the same cylinder (a wrong derivative would stop elsewhere)."""
    from scipy.optimize import least_squares

    rng = np.random.default_rng(7)
    theta, z = rng.uniform(0.0, 1.2, 300), rng.uniform(0.0, 0.05, 300)
    axis_true = np.array([0.1, 0.2, 1.0]) / np.linalg.norm([0.1, 0.2, 1.0])
    e1 = np.cross(axis_true, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis_true, e1)
    radial = np.cos(theta)[:, None] * e1 + np.sin(theta)[:, None] * e2
    pts = 0.035 * radial + z[:, None] * axis_true + rng.normal(0.0, 2e-4, (300, 3))
    centre, axis, radius, rmse = fit_cylinder(pts, radial)

    def resid(x: np.ndarray) -> np.ndarray:  # point on axis (3), axis angles (2), radius
        a = np.array([np.sin(x[3]) * np.cos(x[4]), np.sin(x[3]) * np.sin(x[4]), np.cos(x[3])])
        d = pts - x[:3]
        return np.linalg.norm(d - np.outer(d @ a, a), axis=1) - x[5]

    x0 = np.r_[centre, np.arccos(abs(axis[2])), np.arctan2(axis[1] * np.sign(axis[2]), axis[0] * np.sign(axis[2])),
               radius + 1e-3]
    ref = least_squares(resid, x0, method="lm")
    assert rmse == pytest.approx(float(np.sqrt(np.mean(ref.fun**2))), rel=1e-6)
    assert radius == pytest.approx(abs(ref.x[5]), rel=1e-5)
    assert radius == pytest.approx(0.035, rel=0.02)


def test_batched_obb_search_gives_trimesh_extents() -> None:
    """obb_extents batches trimesh's oriented-bounds search; it must pick the same box."""
    from datagen.geometry.labels import _obb_extents_batched

    rng = np.random.default_rng(3)
    meshes = [trimesh.creation.box(extents=(0.05, 0.03, 0.004)), trimesh.creation.icosphere(2, 0.03)]
    for _ in range(6):
        hull = trimesh.convex.convex_hull(rng.normal(size=(40, 3)) * [0.06, 0.03, 0.005])
        meshes.append(trimesh.Trimesh(hull.vertices, hull.faces))
    for m in meshes:
        mine = _obb_extents_batched(trimesh.Trimesh(m.vertices.copy(), m.faces.copy(), process=False))
        _, ref = trimesh.bounds.oriented_bounds(trimesh.Trimesh(m.vertices.copy(), m.faces.copy(), process=False))
        assert mine is not None
        np.testing.assert_array_equal(mine, np.sort(ref))
