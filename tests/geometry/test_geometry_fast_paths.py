"""The fracture speed-ups (issue 17, target 2) against the slower computations they stand for.

Each shortcut must give what the plain computation gives: the qhull hull arrays are trimesh's
hull, the pruned box search picks the box the full search picks, deferring sphere fits leaves
every class as it was, and a jagged cutter trimmed to the band window cuts the same solid.
"""

from __future__ import annotations

from functools import cache

import manifold3d
import numpy as np
import pytest
import trimesh

from datagen.geometry import labels
from datagen.geometry.cutters import halfspace, make_bisector
from datagen.geometry.fracture import FractureConfig, fracture_object
from datagen.geometry.objects import make_object


@cache
def _fragment_meshes() -> list[tuple[trimesh.Trimesh, np.ndarray]]:
    """Local meshes and intact-face masks of jagged fragments of two curved kinds and a pane."""
    out = []
    for kind in ("cup", "bowl", "pane"):
        cfg = FractureConfig(seed_count=(6, 6), jagged_amplitude=0.0008, min_dimension=0.0, min_thickness=0.0)
        res = fracture_object(make_object(kind, np.random.default_rng(1)), cfg, np.random.default_rng(5))
        out.extend((f.mesh, ~f.fractured_faces) for f in res.fragments)
    return out


def _fresh(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    return trimesh.Trimesh(np.array(mesh.vertices), np.array(mesh.faces), process=False)


def _point_clouds() -> list[np.ndarray]:
    rng = np.random.default_rng(11)
    clouds = [rng.normal(size=(60, 3)) * [0.06, 0.03, 0.005] for _ in range(4)]
    return clouds + [np.asarray(m.vertices) for m, _ in _fragment_meshes()]


def test_hull_arrays_are_trimeshs_hull() -> None:
    for pts in _point_clouds():
        mine = labels._hull_arrays(np.asarray(pts, dtype=np.float64))
        assert mine is not None
        vertices, adj, edge, normals, area = mine
        ref = trimesh.convex.convex_hull(pts)
        np.testing.assert_array_equal(vertices, ref.vertices)
        np.testing.assert_array_equal(normals, ref.face_normals)
        np.testing.assert_array_equal(area, ref.area_faces)
        assert dict(zip(map(tuple, adj), map(tuple, edge), strict=True)) == dict(
            zip(map(tuple, ref.face_adjacency), map(tuple, ref.face_adjacency_edges), strict=True))


def test_pruned_box_search_picks_the_full_searchs_box(monkeypatch: pytest.MonkeyPatch) -> None:
    meshes = [trimesh.convex.convex_hull(p) for p in _point_clouds()]
    pruned = [labels.obb_extents(_fresh(m)) for m in meshes]
    monkeypatch.setattr(labels, "_OBB_FIRST", 10**9)  # every direction in the first batch: no pruning
    full = [labels.obb_extents(_fresh(m)) for m in meshes]
    for a, b in zip(pruned, full, strict=True):
        np.testing.assert_array_equal(a, b)


def test_deferred_sphere_fits_leave_every_class(monkeypatch: pytest.MonkeyPatch) -> None:
    frags = _fragment_meshes()
    deferred = [labels.classify_shape(_fresh(m), intact) for m, intact in frags]
    plain = labels._fit_sheet

    def always_fit(surf: object, faces: np.ndarray, curved_rmse: float, defer_sphere: bool) -> object:
        return plain(surf, faces, curved_rmse, defer_sphere=False)

    monkeypatch.setattr(labels, "_fit_sheet", always_fit)
    assert [labels.classify_shape(_fresh(m), intact) for m, intact in frags] == deferred
    assert {"curved", "irregular"} <= set(deferred)


def test_windowed_jagged_cutter_cuts_like_the_full_one() -> None:
    # A tilted slab: its footprint on the wall's plane is far wider than where it meets the sheet.
    cell = manifold3d.Manifold.cube([0.12, 0.1, 0.01], True).rotate([0.0, 50.0, 20.0])
    mesh = cell.to_mesh64()
    verts, tris = mesh.vert_properties[:, :3], mesh.tri_verts
    for seed in range(3):
        wall = make_bisector(np.array([-0.01, 0.0, -0.004]), np.array([0.012, 0.003, 0.02]), 0.0008, 0.003, 0.12,
                             np.random.default_rng(seed))
        full, windowed = halfspace(wall, verts, 0.0), halfspace(wall, verts, 0.0, tris)
        assert windowed.num_tri() < full.num_tri()
        a, b = cell ^ full, cell ^ windowed
        assert b.volume() == pytest.approx(a.volume(), rel=1e-12)
        assert b.num_tri() == a.num_tri()
        assert b.surface_area() == pytest.approx(a.surface_area(), rel=1e-12)
        np.testing.assert_allclose(b.bounding_box(), a.bounding_box(), rtol=0.0, atol=1e-15)
