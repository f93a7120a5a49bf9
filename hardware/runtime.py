"""The runtime loop of figure 12, each step a function over the device interfaces.

observe -> detect (ONNX TransFragNet) -> sampling poses (hand-eye + depth / table plane) ->
sample both fracture edges with the two Minis -> reconstruct (reassembly.tactile) -> classify
(optional ONNX) -> database query / insert with the fallback rule -> match + plan
(reassembly.assembly) -> execute placements.  Every step goes through RunLog (JSON + images),
so a stopped run resumes where it stopped.  The same code drives the real and the simulated rig.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from hardware.geometry import SIDES
from hardware.interfaces import GripState, RGBDFrame
from hardware.rig import Rig
from hardware.runlog import RunLog
from hardware.transforms import invert, make_pose, vector_to_pose

log = logging.getLogger(__name__)
TABLE_Z = 0.0  # table top in the robot base frame (conf: safety.workspace_min z is just above it)


@dataclass
class Detection:
    id: str
    mask: np.ndarray  # (H, W) bool, full image
    points_px: np.ndarray  # (2, 2) interaction points x/y
    centroid_px: tuple[float, float]
    area: int


# --- geometry helpers -----------------------------------------------------------------------------
def camera_in_base(rig: Rig) -> np.ndarray:
    """Pose of the camera now: TCP pose, back to the flange, then the hand-eye transform."""
    tcp_offset = vector_to_pose(rig.config.arm.tcp_offset)
    return rig.arm.tcp_pose() @ invert(tcp_offset) @ rig.calibration.cam_in_flange


def pixel_to_table(uv: np.ndarray, K: np.ndarray, cam_in_base: np.ndarray, z: float = TABLE_Z) -> np.ndarray:
    """Intersect the pixel's viewing ray with the horizontal plane at height ``z`` (base frame).

    Depth on transparent fragments is unreliable (the sensor sees through or past them), so
    points on fragments lying flat are placed on the table plane instead of trusting depth.
    """
    ray_cam = np.linalg.solve(K, np.array([uv[0], uv[1], 1.0]))
    ray = cam_in_base[:3, :3] @ ray_cam
    o = cam_in_base[:3, 3]
    if abs(ray[2]) < 1e-9:
        raise ValueError("pixel_to_table: viewing ray parallel to the table")
    return o + ray * (z - o[2]) / ray[2]


def table_to_pixel(p: np.ndarray, K: np.ndarray, cam_in_base: np.ndarray) -> np.ndarray:
    c = invert(cam_in_base) @ np.array([*p[:3], 1.0])
    uv = K @ (c[:3] / c[2])
    return uv[:2]


def mm_per_px_on_table(K: np.ndarray, cam_in_base: np.ndarray, at_uv: np.ndarray) -> float:
    p0 = pixel_to_table(at_uv, K, cam_in_base)
    p1 = pixel_to_table(at_uv + np.array([1.0, 0.0]), K, cam_in_base)
    return float(np.linalg.norm(p1 - p0) * 1000.0)


def sampling_pose(p1: np.ndarray, p2: np.ndarray, z_tcp: float) -> np.ndarray:
    """TCP pose midway between two table points, tool down, fingers closing along p1 -> p2."""
    y = np.array([p2[0] - p1[0], p2[1] - p1[1], 0.0])
    y /= np.linalg.norm(y)
    z = np.array([0.0, 0.0, -1.0])
    x = np.cross(y, z)
    mid = (np.asarray(p1) + np.asarray(p2)) / 2
    return make_pose(np.stack([x, y, z], axis=1), [mid[0], mid[1], z_tcp])


# --- steps ------------------------------------------------------------------------------------------
def observe(rig: Rig) -> tuple[RGBDFrame, np.ndarray]:
    """Move to the viewing pose and take one RGB-D frame; returns it with the camera pose."""
    m = rig.config.motion
    rig.arm.move_j(rig.observe_joints, m.joint_speed, m.joint_accel)
    return rig.camera.capture(), camera_in_base(rig)


def detect(segmenter: Any, rgb: np.ndarray, max_fragments: int) -> list[Detection]:
    """Fragments and their interaction points (training.postprocess through the exported model)."""
    _, frags = segmenter(rgb)
    frags = sorted(frags, key=lambda f: -f.area)[:max_fragments]
    return [Detection(f"frag_{i:02d}", f.mask.astype(bool), np.asarray(f.points, dtype=np.float64),
                      tuple(map(float, f.centroid)), int(f.area)) for i, f in enumerate(frags)]


def plan_sampling(det: Detection, K: np.ndarray, cam_in_base: np.ndarray, rig: Rig) -> tuple[np.ndarray, float]:
    """(TCP sampling pose, fragment width m across the fingers) from the two interaction points.

    When the longest chord does not fit the stroke, the fingers close across the mask's
    minimum-area rectangle's short side instead.
    """
    import cv2

    g = rig.config.geometry
    pts = [pixel_to_table(p, K, cam_in_base) for p in det.points_px]
    width = float(np.linalg.norm(pts[1][:2] - pts[0][:2]))
    if width > 0.9 * g.stroke_m:
        ys, xs = np.nonzero(det.mask)
        (cx, cy), (w, h), ang = cv2.minAreaRect(np.c_[xs, ys].astype(np.float32))
        a = np.radians(ang + (90.0 if w > h else 0.0))
        half = min(w, h) / 2
        uv = [np.array([cx - half * np.cos(a), cy - half * np.sin(a)]),
              np.array([cx + half * np.cos(a), cy + half * np.sin(a)])]
        pts = [pixel_to_table(p, K, cam_in_base) for p in uv]
        width = float(np.linalg.norm(pts[1][:2] - pts[0][:2]))
    z = TABLE_Z + g.pad_centre_height_m + 0.0005
    return sampling_pose(pts[0], pts[1], z), width


def sample_edges(rig: Rig, pose: np.ndarray, width: float, log_: RunLog, key: str) -> dict[str, Any]:
    """Press both Minis on the fracture edges across ``pose``: approach, close with the capped
    force, read both sensors, open, retreat.  Returns image paths and the grip state."""
    m, g = rig.config.motion, rig.config.geometry
    above = pose.copy()
    above[2, 3] += m.approach_height
    opening = min(1.0, (width + 0.02) / g.stroke_m)
    refs = {s: rig.tactile[s].reference() for s in SIDES}  # no-contact reference, fingers open
    rig.gripper.move_to(opening)
    rig.arm.move_l(above, m.linear_speed, m.linear_accel)
    rig.arm.move_l(pose, m.linear_speed, m.linear_accel)
    rig.gripper.set_force(m.press_force)
    state = rig.gripper.move_to(0.0)
    out: dict[str, Any] = {"grip_state": GripState(state).name if state is not None else None, "frames": {},
                           "references": {}, "sensor_poses": {}}
    for s in SIDES:
        out["frames"][s] = log_.save_image(f"{key}_{s}.png", rig.tactile[s].read())
        out["references"][s] = log_.save_image(f"{key}_{s}_ref.png", refs[s])
    if rig.world is not None:  # the simulator knows where the gel is (used to pose the profile)
        out["sensor_poses"] = {s: rig.world.sensor_pose(s).tolist() for s in SIDES}
    rig.gripper.move_to(opening)
    rig.arm.move_l(above, m.linear_speed, m.linear_accel)
    return out


def reconstruct_profiles(rig: Rig, sample: dict[str, Any], log_: RunLog, contact: Any = None) -> dict[str, Any]:
    """reassembly.tactile.reconstruct on each side's frame; sides without contact are reported.

    ``contact`` is the optional exported contact U-Net (``models.contact_unet``, an
    OnnxContactSegmenter: (frame, reference) -> bool mask); None thresholds the difference image.
    """
    from reassembly.tactile import TactileInputError, reconstruct

    out = {}
    for s in SIDES:
        frame, ref = log_.load_image(sample["frames"][s]), log_.load_image(sample["references"][s])
        try:
            prof = reconstruct(frame, ref, None, contact_mask=None if contact is None else contact(frame, ref))
        except TactileInputError as e:
            out[s] = {"ok": False, "reason": str(e)}
            continue
        out[s] = {"ok": True, "contact_px": int(prof.contact_mask.sum()),
                  "mask_source": "threshold" if contact is None else "model",
                  "height_max_mm": float(np.nanmax(prof.height_mm)),
                  "height": log_.save_image(f"{sample['frames'][s].split('/')[-1][:-4]}_height.npy", prof.height_mm),
                  "contact": log_.save_image(f"{sample['frames'][s].split('/')[-1][:-4]}_contact.png",
                                             (prof.contact_mask * 255).astype(np.uint8))}
    return out


def classify(classifier: Any, rgb: np.ndarray, det: Detection, tactile: np.ndarray | None) -> str | None:
    if classifier is None:
        return None
    ys, xs = np.nonzero(det.mask)
    crop = rgb[ys.min():ys.max() + 1, xs.min():xs.max() + 1]
    label, _ = classifier(crop, tactile)
    return label


def register(db: Any, det: Detection, mm_per_px: float, material: str | None, rgb: np.ndarray,
             source: str = "sim") -> dict[str, Any]:
    """Query the database with the visual mask (paper's fallback rule inside Retriever); insert when unknown."""
    from reassembly.database import FragmentRecord, SamplingInfo
    from reassembly.retrieval import RetrievalConfig, Retriever
    from reassembly.shape_align import AlignConfig

    # 480 contour points as in reassembly's exp. 6: with the default 160 the Chamfer between two
    # samplings of one outline (~0.6 mm) pushes true matches under the rejection score (docs/reassembly.md).
    cfg = RetrievalConfig(align=AlignConfig(n_points=480))
    result = Retriever(db, cfg).identify(det.mask.astype(np.uint8), mm_per_px,
                                         classify_material=(lambda: material) if material else None) \
        if len(db) else None
    # The ranked candidates are logged whatever the status, so Top-1/Top-3 can be scored afterwards.
    top = [] if result is None else [{"id": c.id, "score": float(c.score), "iou": float(c.iou)}
                                     for c in result.candidates[:3]]
    fallback = bool(result is not None and result.fallback_used)
    if result is not None and result.status == "match":
        return {"status": "match", "id": result.best.id, "score": result.best.score, "candidates": top,
                "fallback_used": fallback}
    db.insert(FragmentRecord(det.id, det.mask.astype(np.uint8), mm_per_px, material,
                             sampling=SamplingInfo(source=source)))  # "sim" | "real": the rig kind
    return {"status": "inserted", "id": det.id, "query": None if result is None else result.status,
            "candidates": top, "fallback_used": fallback}


def plan(detections: list[Detection], mm_per_px: float) -> dict[str, Any]:
    """Contours (vision; tactile fusion when profiles carry poses) -> pairwise matches -> assembly plan."""
    from reassembly.assembly import plan_assembly
    from reassembly.contour import fuse_contour

    fused = {d.id: fuse_contour(d.mask.astype(np.uint8), mm_per_px, []) for d in detections}
    return plan_assembly(fused).to_json()


def execute_placements(rig: Rig, plan_json: dict[str, Any], grasps: dict[str, dict[str, Any]], K: np.ndarray,
                       cam_in_base: np.ndarray, mm_per_px: float) -> list[dict[str, Any]]:
    """Move every planned fragment by its placement transform (image-mm frame), anchor left in place."""
    m = rig.config.motion
    done = []
    for asm in plan_json["assemblies"]:
        for p in asm["placements"]:
            if p["order"] == 0:
                continue
            g = grasps[p["id"]]
            pose = np.asarray(g["pose"])
            P = np.asarray(p["transform"])  # fragment mm -> anchor mm, both in the image-mm frame
            # P moves table-plane (mask) points: map the TCP's foot on the table, not the TCP itself,
            # which sits pad_centre_height above it (projecting that adds parallax, mm at the image edge).
            # Two points symmetric about the foot, because sampling_pose puts the TCP at their midpoint.
            foot = np.array([pose[0, 3], pose[1, 3], TABLE_Z])
            y = 0.01 * np.array([pose[0, 1], pose[1, 1], 0.0])
            uv0, uv1 = table_to_pixel(foot - y, K, cam_in_base), table_to_pixel(foot + y, K, cam_in_base)
            moved = [(P @ np.array([*(uv * mm_per_px), 1.0]))[:2] / mm_per_px for uv in (uv0, uv1)]
            q0, q1 = (pixel_to_table(uv, K, cam_in_base) for uv in moved)
            target = sampling_pose(q0, q1, pose[2, 3])
            width = g["width"]
            above_src, above_dst = pose.copy(), target.copy()
            above_src[2, 3] += m.approach_height
            above_dst[2, 3] += m.approach_height
            opening = min(1.0, (width + 0.02) / rig.config.geometry.stroke_m)
            rig.gripper.move_to(opening)
            rig.arm.move_l(above_src, m.linear_speed, m.linear_accel)
            rig.arm.move_l(pose, m.linear_speed, m.linear_accel)
            state = rig.gripper.move_to(0.0)
            if state is not None and GripState(state) != GripState.CAUGHT:  # None: dry run
                # Nothing between the fingers: carrying an empty gripper to the target would log a
                # placement that never happened.  Open, retreat, report it.
                rig.gripper.move_to(opening)
                rig.arm.move_l(above_src, m.linear_speed, m.linear_accel)
                done.append({"id": p["id"], "grip_state": GripState(state).name, "skipped": "not caught at pick"})
                continue
            rig.arm.move_l(above_src, m.linear_speed, m.linear_accel)
            rig.arm.move_l(above_dst, m.linear_speed, m.linear_accel)
            place = target.copy()
            place[2, 3] += m.place_clearance
            rig.arm.move_l(place, m.linear_speed, m.linear_accel)
            rig.gripper.move_to(opening)
            rig.arm.move_l(above_dst, m.linear_speed, m.linear_accel)
            done.append({"id": p["id"], "grip_state": GripState(state).name if state is not None else None,
                         "target_pose": target.tolist()})
    return done


# --- the loop ---------------------------------------------------------------------------------------
def run(rig: Rig, segmenter: Any, classifier: Any = None, db: Any = None, runlog: RunLog | None = None,
        execute: bool = True, contact: Any = None) -> dict[str, Any]:
    """One reassembly run on ``rig``; returns the summary also written as the last step."""
    cfg = rig.config
    runlog = runlog or RunLog(cfg.run.out_dir, cfg.run.resume)
    runlog.write_run_info({"kind": cfg.kind, "seed": cfg.run.seed, "dry_run": cfg.run.dry_run})
    if db is None:
        from reassembly.database import FragmentDB

        db = FragmentDB(cfg.database)
    with rig:
        rig.gripper.initialise()  # every start (also on resume): a power-cycled gripper must home first

        def _observe() -> dict[str, Any]:
            frame, cam = observe(rig)
            return {"rgb": runlog.save_image("observe_rgb.png", frame.rgb),
                    "depth": runlog.save_image("observe_depth.npy", frame.depth_m), "K": frame.K,
                    "cam_in_base": cam}

        obs = runlog.step("observe", _observe)
        rgb, K, cam = runlog.load_image(obs["rgb"]), np.asarray(obs["K"]), np.asarray(obs["cam_in_base"])
        mmpp = mm_per_px_on_table(K, cam, np.array([K[0, 2], K[1, 2]]))

        def _detect() -> dict[str, Any]:
            dets = detect(segmenter, rgb, cfg.run.max_fragments)
            return {"fragments": [{"id": d.id, "mask": runlog.save_image(f"mask_{d.id}.png",
                                                                          d.mask.astype(np.uint8) * 255),
                                   "points_px": d.points_px, "centroid_px": d.centroid_px, "area": d.area}
                                  for d in dets]}

        det_json = runlog.step("detect", _detect)
        dets = [Detection(f["id"], runlog.load_image(f["mask"]) > 0, np.asarray(f["points_px"]),
                          tuple(f["centroid_px"]), f["area"]) for f in det_json["fragments"]]
        grasps: dict[str, dict[str, Any]] = {}
        for d in dets:
            def _grasp(d: Detection = d) -> dict[str, Any]:
                pose, width = plan_sampling(d, K, cam, rig)
                return {"pose": pose, "width": width}

            grasps[d.id] = runlog.step(f"grasp/{d.id}", _grasp)
            sample = runlog.step(f"sample/{d.id}", lambda d=d: sample_edges(rig, np.asarray(grasps[d.id]["pose"]),
                                                                            grasps[d.id]["width"], runlog, d.id))
            runlog.step(f"reconstruct/{d.id}", lambda s=sample: reconstruct_profiles(rig, s, runlog, contact))
            material = runlog.step(f"classify/{d.id}", lambda d=d, s=sample: {
                "material": classify(classifier, rgb, d, runlog.load_image(s["frames"]["left"]))})["material"]
            # The scale at the fragment itself, not at the image centre: retrieval compares outlines in
            # mm, and with a tilted camera the centre's scale is off by a few % at the image edge.
            runlog.step(f"database/{d.id}", lambda d=d, m=material: register(
                db, d, mm_per_px_on_table(K, cam, np.asarray(d.centroid_px)), m, rgb,
                "sim" if cfg.kind == "sim" else "real"))
        plan_json = runlog.step("plan", lambda: plan(dets, mmpp))
        placed = runlog.step("execute", lambda: execute_placements(rig, plan_json, grasps, K, cam, mmpp)) \
            if execute else []
        rig.arm.move_j(rig.observe_joints, cfg.motion.joint_speed, cfg.motion.joint_accel)
    summary = {"fragments": len(dets), "placed": sum(not e.get("skipped") for e in placed),
               "not_caught": [e["id"] for e in placed if e.get("skipped")], "unplaced": plan_json.get("unplaced", []),
               "refused_commands": len(rig.commands.refused()), "dry_run": cfg.run.dry_run}
    return runlog.step("summary", lambda: summary)
