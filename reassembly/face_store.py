"""Face patches and edge profiles per fragment, stored next to the FragmentDB in its own SQLite file.

The indexing stage (paper section V, experiment 5 (b)) touches every fragment's fracture edges with
side presses; what it keeps for matching is, per fragment,

* its face patches (``reassembly.face_match.FacePatch``: the high-passed relief of each press on a
  (z, s) grid, with the press pose as the robot believed it), in the frame of the fragment's stored
  mask (mm, mask pixel (0, 0) at the origin: the frame of ``visual_contour_mm(record.mask, mm_per_px)``);
* its *edge profile*: the outline the plan worked on (N x 2 mm, same frame), which points of it are
  broken (what the presses were planned over) and which the presses actually touched, and the
  sampling report (coverage, grasps, rig seconds).

Two tables in the database file, ``face_patches`` and ``edge_profiles``, each row tied to
``fragments(id)`` with ``ON DELETE CASCADE``: a fragment deleted through ``FragmentDB.delete`` takes its
faces with it. This module opens the file with its own ``sqlite3`` connection and never touches
FragmentDB's tables; the file must already hold a FragmentDB (open it with ``FragmentDB`` first).
Writes are one transaction per fragment, so a failed ``put`` leaves the previous rows as they were.
"""
from __future__ import annotations

import io
import json
import sqlite3
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from reassembly.face_match import FacePatch

_TABLES = (
    """CREATE TABLE IF NOT EXISTS face_patches (
        fragment_id TEXT NOT NULL REFERENCES fragments(id) ON DELETE CASCADE,
        idx INTEGER NOT NULL,
        step_mm REAL NOT NULL, s0_mm REAL NOT NULL, z0_mm REAL NOT NULL,
        pose TEXT NOT NULL,
        relief BLOB NOT NULL,
        meta TEXT NOT NULL,
        recess BLOB,
        PRIMARY KEY (fragment_id, idx))""",
    """CREATE TABLE IF NOT EXISTS edge_profiles (
        fragment_id TEXT PRIMARY KEY REFERENCES fragments(id) ON DELETE CASCADE,
        arrays BLOB NOT NULL,
        report TEXT NOT NULL)""",
)


class FaceStoreError(ValueError):
    """A bad path, file or value for the face store (one line, naming the field or file)."""


@dataclass
class EdgeProfile:
    """The outline the edge-sampling plan covered, in the stored mask's frame (mm)."""

    contour_mm: np.ndarray  # (N, 2)
    broken: np.ndarray  # (N,) bool: points on the fracture (planned over)
    touched: np.ndarray  # (N,) bool: points some press actually touched
    report: dict[str, Any] = field(default_factory=dict)

    def coverage(self) -> float:
        """Touched share of the broken outline's length (1.0 when nothing is broken)."""
        from reassembly.geometry import vertex_lengths

        length = vertex_lengths(self.contour_mm)
        total = float(length[self.broken].sum())
        return float(length[self.broken & self.touched].sum() / total) if total > 0 else 1.0


def _vec2(name: str, value: Any) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.shape != (2,) or not np.isfinite(a).all():
        raise FaceStoreError(f"FacePatch.{name}: expected 2 finite numbers, got {np.asarray(value).tolist()!r}")
    return a


def _check_patch(k: int, p: Any) -> None:
    if not isinstance(p, FacePatch):
        raise FaceStoreError(f"face_store.put: patches[{k}] is a {type(p).__name__}, not a FacePatch")
    r = np.asarray(p.relief)
    if r.ndim != 2 or r.size == 0 or not np.issubdtype(r.dtype, np.floating):
        raise FaceStoreError(f"FacePatch.relief (patches[{k}]): expected a non-empty 2D float array, got "
                             f"shape {r.shape} dtype {r.dtype}")
    if np.isinf(r).any():
        raise FaceStoreError(f"FacePatch.relief (patches[{k}]): holds inf (NaN marks untouched cells)")
    for name in ("step_mm", "s0_mm", "z0_mm"):
        v = getattr(p, name)
        if not (isinstance(v, int | float | np.floating) and np.isfinite(v)):
            raise FaceStoreError(f"FacePatch.{name} (patches[{k}]): must be a finite number, got {v!r}")
    if not p.step_mm > 0:
        raise FaceStoreError(f"FacePatch.step_mm (patches[{k}]): must be > 0, got {p.step_mm!r}")
    for name in ("centre_mm", "axis", "normal"):
        _vec2(f"{name} (patches[{k}])", getattr(p, name))
    if p.recess is not None and np.shape(p.recess) != r.shape:
        raise FaceStoreError(f"FacePatch.recess (patches[{k}]): shape {np.shape(p.recess)} is not the relief's "
                             f"{r.shape}")


def _npy(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(a), allow_pickle=False)
    return buf.getvalue()


def _json(name: str, obj: Any) -> str:
    def default(o: Any) -> Any:
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, np.generic):
            return o.item()
        raise TypeError(type(o).__name__)

    try:
        return json.dumps(obj, default=default, allow_nan=True)
    except (TypeError, ValueError) as e:
        raise FaceStoreError(f"face_store.put: {name} is not JSON-serialisable ({e})") from None


class FaceStore:
    """Per-fragment face patches and edge profiles in a FragmentDB file. Use as a context manager."""

    def __init__(self, path: str | Path) -> None:
        p = Path(path).expanduser()
        if str(path) == ":memory:":
            raise FaceStoreError("face_store: ':memory:' cannot be shared with a FragmentDB; give the database file")
        if p.is_dir():
            raise FaceStoreError(f"face_store {p}: is a directory, not a database file")
        if not p.is_file():
            raise FaceStoreError(f"face_store {p}: no such database file (create it with FragmentDB first)")
        self.path = str(p)
        try:
            self._conn = sqlite3.connect(self.path, isolation_level=None)
        except sqlite3.Error as e:
            raise FaceStoreError(f"face_store {p}: cannot open ({e})") from None
        try:
            # Read before writing anything: a file that is not SQLite is refused untouched.
            names = {r[0] for r in self._conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
            if "fragments" not in names:
                raise FaceStoreError(f"face_store {p}: no 'fragments' table (not a FragmentDB file; open it with "
                                     "FragmentDB first)")
            self._conn.execute("PRAGMA foreign_keys = ON")
            self._conn.execute("BEGIN IMMEDIATE")
            for stmt in _TABLES:
                self._conn.execute(stmt)
            cols = {r[1] for r in self._conn.execute("PRAGMA table_info(face_patches)")}
            if "recess" not in cols:  # a store written before patches carried their recess: it reads as None
                self._conn.execute("ALTER TABLE face_patches ADD COLUMN recess BLOB")
            self._conn.execute("COMMIT")
        except sqlite3.DatabaseError as e:
            self._conn.close()
            raise FaceStoreError(f"face_store {p}: not a usable SQLite database ({e})") from None
        except FaceStoreError:
            self._conn.close()
            raise

    def __enter__(self) -> FaceStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._conn.close()

    # --- writes ---
    def put(self, fragment_id: str, patches: Sequence[FacePatch], profile: EdgeProfile | None = None) -> None:
        """Store (replace) one fragment's patches and profile in one transaction; validated first."""
        if not isinstance(fragment_id, str) or not fragment_id:
            raise FaceStoreError(f"face_store.put: fragment_id must be a non-empty string, got {fragment_id!r}")
        patches = list(patches)
        for k, p in enumerate(patches):
            _check_patch(k, p)
        rows = [(fragment_id, k, float(p.step_mm), float(p.s0_mm), float(p.z0_mm),
                 _json("pose", {"centre_mm": _vec2("centre_mm", p.centre_mm).tolist(),
                                "axis": _vec2("axis", p.axis).tolist(), "normal": _vec2("normal", p.normal).tolist()}),
                 _npy(np.asarray(p.relief, dtype=np.float32)), _json(f"patches[{k}].meta", p.meta),
                 None if p.recess is None else _npy(np.asarray(p.recess, dtype=np.float32)))
                for k, p in enumerate(patches)]
        prof_row = None
        if profile is not None:
            c = np.asarray(profile.contour_mm, dtype=np.float64)
            if c.ndim != 2 or c.shape[1] != 2 or len(c) < 3 or not np.isfinite(c).all():
                raise FaceStoreError(f"EdgeProfile.contour_mm: expected (N >= 3, 2) finite mm, got shape {c.shape}")
            flags = {}
            for name in ("broken", "touched"):
                f = np.asarray(getattr(profile, name))
                if f.shape != (len(c),) or f.dtype != bool:
                    raise FaceStoreError(f"EdgeProfile.{name}: expected ({len(c)},) bool, got shape {f.shape} "
                                         f"dtype {f.dtype}")
                flags[name] = f
            buf = io.BytesIO()
            np.savez(buf, contour_mm=c, **flags)
            prof_row = (fragment_id, buf.getvalue(), _json("EdgeProfile.report", profile.report))
        conn = self._conn
        if conn.execute("SELECT 1 FROM fragments WHERE id = ?", (fragment_id,)).fetchone() is None:
            raise FaceStoreError(f"face_store.put: fragment {fragment_id!r} is not in the FragmentDB (insert it first)")
        conn.execute("BEGIN IMMEDIATE")
        try:
            conn.execute("DELETE FROM face_patches WHERE fragment_id = ?", (fragment_id,))
            conn.executemany("INSERT INTO face_patches (fragment_id, idx, step_mm, s0_mm, z0_mm, pose, relief, meta, "
                             "recess) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)", rows)
            if prof_row is not None:
                conn.execute("INSERT OR REPLACE INTO edge_profiles VALUES (?, ?, ?)", prof_row)
            conn.execute("COMMIT")
        except BaseException:
            conn.execute("ROLLBACK")
            raise

    # --- reads ---
    def ids(self) -> list[str]:
        """Fragments with stored patches or a profile."""
        q = "SELECT fragment_id FROM face_patches UNION SELECT fragment_id FROM edge_profiles ORDER BY 1"
        return [r[0] for r in self._conn.execute(q)]

    def __contains__(self, fragment_id: object) -> bool:
        return fragment_id in self.ids()

    def patches(self, fragment_id: str) -> list[FacePatch]:
        """The fragment's patches in stored order (empty when it has none)."""
        out = []
        for step, s0, z0, pose, blob, meta, rblob in self._conn.execute(
                "SELECT step_mm, s0_mm, z0_mm, pose, relief, meta, recess FROM face_patches WHERE fragment_id = ? "
                "ORDER BY idx", (fragment_id,)):
            pz = json.loads(pose)
            relief = np.load(io.BytesIO(blob), allow_pickle=False).astype(np.float64)
            recess = None if rblob is None else np.load(io.BytesIO(rblob), allow_pickle=False).astype(np.float64)
            out.append(FacePatch(relief, float(step), float(s0), float(z0), np.asarray(pz["centre_mm"], float),
                                 np.asarray(pz["axis"], float), np.asarray(pz["normal"], float), json.loads(meta),
                                 recess=recess))
        return out

    def profile(self, fragment_id: str) -> EdgeProfile | None:
        row = self._conn.execute("SELECT arrays, report FROM edge_profiles WHERE fragment_id = ?",
                                 (fragment_id,)).fetchone()
        if row is None:
            return None
        with np.load(io.BytesIO(row[0]), allow_pickle=False) as z:
            return EdgeProfile(z["contour_mm"], z["broken"], z["touched"], json.loads(row[1]))
