from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
from pycocotools.coco import COCO

from datagen.writers.coco import build_coco, write_coco
from datagen.writers.sample import read_instances
from reassembly.types import MATERIALS


def test_coco_loads_and_masks_match(tmp_path: Path, make_dataset) -> None:
    root = make_dataset(tmp_path / "ds", [0, 1, 2], hidden=1)
    path = root / "annotations" / "coco_instances.json"
    with contextlib.redirect_stdout(io.StringIO()):  # COCO() prints timing lines
        coco = COCO(str(path))
    assert [c["name"] for c in coco.loadCats(coco.getCatIds())] == list(MATERIALS)
    assert sorted(coco.getImgIds()) == [0, 1, 2]
    # 3 fragments per image, 1 hidden -> 2 annotations per image
    assert len(coco.getAnnIds()) == 6
    for img in coco.loadImgs(coco.getImgIds()):
        stem = img["file_name"].split("/")[1].split(".")[0]
        assert img["file_name"] == f"images/{stem}.png" and (img["width"], img["height"]) == (64, 48)
        assert "seed" in img
        inst = read_instances(root, stem)
        for ann in coco.loadAnns(coco.getAnnIds(imgIds=[img["id"]])):
            iid = ann["attributes"]["instance_id"]
            assert np.array_equal(coco.annToMask(ann), (inst == iid).astype(np.uint8))
            assert ann["area"] == int((inst == iid).sum()) and ann["iscrowd"] == 0
            assert MATERIALS[ann["category_id"] - 1] == ann["attributes"]["material"]
            for key in ("shape_class", "object_kind", "object_id", "fragment_id", "fracture_mode", "is_body",
                        "pose_world", "to_parent"):
                assert key in ann["attributes"]
            assert ann["attributes"]["object_id"] == f"{stem}_o0"


def test_coco_deterministic(tmp_path: Path, make_dataset) -> None:
    a = make_dataset(tmp_path / "a", [5, 3], finalize=False)
    b = make_dataset(tmp_path / "b", [3, 5], finalize=False)
    assert write_coco(a).read_bytes() == write_coco(b).read_bytes()
    first = (a / "annotations" / "coco_instances.json").read_bytes()
    assert write_coco(a).read_bytes() == first
    coco = build_coco(a)
    assert [im["id"] for im in coco["images"]] == [3, 5]
    assert [an["id"] for an in coco["annotations"]] == list(range(1, 7))


def test_coco_empty_dataset(tmp_path: Path) -> None:
    coco = build_coco(tmp_path)
    assert coco["images"] == [] and coco["annotations"] == [] and len(coco["categories"]) == 5
