from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from datagen.writers import atomic
from datagen.writers.atomic import (
    atomic_save_npy,
    atomic_save_png,
    atomic_write_bytes,
    atomic_write_json,
    cleanup_partial,
)
from datagen.writers.readers import read_png


def _names(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir())


def test_replace_failure_leaves_old_file_and_no_temp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "meta" / "x.json"
    atomic_write_json(target, {"v": 1})

    def boom(src: str, dst: str) -> None:
        raise OSError("simulated kill before rename")

    monkeypatch.setattr(atomic.os, "replace", boom)
    with pytest.raises(OSError, match="simulated"):
        atomic_write_json(target, {"v": 2})
    assert json.loads(target.read_text()) == {"v": 1}
    assert _names(target.parent) == ["x.json"]


def test_interrupt_mid_write_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real_fsync = os.fsync

    def interrupted(fd: int) -> None:
        raise KeyboardInterrupt  # a Ctrl-C between write and rename

    monkeypatch.setattr(atomic.os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        atomic_write_bytes(tmp_path / "a.png", b"x" * 1000)
    monkeypatch.setattr(atomic.os, "fsync", real_fsync)
    assert _names(tmp_path) == []


def test_cleanup_partial_removes_only_temp_files(tmp_path: Path) -> None:
    atomic_write_bytes(tmp_path / "images" / "000001.png", b"data")
    # What a SIGKILL between write and rename leaves behind:
    stray = atomic.temp_path_for(tmp_path / "images" / "000002.png")
    stray.write_bytes(b"half")
    assert stray.name.startswith(".000002.png")
    removed = cleanup_partial(tmp_path)
    assert removed == [stray]
    assert _names(tmp_path / "images") == ["000001.png"]


def test_png_rgb_order_and_uint16(tmp_path: Path) -> None:
    rgb = np.zeros((4, 5, 3), np.uint8)
    rgb[..., 0] = 200  # pure red in RGB order
    atomic_save_png(tmp_path / "c.png", rgb)
    back = read_png(tmp_path / "c.png", color=True)
    assert np.array_equal(back, rgb)
    ids = np.arange(20, dtype=np.uint16).reshape(4, 5) * 3000
    atomic_save_png(tmp_path / "i.png", ids)
    back16 = read_png(tmp_path / "i.png")
    assert back16.dtype == np.uint16 and np.array_equal(back16, ids)


def test_png_rejects_bad_dtype(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="uint8 or uint16, got float32"):
        atomic_save_png(tmp_path / "f.png", np.zeros((3, 3), np.float32))
    with pytest.raises(ValueError, match="single-channel"):
        atomic_save_png(tmp_path / "f.png", np.zeros((3, 3, 3), np.uint16))
    assert not (tmp_path / "f.png").exists()


def test_json_numpy_and_nan(tmp_path: Path) -> None:
    p = atomic_write_json(tmp_path / "n.json", {"a": np.int64(3), "b": np.float32(0.5), "m": np.eye(2),
                                                 "t": np.bool_(True)})
    assert json.loads(p.read_text()) == {"a": 3, "b": 0.5, "m": [[1.0, 0.0], [0.0, 1.0]], "t": True}
    with pytest.raises(ValueError, match="NaN"):
        atomic_write_json(tmp_path / "nan.json", {"x": float("nan")})
    assert _names(tmp_path) == ["n.json"]


def test_npy_roundtrip(tmp_path: Path) -> None:
    arr = np.random.default_rng(0).random((3, 4)).astype(np.float32)
    atomic_save_npy(tmp_path / "d.npy", arr)
    assert np.array_equal(np.load(tmp_path / "d.npy"), arr)
