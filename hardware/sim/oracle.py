"""Ground-truth stand-ins for the demo on the simulated rig, each labelled as such in its output.

* ``OracleSegmenter``: the dataset's instance map in place of TransFragNet (same call signature as
  ``hardware.perception.onnx_models.OnnxSegmenter``: RGB -> (mask, fragments)).  It exists so the
  figure-12 loop can be demonstrated on 2 CPU cores without a trained network; it measures the
  rest of the loop, not detection.  Only the simulated rig has an instance map, so it cannot be
  used on the real rig.
* ``reference_scan``: the paper's first pass (exp. 5: "the complete set of fragments is imaged ...
  to create an initial index in the database"), here as top-down silhouettes rasterised from the
  true meshes at a different, seeded yaw, so the loop's database query is a real retrieval.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from hardware.sim.scene import SimScene

ORACLE_NOTE = "ORACLE segmenter: ground-truth instance masks of the rendered scene, not a model"


@dataclass
class OracleSegmenter:
    """Per-instance masks from ``instances/<stem>.png``; interaction points as core.postprocess."""

    instances: np.ndarray  # (H, W) uint16, 0 = background
    min_area: int = 20
    kind: str = "oracle"
    note: str = ORACLE_NOTE

    @classmethod
    def from_dataset(cls, root: str | Path, stem: str, min_area: int = 20) -> OracleSegmenter:
        path = Path(root) / "instances" / f"{stem}.png"
        inst = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if inst is None:
            raise FileNotFoundError(f"oracle segmenter: {path} is missing")
        return cls(inst, min_area)

    def __call__(self, rgb: np.ndarray) -> tuple[np.ndarray, list[Any]]:
        from core.postprocess import Fragment, longest_chord

        if rgb.shape[:2] != self.instances.shape:
            raise ValueError(f"oracle segmenter: image {rgb.shape[:2]} != instance map {self.instances.shape}")
        frags = []
        for k in np.unique(self.instances):
            comp = self.instances == k
            if k == 0 or comp.sum() < self.min_area:
                continue
            contours, _ = cv2.findContours(comp.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            contour = max(contours, key=cv2.contourArea).reshape(-1, 2)
            ys, xs = np.nonzero(comp)
            bbox = (int(xs.min()), int(ys.min()), int(np.ptp(xs)) + 1, int(np.ptp(ys)) + 1)
            frags.append(Fragment(comp, contour, longest_chord(contour), int(comp.sum()), bbox,
                                  (float(xs.mean()), float(ys.mean()))))
        mask = np.zeros(self.instances.shape, bool)
        for f in frags:
            mask |= f.mask
        return mask, frags


def footprint(vertices_xy_mm: np.ndarray, faces: np.ndarray, mm_per_px: float, offset_mm: np.ndarray,
              shape: tuple[int, int]) -> np.ndarray:
    """Orthographic top-down mask: every projected triangle filled one by one (a single fillPoly over
    many triangles fills by parity and would punch holes where they overlap)."""
    img = np.zeros(shape, np.uint8)
    shift = 4
    px = np.round((np.asarray(vertices_xy_mm)[:, :2] - offset_mm) / mm_per_px * (1 << shift)).astype(np.int32)
    for tri in px[np.asarray(faces)]:
        cv2.fillConvexPoly(img, tri.reshape(3, 1, 2), 1, lineType=cv2.LINE_8, shift=shift)
    return img.astype(bool)


def reference_scan(scene: SimScene, rng: np.random.Generator, mm_per_px: float = 0.25) -> list[dict[str, Any]]:
    """One database record per true fragment: its silhouette lying as it lies now (same face up),
    turned by a random yaw, at ``mm_per_px``.  Materials and parents are the true ones, i.e. as if
    the scan pass had classified them correctly (an assumption stated in the demo report)."""
    out = []
    for fid, f in scene.fragments.items():
        v = f.vertices_base()[:, :2] * 1000.0
        c = v.mean(axis=0)
        a = rng.uniform(-np.pi, np.pi)
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        v = (v - c) @ R.T
        pad = 8 * mm_per_px
        lo = v.min(axis=0) - pad
        size = np.ceil((v.max(axis=0) + pad - lo) / mm_per_px).astype(int) + 1
        mask = footprint(v, np.asarray(f.mesh.faces), mm_per_px, lo, (int(size[1]), int(size[0])))
        out.append({"id": fid, "mask": mask, "mm_per_px": mm_per_px, "material": f.material,
                    "parent_object": f.object_id, "yaw_deg": float(np.degrees(a))})
    return out


@dataclass
class OraclePlanner:
    """Ground-truth stand-in for matching + planning (``runtime.run(planner=...)``), labelled as such.

    Per detection: its true fragment (majority instance under the mask), turned over when it lies
    mirrored relative to the anchor (the largest detection), and the table-mm transform that takes
    its footprint as it lies now (after the sampling grasp centred it, and after the turn-over about
    its grasp line) onto where the intact object re-posed on the anchor puts it.  Everything after
    the plan (frames, turn-over, pick and place) is then tested against the same truth."""

    scene: SimScene
    instances: np.ndarray
    kind: str = "oracle"
    note: str = "ORACLE plan: ground-truth placements and faces, not the matcher"

    def truth_of(self, mask: np.ndarray) -> str | None:
        by_instance = {f.instance_id: fid for fid, f in self.scene.fragments.items()}
        k = np.bincount(self.instances[mask].ravel()).argmax() if mask.any() else 0
        return by_instance.get(int(k))

    def __call__(self, detections: list[Any], K: np.ndarray, cam_in_base: np.ndarray,
                 grasps: dict[str, dict[str, Any]]) -> dict[str, Any]:
        from hardware.table import reflect_about_grasp
        from hardware.transforms import invert, table_xy_mm

        gt = {d.id: self.truth_of(d.mask) for d in detections}
        dets = [d for d in sorted(detections, key=lambda d: -d.area) if gt[d.id] is not None]
        if len(dets) < 2:
            return {"assemblies": [], "unplaced": [], "frame": "table_mm", "turn_over": {}, "note": self.note}
        A = self.scene.fragments[gt[dets[0].id]]
        placements, faces, lying = [], {}, {}
        for order, d in enumerate(dets):
            f = self.scene.fragments[gt[d.id]]
            rel = invert(invert(A.to_parent) @ f.to_parent) @ (invert(A.pose) @ f.pose)
            faces[d.id] = bool(rel[2, 2] < 0.0)
            v = np.asarray(f.mesh.vertices)
            G = A.pose @ invert(A.to_parent) @ f.to_parent
            cur = table_xy_mm(v, f.pose)
            # The footprint as it lies now (its 2D hull), for placement_order's clearance check.
            hull = cv2.convexHull(cur.astype(np.float32)).reshape(-1, 2).astype(float)
            lying[d.id] = np.round(hull, 3).tolist()
            if faces[d.id]:
                cur = reflect_about_grasp(cur, np.asarray(grasps[d.id]["pose"]), keep_order=True)
            goal = table_xy_mm(v, G)
            P = np.eye(3) if order == 0 else rigid_fit_2d(cur, goal)
            placements.append({"id": d.id, "order": order, "attached_to": None if order == 0 else dets[0].id,
                               "score": 1.0, "transform": np.round(P, 6).tolist()})
        return {"assemblies": [{"parent_object": A.object_id, "anchor": dets[0].id, "placements": placements,
                                "loop_closures": []}], "unplaced": [], "frame": "table_mm", "turn_over": faces,
                "footprints_mm": lying, "note": self.note}


def rigid_fit_2d(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Least-squares proper rigid 3x3 transform taking points ``src`` onto ``dst`` (Kabsch)."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    U, _, Vt = np.linalg.svd((src - cs).T @ (dst - cd))
    D = np.diag([1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    T = np.eye(3)
    T[:2, :2], T[:2, 2] = R, cd - R @ cs
    return T
