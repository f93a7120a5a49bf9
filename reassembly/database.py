"""Fragment database (paper section IV.D-E): SQLite by default, schema portable to a server DB.

Design choices, and why:

* plain tables with explicit column types (TEXT / INTEGER / REAL / BLOB) and no SQLite-only
  features beyond PRAGMAs, so the same DDL maps onto PostgreSQL (BLOB -> BYTEA);
* a ``schema_version`` table and an ordered list of migrations, each applied in its own
  transaction, so later versions add columns without rebuilding;
* arrays are BLOBs: binary masks and 8-bit images as PNG (small, lossless), float fields as
  compressed npz; the ``codec`` column says which;
* every insert is one explicit transaction (BEGIN IMMEDIATE ... COMMIT, ROLLBACK on any error);
  the fragment row records how many array rows and profile rows belong to it, so ``verify`` can
  prove that no half-written fragment survived a crash;
* the retrieval prefilter descriptors (area, perimeter, Hu moments) live in indexed REAL columns;
* schema v2 adds ``retrieval_templates``: the contour as retrieval uses it (centred, resampled to
  ``TEMPLATE_POINTS``, raw little-endian float64), written with the fragment, so a query loads 300
  candidates in one indexed SELECT instead of decoding and resampling 300 npz contours. Fragments
  written by v1 have no row there; readers fall back to the contour;
* tables this module does not know (e.g. ``reassembly.face_store``'s) are left alone.

Why one module of ~500 lines: the record type, its BLOB codecs, the DDL with its migrations and the
queries describe one on-disk format, and a change to any of them (a column, a codec) must change the
others in the same commit; ``verify`` checks them against each other.
"""
from __future__ import annotations

import io
import json
import sqlite3
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import cv2
import numpy as np

from reassembly import _validate as v
from reassembly.contour import FusedContour
from reassembly.descriptors import ShapeDescriptor, contour_descriptor
from reassembly.geometry import mask_to_contour
from reassembly.shape_align import AlignConfig, ShapeTemplate
from reassembly.types import MATERIALS, TactileProfile

SOURCES: tuple[str, ...] = ("sim", "real")


class FragmentDBError(ValueError):
    """A database file that cannot be used (not SQLite, corrupt, newer schema); the message names the path."""

# Each entry is one schema version; never edit a released entry, append a new one.
MIGRATIONS: list[list[str]] = [
    [
        """CREATE TABLE fragments (
            id TEXT PRIMARY KEY,
            parent_object TEXT,
            material TEXT,
            mm_per_px REAL NOT NULL,
            area_mm2 REAL NOT NULL,
            perimeter_mm REAL NOT NULL,
            hu1 REAL NOT NULL, hu2 REAL NOT NULL, hu3 REAL NOT NULL, hu4 REAL NOT NULL,
            hu5 REAL NOT NULL, hu6 REAL NOT NULL, hu7 REAL NOT NULL,
            n_arrays INTEGER NOT NULL,
            n_profiles INTEGER NOT NULL,
            sampled_at TEXT NOT NULL,
            source TEXT NOT NULL CHECK (source IN ('sim', 'real')),
            sensor TEXT NOT NULL,
            notes TEXT NOT NULL,
            created_at TEXT NOT NULL
        )""",
        "CREATE INDEX idx_fragments_area ON fragments (area_mm2)",
        "CREATE INDEX idx_fragments_material_area ON fragments (material, area_mm2)",
        "CREATE INDEX idx_fragments_hu1 ON fragments (hu1)",
        "CREATE INDEX idx_fragments_parent ON fragments (parent_object)",
        """CREATE TABLE fragment_arrays (
            fragment_id TEXT NOT NULL REFERENCES fragments (id) ON DELETE CASCADE,
            name TEXT NOT NULL,
            codec TEXT NOT NULL CHECK (codec IN ('png', 'npz')),
            data BLOB NOT NULL,
            PRIMARY KEY (fragment_id, name)
        )""",
        """CREATE TABLE tactile_profiles (
            fragment_id TEXT NOT NULL REFERENCES fragments (id) ON DELETE CASCADE,
            idx INTEGER NOT NULL,
            mm_per_px REAL NOT NULL,
            data BLOB NOT NULL,
            meta TEXT NOT NULL,
            PRIMARY KEY (fragment_id, idx)
        )""",
    ],
    [
        # One row per fragment (v1 fragments have none). points: raw '<f8', shape (n_points, 2).
        """CREATE TABLE retrieval_templates (
            fragment_id TEXT PRIMARY KEY REFERENCES fragments (id) ON DELETE CASCADE,
            n_points INTEGER NOT NULL,
            centroid_x REAL NOT NULL,
            centroid_y REAL NOT NULL,
            area REAL NOT NULL,
            radius REAL NOT NULL,
            points BLOB NOT NULL
        )""",
    ],
]
SCHEMA_VERSION = len(MIGRATIONS)
# Contour resampling of the stored retrieval templates: the retrieval default. A Retriever with
# another ``AlignConfig.n_points`` (exp. 6 uses 480) builds its templates from the contours instead.
TEMPLATE_POINTS = AlignConfig().n_points


@dataclass
class SamplingInfo:
    """When and how a fragment was sampled."""

    source: str = "sim"
    sensor: str = ""
    notes: str = ""
    timestamp: str = field(default_factory=lambda: datetime.now(UTC).isoformat(timespec="seconds"))

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise ValueError(f"SamplingInfo.source: must be one of {SOURCES}, got {self.source!r}")


@dataclass
class FragmentRecord:
    """Everything stored per fragment. ``contour_mm`` is derived from the mask when omitted."""

    id: str
    mask: np.ndarray
    mm_per_px: float
    material: str | None = None
    parent_object: str | None = None
    sampling: SamplingInfo = field(default_factory=SamplingInfo)
    rgb: np.ndarray | None = None
    contour_mm: np.ndarray | None = None
    tactile: list[TactileProfile] = field(default_factory=list)
    fused: FusedContour | None = None

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Check every field (one-line ValueError naming it); ``insert`` calls it again, as fields are mutable."""
        if not isinstance(self.id, str) or not self.id:
            raise ValueError(f"FragmentRecord.id: must be a non-empty string, got {self.id!r}")
        if self.material is not None and self.material not in MATERIALS:
            raise ValueError(f"FragmentRecord.material: must be one of {MATERIALS} or None, got {self.material!r}")
        if self.parent_object is not None and not isinstance(self.parent_object, str):
            raise ValueError(f"FragmentRecord.parent_object: must be a string or None, got {self.parent_object!r}")
        if not isinstance(self.sampling, SamplingInfo):
            raise ValueError(f"FragmentRecord.sampling: must be a SamplingInfo, got {type(self.sampling).__name__}")
        # A non-finite scale used to surface much later as "contour has zero area" (inf * 0 = nan).
        self.mm_per_px = v.finite_positive("FragmentRecord.mm_per_px", self.mm_per_px)
        self.mask = v.mask_2d("FragmentRecord.mask", self.mask)
        if self.rgb is not None:
            rgb = self.rgb
            if not (isinstance(rgb, np.ndarray) and rgb.dtype == np.uint8 and rgb.shape == (*self.mask.shape, 3)):
                got = f"{rgb.dtype} {rgb.shape}" if isinstance(rgb, np.ndarray) else type(rgb).__name__
                raise ValueError(f"FragmentRecord.rgb: expected uint8 {(*self.mask.shape, 3)} (the mask's size), "
                                 f"got {got}")
        for i, prof in enumerate(self.tactile):
            if not isinstance(prof, TactileProfile):
                raise ValueError(f"FragmentRecord.tactile[{i}]: expected a TactileProfile, got {type(prof).__name__}")
            v.finite_positive(f"FragmentRecord.tactile[{i}].mm_per_px", prof.mm_per_px)
        if self.contour_mm is None:
            try:
                self.contour_mm = mask_to_contour(self.mask) * self.mm_per_px
            except ValueError as e:  # e.g. a single-pixel mask has no usable outline
                raise ValueError(f"FragmentRecord.mask: {e}") from None
        self.contour_mm = v.points_2d("FragmentRecord.contour_mm", self.contour_mm)


# --- array codecs -------------------------------------------------------------------------------

def encode_png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(img))
    if not ok:
        raise ValueError(f"encode_png: cannot encode array of shape {img.shape} dtype {img.dtype}")
    return buf.tobytes()


def decode_png(data: bytes) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:  # cv2 signals undecodable bytes with None, not an exception
        raise ValueError("decode_png: not a decodable PNG")
    return img


def encode_npz(**arrays: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def decode_npz(data: bytes) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _encode_profile(p: TactileProfile) -> bytes:
    arrays = {"contact_mask": p.contact_mask.astype(bool), "edge_mask": p.edge_mask.astype(bool),
              "gradient": p.gradient.astype(np.float32), "height_mm": p.height_mm.astype(np.float32)}
    if p.pose is not None:
        arrays["pose"] = np.asarray(p.pose, dtype=np.float64)
    if p.rgb is not None:
        arrays["rgb"] = np.asarray(p.rgb)
    return encode_npz(**arrays)


def _decode_profile(data: bytes, mm_per_px: float, meta: str) -> TactileProfile:
    a = decode_npz(data)
    return TactileProfile(contact_mask=a["contact_mask"], edge_mask=a["edge_mask"], gradient=a["gradient"],
                          height_mm=a["height_mm"], mm_per_px=mm_per_px, pose=a.get("pose"),
                          rgb=a.get("rgb"), meta=json.loads(meta))


def _record_arrays(rec: FragmentRecord) -> Iterator[tuple[str, str, bytes]]:
    """(name, codec, blob) per stored array; a generator so encoding happens inside the transaction."""
    yield "mask", "png", encode_png((rec.mask > 0).astype(np.uint8) * 255)
    yield "contour_mm", "npz", encode_npz(points=np.asarray(rec.contour_mm, dtype=np.float64))
    if rec.rgb is not None:
        yield "rgb", "png", encode_png(np.asarray(rec.rgb, dtype=np.uint8))
    if rec.fused is not None:
        f = rec.fused
        yield "fused_contour", "npz", encode_npz(points_mm=f.points_mm, source=f.source, height_mm=f.height_mm,
                                                 gradient=f.gradient, profile_index=f.profile_index)


def _n_arrays(rec: FragmentRecord) -> int:
    return 2 + (rec.rgb is not None) + (rec.fused is not None)


def _template_row(t: ShapeTemplate) -> tuple[int, float, float, float, float, bytes]:
    pts = np.ascontiguousarray(t.points, dtype="<f8")
    return len(pts), float(t.centroid[0]), float(t.centroid[1]), float(t.area), float(t.radius), pts.tobytes()


@dataclass(frozen=True)
class CandidateRow:
    id: str
    material: str | None
    parent_object: str | None
    descriptor: ShapeDescriptor


@dataclass(frozen=True)
class DescriptorTable:
    """Every fragment's prefilter columns as arrays (row i is fragment ``ids[i]``; ids sorted)."""

    ids: list[str]
    material: np.ndarray  # (n,) object: str or None
    parent_object: np.ndarray  # (n,) object: str or None
    area_mm2: np.ndarray  # (n,) float64
    perimeter_mm: np.ndarray  # (n,) float64
    hu: np.ndarray  # (n, 7) float64


class FragmentDB:
    """The fragment database. Use as a context manager or call ``close``."""

    def __init__(self, path: str | Path = ":memory:") -> None:
        self.path = str(path)
        if self.path != ":memory:":
            p = Path(self.path).expanduser()
            if p.is_dir():
                raise FragmentDBError(f"FragmentDB {p}: is a directory, not a database file")
            if not p.parent.is_dir():
                raise FragmentDBError(f"FragmentDB {p}: parent folder {p.parent} does not exist")
            self.path = str(p)
        self._writes = 0  # commits through this connection (PRAGMA data_version only sees other connections')
        # Autocommit mode: transactions are explicit, so a failed insert can never be half-committed
        # by the driver's implicit transaction handling.
        try:
            self._conn = sqlite3.connect(self.path, isolation_level=None)
        except sqlite3.Error as e:
            raise FragmentDBError(f"FragmentDB {self.path}: cannot open ({e})") from None
        try:
            # Read the schema before any PRAGMA that writes (WAL): a file that is not SQLite is refused
            # untouched, with no -wal/-shm files left next to it.
            self._conn.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()
            self._conn.execute("PRAGMA foreign_keys = ON")
            if self.path != ":memory:":
                self._conn.execute("PRAGMA journal_mode = WAL")
                self._conn.execute("PRAGMA synchronous = NORMAL")
            self._migrate()
        except sqlite3.DatabaseError as e:
            self._conn.close()
            raise FragmentDBError(f"FragmentDB {self.path}: not a usable SQLite database ({e})") from None
        except FragmentDBError:
            self._conn.close()
            raise

    # --- lifecycle ---
    def __enter__(self) -> FragmentDB:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._conn.close()

    def _migrate(self) -> None:
        c = self._conn
        c.execute("CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL, applied_at TEXT NOT NULL)")
        current = c.execute("SELECT COALESCE(MAX(version), 0) FROM schema_version").fetchone()[0]
        if current > SCHEMA_VERSION:
            raise FragmentDBError(f"FragmentDB {self.path}: database schema v{current} is newer than this code "
                                  f"(v{SCHEMA_VERSION})")
        for version in range(current + 1, SCHEMA_VERSION + 1):
            c.execute("BEGIN IMMEDIATE")
            try:
                for stmt in MIGRATIONS[version - 1]:
                    c.execute(stmt)
                c.execute("INSERT INTO schema_version VALUES (?, ?)",
                          (version, datetime.now(UTC).isoformat(timespec="seconds")))
                c.execute("COMMIT")
            except BaseException:
                c.execute("ROLLBACK")
                raise

    @property
    def schema_version(self) -> int:
        return int(self._conn.execute("SELECT MAX(version) FROM schema_version").fetchone()[0])

    # --- writes ---
    def insert(self, rec: FragmentRecord) -> None:
        """Insert one fragment atomically; raises ValueError if the id exists or a field is invalid."""
        rec.validate()  # a field set after construction (rec.mm_per_px = inf) must not reach the file
        d = contour_descriptor(rec.contour_mm)
        template = _template_row(ShapeTemplate.from_contour(rec.contour_mm, TEMPLATE_POINTS))
        c = self._conn
        c.execute("BEGIN IMMEDIATE")
        try:
            c.execute(
                "INSERT INTO fragments (id, parent_object, material, mm_per_px, area_mm2, perimeter_mm,"
                " hu1, hu2, hu3, hu4, hu5, hu6, hu7, n_arrays, n_profiles, sampled_at, source, sensor, notes,"
                " created_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (rec.id, rec.parent_object, rec.material, float(rec.mm_per_px), d.area_mm2, d.perimeter_mm,
                 *d.hu, _n_arrays(rec), len(rec.tactile), rec.sampling.timestamp, rec.sampling.source,
                 rec.sampling.sensor, rec.sampling.notes, datetime.now(UTC).isoformat(timespec="seconds")))
            for name, codec, blob in _record_arrays(rec):
                c.execute("INSERT INTO fragment_arrays VALUES (?, ?, ?, ?)", (rec.id, name, codec, blob))
            for i, prof in enumerate(rec.tactile):
                c.execute("INSERT INTO tactile_profiles VALUES (?, ?, ?, ?, ?)",
                          (rec.id, i, float(prof.mm_per_px), _encode_profile(prof),
                           json.dumps(prof.meta, default=str)))
            c.execute("INSERT INTO retrieval_templates VALUES (?, ?, ?, ?, ?, ?, ?)", (rec.id, *template))
            c.execute("COMMIT")
            self._writes += 1
        except sqlite3.IntegrityError as exc:
            c.execute("ROLLBACK")
            if rec.id in self:
                raise ValueError(f"FragmentDB.insert: fragment id {rec.id!r} already exists") from exc
            raise
        except BaseException:
            c.execute("ROLLBACK")
            raise

    def delete(self, fragment_id: str) -> None:
        c = self._conn
        c.execute("BEGIN IMMEDIATE")
        try:
            c.execute("DELETE FROM fragments WHERE id = ?", (fragment_id,))
            c.execute("COMMIT")
            self._writes += 1
        except BaseException:
            c.execute("ROLLBACK")
            raise

    # --- reads ---
    def change_token(self) -> tuple[int, int]:
        """Changes whenever a write is committed, through this connection or any other.

        In-memory indexes built from this database (``reassembly.retrieval_index``) compare it per query
        and rebuild when it moved.
        """
        return self._writes, int(self._conn.execute("PRAGMA data_version").fetchone()[0])

    def __contains__(self, fragment_id: object) -> bool:
        return self._conn.execute("SELECT 1 FROM fragments WHERE id = ?", (fragment_id,)).fetchone() is not None

    def __len__(self) -> int:
        return int(self._conn.execute("SELECT COUNT(*) FROM fragments").fetchone()[0])

    def ids(self, material: str | None = None, parent_object: str | None = None) -> list[str]:
        sql, args = "SELECT id FROM fragments WHERE 1 = 1", []
        if material is not None:
            sql += " AND material = ?"
            args.append(material)
        if parent_object is not None:
            sql += " AND parent_object = ?"
            args.append(parent_object)
        return [r[0] for r in self._conn.execute(sql + " ORDER BY id", args)]

    def _array(self, fragment_id: str, name: str) -> np.ndarray | dict[str, np.ndarray] | None:
        row = self._conn.execute("SELECT codec, data FROM fragment_arrays WHERE fragment_id = ? AND name = ?",
                                 (fragment_id, name)).fetchone()
        if row is None:
            return None
        try:
            return decode_png(row[1]) if row[0] == "png" else decode_npz(row[1])
        except (ValueError, OSError, KeyError) as e:  # a damaged blob: say which fragment and array
            raise FragmentDBError(f"FragmentDB {self.path}: fragment {fragment_id!r} array {name!r} cannot be "
                                  f"decoded ({str(e).splitlines()[0] if str(e) else type(e).__name__})") from None

    def contour(self, fragment_id: str) -> np.ndarray:
        """The stored visual contour in mm (the only array retrieval needs)."""
        arr = self._array(fragment_id, "contour_mm")
        if arr is None:
            raise KeyError(f"FragmentDB.contour: no fragment {fragment_id!r}")
        return arr["points"]

    def get(self, fragment_id: str) -> FragmentRecord:
        row = self._conn.execute(
            "SELECT parent_object, material, mm_per_px, sampled_at, source, sensor, notes FROM fragments"
            " WHERE id = ?", (fragment_id,)).fetchone()
        if row is None:
            raise KeyError(f"FragmentDB.get: no fragment {fragment_id!r}")
        parent, material, mm_per_px, sampled_at, source, sensor, notes = row
        mask = self._array(fragment_id, "mask") > 0
        rgb = self._array(fragment_id, "rgb")
        fz = self._array(fragment_id, "fused_contour")
        fused = None if fz is None else FusedContour(fz["points_mm"], fz["source"], fz["height_mm"], fz["gradient"],
                                                     fz["profile_index"])
        profiles = [_decode_profile(data, mpp, meta) for data, mpp, meta in self._conn.execute(
            "SELECT data, mm_per_px, meta FROM tactile_profiles WHERE fragment_id = ? ORDER BY idx", (fragment_id,))]
        return FragmentRecord(id=fragment_id, mask=mask, mm_per_px=mm_per_px, material=material,
                              parent_object=parent,
                              sampling=SamplingInfo(source=source, sensor=sensor, notes=notes, timestamp=sampled_at),
                              rgb=rgb, contour_mm=self.contour(fragment_id), tactile=profiles, fused=fused)

    def prefilter(self, desc: ShapeDescriptor, area_tol: float = 0.25, hu1_tol: float = 0.15,
                  material: str | None = None, limit: int | None = None) -> list[CandidateRow]:
        """Fragments whose area is within ``area_tol`` (relative) and log-Hu1 within ``hu1_tol``.

        Both ranges hit indexes; the rows are then ranked by descriptor distance and cut to ``limit``.
        """
        sql = ("SELECT id, material, parent_object, area_mm2, perimeter_mm, hu1, hu2, hu3, hu4, hu5, hu6, hu7"
               " FROM fragments WHERE area_mm2 BETWEEN ? AND ? AND hu1 BETWEEN ? AND ?")
        args: list[object] = [desc.area_mm2 / (1 + area_tol), desc.area_mm2 * (1 + area_tol),
                              desc.hu[0] - hu1_tol, desc.hu[0] + hu1_tol]
        if material is not None:
            sql += " AND material = ?"
            args.append(material)
        rows = [CandidateRow(r[0], r[1], r[2], ShapeDescriptor(r[3], r[4], tuple(r[5:12])))
                for r in self._conn.execute(sql, args)]
        rows.sort(key=lambda r: desc.distance(r.descriptor))
        return rows if limit is None else rows[:limit]

    def descriptor_table(self) -> DescriptorTable:
        """All fragments' prefilter descriptors in one scan (what an in-memory retrieval index is built from)."""
        rows = self._conn.execute("SELECT id, material, parent_object, area_mm2, perimeter_mm, hu1, hu2, hu3, hu4,"
                                  " hu5, hu6, hu7 FROM fragments ORDER BY id").fetchall()
        num = np.array([r[3:] for r in rows], dtype=np.float64).reshape(len(rows), 9)
        return DescriptorTable(ids=[r[0] for r in rows], material=np.array([r[1] for r in rows], dtype=object),
                               parent_object=np.array([r[2] for r in rows], dtype=object),
                               area_mm2=num[:, 0].copy(), perimeter_mm=num[:, 1].copy(),
                               hu=np.ascontiguousarray(num[:, 2:]))

    def stored_templates(self, fragment_ids: list[str], n_points: int = TEMPLATE_POINTS) -> dict[str, ShapeTemplate]:
        """Retrieval templates of these fragments stored at ``n_points`` (those without one are absent).

        Bit-identical to ``ShapeTemplate.from_contour(self.contour(id), n_points)``; one indexed SELECT
        per 500 ids instead of an npz decode and a resampling per fragment.
        """
        out: dict[str, ShapeTemplate] = {}
        ids = list(fragment_ids)
        for i in range(0, len(ids), 500):  # below SQLite's bound-parameter limit on every build
            chunk = ids[i:i + 500]
            sql = ("SELECT fragment_id, n_points, centroid_x, centroid_y, area, radius, points"
                   f" FROM retrieval_templates WHERE n_points = ? AND fragment_id IN ({','.join('?' * len(chunk))})")
            for fid, n, cx, cy, area, radius, blob in self._conn.execute(sql, [n_points, *chunk]):
                if len(blob) != 16 * n:
                    raise FragmentDBError(f"FragmentDB {self.path}: fragment {fid!r} retrieval template holds "
                                          f"{len(blob)} bytes, expected {16 * n} for {n} points")
                pts = np.frombuffer(blob, dtype="<f8").reshape(n, 2).astype(np.float64)  # owned, writable copy
                out[fid] = ShapeTemplate(points=pts, centroid=np.array([cx, cy]), area=area, radius=radius)
        return out

    def verify(self) -> list[str]:
        """Consistency problems (empty list when the database is sound).

        A malformed file is reported as a problem, not raised: verify is what one runs on a suspect file.
        """
        try:
            return self._verify()
        except sqlite3.DatabaseError as e:
            return [f"{self.path}: database is malformed ({e})"]

    def _verify(self) -> list[str]:
        problems = [f"{self.path}: {r[0]}" for r in self._conn.execute("PRAGMA integrity_check") if r[0] != "ok"]
        problems += [f"foreign key violation in {r[0]}" for r in self._conn.execute("PRAGMA foreign_key_check")]
        for fid, n_arr, n_prof, got_arr, got_prof in self._conn.execute(
                "SELECT f.id, f.n_arrays, f.n_profiles,"
                " (SELECT COUNT(*) FROM fragment_arrays a WHERE a.fragment_id = f.id),"
                " (SELECT COUNT(*) FROM tactile_profiles t WHERE t.fragment_id = f.id) FROM fragments f"):
            if n_arr != got_arr or n_prof != got_prof:
                problems.append(f"fragment {fid!r}: {got_arr}/{n_arr} arrays, {got_prof}/{n_prof} profiles")
        problems += [f"fragment {fid!r}: retrieval template of {n} points holds {size} bytes" for fid, n, size in
                     self._conn.execute("SELECT fragment_id, n_points, LENGTH(points) FROM retrieval_templates"
                                        " WHERE LENGTH(points) != 16 * n_points")]
        return problems
