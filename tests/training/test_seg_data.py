from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from training.datamodules.datamodule import SegmentationDataModule
from training.datamodules.datasets import discover, load_sample, read_mask, split_samples
from training.datamodules.toy import make_toy_dataset
from training.errors import TransFragInputError


def test_discover_both_layouts(ours_root: Path, k27_root: Path) -> None:
    ours, k27 = discover(ours_root), discover(k27_root)
    assert len(ours) == 8 and len(k27) == 6
    img, mask = load_sample(k27[0])
    assert img.shape == (60, 80, 3) and mask.shape == (60, 80) and mask.dtype == bool and mask.any()
    assert ours[0].meta["seed"] == 3


def test_incomplete_samples_are_skipped(tmp_path: Path) -> None:
    root = make_toy_dataset(tmp_path / "d", "ours", n=4)
    (root / "meta" / "00001.json").unlink()  # generator had not finished this one
    assert [s.stem for s in discover(root)] == ["00000", "00002", "00003"]


def test_split_is_seeded_and_disjoint(ours_root: Path, tmp_path: Path) -> None:
    samples = discover(ours_root)
    a, b = split_samples(samples, seed=7), split_samples(samples, seed=7)
    assert [s.stem for s in a["val"]] == [s.stem for s in b["val"]]
    stems = [s.stem for part in a.values() for s in part]
    assert sorted(stems) == sorted(s.stem for s in samples)
    spec = tmp_path / "split.json"
    spec.write_text(json.dumps({"train": ["00000", "00001"], "val": ["00002"], "test": []}))
    assert [s.stem for s in split_samples(samples, split_file=spec)["val"]] == ["00002"]
    spec.write_text(json.dumps({"train": ["nope"]}))
    with pytest.raises(TransFragInputError, match="unknown stem 'nope'"):
        split_samples(samples, split_file=spec)


@pytest.mark.parametrize("encoding", ["bool", "01", "0255"])
def test_npy_mask_encodings(tmp_path: Path, encoding: str) -> None:
    m = np.zeros((5, 6), bool)
    m[1:3, 2:4] = True
    arr = {"bool": m, "01": m.astype(np.uint8), "0255": m.astype(np.uint8) * 255}[encoding]
    np.save(tmp_path / "m.npy", arr)
    assert np.array_equal(read_mask(tmp_path / "m.npy"), m)


def test_missing_data_dir_is_one_line_naming_the_field(tmp_path: Path) -> None:
    with pytest.raises(TransFragInputError) as e:
        discover(tmp_path / "absent")
    assert "data.root=" in str(e.value) and "\n" not in str(e.value)


def test_wrong_mask_shape_names_the_file(tmp_path: Path) -> None:
    root = make_toy_dataset(tmp_path / "d", "transfrag27k", n=2, size=(48, 64))
    bad = root / "anno_mask" / "00001.npy"
    np.save(bad, np.zeros((480, 640), bool))
    samples = discover(root)
    with pytest.raises(TransFragInputError, match=r"00001\.npy: mask shape \(480, 640\)") as e:
        load_sample(samples[1])
    assert "\n" not in str(e.value)
    np.save(bad, np.zeros((48, 64, 3), np.uint8))
    with pytest.raises(TransFragInputError, match="mask must be 2-D"):
        load_sample(samples[1])


def test_non_binary_mask_is_refused(tmp_path: Path) -> None:
    root = make_toy_dataset(tmp_path / "d", "ours", n=1)
    cv2.imwrite(str(root / "masks" / "00000.png"), np.full((64, 64), 7, np.uint8))
    with pytest.raises(TransFragInputError, match="00000.png: mask is not binary"):
        load_sample(discover(root)[0])


def test_datamodule_batches(ours_root: Path) -> None:
    dm = SegmentationDataModule(str(ours_root), img_size=48, batch_size=3, num_workers=0, split_seed=1)
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    assert batch["image"].shape == (3, 3, 48, 48) and batch["mask"].shape == (3, 1, 48, 48)
    assert set(batch["mask"].unique().tolist()) <= {0.0, 1.0}
    val = next(iter(dm.val_dataloader()))
    assert val["image"].shape[1:] == (3, 48, 48)
