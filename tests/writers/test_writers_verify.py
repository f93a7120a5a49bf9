from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from datagen.writers.atomic import atomic_save_png
from datagen.writers.manifest import load_manifest, write_manifest
from datagen.writers.readers import read_png
from datagen.writers.verify import verify_dataset


def test_clean_dataset_verifies(tmp_path: Path, make_dataset) -> None:
    root = make_dataset(tmp_path, [0, 1], hidden=1)
    assert verify_dataset(root) == []
    manifest = load_manifest(root)
    assert "manifest.json" not in manifest
    assert "images/000000.png" in manifest and "meshes/000001_o0_f02.ply" in manifest
    assert list(manifest) == sorted(manifest)
    assert manifest["dataset.json"].size == (root / "dataset.json").stat().st_size


def test_checksum_mismatch(tmp_path: Path, make_dataset) -> None:
    root = make_dataset(tmp_path, [0, 1])
    p = root / "meshes" / "000001_o0_f01.ply"
    data = bytearray(p.read_bytes())
    data[-20] ^= 0x01  # same size, different bytes: only the checksum can tell
    p.write_bytes(bytes(data))
    problems = verify_dataset(root)
    assert problems == ["manifest: checksum mismatch for meshes/000001_o0_f01.ply (file changed or corrupt)"]
    assert verify_dataset(root, checksums=False) == []


def test_missing_file(tmp_path: Path, make_dataset) -> None:
    root = make_dataset(tmp_path, [0, 1])
    (root / "masks" / "000000.png").unlink()
    (root / "meshes" / "000001_o0_f00.ply").unlink()
    problems = "\n".join(verify_dataset(root))
    assert "missing file" in problems and "masks/000000.png" in problems
    assert "manifest: file missing: masks/000000.png" in problems
    assert "mesh file missing: meshes/000001_o0_f00.ply" in problems


def test_mask_instance_disagreement(tmp_path: Path, make_dataset) -> None:
    root = make_dataset(tmp_path, [0], finalize=True)
    mask_path = root / "masks" / "000000.png"
    mask = np.zeros((48, 64), np.uint8)
    atomic_save_png(mask_path, mask)
    write_manifest(root)  # isolate the semantic check from the checksum check
    problems = verify_dataset(root)
    assert len(problems) == 1 and "mask disagrees with instances > 0" in problems[0]


def test_undeclared_instance_and_coco_mismatch(tmp_path: Path, make_dataset) -> None:
    root = make_dataset(tmp_path, [0])
    inst_path = root / "instances" / "000000.png"
    inst = read_png(inst_path)
    inst[inst == 2] = 7
    atomic_save_png(inst_path, inst)
    write_manifest(root)
    problems = "\n".join(verify_dataset(root))
    assert "instance ids [7]" in problems and "not declared in meta" in problems
    assert "annotation for instance 2, which is not in the map" in problems


def test_coco_rle_tampered(tmp_path: Path, make_dataset) -> None:
    root = make_dataset(tmp_path, [0, 1])
    coco_path = root / "annotations" / "coco_instances.json"
    coco = json.loads(coco_path.read_text())
    coco["annotations"][0]["segmentation"], coco["annotations"][1]["segmentation"] = (
        coco["annotations"][1]["segmentation"], coco["annotations"][0]["segmentation"])
    coco_path.write_text(json.dumps(coco))
    write_manifest(root)
    problems = verify_dataset(root)
    assert any("RLE mask differs from the instance map" in p for p in problems)


def test_leftover_temp_and_incomplete_sample(tmp_path: Path, make_dataset) -> None:
    root = make_dataset(tmp_path, [0, 1])
    (root / "meta" / "000001.json").unlink()
    (root / "images" / ".000002.png.tmp-abc.tmp").write_bytes(b"x")
    problems = "\n".join(verify_dataset(root))
    assert "leftover temp file" in problems
    assert "incomplete sample (no meta): images/000001.png" in problems
    assert "image id 1 has no complete, readable sample" in problems


def test_not_a_dataset(tmp_path: Path) -> None:
    assert verify_dataset(tmp_path / "nope") == [f"dataset directory does not exist: {tmp_path / 'nope'}"]
    problems = verify_dataset(tmp_path)
    assert "no samples: meta/ is empty or missing" in problems
    assert any("manifest.json" in p for p in problems)


def test_manifest_entry_outside_the_dataset_is_refused(tmp_path, make_dataset) -> None:
    root = make_dataset(tmp_path / "ds", [0])
    (tmp_path / "outside.txt").write_text("not part of the dataset")
    doc = json.loads((root / "manifest.json").read_text())
    doc["files"]["../outside.txt"] = {"sha256": "0" * 64, "size": 23}
    (root / "manifest.json").write_text(json.dumps(doc))
    want = f"{root / 'manifest.json'}: entry '../outside.txt' is not a path inside the dataset"
    assert verify_dataset(root) == [want]
