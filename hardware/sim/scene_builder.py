"""A toy fractured plate on a table, written in the dataset layout (docs/dataset_format.md).

For tests and quick demos where no Blender render exists: convex wedge fragments of a disc,
scattered flat on the table, seen by an overhead camera and drawn analytically (top faces only).
Real demos use the Blender generator's output instead; the sim camera reads either.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import trimesh

from hardware.transforms import invert, make_pose


def prism(polygon_xy: np.ndarray, thickness: float) -> trimesh.Trimesh:
    """Watertight prism over a convex CCW polygon, bottom at z=0."""
    p = np.asarray(polygon_xy, dtype=np.float64)
    n = len(p)
    verts = np.vstack([np.c_[p, np.zeros(n)], np.c_[p, np.full(n, thickness)]])
    faces = []
    for i in range(1, n - 1):
        faces.append([0, i + 1, i])  # bottom, facing -z
        faces.append([n, n + i, n + i + 1])  # top, facing +z
    for i in range(n):
        j = (i + 1) % n
        faces += [[i, j, n + j], [i, n + j, n + i]]
    mesh = trimesh.Trimesh(verts, np.asarray(faces), process=True)
    trimesh.repair.fix_normals(mesh)
    return mesh


def wedge(radius: float, a0: float, a1: float, arc_points: int = 12,
          apex: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """The disc's arc from angle a0 to a1 closed through ``apex`` (the point all cuts share)."""
    ang = np.linspace(a0, a1, arc_points)
    return np.vstack([list(apex), np.c_[radius * np.cos(ang), radius * np.sin(ang)]])


def write_toy_dataset(root: str | Path, rng: np.random.Generator, n_fragments: int = 3, radius: float = 0.035,
                      thickness: float = 0.003, size: tuple[int, int] = (640, 480), height: float = 0.45,
                      focal: float = 700.0, stem: str = "000000", apex: tuple[float, float] = (0.0, 0.0)) -> Path:
    """Write one sample (image, mask, instances, depth, meta, meshes) and return the root.

    The cuts run from the disc's rim to ``apex`` (metres from its centre): at the centre every wedge is
    mirror-symmetric, so its outline cannot tell which face is up; an apex off the centre breaks that.
    The radial sides are labelled as fracture faces in the PLY (``fractured``, as the generator does)."""
    root = Path(root)
    for d in ("images", "masks", "instances", "depth", "meta", "meshes"):
        (root / d).mkdir(parents=True, exist_ok=True)
    w, h = size
    K = np.array([[focal, 0.0, (w - 1) / 2], [0.0, focal, (h - 1) / 2], [0.0, 0.0, 1.0]])
    cam_to_world = make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, height])  # overhead, OpenCV axes
    world_to_cam = invert(cam_to_world)
    cuts = np.linspace(0, 2 * np.pi, n_fragments + 1)[:-1] + rng.uniform(-0.2, 0.2, n_fragments) * (n_fragments > 1)
    spots = [np.array([x, y]) for x in (-0.09, 0.0, 0.09) for y in (-0.06, 0.06)]
    order = rng.permutation(len(spots))
    table = np.clip(rng.normal(45, 4, (h, w, 3)), 0, 255).astype(np.uint8)
    image, instances = table.copy(), np.zeros((h, w), np.uint16)
    depth = np.full((h, w), height, np.float32)
    fragments = []
    for k in range(n_fragments):
        a0, a1 = cuts[k], cuts[(k + 1) % n_fragments] + (2 * np.pi if k == n_fragments - 1 else 0.0)
        poly = wedge(radius, a0, a1, apex=apex) if n_fragments > 1 else wedge(radius, 0, 2 * np.pi, 40)[1:]
        centroid = poly.mean(axis=0)
        local = prism(poly - centroid, thickness)
        to_parent = make_pose(np.eye(3), [*centroid, 0.0])
        theta = rng.uniform(-np.pi, np.pi)
        c, s = np.cos(theta), np.sin(theta)
        xy = spots[order[k % len(spots)]] + rng.uniform(-0.01, 0.01, 2)
        pose_world = make_pose([[c, -s, 0], [s, c, 0], [0, 0, 1]], [*xy, 0.0])
        fid = f"{stem}_o0_f{k:02d}"
        if n_fragments > 1:
            # The two radial sides are the breaks: side faces touching the disc centre (the wedge's vertex
            # 0). Stored as the PLY's per-face ``fractured`` property, as the generator writes it.
            ctr = np.asarray(apex) - centroid
            tri = np.asarray(local.vertices)[np.asarray(local.faces)]
            side = np.abs(local.face_normals[:, 2]) < 0.5
            at_centre = (np.linalg.norm(tri[:, :, :2] - ctr, axis=2) < 1e-9).any(axis=1)
            local.face_attributes["fractured"] = (side & at_centre).astype(np.uint8)
        local.export(root / "meshes" / f"{fid}.ply")
        top = (poly - centroid) @ pose_world[:2, :2].T + pose_world[:2, 3]
        pts_cam = (world_to_cam @ np.c_[top, np.full(len(top), thickness), np.ones(len(top))].T)[:3]
        px = (K @ (pts_cam / pts_cam[2]))[:2].T
        poly_px = np.round(px * 16).astype(np.int32)  # 4 fractional bits: sub-pixel polygon edges
        cv2.fillPoly(instances, [poly_px], k + 1, lineType=cv2.LINE_8, shift=4)
        inside = instances == k + 1
        shade = rng.uniform(150, 200)
        image[inside] = np.clip(shade + rng.normal(0, 6, (int(inside.sum()), 3)), 0, 255).astype(np.uint8)
        depth[inside] = height - thickness
        ys, xs = np.nonzero(inside)
        fragments.append({
            "instance_id": k + 1, "fragment_id": fid, "object_id": f"{stem}_o0", "object_kind": "plate",
            "material": "glass", "shape_class": "planar", "fracture_mode": "complete", "is_body": False,
            "pose_world": pose_world.tolist(), "to_parent": to_parent.tolist(),
            "mesh_file": f"meshes/{fid}.ply", "pixel_count": int(inside.sum()),
            "bbox": [int(xs.min()), int(ys.min()), int(np.ptp(xs)) + 1, int(np.ptp(ys)) + 1] if xs.size else [0] * 4,
        })
    cv2.imwrite(str(root / "images" / f"{stem}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(root / "masks" / f"{stem}.png"), ((instances > 0) * 255).astype(np.uint8))
    cv2.imwrite(str(root / "instances" / f"{stem}.png"), instances)
    np.save(root / "depth" / f"{stem}.npy", depth)
    meta = {"image_id": int(stem), "stem": stem, "index": int(stem), "seed": 0, "global_seed": 0,
            "width": w, "height": h,
            "camera": {"K": K.tolist(), "world_to_cam": world_to_cam.tolist(), "cam_to_world": cam_to_world.tolist(),
                       "mode": "overhead"},
            "fragments": fragments, "render": {"engine": "hardware.sim.scene_builder"}, "scene": {}}
    (root / "meta" / f"{stem}.json").write_text(json.dumps(meta, indent=1))
    return root
