"""reassembly.face_store: face patches and edge profiles round-trip through the FragmentDB's file, bad
input is refused with a one-line error naming the field, and nothing half-written stays behind."""
from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest

from reassembly.database import FragmentDB, FragmentRecord
from reassembly.face_match import FacePatch
from reassembly.face_store import EdgeProfile, FaceStore, FaceStoreError


def _patch(rng: np.random.Generator, k: int) -> FacePatch:
    relief = rng.normal(0, 0.01, (12, 40))
    relief[:2] = np.nan  # untouched rows stay NaN
    return FacePatch(relief, 0.125, -2.5 + k, -0.75, np.array([3.0 + k, 4.0]), np.array([0.6, 0.8]),
                     np.array([0.8, -0.6]), {"contour_index": k, "depth_mm": np.float64(0.7)})


def _db(tmp_path: Path, ids: tuple[str, ...] = ("a", "b")) -> Path:
    path = tmp_path / "frag.db"
    mask = np.zeros((40, 40), np.uint8)
    mask[5:30, 8:35] = 1
    with FragmentDB(path) as db:
        for i in ids:
            db.insert(FragmentRecord(i, mask, 0.25, "glass"))
    return path


def _profile() -> EdgeProfile:
    t = np.linspace(0, 2 * np.pi, 50, endpoint=False)
    c = np.c_[10 * np.cos(t), 10 * np.sin(t)]
    broken = np.arange(50) < 30
    touched = np.arange(50) < 24
    return EdgeProfile(c, broken, touched, {"grasps": 3, "coverage": 0.8})


def test_round_trip(tmp_path: Path) -> None:
    path = _db(tmp_path)
    rng = np.random.default_rng(0)
    patches = [_patch(rng, k) for k in range(3)]
    with FaceStore(path) as fs:
        fs.put("a", patches, _profile())
        fs.put("b", [], _profile())  # sampled, but no press gave a patch
    with FaceStore(path) as fs:  # a fresh connection reads what the first wrote
        got = fs.patches("a")
        assert fs.ids() == ["a", "b"] and "a" in fs and "zz" not in fs
        assert len(got) == 3 and fs.patches("b") == [] and fs.profile("b") is not None
        for p, q in zip(patches, got, strict=True):
            np.testing.assert_allclose(q.relief, p.relief.astype(np.float32), equal_nan=True)
            assert np.isnan(q.relief[:2]).all()
            assert (q.step_mm, q.s0_mm, q.z0_mm) == (p.step_mm, p.s0_mm, p.z0_mm)
            for name in ("centre_mm", "axis", "normal"):
                np.testing.assert_array_equal(getattr(q, name), getattr(p, name))
            assert q.meta == {"contour_index": p.meta["contour_index"], "depth_mm": 0.7}
        prof = fs.profile("a")
        ref = _profile()
        np.testing.assert_array_equal(prof.contour_mm, ref.contour_mm)
        assert prof.broken.dtype == bool and (prof.broken == ref.broken).all() and (prof.touched == ref.touched).all()
        assert prof.report == ref.report and prof.coverage() == pytest.approx(0.8)
        fs.put("a", patches[:1])  # replace: one patch now, the profile kept
        assert len(fs.patches("a")) == 1 and fs.profile("a") is not None
    # The FragmentDB still opens, verifies clean, and a delete there takes the faces with it.
    with FragmentDB(path) as db:
        assert db.verify() == [] and len(db) == 2
        db.delete("a")
    with FaceStore(path) as fs:
        assert fs.ids() == ["b"] and fs.patches("a") == []


@pytest.mark.parametrize("mutate, field", [
    (lambda p: setattr(p, "relief", np.zeros(5)), "FacePatch.relief"),
    (lambda p: setattr(p, "relief", np.full((3, 3), np.inf)), "FacePatch.relief"),
    (lambda p: setattr(p, "step_mm", 0.0), "FacePatch.step_mm"),
    (lambda p: setattr(p, "s0_mm", float("nan")), "FacePatch.s0_mm"),
    (lambda p: setattr(p, "axis", np.array([1.0, 0.0, 0.0])), "FacePatch.axis"),
    (lambda p: setattr(p, "centre_mm", np.array([np.nan, 0.0])), "FacePatch.centre_mm"),
    (lambda p: setattr(p, "meta", {"x": object()}), "meta"),
])
def test_bad_patch_is_refused_and_nothing_is_written(tmp_path: Path, mutate, field: str) -> None:
    path = _db(tmp_path)
    rng = np.random.default_rng(1)
    with FaceStore(path) as fs:
        fs.put("a", [_patch(rng, 0)])
        bad = [_patch(rng, 1), _patch(rng, 2)]
        mutate(bad[1])
        with pytest.raises(FaceStoreError, match=field) as e:
            fs.put("a", bad)
        assert "\n" not in str(e.value)
        assert len(fs.patches("a")) == 1  # the earlier rows are untouched


def test_bad_profile_and_ids(tmp_path: Path) -> None:
    path = _db(tmp_path)
    with FaceStore(path) as fs:
        prof = _profile()
        prof.broken = prof.broken.astype(int)
        with pytest.raises(FaceStoreError, match="EdgeProfile.broken"):
            fs.put("a", [], prof)
        prof = _profile()
        prof.contour_mm = prof.contour_mm[:, :1]
        with pytest.raises(FaceStoreError, match="EdgeProfile.contour_mm"):
            fs.put("a", [], prof)
        with pytest.raises(FaceStoreError, match="not in the FragmentDB"):
            fs.put("ghost", [])
        with pytest.raises(FaceStoreError, match="fragment_id"):
            fs.put("", [])
        with pytest.raises(FaceStoreError, match="patches\\[0\\]"):
            fs.put("a", ["not a patch"])  # type: ignore[list-item]
        assert fs.ids() == []


def test_bad_files(tmp_path: Path) -> None:
    with pytest.raises(FaceStoreError, match="no such database file"):
        FaceStore(tmp_path / "missing.db")
    with pytest.raises(FaceStoreError, match="is a directory"):
        FaceStore(tmp_path)
    junk = tmp_path / "junk.db"
    junk.write_bytes(b"this is not sqlite at all" * 40)
    with pytest.raises(FaceStoreError, match="not a usable SQLite database"):
        FaceStore(junk)
    assert junk.read_bytes() == b"this is not sqlite at all" * 40
    other = tmp_path / "other.db"
    sqlite3.connect(other).execute("CREATE TABLE t (x)").connection.close()
    with pytest.raises(FaceStoreError, match="no 'fragments' table"):
        FaceStore(other)


def test_recess_round_trips_and_an_older_store_reads_without_it(tmp_path: Path) -> None:
    path = _db(tmp_path)
    rng = np.random.default_rng(3)
    with_recess, without = _patch(rng, 0), _patch(rng, 1)
    with_recess.recess = np.where(np.isfinite(with_recess.relief), 0.3, np.nan)
    with FaceStore(path) as fs:
        fs.put("a", [with_recess, without])
    with FaceStore(path) as fs:
        got = fs.patches("a")
    np.testing.assert_allclose(got[0].recess, with_recess.recess, equal_nan=True)
    assert got[1].recess is None
    # A store written before the recess column existed: opened, migrated, its patches read with None.
    (tmp_path / "old").mkdir()
    old = _db(tmp_path / "old")
    conn = sqlite3.connect(old)
    conn.execute("CREATE TABLE face_patches (fragment_id TEXT NOT NULL, idx INTEGER NOT NULL, step_mm REAL NOT NULL, "
                 "s0_mm REAL NOT NULL, z0_mm REAL NOT NULL, pose TEXT NOT NULL, relief BLOB NOT NULL, "
                 "meta TEXT NOT NULL, PRIMARY KEY (fragment_id, idx))")
    conn.commit()
    conn.close()
    with FaceStore(old) as fs:
        fs.put("a", [without])
        assert fs.patches("a")[0].recess is None


def test_recess_of_the_wrong_shape_is_refused(tmp_path: Path) -> None:
    p = _patch(np.random.default_rng(4), 0)
    p.recess = np.zeros((3, 3))
    with FaceStore(_db(tmp_path)) as fs, pytest.raises(FaceStoreError, match=r"FacePatch.recess \(patches\[0\]\)"):
        fs.put("a", [p])
