"""Paired data: discovery in both layouts, fragment-disjoint splits, the imbalance, crops and bad inputs."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from reassembly.types import MATERIALS
from training.datamodules.material import (
    MaterialDataModule,
    MaterialPairDataset,
    discover_pairs,
    limit_tactile,
    split_fragments,
)
from training.errors import TransFragInputError
from training.infer.material_onnx import crop_fragment, resize_square, square_box


def _ids(recs: list) -> set[str]:
    return {r.fragment_id for r in recs}


def test_discover_generated_pairs(pairs_root: Path) -> None:
    recs = discover_pairs(pairs_root)
    assert len(recs) == 15 and all(len(r.visual) == 1 for r in recs)
    with_t = [r for r in recs if r.tactile]
    assert len(with_t) == 8 and all(len(r.tactile) == 2 for r in with_t)  # 7 fragments have no frame
    assert {r.material for r in recs} == set(MATERIALS)
    assert all(p.name.startswith(r.fragment_id) for r in with_t for p in r.tactile)


def test_discover_real_folder_layout(folders_root: Path) -> None:
    recs = discover_pairs(folders_root)
    assert len(recs) == 15 and recs[0].fragment_id == "acrylic/frag0"
    assert sum(1 for r in recs if not r.tactile) == 5
    ds = MaterialPairDataset(recs, "fused", train=False, visual_size=32, tactile_size=16)
    item = ds[0]
    assert item["visual"].shape == (3, 32, 32) and item["tactile"].shape == (3, 16, 16)
    assert item["label"] == MATERIALS.index("acrylic")


@pytest.mark.parametrize("group_by", ["fragment", "object"])
def test_splits_are_fragment_disjoint_and_stratified(pairs_root: Path, group_by: str) -> None:
    recs = discover_pairs(pairs_root)
    splits = split_fragments(recs, (0.6, 0.2, 0.2), seed=3, group_by=group_by)
    sets = [_ids(splits[k]) for k in ("train", "val", "test")]
    assert not (sets[0] & sets[1] or sets[0] & sets[2] or sets[1] & sets[2])
    assert set.union(*sets) == _ids(recs)
    objs = [{r.object_id for r in splits[k]} for k in ("train", "val", "test")]
    assert not (objs[0] & objs[1] or objs[0] & objs[2] or objs[1] & objs[2])
    for k in ("train", "val", "test"):  # three fragments per class: one in each split
        assert {r.material for r in splits[k]} == set(MATERIALS)
    again = split_fragments(recs, (0.6, 0.2, 0.2), seed=3, group_by=group_by)
    assert all(_ids(again[k]) == _ids(splits[k]) for k in splits)


def test_variants_see_the_same_fragments(pairs_root: Path) -> None:
    dms = {v: MaterialDataModule(str(pairs_root), variant=v, split_seed=5, num_workers=0) for v in
           ("fused", "visual", "tactile")}
    for dm in dms.values():
        dm.setup()
    for k in ("train", "val", "test"):
        assert _ids(dms["fused"].splits[k]) == _ids(dms["visual"].splits[k]) == _ids(dms["tactile"].splits[k])
    n_frames = sum(len(r.tactile) for r in dms["tactile"].splits["train"])
    assert len(dms["tactile"].datasets["train"]) == n_frames
    assert len(dms["fused"].datasets["train"]) == len(dms["fused"].splits["train"])


def test_missing_tactile_items(pairs_root: Path) -> None:
    recs = discover_pairs(pairs_root)
    ds = MaterialPairDataset(recs, "fused", train=False, visual_size=32, tactile_size=16)
    flags = [float(ds[i]["has_tactile"]) for i in range(len(ds))]
    assert flags == [1.0 if recs[i].tactile else 0.0 for i in range(len(ds))]
    missing = flags.index(0.0)
    assert float(ds[missing]["tactile"].abs().sum()) == 0.0
    dropped = MaterialPairDataset(recs, "fused", train=True, visual_size=32, tactile_size=16, tactile_dropout=1.0)
    assert all(float(dropped[i]["has_tactile"]) == 0.0 for i in range(len(ds)))


def test_paper_imbalance_knob(pairs_root: Path) -> None:
    recs = discover_pairs(pairs_root)
    thin = limit_tactile(recs, keep_fraction=0.0, max_frames=None, seed=0)
    assert not any(r.tactile for r in thin) and all(r.visual for r in thin)
    capped = limit_tactile(recs, keep_fraction=None, max_frames=1, seed=0)
    assert max(len(r.tactile) for r in capped) == 1
    assert sum(len(r.tactile) for r in recs) == 16  # the originals are untouched


def test_split_file(pairs_root: Path, tmp_path: Path) -> None:
    recs = discover_pairs(pairs_root)
    ids = sorted(_ids(recs))
    good = tmp_path / "split.json"
    good.write_text(json.dumps({"train": ids[:10], "val": ids[10:13], "test": ids[13:]}))
    assert _ids(split_fragments(recs, split_file=good)["val"]) == set(ids[10:13])
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"train": ids[:10], "val": ids[9:13]}))
    with pytest.raises(TransFragInputError, match="fragments in two splits"):
        split_fragments(recs, split_file=bad)


def test_crop_around_mask() -> None:
    img = np.zeros((60, 80, 3), np.uint8)
    mask = np.zeros((60, 80), bool)
    mask[10:20, 30:60] = True  # 30 wide, 10 high
    img[mask] = 255
    crop = crop_fragment(img, mask, 32, margin=0.0)
    assert crop.shape == (32, 32, 3)
    assert crop[16, :, 0].min() == 255 and crop[0, 16, 0] == 0  # full width, centred vertically
    assert square_box((30, 10, 30, 10), 0.1) == (27, -3, 36)
    assert resize_square(np.zeros((10, 20, 3), np.uint8), 8).shape == (8, 8, 3)


def test_bad_inputs_one_line(tmp_path: Path, pairs_root: Path) -> None:
    cases = [
        (lambda: discover_pairs(tmp_path / "nope"), "directory does not exist"),
        (lambda: discover_pairs(tmp_path), "neither images/"),
        (lambda: split_fragments(discover_pairs(pairs_root), (0.5, 0.5, 0.5)), "summing to 1"),
        (lambda: split_fragments(discover_pairs(pairs_root), group_by="scene"), "fragment or object"),
    ]
    weird = tmp_path / "weird"
    (weird / "glass" / "f0" / "visual").mkdir(parents=True)
    (weird / "glas").mkdir()
    cases.append((lambda: discover_pairs(weird), r"material 'glas' is not one of"))
    visual_only = tmp_path / "visual_only"
    (visual_only / "images").mkdir(parents=True)
    (visual_only / "meta").mkdir()
    for name in ("images", "masks", "instances", "depth", "meta"):
        for f in (pairs_root / name).glob("*"):
            (visual_only / name).mkdir(exist_ok=True)
            (visual_only / name / f.name).write_bytes(f.read_bytes())
    dm = MaterialDataModule(str(visual_only), variant="tactile", num_workers=0)
    cases.append((dm.setup, "has no tactile frames for variant 'tactile'"))
    for fn, msg in cases:
        with pytest.raises(TransFragInputError, match=msg) as e:
            fn()
        assert "\n" not in str(e.value)
