"""The simulated table: fragments (true meshes + poses) read from a dataset sample.

Reads the dataset layout of docs/dataset_format.md (meta/<stem>.json, meshes/*.ply) with plain
json + trimesh; no bpy.  Poses are kept in the robot base frame (``world_in_base`` places the
dataset's world origin on the table in front of the robot).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from hardware.errors import RigConfigError


@dataclass
class SimFragment:
    id: str
    mesh: trimesh.Trimesh  # local frame, metres
    pose: np.ndarray  # local -> robot base
    material: str | None = None
    object_id: str | None = None
    to_parent: np.ndarray = field(default_factory=lambda: np.eye(4))
    instance_id: int = 0

    def vertices_base(self) -> np.ndarray:
        v = np.asarray(self.mesh.vertices)
        return v @ self.pose[:3, :3].T + self.pose[:3, 3]


def pixel_centre_K(K_dataset: object) -> np.ndarray:
    """The dataset's K in the convention the rig code and real cameras use.

    The generator writes Blender's K: principal point at (W/2, H/2) with the origin at the image's
    corner, so pixel (i, j) is centred at (i + 0.5, j + 0.5). The rig code, like OpenCV and the
    RealSense intrinsics, puts pixel (i, j)'s centre at (i, j). Taken as written, every outline the
    camera saw (mask pixel indices) was off by half a pixel in both axes, 0.3-0.5 mm on the table and
    the same way for every piece of a scene (demo tuning seed 104: the pieces' alignment to their
    records was biased by +0.47 mm in x on all four).
    """
    K = np.array(K_dataset, dtype=np.float64)
    K[0, 2] -= 0.5
    K[1, 2] -= 0.5
    return K


@dataclass
class SimScene:
    root: Path
    stem: str
    world_in_base: np.ndarray
    K: np.ndarray
    world_to_cam: np.ndarray
    fragments: dict[str, SimFragment]
    # The generator's seed of this image (meta "seed"): what identifies the scene wherever its folder lies.
    seed: int | None = None

    @property
    def cam_in_base(self) -> np.ndarray:
        return self.world_in_base @ np.linalg.inv(self.world_to_cam)

    @classmethod
    def from_dataset(cls, root: str | Path, stem: str | None, world_in_base: np.ndarray) -> SimScene:
        root = Path(root)
        metas = sorted((root / "meta").glob("*.json"))
        if not metas:
            raise RigConfigError(f"rig.sim.dataset: no meta/*.json under {root} (not a dataset root?)")
        path = root / "meta" / f"{stem}.json" if stem is not None else metas[0]
        if not path.is_file():
            raise RigConfigError(f"rig.sim.stem: {path} does not exist")
        meta = json.loads(path.read_text())
        frags = {}
        for f in meta["fragments"]:
            mesh_path = root / f["mesh_file"]
            if not mesh_path.is_file():
                raise RigConfigError(f"rig.sim.dataset: fragment {f['fragment_id']} mesh {mesh_path} is missing")
            mesh = trimesh.load(mesh_path, force="mesh", process=False)
            pose = np.asarray(world_in_base) @ np.asarray(f["pose_world"], dtype=np.float64)
            frags[f["fragment_id"]] = SimFragment(f["fragment_id"], mesh, pose, f.get("material"), f.get("object_id"),
                                                  np.asarray(f.get("to_parent", np.eye(4)), dtype=np.float64),
                                                  int(f.get("instance_id", 0)))
        cam = meta["camera"]
        return cls(root, meta["stem"], np.asarray(world_in_base, dtype=np.float64),
                   pixel_centre_K(cam["K"]), np.asarray(cam["world_to_cam"], dtype=np.float64), frags,
                   None if meta.get("seed") is None else int(meta["seed"]))
