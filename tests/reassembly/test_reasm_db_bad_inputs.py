"""Bad inputs to the fragment database and retrieval, tried as a new user would (issue 15).

Every case asserts the documented exception (``ValueError``, or ``KeyError`` for a missing id), a one-line
message naming the field or file, and that nothing was written: the database keeps its fragments and a
refused file is left as it was.
"""
from __future__ import annotations

import os
import sqlite3
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from reassembly.database import FragmentDB, FragmentDBError, FragmentRecord, SamplingInfo
from reassembly.retrieval import Retriever
from reassembly.synth import edge_profile, polygon_mask, random_polygon

MPP = 0.25


def _poly_mask(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    poly = random_polygon(rng, 15.0)
    mask, origin = polygon_mask(poly, MPP)
    return mask, poly - origin


MASK, POLY = _poly_mask(0)


@pytest.fixture
def db() -> FragmentDB:
    d = FragmentDB()
    for i in range(4):
        m, _ = _poly_mask(10 + i)
        d.insert(FragmentRecord(id=f"f{i}", mask=m, mm_per_px=MPP, material="glass"))
    d.insert(FragmentRecord(id="q", mask=MASK, mm_per_px=MPP, material="glass"))
    return d


def _one_line(exc: BaseException, *needles: str) -> None:
    msg = str(exc)
    assert "\n" not in msg, msg
    for n in needles:
        assert n in msg, f"{n!r} not in {msg!r}"


def _profile(mm_per_px: float) -> Any:
    prof = edge_profile(np.random.default_rng(1), POLY, POLY[0], 0.0, shape=(40, 50))
    object.__setattr__(prof, "mm_per_px", mm_per_px)  # bypass TactileProfile's own check: a record from elsewhere
    return prof


# --- FragmentRecord / insert -----------------------------------------------------------------------------------

RECORD_CASES: list[tuple[str, dict[str, Any], str]] = [
    # fault 9: an infinite scale was refused as "zero area"; it must name mm_per_px
    ("mm_per_px_inf", {"mm_per_px": float("inf")}, "mm_per_px"),
    ("mm_per_px_nan", {"mm_per_px": float("nan")}, "mm_per_px"),
    ("mm_per_px_negative", {"mm_per_px": -0.25}, "mm_per_px"),
    ("mm_per_px_zero", {"mm_per_px": 0.0}, "mm_per_px"),
    ("mm_per_px_string", {"mm_per_px": "0.25"}, "mm_per_px"),
    ("mm_per_px_bool", {"mm_per_px": True}, "mm_per_px"),
    ("mask_empty", {"mask": np.zeros((40, 40), bool)}, "FragmentRecord.mask"),
    ("mask_nan", {"mask": np.where(MASK, np.nan, 0.0)}, "FragmentRecord.mask"),
    ("mask_3d", {"mask": np.stack([MASK] * 3, -1)}, "FragmentRecord.mask"),
    ("mask_list", {"mask": [[0, 1], [1, 0]]}, "FragmentRecord.mask"),
    ("mask_strings", {"mask": np.full((8, 8), "x")}, "FragmentRecord.mask"),
    ("mask_single_pixel", {"mask": np.pad(np.ones((1, 1), bool), 4)}, "FragmentRecord.mask"),
    ("id_int", {"id": 7}, "FragmentRecord.id"),
    ("id_empty", {"id": ""}, "FragmentRecord.id"),
    ("material_unknown", {"material": "wood"}, "FragmentRecord.material"),
    ("parent_not_str", {"parent_object": 3}, "FragmentRecord.parent_object"),
    ("rgb_wrong_size", {"rgb": np.zeros((3, 3, 3), np.uint8)}, "FragmentRecord.rgb"),
    ("rgb_float", {"rgb": np.full((*MASK.shape, 3), 0.5)}, "FragmentRecord.rgb"),
    ("contour_nan", {"contour_mm": np.full((10, 2), np.nan)}, "FragmentRecord.contour_mm"),
    ("contour_3_columns", {"contour_mm": np.ones((10, 3))}, "FragmentRecord.contour_mm"),
    ("contour_two_points", {"contour_mm": np.ones((2, 2))}, "FragmentRecord.contour_mm"),
    ("sampling_not_info", {"sampling": "sim"}, "FragmentRecord.sampling"),
    ("tactile_mm_per_px_inf", {"tactile": [_profile(float("inf"))]}, "FragmentRecord.tactile[0].mm_per_px"),
    ("tactile_not_profile", {"tactile": [np.zeros((4, 4))]}, "FragmentRecord.tactile[0]"),
]


@pytest.mark.parametrize(("kwargs", "needle"), [c[1:] for c in RECORD_CASES], ids=[c[0] for c in RECORD_CASES])
def test_bad_record_is_refused_and_nothing_is_stored(db: FragmentDB, kwargs: dict[str, Any], needle: str) -> None:
    before = db.ids()
    fields = {"id": "new", "mask": MASK, "mm_per_px": MPP, **kwargs}
    with pytest.raises(ValueError) as ei:
        db.insert(FragmentRecord(**fields))
    _one_line(ei.value, needle)
    assert db.ids() == before and db.verify() == []


def test_field_changed_after_construction_is_refused_on_insert(db: FragmentDB) -> None:
    rec = FragmentRecord(id="late", mask=MASK, mm_per_px=MPP)
    rec.mm_per_px = float("inf")
    with pytest.raises(ValueError) as ei:
        db.insert(rec)
    _one_line(ei.value, "FragmentRecord.mm_per_px")
    assert "late" not in db


def test_duplicate_id_is_refused_and_the_first_kept(db: FragmentDB) -> None:
    m, _ = _poly_mask(99)
    with pytest.raises(ValueError) as ei:
        db.insert(FragmentRecord(id="f1", mask=m, mm_per_px=MPP))
    _one_line(ei.value, "'f1'", "already exists")
    assert np.array_equal(db.get("f1").mask, _poly_mask(11)[0]) and len(db) == 5


def test_missing_id_is_a_key_error(db: FragmentDB) -> None:
    for call in (db.get, db.contour):
        with pytest.raises(KeyError) as ei:
            call("nope")
        _one_line(ei.value, "'nope'")


# --- retrieval -------------------------------------------------------------------------------------------------

QUERY_CASES: list[tuple[str, Callable[[Retriever], Any], str]] = [
    # fault 9: a negative scale returned a match
    ("scale_negative", lambda r: r.query(MASK, -0.25), "mm_per_px"),
    ("scale_zero", lambda r: r.query(MASK, 0.0), "mm_per_px"),
    ("scale_nan", lambda r: r.query(MASK, float("nan")), "mm_per_px"),
    ("scale_inf", lambda r: r.query(MASK, float("inf")), "mm_per_px"),
    ("scale_string", lambda r: r.query(MASK, "0.25"), "mm_per_px"),
    ("mask_empty", lambda r: r.query(np.zeros((30, 30), bool), MPP), "mask"),
    ("mask_nan", lambda r: r.query(np.full((30, 30), np.nan), MPP), "mask"),
    ("mask_3d", lambda r: r.query(np.stack([MASK] * 3, -1), MPP), "mask"),
    ("mask_none", lambda r: r.query(None, MPP), "mask"),
    ("material_unknown", lambda r: r.query(MASK, MPP, material="wood"), "material"),
    ("contour_nan", lambda r: r.query_contour(np.full((10, 2), np.nan)), "contour_mm"),
    ("contour_3_columns", lambda r: r.query_contour(np.ones((10, 3))), "contour_mm"),
    ("identify_bad_scale", lambda r: r.identify(MASK, -1.0), "mm_per_px"),
]


@pytest.mark.parametrize(("call", "needle"), [c[1:] for c in QUERY_CASES], ids=[c[0] for c in QUERY_CASES])
def test_bad_query_is_refused(db: FragmentDB, call: Callable[[Retriever], Any], needle: str) -> None:
    with pytest.raises(ValueError) as ei:
        call(Retriever(db))
    _one_line(ei.value, needle)
    assert len(db) == 5


def test_identify_refuses_a_bad_material_from_the_fallback(db: FragmentDB) -> None:
    db.insert(FragmentRecord(id="q_twin", mask=MASK, mm_per_px=MPP, material="glass"))  # Top-1 = Top-2: ambiguous
    asked = []
    with pytest.raises(ValueError) as ei:
        Retriever(db).identify(MASK, MPP, classify_material=lambda: asked.append(1) or "wood")
    assert asked == [1]
    _one_line(ei.value, "material", "'wood'")


def test_valid_query_still_matches(db: FragmentDB) -> None:
    """The validation refuses bad input only: the stored fragment is still found at the right scale."""
    res = Retriever(db).query(MASK, MPP)
    assert res.status == "match" and res.best is not None and res.best.id == "q"


# --- the database file -----------------------------------------------------------------------------------------

def _sidecars(path: Path) -> list[Path]:
    return [p for p in (Path(f"{path}-wal"), Path(f"{path}-shm"), Path(f"{path}-journal")) if p.exists()]


def test_random_bytes_file_is_refused_with_its_path(tmp_path: Path) -> None:
    path = tmp_path / "junk.sqlite"
    data = np.random.default_rng(3).bytes(8192)
    path.write_bytes(data)
    with pytest.raises(ValueError) as ei:
        FragmentDB(path)
    assert isinstance(ei.value, FragmentDBError)
    _one_line(ei.value, str(path))
    assert path.read_bytes() == data and _sidecars(path) == []


def test_directory_and_missing_parent_are_refused_with_their_path(tmp_path: Path) -> None:
    for path in (tmp_path, tmp_path / "no" / "such" / "frag.sqlite"):
        with pytest.raises(FragmentDBError) as ei:
            FragmentDB(path)
        _one_line(ei.value, str(path))
    assert not (tmp_path / "no").exists()


def test_newer_schema_is_refused_with_its_path(tmp_path: Path) -> None:
    path = tmp_path / "frag.sqlite"
    FragmentDB(path).close()
    with sqlite3.connect(path) as c:
        c.execute("INSERT INTO schema_version VALUES (99, 'future')")
    with pytest.raises(FragmentDBError) as ei:
        FragmentDB(path)
    _one_line(ei.value, str(path), "v99")


def _corrupt_pages(path: Path, seed: int) -> None:
    """Overwrite the middle of every page after the first two: a disk-level corruption, header intact."""
    rng = np.random.default_rng(seed)
    b = bytearray(path.read_bytes())
    for off in range(8192, len(b) - 4096, 4096):
        b[off + 100 : off + 400] = rng.bytes(300)
    path.write_bytes(bytes(b))


def test_verify_reports_a_malformed_database_instead_of_raising(tmp_path: Path) -> None:
    path = tmp_path / "frag.sqlite"
    rng = np.random.default_rng(5)
    with FragmentDB(path) as d:
        for i in range(12):
            m, _ = _poly_mask(40 + i)
            d.insert(FragmentRecord(id=f"m{i}", mask=m, mm_per_px=MPP, rgb=rng.integers(0, 255, (*m.shape, 3),
                                                                                      dtype=np.uint8),
                                    sampling=SamplingInfo(notes="x" * 2000)))
    for s in _sidecars(path):  # a checkpointed, closed database: the corruption hits the main file
        os.remove(s)
    _corrupt_pages(path, 6)
    with FragmentDB(path) as d:
        problems = d.verify()
    assert problems, "a malformed database must not verify clean"
    assert any("malformed" in p or "corrupt" in p for p in problems), problems
    assert all("\n" not in p for p in problems)


def test_corrupt_array_blob_names_the_fragment(tmp_path: Path) -> None:
    path = tmp_path / "frag.sqlite"
    with FragmentDB(path) as d:
        d.insert(FragmentRecord(id="a", mask=MASK, mm_per_px=MPP))
    with sqlite3.connect(path) as c:
        c.execute("UPDATE fragment_arrays SET data = ? WHERE name = 'mask'", (b"not a png",))
    with FragmentDB(path) as d, pytest.raises(FragmentDBError) as ei:
        d.get("a")
    _one_line(ei.value, "'a'", "mask")
