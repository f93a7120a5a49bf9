"""Retrieval: rotated / mirrored Top-1 with the right angle, fallback by material, unknown rejection."""
from __future__ import annotations

import numpy as np
import pytest

from reassembly.database import FragmentDB, FragmentRecord
from reassembly.geometry import apply_transform, make_transform, nn_distances
from reassembly.retrieval import RetrievalConfig, Retriever
from reassembly.synth import polygon_mask, random_polygon
from reassembly.types import MATERIALS

MPP = 0.25  # mm per pixel of the camera masks


@pytest.fixture
def library(rng: np.random.Generator) -> tuple[FragmentDB, dict[str, np.ndarray]]:
    db = FragmentDB()
    polys = {}
    for i in range(40):
        poly = random_polygon(rng, rng.uniform(10, 18))
        polys[f"f{i:02d}"] = poly
        mask, origin = polygon_mask(poly, MPP)
        db.insert(FragmentRecord(id=f"f{i:02d}", mask=mask, mm_per_px=MPP, material=MATERIALS[i % 5]))
    return db, polys


def _query_mask(poly: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mask, origin = polygon_mask(poly, MPP, T=T)
    return mask, origin


@pytest.mark.parametrize("mirror", [False, True])
def test_rotated_copy_is_top1_with_right_angle(library, rng: np.random.Generator, mirror: bool) -> None:
    db, polys = library
    retr = Retriever(db)
    for fid in ("f03", "f17", "f31"):
        angle = rng.uniform(-180, 180)
        T = make_transform(np.radians(angle), 7.0, -3.0, mirror=mirror)
        mask, origin = _query_mask(polys[fid], T)
        res = retr.query(mask, MPP)
        assert res.status == "match", res.reason
        best = res.best
        assert best.id == fid and best.mirrored == mirror
        assert best.iou > 0.9
        # The returned transform maps the query back onto the stored fragment: compare with truth.
        q_pts = apply_transform(T, polys[fid]) - origin  # query frame (mask pixels in mm)
        stored_mask, stored_origin = polygon_mask(polys[fid], MPP)
        on_db = apply_transform(best.transform, q_pts)
        assert np.median(nn_distances(on_db, polys[fid] - stored_origin)) < 0.15
        # The angle: query -> stored undoes the applied rotation.
        expected = -angle if not mirror else angle  # for a mirror the reflection conjugates the angle
        err = (best.angle_deg - expected + 180) % 360 - 180
        assert abs(err) < 1.0, (best.angle_deg, expected)


def test_ambiguous_near_duplicates_resolved_by_material(rng: np.random.Generator) -> None:
    db = FragmentDB()
    base = random_polygon(rng, 14.0)
    for i in range(10):
        p = random_polygon(rng, 14.0)
        m, _ = polygon_mask(p, MPP)
        db.insert(FragmentRecord(id=f"other{i}", mask=m, mm_per_px=MPP, material="glass"))
    # Two near-identical shapes (CF3 vs CL3 in the paper), different materials.
    twin = base + rng.normal(0.0, 0.03, base.shape)
    for fid, poly, mat in (("CF3", base, "colored_crystal"), ("CL3", twin, "colorless_crystal")):
        m, _ = polygon_mask(poly, MPP)
        db.insert(FragmentRecord(id=fid, mask=m, mm_per_px=MPP, material=mat))
    retr = Retriever(db)
    mask, _ = _query_mask(twin, make_transform(np.radians(40.0), 3, 3))
    first = retr.query(mask, MPP)
    assert first.status == "ambiguous" and {c.id for c in first.candidates[:2]} == {"CF3", "CL3"}
    calls = []

    def classify() -> str:  # the caller resamples the fragment with touch and classifies it
        calls.append(1)
        return "colorless_crystal"

    res = retr.identify(mask, MPP, classify_material=classify)
    assert calls == [1] and res.fallback_used and res.material == "colorless_crystal"
    assert res.status == "match" and res.best.id == "CL3"
    # No fallback needed for a clear match: the classifier is not called.
    clear, _ = _query_mask(db.contour("other3"), make_transform(0.3, 0, 0))
    calls.clear()
    assert retr.identify(clear, MPP, classify_material=classify).status == "match" and calls == []


def test_unknown_fragment_is_rejected(library, rng: np.random.Generator) -> None:
    db, polys = library
    retr = Retriever(db)
    hits = 0
    for _ in range(5):
        stranger = random_polygon(rng, 14.0)
        mask, _ = _query_mask(stranger, make_transform(0.5, 0, 0))
        res = retr.query(mask, MPP)
        hits += res.status == "unknown"
        assert res.best is None
    assert hits == 5


def test_fallback_rule_is_configurable(library) -> None:
    db, polys = library
    mask, _ = _query_mask(polys["f05"], make_transform(1.0, 0, 0))
    strict = Retriever(db, RetrievalConfig(min_iou=0.999))
    assert strict.query(mask, MPP).status == "ambiguous"
    restricted = Retriever(db).query(mask, MPP, material=MATERIALS[1])  # wrong material: f05 is MATERIALS[0]
    assert all(c.material == MATERIALS[1] for c in restricted.candidates)
    assert restricted.best is None or restricted.best.id != "f05"
