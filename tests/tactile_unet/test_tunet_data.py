from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from tests.tactile_unet.conftest import FRAME_HW, write_png
from training.datamodules.tactile import (
    TactileAugment,
    TactileDataModule,
    discover_tactile,
    load_tactile,
    split_by_fragment,
)
from training.errors import TransFragInputError


def test_split_is_by_fragment_and_seeded(sim_root: Path) -> None:
    items = discover_tactile(sim_root)
    assert len(items) == 12 and {it.layout for it in items} == {"sim"}
    splits = split_by_fragment(items, (0.6, 0.2, 0.2), seed=3)
    frags = {k: {it.fragment for it in v} for k, v in splits.items()}
    assert all(frags[k] for k in frags)
    assert not (frags["train"] & frags["val"]) and not (frags["train"] & frags["test"])
    assert not (frags["val"] & frags["test"])
    assert sum(len(v) for v in splits.values()) == len(items)  # every frame used exactly once
    # Both presses of a fragment travel together.
    assert all(len(v) == 2 * len(frags[k]) for k, v in splits.items())
    again = split_by_fragment(list(reversed(items)), (0.6, 0.2, 0.2), seed=3)
    assert {k: [it.frame_id for it in v] for k, v in again.items()} == {
        k: [it.frame_id for it in v] for k, v in splits.items()}
    assert split_by_fragment(items, (0.6, 0.2, 0.2), seed=4) != splits


def test_split_file(sim_root: Path, tmp_path: Path) -> None:
    items = discover_tactile(sim_root)
    frags = sorted({it.fragment for it in items})
    spec = tmp_path / "split.json"
    spec.write_text(json.dumps({"train": frags[:4], "val": frags[4:5], "test": frags[5:]}))
    out = split_by_fragment(items, split_file=spec)
    assert [len(out[k]) for k in ("train", "val", "test")] == [8, 2, 2]
    spec.write_text(json.dumps({"train": ["nope"]}))
    with pytest.raises(TransFragInputError, match="unknown fragment 'nope'"):
        split_by_fragment(items, split_file=spec)


def test_datamodule_batches_and_meta(sim_root: Path) -> None:
    dm = TactileDataModule(str(sim_root), input_size=(48, 64), frame_size=FRAME_HW, batch_size=3, num_workers=0,
                           split=(0.6, 0.2, 0.2), split_seed=1)
    dm.setup()
    batch = next(iter(dm.train_dataloader()))
    assert batch["image"].shape == (3, 6, 48, 64) and batch["mask"].shape == (3, 1, 48, 64)
    assert set(np.unique(batch["mask"].numpy())) <= {0.0, 1.0} and batch["mask"].sum() > 0
    assert all(isinstance(m, str) for m in batch["material"])
    meta = dm.data_meta()
    assert meta["split_by"] == "fragment" and meta["in_channels"] == 6 and len(meta["mean"]) == 6
    assert meta["export_meta"]["frame_size_hw"] == list(FRAME_HW)
    dm3 = TactileDataModule(str(sim_root), input_size=(48, 64), frame_size=None, use_difference=False, num_workers=0)
    dm3.setup()
    assert next(iter(dm3.val_dataloader()))["image"].shape[1] == 3


def test_folder_layout_reads_real_frames(folder_root: Path, sim_root: Path) -> None:
    items = discover_tactile(folder_root)
    assert {it.layout for it in items} == {"folder"} and len(items) == 12
    assert len({it.fragment for it in items}) == 6  # <fragment>_cNNN names are grouped by fragment
    rgb, bg, mask = load_tactile(items[0])
    assert rgb.shape == bg.shape == (*FRAME_HW, 3) and mask.dtype == bool and mask.any()
    _r, _b, sim_mask = load_tactile(discover_tactile(sim_root)[0])
    assert np.array_equal(mask, sim_mask)


def test_augment_keeps_physics() -> None:
    rng = np.random.default_rng(0)
    bg = np.full((40, 50, 3), 0.5, np.float32) + rng.uniform(-0.05, 0.05, (40, 50, 3)).astype(np.float32)
    frame = bg.copy()
    mask = np.zeros((40, 50), np.uint8)
    mask[10:20, 30:45] = 1
    frame[mask > 0] += np.float32([0.1, -0.05, 0.02])
    aug = TactileAugment(rotation_deg=5.0, hflip=1.0, vflip=0.0, brightness=0.15, contrast=0.15)
    f2, b2, m2 = aug(frame, bg, mask, np.random.default_rng(1))
    assert m2.sum() > 0.8 * mask.sum() and m2[:, :25].sum() > m2[:, 25:].sum()  # flipped with the frame
    # Outside the contact, frame and background are still identical: one photometric change for both.
    away = ~ndimage.binary_dilation(m2 > 0, iterations=2)
    assert np.abs(f2 - b2)[away].max() < 1e-6
    # No hue shift: the contact's colour change keeps its direction (only its scale changes).
    d = (f2 - b2)[m2 > 0].mean(0)
    cos = d @ np.float32([0.1, -0.05, 0.02]) / (np.linalg.norm(d) * np.linalg.norm([0.1, -0.05, 0.02]))
    assert cos > 0.95
    assert not {"hue", "blur_p", "crop_scale"} & set(TactileAugment.__dataclass_fields__)


def test_bad_inputs_one_line(tmp_path: Path, sim_root: Path) -> None:
    with pytest.raises(TransFragInputError, match="data.root=.*does not exist") as e:
        TactileDataModule(str(tmp_path / "missing")).setup()
    assert "\n" not in str(e.value)
    (tmp_path / "empty").mkdir()
    with pytest.raises(TransFragInputError, match="neither a simulated tactile dataset"):
        discover_tactile(tmp_path / "empty")
    with pytest.raises(TransFragInputError, match=r"frames are 80x60, data.frame_size says 320x240") as e:
        TactileDataModule(str(sim_root), frame_size=(240, 320), num_workers=0).setup()
    assert "\n" not in str(e.value)
    bad = tmp_path / "real"
    # Coloured: a grey-level (R = G = B) frame is refused before the size check (test_tunet_bitdepth.py).
    write_png(bad / "frames" / "a_c000.png", np.full((60, 80, 3), (90, 60, 120), np.uint8))
    write_png(bad / "masks" / "a_c000.png", np.zeros((60, 80), np.uint8))
    with pytest.raises(TransFragInputError, match="background.png"):
        discover_tactile(bad)
    write_png(bad / "background.png", np.full((30, 40, 3), (90, 60, 120), np.uint8))
    with pytest.raises(TransFragInputError, match="background is 40x30, frame is 80x60"):
        load_tactile(discover_tactile(bad)[0])
