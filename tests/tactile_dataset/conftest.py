"""A tiny visual dataset written without Blender: fragment PLYs (with and without labels) plus meta."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh
from omegaconf import OmegaConf

REPO = Path(__file__).resolve().parents[2]


def slab(extents: tuple[float, float, float]) -> tuple[trimesh.Trimesh, np.ndarray]:
    """A pane shard: its thin side faces are the fracture faces, the two large faces the original skin."""
    mesh = trimesh.creation.box(extents=extents)
    fractured = np.abs(mesh.face_normals[:, 2]) < 0.5
    return mesh, fractured


def write_ply(path: Path, mesh: trimesh.Trimesh, labels: np.ndarray | None) -> None:
    mesh = mesh.copy()
    if labels is not None:
        mesh.face_attributes["fractured"] = labels.astype(np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding="binary"))


def _fragment(stem: str, k: int, material: str, kind: str) -> dict[str, Any]:
    fid = f"{stem}_o0_f{k:02d}"
    return {"instance_id": k + 1, "fragment_id": fid, "object_id": f"{stem}_o0", "object_kind": kind,
            "material": material, "shape_class": "planar", "fracture_mode": "complete", "is_body": False,
            "mesh_file": f"meshes/{fid}.ply", "to_parent": np.eye(4).tolist(), "fractured_face_fraction": 0.33}


@pytest.fixture
def visual_dataset(tmp_path: Path) -> Path:
    """Two images: 000000 has a labelled glass and a labelled acrylic slab; 000001 an unlabelled plastic
    slab (old dataset, geometric fallback) and a labelled slab without any fracture face."""
    root = tmp_path / "visual"
    specs = {
        "000000": [("glass", "pane", (0.030, 0.020, 0.003), "labels"),
                   ("acrylic", "dish", (0.025, 0.025, 0.004), "labels")],
        "000001": [("plastic", "lid", (0.030, 0.022, 0.003), "none"),
                   ("colored_crystal", "cup", (0.020, 0.020, 0.003), "empty")],
    }
    for stem, frags in specs.items():
        metas = []
        for k, (material, kind, extents, mode) in enumerate(frags):
            meta = _fragment(stem, k, material, kind)
            mesh, labels = slab(extents)
            labels = {"labels": labels, "none": None, "empty": np.zeros_like(labels)}[mode]
            write_ply(root / meta["mesh_file"], mesh, labels)
            metas.append(meta)
        for sub, ext in (("images", "png"), ("masks", "png"), ("instances", "png"), ("depth", "npy")):
            (root / sub).mkdir(parents=True, exist_ok=True)
            (root / sub / f"{stem}.{ext}").write_bytes(b"x")  # only existence matters to the tactile job
        (root / "meta").mkdir(exist_ok=True)
        (root / "meta" / f"{stem}.json").write_text(json.dumps({"stem": stem, "fragments": metas}))
    (root / "dataset.json").write_text(json.dumps({"content_hash": "fake0000"}))
    return root


def make_cfg(dataset_dir: Path, output_dir: Path | None = None, **overrides: Any) -> dict[str, Any]:
    """conf/tactile_dataset.yaml as run() sees it, with a small sensor so a frame takes ~20 ms."""
    cfg = OmegaConf.load(REPO / "conf" / "tactile_dataset.yaml")
    cfg.pop("hydra")
    cfg.dataset_dir = str(dataset_dir)
    cfg.output_dir = str(output_dir if output_dir is not None else dataset_dir / "tactile")
    base = {"sensor": {"width_px": 80, "height_px": 60, "mm_per_px": 0.25}, "progress": False,
            "contacts_per_edge": 2, "max_frames_per_fragment": 5, "preview": {"max_frames": 8, "cols": 4}}
    for key, value in {**base, **overrides}.items():
        OmegaConf.update(cfg, key, value, merge=True)
    return OmegaConf.to_container(cfg, resolve=True)
