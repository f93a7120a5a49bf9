"""Tiny synthetic samples (64x48, a few drawn polygons) for the writer tests."""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from datagen.writers.atomic import atomic_write_json
from datagen.writers.coco import write_coco
from datagen.writers.manifest import write_manifest
from datagen.writers.sample import write_sample

W, H = 64, 48
_MATS = ("glass", "acrylic", "colored_crystal", "colorless_crystal", "plastic")
_SHAPES = ("planar", "curved", "irregular")


def _pose(tx: float) -> list[list[float]]:
    m = np.eye(4)
    m[0, 3] = tx
    return m.tolist()


Arrays = tuple[dict[str, Any], np.ndarray, np.ndarray, np.ndarray]


def synth_sample(index: int, n_frags: int = 3, hidden: int = 0) -> Arrays:
    """Meta + arrays of one sample; the last ``hidden`` fragments are declared but not visible."""
    rng = np.random.default_rng(index)
    stem = str(index).zfill(6)
    rgb = rng.integers(0, 255, size=(H, W, 3), dtype=np.uint8)
    inst = np.zeros((H, W), np.uint16)
    frags = []
    for k in range(n_frags):
        iid = k + 1
        if k < n_frags - hidden:
            cx, cy = 10 + 20 * k, 12 + 10 * (k % 2)
            pts = np.array([[cx, cy - 8], [cx + 9, cy + 2], [cx + 3, cy + 12], [cx - 7, cy + 6]], np.int32)
            cv2.fillPoly(inst, [pts], int(iid))
        fid = f"{stem}_o0_f{k:02d}"
        frags.append({
            "instance_id": iid, "fragment_id": fid, "object_id": f"{stem}_o0", "object_kind": "cup",
            "material": _MATS[(index + k) % 5],
            "material_params": {"ior": 1.5, "roughness": np.float32(0.1)},
            "shape_class": _SHAPES[k % 3], "fracture_mode": "complete", "is_body": False,
            "pose_world": _pose(0.01 * k), "to_parent": np.eye(4), "mesh_file": f"meshes/{fid}.ply",
        })
    w2c = np.eye(4)
    w2c[2, 3] = 0.5
    depth = np.where(inst > 0, 0.45, 0.0).astype(np.float32)
    meta = {
        "image_id": index, "stem": stem, "index": index, "seed": int(rng.integers(1 << 31)), "global_seed": 7,
        "width": W, "height": H,
        "camera": {"K": [[50.0, 0, W / 2], [0, 50.0, H / 2], [0, 0, 1]], "world_to_cam": w2c,
                   "cam_to_world": np.linalg.inv(w2c), "mode": "overhead"},
        "fragments": frags, "render": {"samples": 16}, "scene": {"hdri": "studio"},
    }
    return meta, rgb, inst, depth


def write_meshes(root: Path, meta: dict[str, Any]) -> None:
    # The pipeline writes meshes with trimesh; any small PLY will do for the writers.
    import trimesh

    for frag in meta["fragments"]:
        p = root / frag["mesh_file"]
        p.parent.mkdir(parents=True, exist_ok=True)
        trimesh.creation.box(extents=(0.02, 0.02, 0.005)).export(p)


@pytest.fixture
def make_dataset() -> Callable[..., Path]:
    def make(root: Path, indices: list[int], *, finalize: bool = True, hidden: int = 0) -> Path:
        for i in indices:
            meta, rgb, inst, depth = synth_sample(i, hidden=hidden)
            write_meshes(root, meta)
            write_sample(root, meta, rgb, inst, depth)
        atomic_write_json(root / "dataset.json", {"version": "0.1.0", "global_seed": 7, "config": {"n": 3}})
        if finalize:
            write_coco(root)
            write_manifest(root)
        return root

    return make


@pytest.fixture
def synth() -> Callable[..., Arrays]:
    return synth_sample
