"""Tiny paired visual/tactile datasets written without Blender, and the real Hydra configs."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("lightning")

from hydra import compose, initialize_config_dir  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

from datagen.tactile_dataset import write_frame  # noqa: E402
from datagen.tactile_io import format_frame_id  # noqa: E402
from datagen.tactile_sim import SensorSpec, SimConfig, simulate_from_penetration  # noqa: E402
from datagen.writers.sample import write_sample  # noqa: E402
from reassembly.types import MATERIALS  # noqa: E402

CONF_DIR = str(Path(__file__).resolve().parents[2] / "conf")
W, H = 96, 72
SENSOR = SensorSpec(width_px=64, height_px=48, mm_per_px=0.25)
# One colour per material so that a model could learn it; the tests only need the plumbing.
COLOURS = {m: c for m, c in zip(MATERIALS, [(200, 60, 60), (60, 200, 60), (60, 60, 200), (200, 200, 60),
                                            (60, 200, 200)], strict=True)}


def _meta(stem: str, index: int, frags: list[dict]) -> dict:
    w2c = np.eye(4)
    w2c[2, 3] = 0.5
    return {"image_id": index, "stem": stem, "index": index, "seed": index, "global_seed": 7, "width": W,
            "height": H, "camera": {"K": [[50.0, 0, W / 2], [0, 50.0, H / 2], [0, 0, 1]], "world_to_cam": w2c,
                                    "cam_to_world": np.linalg.inv(w2c), "mode": "overhead"},
            "fragments": frags, "render": {"samples": 1}, "scene": {}}


def make_pairs(root: Path, n_images: int = 5, per_image: int = 3, tactile_every: int = 2, frames: int = 2,
               seed: int = 0) -> Path:
    """``n_images`` samples with ``per_image`` fragments each (materials cycle through the five classes);
    every ``tactile_every``-th fragment gets ``frames`` simulated GelSight frames under root/tactile."""
    rng = np.random.default_rng(seed)
    k_global = 0
    troot = root / "tactile"
    yy, xx = np.mgrid[: SENSOR.height_px, : SENSOR.width_px]
    for i in range(n_images):
        stem = f"{i:06d}"
        rgb = rng.integers(0, 80, (H, W, 3), dtype=np.uint8)
        inst = np.zeros((H, W), np.uint16)
        frags = []
        for k in range(per_image):
            material = MATERIALS[k_global % len(MATERIALS)]
            cx, cy = 16 + 30 * k, 20 + 25 * (k % 2)
            pts = np.array([[cx, cy - 12], [cx + 12, cy + 2], [cx + 4, cy + 16], [cx - 10, cy + 6]], np.int32)
            cv2.fillPoly(inst, [pts], k + 1)
            rgb[inst == k + 1] = COLOURS[material]
            fid = f"{stem}_o{k}_f00"
            frags.append({"instance_id": k + 1, "fragment_id": fid, "object_id": f"{stem}_o{k}",
                          "object_kind": "cup", "material": material, "material_params": {},
                          "shape_class": "planar", "fracture_mode": "complete", "is_body": False,
                          "pose_world": np.eye(4), "to_parent": np.eye(4), "mesh_file": f"meshes/{fid}.ply"})
            if k_global % tactile_every == 0:
                for c in range(frames):
                    pen = np.clip(1.0 - np.hypot(xx - 32 - 4 * c, yy - 24) / 12.0, 0, None) * 0.6
                    sample = simulate_from_penetration(pen, np.random.default_rng([seed, k_global, c]),
                                                       SimConfig(sensor=SENSOR))
                    frame_id = format_frame_id(fid, c)
                    write_frame(troot, frame_id, sample, {"frame_id": frame_id, "fragment_id": fid,
                                                          "contact_index": c, "material": material})
            k_global += 1
        write_sample(root, _meta(stem, i, frags), rgb, inst, np.where(inst > 0, 0.45, 0).astype(np.float32))
    return root


def make_folders(root: Path, per_material: int = 3, seed: int = 0) -> Path:
    """The real-rig layout: <material>/<fragment>/visual/*.png and tactile/*.png (the last has no tactile)."""
    rng = np.random.default_rng(seed)
    for m in MATERIALS:
        for f in range(per_material):
            fdir = root / m / f"frag{f}"
            (fdir / "visual").mkdir(parents=True)
            img = np.full((40, 50, 3), COLOURS[m], np.uint8)
            cv2.imwrite(str(fdir / "visual" / "v0.png"), img[..., ::-1])
            if f < per_material - 1:
                (fdir / "tactile").mkdir()
                cv2.imwrite(str(fdir / "tactile" / "t0.png"), rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    return root


@pytest.fixture(scope="session")
def pairs_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_pairs(tmp_path_factory.mktemp("pairs"))


@pytest.fixture(scope="session")
def folders_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_folders(tmp_path_factory.mktemp("folders"))


def compose_material(overrides: list[str], out_dir: Path) -> DictConfig:
    """The real conf/train_material.yaml composed with ``overrides`` (as the CLI would)."""
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose(config_name="train_material", overrides=[*overrides, f"paths.output_dir={out_dir}"])


SMOKE = ["experiment=material_smoke", "logger=csv", "visual_size=32", "tactile_size=32", "data.batch_size=4"]
