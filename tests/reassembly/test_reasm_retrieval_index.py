"""The in-memory retrieval index answers exactly as the SQL path, and follows writes to the database."""
from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest

from reassembly.database import TEMPLATE_POINTS, FragmentDB, FragmentDBError, FragmentRecord
from reassembly.descriptors import contour_descriptor
from reassembly.geometry import apply_transform, chamfer, make_transform, mask_to_contour, rasterize, resample_polyline
from reassembly.icp import icp_2d
from reassembly.retrieval import RetrievalConfig, RetrievalResult, Retriever
from reassembly.retrieval_index import (
    IndexedSweep,
    RetrievalIndex,
    batch_rasterize,
    chamfer_dense,
    icp_refine,
    index_for,
    pose_all,
    single_threaded_blas,
    sq_distances,
)
from reassembly.shape_align import AlignConfig, RotationSweep, ShapeTemplate
from reassembly.synth import polygon_mask, random_polygon
from reassembly.types import MATERIALS

MPP = 0.25


def _insert(db: FragmentDB, fid: str, poly: np.ndarray, material: str) -> None:
    mask, _ = polygon_mask(poly, MPP)
    db.insert(FragmentRecord(id=fid, mask=mask, mm_per_px=MPP, material=material))


@pytest.fixture
def library(rng: np.random.Generator) -> tuple[FragmentDB, dict[str, np.ndarray]]:
    db = FragmentDB()
    polys = {f"f{i:02d}": random_polygon(rng, rng.uniform(10, 18)) for i in range(40)}
    for i, (fid, poly) in enumerate(polys.items()):
        _insert(db, fid, poly, MATERIALS[i % 5])
    return db, polys


def _same(a: RetrievalResult, b: RetrievalResult) -> None:
    assert (a.status, a.reason, a.n_prefiltered, a.n_aligned, a.material, a.fallback_used) == \
        (b.status, b.reason, b.n_prefiltered, b.n_aligned, b.material, b.fallback_used)
    assert len(a.candidates) == len(b.candidates)
    for x, y in zip(a.candidates, b.candidates, strict=True):  # exact: the same floats, not close ones
        assert (x.id, x.material, x.score, x.iou, x.chamfer_mm, x.angle_deg, x.mirrored) == \
            (y.id, y.material, y.score, y.iou, y.chamfer_mm, y.angle_deg, y.mirrored)
        assert np.array_equal(x.transform, y.transform)


def test_batch_rasterize_equals_rasterize(rng: np.random.Generator) -> None:
    size, px = 64, 0.5
    origin = np.full(2, -(size - 1) / 2.0 * px)
    # Small, grid-filling and larger-than-grid polygons, some off-centre: the last ones leave their tile.
    polys = [random_polygon(rng, r) + rng.uniform(-4, 4, 2) for r in (2.0, 8.0, 14.0, 15.5, 16.5, 25.0, 40.0)]
    polys += [random_polygon(rng, rng.uniform(3, 20)) for _ in range(40)]
    got = batch_rasterize(polys, size, origin, px)
    assert got.shape == (len(polys), size, size) and got.dtype == bool
    for k, p in enumerate(polys):
        assert np.array_equal(got[k], rasterize(p, (size, size), origin, px)), k
    assert batch_rasterize([], size, origin, px).shape == (0, size, size)


@pytest.mark.parametrize("allow_mirror", [True, False])
def test_indexed_sweep_matches_rotation_sweep(rng: np.random.Generator, allow_mirror: bool) -> None:
    cfg = AlignConfig(allow_mirror=allow_mirror)
    query = ShapeTemplate.from_contour(random_polygon(rng, 12.0))
    slow, fast = RotationSweep(query, cfg), IndexedSweep(query, cfg)
    for name, value in vars(slow).items():  # every attribute the parent's align() reads, identical
        assert np.array_equal(getattr(fast, name), value) if isinstance(value, np.ndarray) \
            else getattr(fast, name) == value, name
    # Targets smaller, similar and much larger than the query (the last exceeds the grid).
    targets = [ShapeTemplate.from_contour(random_polygon(rng, r)) for r in (6.0, 11.0, 12.0, 13.0, 20.0, 30.0)]
    assert np.array_equal(fast.coarse_iou(targets), slow.coarse_iou(targets))
    assert fast.coarse_iou([]).shape == (0,)


def test_pose_all_equals_apply_transform(rng: np.random.Generator) -> None:
    pts = random_polygon(rng, 12.0) + rng.normal(size=2)
    Ts = np.stack([make_transform(rng.uniform(-np.pi, np.pi), *rng.normal(size=2), mirror=bool(m)) for m in
                   rng.integers(0, 2, 50)])
    got = pose_all(Ts, pts)
    for T, p in zip(Ts, got, strict=True):
        assert np.array_equal(p, apply_transform(T, pts))


def test_dense_distances_are_the_tree_floats(rng: np.random.Generator) -> None:
    """chamfer_dense and the ICP correspondences rely on cdist giving cKDTree's floats exactly."""
    from scipy.spatial import cKDTree
    for _ in range(30):
        a = resample_polyline(random_polygon(rng, rng.uniform(3, 30)), n=160)
        b = apply_transform(make_transform(rng.uniform(-3, 3), *rng.normal(size=2)), a) + rng.normal(0, 0.2, a.shape)
        d_tree, i_tree = cKDTree(a).query(b, k=1)
        d2 = sq_distances(b, a)
        assert np.array_equal(np.sqrt(d2.min(axis=1)), d_tree)
        assert np.array_equal(d2.argmin(axis=1), i_tree)
        assert chamfer_dense(b, a) == chamfer(b, a)


def test_icp_refine_equals_icp_2d(rng: np.random.Generator) -> None:
    for k in range(20):
        target = ShapeTemplate.from_contour(random_polygon(rng, rng.uniform(6, 20)))
        src = target.points[rng.permutation(len(target.points))] + rng.normal(0, 0.05, target.points.shape)
        init = make_transform(rng.normal(0, 0.1), *rng.normal(0, 0.5, 2), mirror=bool(k % 2))
        max_dist = rng.uniform(0.3, 3.0)  # small ones drop correspondences
        want = icp_2d(src, target.points, init=init, max_iter=30, max_dist=max_dist, target_tree=target.tree())
        assert np.array_equal(icp_refine(src, target, init, max_dist), want.transform)


def test_indexed_align_equals_parent_align(rng: np.random.Generator) -> None:
    """Bit for bit, with and without the coarse pass first (its rasters are reused), mirrors on and off."""
    for allow_mirror in (True, False):
        cfg = AlignConfig(allow_mirror=allow_mirror)
        query = ShapeTemplate.from_contour(random_polygon(rng, 12.0))
        targets = [ShapeTemplate.from_contour(random_polygon(rng, r)) for r in (6.0, 11.0, 12.0, 13.0, 30.0)]
        targets.append(ShapeTemplate.from_contour(apply_transform(make_transform(0.4, mirror=True), query.points)))
        slow = RotationSweep(query, cfg)
        for coarse_first in (False, True):
            fast = IndexedSweep(query, cfg)
            if coarse_first:
                fast.coarse_iou(targets)
            for t in targets:
                a, b = slow.align(t), fast.align(t)
                assert (a.score, a.iou, a.chamfer, a.angle_deg, a.mirrored) == \
                    (b.score, b.iou, b.chamfer, b.angle_deg, b.mirrored)
                assert np.array_equal(a.transform, b.transform)


def test_single_threaded_blas_restores() -> None:
    from reassembly import retrieval_index as ri
    with single_threaded_blas():
        with single_threaded_blas():  # nested: the outer block restores
            pass
        blas = ri._BLAS
        if blas:
            assert blas[0]() == 1
    if blas:
        assert blas[0]() == ri._BLAS_SAVED


def test_stored_templates_are_bit_identical(library) -> None:
    db, _ = library
    ids = db.ids()
    stored = db.stored_templates(ids)
    assert sorted(stored) == ids
    for fid in ids:
        ref = ShapeTemplate.from_contour(db.contour(fid), TEMPLATE_POINTS)
        got = stored[fid]
        assert np.array_equal(got.points, ref.points) and np.array_equal(got.centroid, ref.centroid)
        assert (got.area, got.radius) == (ref.area, ref.radius)
    assert db.stored_templates(ids, n_points=480) == {}  # other resamplings are not stored


@pytest.mark.parametrize("material", [None, "glass"])
def test_index_prefilter_matches_sql(library, material: str | None) -> None:
    db, polys = library
    index = RetrievalIndex(db)
    for fid in ("f01", "f12", "f33"):
        d = contour_descriptor(db.contour(fid))
        for area_tol, hu1_tol, limit in ((0.3, 0.2, 300), (0.3, 0.2, 3), (1e6, 1e6, None)):
            want = db.prefilter(d, area_tol, hu1_tol, material, limit)
            got = index.prefilter(d, area_tol, hu1_tol, material, limit)
            assert got == want  # same rows, same order, same descriptors


def test_index_answers_exactly_as_sql_path(library, rng: np.random.Generator) -> None:
    db, polys = library
    old, new = Retriever(db, use_index=False), Retriever(db)
    queries = [(polys[f], make_transform(rng.uniform(-np.pi, np.pi), 2.0, -1.0, mirror=m))
               for f, m in (("f03", False), ("f17", True))]
    queries.append((random_polygon(rng, 14.0), make_transform(0.5, 0, 0)))  # not in the database: unknown
    for poly, T in queries:
        mask, _ = polygon_mask(poly, MPP, T=T)
        _same(old.query(mask, MPP), new.query(mask, MPP))
    mask, _ = polygon_mask(polys["f05"], MPP, T=make_transform(1.0, 0, 0))
    _same(old.query(mask, MPP, material=MATERIALS[1]), new.query(mask, MPP, material=MATERIALS[1]))
    # Another resampling than the stored one (exp. 6 uses 480 points): templates built from the contours.
    cfg = RetrievalConfig(align=AlignConfig(n_points=480))
    _same(Retriever(db, cfg, use_index=False).query(mask, MPP), Retriever(db, cfg).query(mask, MPP))


def test_fallback_is_unchanged(rng: np.random.Generator) -> None:
    db = FragmentDB()
    base = random_polygon(rng, 14.0)
    for i in range(6):
        _insert(db, f"other{i}", random_polygon(rng, 14.0), "glass")
    twin = base + rng.normal(0.0, 0.03, base.shape)
    _insert(db, "CF3", base, "colored_crystal")
    _insert(db, "CL3", twin, "colorless_crystal")
    mask, _ = polygon_mask(twin, MPP, T=make_transform(np.radians(40.0), 3, 3))
    results = [Retriever(db, use_index=use).identify(mask, MPP, classify_material=lambda: "colorless_crystal")
               for use in (False, True)]
    _same(*results)
    assert results[1].fallback_used and results[1].best is not None and results[1].best.id == "CL3"


def test_index_follows_inserts_and_deletes(library, rng: np.random.Generator) -> None:
    db, polys = library
    retr = Retriever(db)
    newcomer = random_polygon(rng, 14.0)
    mask, _ = polygon_mask(newcomer, MPP, T=make_transform(0.7, 0, 0))
    assert retr.query(mask, MPP).status == "unknown"
    first = index_for(db)
    _insert(db, "new", newcomer, "plastic")
    res = retr.query(mask, MPP)
    assert res.status == "match" and res.best.id == "new" and index_for(db) is not first
    # Same id, another shape: the cached template of the old one must not be used.
    db.delete("new")
    assert all(c.id != "new" for c in retr.query(mask, MPP).candidates)
    _insert(db, "new", polys["f07"], "plastic")
    assert retr.query(mask, MPP).status == "unknown"  # a stale template of the first "new" would match


def test_index_sees_writes_of_another_connection(tmp_path: Path, rng: np.random.Generator) -> None:
    path = tmp_path / "frag.sqlite"
    polys = [random_polygon(rng, 12.0) for _ in range(3)]
    with FragmentDB(path) as reader:
        _insert(reader, "a", polys[0], "glass")
        retr = Retriever(reader)
        mask, _ = polygon_mask(polys[2], MPP, T=make_transform(2.0, 0, 0))
        assert all(c.id != "c" for c in retr.query(mask, MPP).candidates)
        with FragmentDB(path) as writer:  # e.g. the indexing stage, in another process
            _insert(writer, "b", polys[1], "glass")
            _insert(writer, "c", polys[2], "glass")
        res = retr.query(mask, MPP)
        assert res.status == "match" and res.best.id == "c"


def test_v1_fragments_without_stored_templates(library) -> None:
    db, polys = library
    mask, _ = polygon_mask(polys["f21"], MPP, T=make_transform(-2.0, 1, 1, mirror=True))
    want = Retriever(db, use_index=False).query(mask, MPP)
    db._conn.execute("DELETE FROM retrieval_templates")  # what a database written before v2 holds
    got = Retriever(db).query(mask, MPP)
    _same(want, got)
    assert got.best is not None and got.best.id == "f21"


def test_damaged_template_is_named(tmp_path: Path, rng: np.random.Generator) -> None:
    path = tmp_path / "frag.sqlite"
    polys = [random_polygon(rng, 12.0) for _ in range(2)]
    with FragmentDB(path) as db:
        _insert(db, "a", polys[0], "glass")
        _insert(db, "b", polys[1], "glass")
    with sqlite3.connect(path) as c:
        c.execute("UPDATE retrieval_templates SET points = x'0011' WHERE fragment_id = 'b'")
    with FragmentDB(path) as db:
        assert db.verify() == ["fragment 'b': retrieval template of 160 points holds 2 bytes"]
        contour = mask_to_contour(polygon_mask(polys[1], MPP)[0]) * MPP
        with pytest.raises(FragmentDBError, match=f"FragmentDB {path}: fragment 'b' retrieval template holds 2 "):
            Retriever(db).query_contour(contour)
        assert Retriever(db, use_index=False).query_contour(contour).best.id == "b"  # the SQL path never reads it
