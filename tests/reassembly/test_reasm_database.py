"""Fragment database: insert / query, transactional writes, consistency after failures and kills."""
from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import reassembly.database as database
from reassembly.contour import FusedContour
from reassembly.database import SCHEMA_VERSION, FragmentDB, FragmentRecord, SamplingInfo
from reassembly.descriptors import mask_descriptor
from reassembly.synth import edge_profile, polygon_mask, random_polygon


def _record(rng: np.random.Generator, fid: str, material: str = "glass", n_profiles: int = 2) -> FragmentRecord:
    poly = random_polygon(rng, 15.0)
    mask, origin = polygon_mask(poly, 0.25)
    profiles = [edge_profile(rng, poly - origin, poly[i] - origin, 0.3 * i, shape=(40, 50)) for i in range(n_profiles)]
    rgb = rng.integers(0, 255, (*mask.shape, 3), dtype=np.uint8)
    fused = FusedContour.from_points(poly - origin)
    return FragmentRecord(id=fid, mask=mask, mm_per_px=0.25, material=material, parent_object="dish-1",
                          sampling=SamplingInfo(source="sim", sensor="gelsight-mini-sim", notes="test"),
                          rgb=rgb, tactile=profiles, fused=fused)


def test_insert_get_roundtrip(tmp_path: Path, rng: np.random.Generator) -> None:
    rec = _record(rng, "f1")
    with FragmentDB(tmp_path / "frag.sqlite") as db:
        assert db.schema_version == SCHEMA_VERSION
        db.insert(rec)
        got = db.get("f1")
    assert np.array_equal(got.mask, rec.mask) and np.array_equal(got.rgb, rec.rgb)
    assert got.material == "glass" and got.parent_object == "dish-1"
    assert got.sampling.source == "sim" and got.sampling.sensor == "gelsight-mini-sim"
    assert len(got.tactile) == 2
    assert np.allclose(got.tactile[1].height_mm, rec.tactile[1].height_mm, atol=1e-6)
    assert np.allclose(got.tactile[1].pose, rec.tactile[1].pose)
    assert np.allclose(got.contour_mm, rec.contour_mm)
    assert got.fused is not None and np.allclose(got.fused.points_mm, rec.fused.points_mm)


def test_incremental_insert_prefilter_and_duplicates(tmp_path: Path, rng: np.random.Generator) -> None:
    path = tmp_path / "frag.sqlite"
    recs = [_record(rng, f"f{i}", material="acrylic" if i % 2 else "glass", n_profiles=0) for i in range(6)]
    with FragmentDB(path) as db:
        for r in recs[:3]:
            db.insert(r)
    with FragmentDB(path) as db:  # reopen: no rebuild, schema migration is a no-op
        for r in recs[3:]:
            db.insert(r)
        assert len(db) == 6 and db.ids(material="acrylic") == ["f1", "f3", "f5"]
        with pytest.raises(ValueError, match="already exists"):
            db.insert(recs[0])
        assert len(db) == 6 and db.verify() == []
        d = mask_descriptor(recs[4].mask, 0.25)
        rows = db.prefilter(d, area_tol=0.01, hu1_tol=0.01)
        assert "f4" in [r.id for r in rows]
        acrylic = db.prefilter(d, area_tol=10.0, hu1_tol=10.0, material="acrylic")
        assert [r.id for r in acrylic] == ["f1", "f3", "f5"] or sorted(r.id for r in acrylic) == ["f1", "f3", "f5"]
        assert all(r.material == "acrylic" for r in acrylic)


def test_failed_insert_rolls_back(tmp_path: Path, rng: np.random.Generator, monkeypatch) -> None:
    with FragmentDB(tmp_path / "frag.sqlite") as db:
        db.insert(_record(rng, "ok"))
        calls = {"n": 0}
        real = database._encode_profile

        def exploding(p):  # fail while writing the second tactile profile, mid-transaction
            calls["n"] += 1
            if calls["n"] == 2:
                raise RuntimeError("simulated crash")
            return real(p)

        monkeypatch.setattr(database, "_encode_profile", exploding)
        with pytest.raises(RuntimeError, match="simulated crash"):
            db.insert(_record(rng, "broken"))
        assert "broken" not in db and len(db) == 1 and db.verify() == []
        monkeypatch.setattr(database, "_encode_profile", real)
        db.insert(_record(rng, "after"))  # the database is still writable
        assert db.ids() == ["after", "ok"]


_WRITER = """
import sys
import numpy as np
from reassembly.database import FragmentDB, FragmentRecord
from reassembly.synth import edge_profile, polygon_mask, random_polygon
rng = np.random.default_rng(7)
db = FragmentDB(sys.argv[1])
i = 0
while True:
    poly = random_polygon(rng, 15.0)
    mask, origin = polygon_mask(poly, 0.1)
    profs = [edge_profile(rng, poly - origin, poly[k] - origin, 0.0, shape=(120, 160)) for k in range(4)]
    db.insert(FragmentRecord(id=f"k{i}", mask=mask, mm_per_px=0.1, tactile=profs))
    print(i, flush=True)
    i += 1
"""


def test_killed_writer_leaves_consistent_db(tmp_path: Path) -> None:
    path = tmp_path / "frag.sqlite"
    script = tmp_path / "writer.py"
    script.write_text(_WRITER)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    proc = subprocess.Popen([sys.executable, str(script), str(path)], stdout=subprocess.PIPE, text=True, env=env)
    try:
        for _ in range(3):  # let a few inserts commit, then kill it in the middle of the next one
            assert proc.stdout.readline()
        time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    with FragmentDB(path) as db:
        assert len(db) >= 3
        assert db.verify() == []
        for fid in db.ids():
            assert len(db.get(fid).tactile) == 4


def test_v1_file_migrates_to_v2_keeping_other_tables(tmp_path: Path, rng: np.random.Generator) -> None:
    path = tmp_path / "frag.sqlite"
    with FragmentDB(path) as db:
        db.insert(_record(rng, "old", n_profiles=0))
    # Turn it into what schema v1 wrote, plus a table another module owns (e.g. reassembly.face_store).
    with sqlite3.connect(path) as c:
        c.execute("DROP TABLE retrieval_templates")
        c.execute("DELETE FROM schema_version WHERE version > 1")
        c.execute("CREATE TABLE extra_notes (fragment_id TEXT REFERENCES fragments (id) ON DELETE CASCADE, note TEXT)")
        c.execute("INSERT INTO extra_notes VALUES ('old', 'kept')")
    with FragmentDB(path) as db:
        assert db.schema_version == SCHEMA_VERSION == 2 and db.verify() == []
        assert db.stored_templates(["old"]) == {}  # v1 fragments have none; retrieval builds them from the contour
        db.insert(_record(rng, "new", n_profiles=0))
        assert sorted(db.stored_templates(["old", "new"])) == ["new"]
        assert db.descriptor_table().ids == ["new", "old"]
    with sqlite3.connect(path) as c:
        assert c.execute("SELECT note FROM extra_notes").fetchall() == [("kept",)]


def test_delete_takes_the_template_and_moves_the_change_token(tmp_path: Path, rng: np.random.Generator) -> None:
    with FragmentDB(tmp_path / "frag.sqlite") as db:
        t0 = db.change_token()
        db.insert(_record(rng, "a", n_profiles=0))
        t1 = db.change_token()
        db.delete("a")
        assert t0 != t1 != db.change_token()
        assert db._conn.execute("SELECT COUNT(*) FROM retrieval_templates").fetchone()[0] == 0
        assert db.descriptor_table().ids == [] and db.descriptor_table().hu.shape == (0, 7)
