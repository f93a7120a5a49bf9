"""Voronoi fracture: exact tiling, watertight pieces, correct frames, labels, modes, filter."""

from __future__ import annotations

from functools import cache

import manifold3d
import numpy as np
import pytest
import trimesh

from datagen.geometry.fracture import FractureConfig, FractureResult, fracture_object
from datagen.geometry.labels import fit_plane, smooth_sheets
from datagen.geometry.meshio import to_manifold
from datagen.geometry.objects import OBJECT_KINDS, ParametricObject, make_object

NO_FILTER = {"min_dimension": 0.0, "min_thickness": 0.0}


@cache
def _obj(kind: str, seed: int = 1) -> ParametricObject:
    return make_object(kind, np.random.default_rng(seed))


@cache
def _frac(kind: str, amplitude: float, seed: int = 2, margin: float = 0.0, count: int = 8) -> FractureResult:
    cfg = FractureConfig(seed_count=(count, count), jagged_amplitude=amplitude, margin=margin, **NO_FILTER)
    return fracture_object(_obj(kind), cfg, np.random.default_rng(seed))


def _in_parent(frag) -> trimesh.Trimesh:
    mesh = frag.mesh.copy()
    mesh.apply_transform(frag.to_parent)
    return mesh


def _union_volume(meshes: list[trimesh.Trimesh]) -> float:
    solids = [to_manifold(m) for m in meshes]
    return manifold3d.Manifold.batch_boolean(solids, manifold3d.OpType.Add).volume()


@pytest.mark.parametrize("kind", OBJECT_KINDS)
def test_planar_fracture_tiles_every_kind(kind: str) -> None:
    res = _frac(kind, 0.0)
    obj = _obj(kind)
    assert res.mode == "complete" and res.seed_count == 8 and len(res.fragments) >= 2
    total = sum(f.volume for f in res.fragments)
    assert total == pytest.approx(obj.mesh.volume, rel=1e-6)
    for f in res.fragments:
        assert f.mesh.is_watertight and f.mesh.is_winding_consistent and f.mesh.is_volume
        assert f.volume > 0 and f.fractured_faces.shape == (len(f.mesh.faces),)
        assert f.fractured_faces.dtype == bool and f.fractured_faces.any() and not f.fractured_faces.all()
        assert f.shape_class in ("planar", "curved", "irregular") and not f.is_body


@pytest.mark.parametrize("kind", ["cup", "dish", "pane", "wine_glass"])
def test_jagged_fracture_tiles_exactly(kind: str) -> None:
    res = _frac(kind, 0.0015)
    assert sum(f.volume for f in res.fragments) == pytest.approx(_obj(kind).mesh.volume, rel=1e-6)
    assert all(f.mesh.is_volume for f in res.fragments)


@pytest.mark.slow
@pytest.mark.parametrize("kind", OBJECT_KINDS)
def test_jagged_fracture_every_kind(kind: str) -> None:
    res = _frac(kind, 0.001)
    assert sum(f.volume for f in res.fragments) == pytest.approx(_obj(kind).mesh.volume, rel=1e-6)
    assert all(f.mesh.is_volume for f in res.fragments)


@pytest.mark.parametrize("amplitude", [0.0, 0.0015])
def test_to_parent_puts_pieces_back(amplitude: float) -> None:
    res = _frac("cup", amplitude)
    obj = _obj("cup").mesh
    placed = []
    for f in res.fragments:
        rot = f.to_parent[:3, :3]
        np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-9)
        assert np.linalg.det(rot) == pytest.approx(1.0)
        np.testing.assert_allclose(f.mesh.center_mass, 0.0, atol=1e-9)  # local frame at centroid
        mesh = _in_parent(f)
        placed.append(mesh)
        # Intact faces lie on the original surface; every vertex is on or inside the object.
        pts = mesh.triangles_center[~f.fractured_faces][:100]
        _, dist, _ = trimesh.proximity.closest_point(obj, pts)
        assert dist.max() < 1e-6
        inside = trimesh.proximity.signed_distance(obj, mesh.vertices[:: max(1, len(mesh.vertices) // 100)])
        assert inside.min() > -1e-6
    # Union of the placed pieces is the object, with no overlaps (union = sum of parts).
    union = _union_volume(placed)
    assert union == pytest.approx(obj.volume, rel=1e-6)
    assert union == pytest.approx(sum(f.volume for f in res.fragments), rel=1e-6)


def test_jagged_cut_faces_are_not_planar_and_planar_ones_are() -> None:
    planar = _frac("pane", 0.0)
    for f in planar.fragments:
        # Faces meeting at any visible angle start a new sheet: each sheet is one exact plane.
        sheets = smooth_sheets(f.mesh, f.fractured_faces, max_angle_deg=0.01)
        assert len(sheets) <= 8
        for sheet in sheets:
            _, _, rmse = fit_plane(f.mesh.triangles[sheet].reshape(-1, 3))
            assert rmse < 1e-9
    amplitude = 0.0015
    jagged = _frac("pane", amplitude)
    for f in jagged.fragments:
        normals = np.round(f.mesh.face_normals[f.fractured_faces], 3)
        assert len(np.unique(normals, axis=0)) > 50  # a refined, bent surface, not a few planes
    # The cut surface between two pieces bulges away from its best plane by about the amplitude.
    f = max(jagged.fragments, key=lambda g: g.mesh.area_faces[g.fractured_faces].sum())
    biggest = smooth_sheets(f.mesh, f.fractured_faces, max_angle_deg=35.0)[0]
    pts = f.mesh.triangles[biggest].reshape(-1, 3)
    c, n, _ = fit_plane(pts)
    assert np.abs((pts - c) @ n).max() > 0.3 * amplitude


@pytest.mark.parametrize("kind", ["pane", "cup"])
def test_neighbours_share_identical_jagged_surface(kind: str) -> None:
    # Every cut face has a neighbouring piece lying exactly against it (same displaced sheet).
    res = _frac(kind, 0.0015)
    placed = [_in_parent(f) for f in res.fragments]
    for i, f in enumerate(res.fragments):
        others = trimesh.util.concatenate([m for j, m in enumerate(placed) if j != i])
        centres = placed[i].triangles_center[f.fractured_faces]
        centres = centres[:: max(1, len(centres) // 150)]
        _, dist, _ = trimesh.proximity.closest_point(others, centres)
        assert dist.max() < 1e-8


def test_margin_leaves_a_gap() -> None:
    res = _frac("pane", 0.0, margin=0.002)
    obj = _obj("pane").mesh
    total = sum(f.volume for f in res.fragments)
    assert total < obj.volume * 0.999
    placed = [_in_parent(f) for f in res.fragments]
    assert _union_volume(placed) == pytest.approx(total, rel=1e-6)  # no overlaps
    # Every piece keeps at least ~margin/2 from the other pieces' cut faces.
    a, b = placed[0], placed[1:]
    others = trimesh.util.concatenate(b)
    _, dist, _ = trimesh.proximity.closest_point(others, a.vertices)
    assert dist.min() > 0.0019


def test_box_cut_in_two_has_exact_labels() -> None:
    box = trimesh.creation.box(extents=(0.1, 0.06, 0.01))
    obj = ParametricObject(kind="pane", mesh=box, params={})
    cfg = FractureConfig(seed_count=(2, 2), seed_noise=0.0, jagged_amplitude=0.0, **NO_FILTER)
    res = fracture_object(obj, cfg, np.random.default_rng(0))
    assert len(res.fragments) == 2
    cut = [f.mesh.area_faces[f.fractured_faces].sum() for f in res.fragments]
    intact = [f.mesh.area_faces[~f.fractured_faces].sum() for f in res.fragments]
    assert cut[0] == pytest.approx(cut[1], rel=1e-9)
    assert sum(intact) == pytest.approx(box.area, rel=1e-9)
    # The cut faces are one planar polygon equal to the box's section by that plane.
    first = _in_parent(res.fragments[0])
    pts = first.triangles[res.fragments[0].fractured_faces].reshape(-1, 3)
    c, n, rmse = fit_plane(pts)
    assert rmse < 1e-12
    # Rotate the cut normal onto +z and slice the box there (manifold3d slices along z).
    align = trimesh.geometry.align_vectors(n, [0.0, 0.0, 1.0])
    rotated = box.copy().apply_transform(align)
    height = float((align[:3, :3] @ c)[2])
    assert to_manifold(rotated).slice(height).area() == pytest.approx(cut[0], rel=1e-6)
    # Intact faces of each piece lie on the box's faces (axis-aligned normals).
    for f in res.fragments:
        normals = _in_parent(f).face_normals[~f.fractured_faces]
        assert np.allclose(np.abs(normals).max(axis=1), 1.0)


def test_partial_mode_keeps_body_and_detaches_one_or_two() -> None:
    for kind, seed in [("cup", 0), ("pane", 1), ("bowl", 2), ("bottle", 3)]:
        obj = _obj(kind)
        cfg = FractureConfig(mode="partial", jagged_amplitude=0.001, **NO_FILTER)
        res = fracture_object(obj, cfg, np.random.default_rng(seed))
        bodies = [f for f in res.fragments if f.is_body]
        detached = [f for f in res.fragments if not f.is_body]
        assert res.mode == "partial" and len(bodies) == 1 and bodies[0].index == 0
        assert 1 <= len(detached) <= 2, (kind, len(detached))
        assert all(bodies[0].volume > f.volume for f in detached)
        assert sum(f.volume for f in res.fragments) == pytest.approx(obj.mesh.volume, rel=1e-6)
        assert all(f.mesh.is_volume for f in res.fragments)


def test_filter_drops_small_pieces_with_reason() -> None:
    cfg = FractureConfig(seed_count=(14, 14), jagged_amplitude=0.0, min_dimension=0.03)
    res = fracture_object(_obj("cup"), cfg, np.random.default_rng(4))
    assert res.dropped, "expected some pieces under 3 cm"
    kept = {f.index for f in res.fragments}
    for index, reason in res.dropped:
        assert index not in kept
        assert "min_dimension" in reason or "min_thickness" in reason
    for f in res.fragments:
        assert f.extents[1] >= 0.03 and f.extents[0] >= cfg.min_thickness
    thin = FractureConfig(seed_count=(6, 6), jagged_amplitude=0.0, min_dimension=0.0, min_thickness=0.05)
    res = fracture_object(_obj("pane"), thin, np.random.default_rng(4))
    assert not res.fragments and all("min_thickness" in r for _, r in res.dropped)


def test_recursion_adds_pieces_and_still_tiles() -> None:
    base = FractureConfig(seed_count=(4, 4), jagged_amplitude=0.0, **NO_FILTER)
    rec = FractureConfig(seed_count=(4, 4), jagged_amplitude=0.0, recursion=1, recursion_fraction=0.5, **NO_FILTER)
    a = fracture_object(_obj("dish"), base, np.random.default_rng(3))
    b = fracture_object(_obj("dish"), rec, np.random.default_rng(3))
    assert len(b.fragments) > len(a.fragments)
    assert sum(f.volume for f in b.fragments) == pytest.approx(_obj("dish").mesh.volume, rel=1e-6)


def test_determinism() -> None:
    cfg = FractureConfig(seed_count=(5, 9), jagged_amplitude=0.001)
    a = fracture_object(_obj("beaker"), cfg, np.random.default_rng(11))
    b = fracture_object(_obj("beaker"), cfg, np.random.default_rng(11))
    c = fracture_object(_obj("beaker"), cfg, np.random.default_rng(12))
    assert [f.index for f in a.fragments] == [f.index for f in b.fragments]
    assert a.dropped == b.dropped and a.seed_count == b.seed_count
    for fa, fb in zip(a.fragments, b.fragments, strict=True):
        np.testing.assert_array_equal(fa.mesh.vertices, fb.mesh.vertices)
        np.testing.assert_array_equal(fa.mesh.faces, fb.mesh.faces)
        np.testing.assert_array_equal(fa.to_parent, fb.to_parent)
        np.testing.assert_array_equal(fa.fractured_faces, fb.fractured_faces)
        assert fa.shape_class == fb.shape_class
    vols_a = sorted(f.volume for f in a.fragments)
    vols_c = sorted(f.volume for f in c.fragments)
    assert len(vols_a) != len(vols_c) or not np.allclose(vols_a, vols_c)


def test_shape_classes_on_real_fragments() -> None:
    assert {f.shape_class for f in _frac("pane", 0.0).fragments} == {"planar"}
    cup = _frac("cup", 0.0).fragments
    assert "curved" in {f.shape_class for f in cup}


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("seed_count", (12, 6), "fracture.seed_count: min 12 > max 6"),
        ("seed_count", (1, 6), "fracture.seed_count: min 1 < 2"),
        ("mode", "shatter", "fracture.mode: expected one of"),
        ("margin", -0.001, "fracture.margin: must be a finite number >= 0"),
        ("jagged_resolution", 0.0, "fracture.jagged_resolution: must be > 0"),
        ("recursion", -1, "fracture.recursion: must be an integer >= 0"),
        ("recursion_fraction", 1.5, "fracture.recursion_fraction: must be in (0, 1]"),
        ("partial_pieces", (3, 2), "fracture.partial_pieces: min 3 > max 2"),
    ],
)
def test_config_validation(field: str, value: object, message: str) -> None:
    cfg = FractureConfig(**{field: value})
    with pytest.raises(ValueError) as err:
        cfg.validate()
    assert str(err.value).startswith(message) and "\n" not in str(err.value)
    with pytest.raises(ValueError):
        fracture_object(_obj("pane"), cfg, np.random.default_rng(0))
