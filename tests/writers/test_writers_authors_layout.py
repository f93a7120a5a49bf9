from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from datagen.writers.atomic import atomic_save_npy, atomic_save_png
from datagen.writers.authors_layout import export_authors_layout, read_authors_layout
from datagen.writers.layout import DatasetFileError
from datagen.writers.sample import read_sample


def test_roundtrip(tmp_path: Path, make_dataset) -> None:
    root = make_dataset(tmp_path / "ds", [0, 1, 2], finalize=False)
    out = export_authors_layout(root, tmp_path / "authors")
    raw = np.load(out / "anno_mask" / "000001.npy")
    assert raw.dtype == np.uint8 and set(np.unique(raw).tolist()) == {0, 1}
    export_authors_layout(root, out)  # re-export over itself: no stray temp files
    assert not [p for p in out.rglob(".*")]
    items = list(read_authors_layout(out))
    assert [s for s, _, _ in items] == ["000000", "000001", "000002"]
    for stem, rgb, mask in items:
        s = read_sample(root, stem)
        assert np.array_equal(rgb, s.rgb)
        assert mask.dtype == np.uint8 and np.array_equal(mask, (s.instances > 0).astype(np.uint8))


@pytest.mark.parametrize("kind", ["bool", "255"])
def test_accepts_bool_and_255_masks(tmp_path: Path, kind: str) -> None:
    m = np.zeros((6, 8), bool)
    m[1:3, 2:5] = True
    atomic_save_png(tmp_path / "rgb" / "7.png", np.zeros((6, 8, 3), np.uint8))
    atomic_save_npy(tmp_path / "anno_mask" / "7.npy", m if kind == "bool" else m.astype(np.uint8) * 255)
    [(stem, _rgb, mask)] = list(read_authors_layout(tmp_path))
    assert stem == "7" and np.array_equal(mask, m.astype(np.uint8))


def test_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(DatasetFileError, match="missing directory"):
        read_authors_layout(tmp_path)
    atomic_save_png(tmp_path / "rgb" / "1.png", np.zeros((6, 8, 3), np.uint8))
    atomic_save_png(tmp_path / "rgb" / "2.png", np.zeros((6, 8, 3), np.uint8))
    atomic_save_npy(tmp_path / "anno_mask" / "1.npy", np.zeros((5, 8), np.uint8))
    with pytest.raises(DatasetFileError, match=r"1 rgb without mask \(e.g. \['2'\]\)"):
        read_authors_layout(tmp_path)
    (tmp_path / "rgb" / "2.png").unlink()
    with pytest.raises(DatasetFileError, match=r"mask shape \(5, 8\) does not match rgb shape \(6, 8\)"):
        list(read_authors_layout(tmp_path))
    atomic_save_npy(tmp_path / "anno_mask" / "1.npy", np.full((6, 8), 3, np.uint8))
    with pytest.raises(DatasetFileError, match="neither 0/1 nor 0/255"):
        list(read_authors_layout(tmp_path))


def test_export_empty(tmp_path: Path) -> None:
    (tmp_path / "ds").mkdir()
    with pytest.raises(ValueError, match="no complete samples"):
        export_authors_layout(tmp_path / "ds", tmp_path / "out")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_reexport_replaces_the_old_export_whole(tmp_path: Path, make_dataset) -> None:
    root = make_dataset(tmp_path / "ds", [0, 1])
    out = export_authors_layout(root, tmp_path / "authors")
    (root / "meta" / "000001.json").unlink()  # the sample is gone: a new export must not keep it
    export_authors_layout(root, out)
    assert sorted(p.name for p in (out / "rgb").iterdir()) == ["000000.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["authors", "ds"]


def test_failed_export_keeps_the_earlier_export(tmp_path: Path, make_dataset) -> None:
    root = make_dataset(tmp_path / "ds", [0, 1])
    out = export_authors_layout(root, tmp_path / "authors")
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    img = root / "images" / "000001.png"
    # Truncated (the manifest and the decoder both object); replaced, not edited: the old export links it.
    (tmp_path / "cut.png").write_bytes(img.read_bytes()[:100])
    os.replace(tmp_path / "cut.png", img)
    with pytest.raises(DatasetFileError, match="000001.png"):
        export_authors_layout(root, out)
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["authors", "ds"]
