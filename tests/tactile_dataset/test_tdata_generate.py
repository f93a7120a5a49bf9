"""A full small run: files, labels carried over, contacts on fracture faces, reader, preview, manifest."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from datagen.tactile_dataset import run
from datagen.tactile_io import frame_paths, list_tactile_frames, load_fragment_mesh, read_tactile_frame
from datagen.writers.manifest import check_manifest
from tests.tactile_dataset.conftest import make_cfg


@pytest.fixture
def generated(visual_dataset: Path) -> tuple[Path, dict]:
    summary = run(make_cfg(visual_dataset))
    return visual_dataset / "tactile", summary


def test_frames_written_and_readable(generated: tuple[Path, dict]) -> None:
    root, summary = generated
    ids = list_tactile_frames(root)
    # 3 fragments with fracture faces x min(4 sides x 2 per edge, cap 5); the unfractured one is skipped.
    assert len(ids) == summary["frames"] == summary["rendered"] == 15
    assert "000001_o0_f01" in summary["skipped_fragments"]
    rgb, bg, mask, height, grad, meta = read_tactile_frame(root, ids[0])
    assert rgb.shape == bg.shape == (60, 80, 3) and rgb.dtype == bg.dtype == np.uint8
    assert mask.dtype == bool and height.dtype == np.float32 and grad.shape == (60, 80, 2)
    assert mask.any() and np.array_equal(mask, height > 0.01)
    assert 0.4 <= meta["press_depth_mm"] <= 1.2 and meta["frame_id"] == ids[0]
    assert meta["seed"] > 0 and meta["sensor"]["mm_per_px"] == 0.25
    # Passing the visual root instead of the tactile root works too.
    assert list_tactile_frames(root.parent) == ids


def test_material_and_object_labels_carried_over(generated: tuple[Path, dict]) -> None:
    root, _ = generated
    visual = {f["fragment_id"]: f for p in sorted((root.parent / "meta").glob("*.json"))
              for f in json.loads(p.read_text())["fragments"]}
    seen = set()
    for fid in list_tactile_frames(root):
        meta = read_tactile_frame(root, fid)[-1]
        src = visual[meta["fragment_id"]]
        for key in ("material", "object_id", "object_kind", "shape_class", "mesh_file"):
            assert meta[key] == src[key], key
        seen.add(meta["material"])
    assert seen == {"glass", "acrylic", "plastic"}


def test_contacts_lie_on_fracture_faces(generated: tuple[Path, dict]) -> None:
    root, _ = generated
    for fid in list_tactile_frames(root):
        meta = read_tactile_frame(root, fid)[-1]
        mesh, labels = load_fragment_mesh(root.parent / meta["mesh_file"])
        c = meta["contact"]
        assert c["on_fracture_face"]
        # Independent check: the point is on the surface and on a side (fracture) face of the slab.
        point = np.asarray(c["point_m"])
        half = mesh.extents / 2
        assert np.all(np.abs(point) <= half + 1e-9)
        on_side = np.isclose(np.abs(point[:2]), half[:2], atol=1e-7).any()
        assert on_side
        # The press direction points into the object (against the side's outward normal).
        outward = np.sign(point[:2]) * np.isclose(np.abs(point[:2]), half[:2], atol=1e-7)
        assert np.dot(np.asarray(c["direction"])[:2], outward) < 0
        expected = "ply" if labels is not None else "geometric"
        assert meta["fracture_labels"] == expected
        assert isinstance(meta["centre_in_contact"], bool)  # False when a tilted press touches elsewhere first


def test_per_frame_variation(generated: tuple[Path, dict]) -> None:
    root, _ = generated
    metas = [read_tactile_frame(root, f)[-1]["sensor"] for f in list_tactile_frames(root)]
    for key in ("led_gain", "noise_dn", "gel_sigma_mm"):
        assert len({round(m[key], 6) for m in metas}) == len(metas), key
    assert len({m["background_frames"] for m in metas}) > 1
    bgs = [read_tactile_frame(root, f)[1].astype(float).mean() for f in list_tactile_frames(root)[:5]]
    assert np.ptp(bgs) > 1.0  # background frames differ in brightness between frames


def test_preview_manifest_and_dataset_json(generated: tuple[Path, dict]) -> None:
    root, _ = generated
    preview = cv2.imread(str(root / "preview.png"))
    assert preview is not None and preview.shape[0] > 100 and preview.shape[1] > 400
    assert check_manifest(root) == []
    info = json.loads((root / "dataset.json").read_text())
    assert info["status"] == "complete" and info["frames"] == 15
    assert info["label_sources"] == {"ply": 3, "geometric": 1}
    assert frame_paths(root, list_tactile_frames(root)[0]).rgb.is_file()


def test_markers_option(visual_dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "markers"
    run(make_cfg(visual_dataset, out, **{"markers.enabled": True, "limit_fragments": 1,
                                        "max_frames_per_fragment": 2, "finalize": False}))
    ids = list_tactile_frames(out)
    assert len(ids) == 2
    sensor = read_tactile_frame(out, ids[0])[-1]["sensor"]
    assert sensor["markers"] and len(sensor["markers_mm"]) > 10
