"""The runtime loop of figure 12, each step a function over the device interfaces.

observe -> detect (ONNX TransFragNet) -> sampling poses (hand-eye + depth / table plane) ->
sample both fracture edges with the two Minis -> reconstruct (reassembly.tactile) -> classify
(optional ONNX) -> database query / insert with the fallback rule -> match + plan
(hardware.planners) -> execute placements.  Every step goes through RunLog (JSON + images),
so a stopped run resumes where it stopped.  The same code drives the real and the simulated rig.

The table frame lives in hardware.table, the planners in hardware.planners, and the pure planning
decisions (turn-over, placement order) in reassembly.planning.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from hardware.detection import Detection
from hardware.geometry import SIDES, nominal_finger_in_tcp
from hardware.interfaces import GripState, RGBDFrame
from hardware.planners import plan
from hardware.rig import Rig
from hardware.runlog import RunLog
from hardware.table import (
    PAD_HALF_WIDTH_MM,
    TABLE_Z,
    grasp_line,
    mm_per_px_on_table,
    pixel_to_table,
    placement_target,
    rasterize_origin_mm,
    rasterize_table,
    sampling_pose,
    table_contour_mm,
)
from hardware.transforms import invert, vector_to_pose

log = logging.getLogger(__name__)


def camera_in_base(rig: Rig) -> np.ndarray:
    """Pose of the camera now: TCP pose, back to the flange, then the hand-eye transform."""
    tcp_offset = vector_to_pose(rig.config.arm.tcp_offset)
    return rig.arm.tcp_pose() @ invert(tcp_offset) @ rig.calibration.cam_in_flange


# --- steps ------------------------------------------------------------------------------------------
def observe(rig: Rig) -> tuple[RGBDFrame, np.ndarray]:
    """Move to the viewing pose and take one RGB-D frame; returns it with the camera pose."""
    m = rig.config.motion
    rig.arm.move_j(rig.observe_joints, m.joint_speed, m.joint_accel)
    return rig.camera.capture(), camera_in_base(rig)


def detect(segmenter: Any, rgb: np.ndarray, max_fragments: int) -> list[Detection]:
    """Fragments and their interaction points (core.postprocess through the exported model)."""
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


def sensor_pose_now(rig: Rig, side: str) -> np.ndarray:
    """Where the ``side`` gel is now (sensor -> base, metres): TCP pose, the nominal pad frame at the
    gripper's reported opening (``hardware.geometry``), then the calibrated ``sensor_to_finger``.

    The same on both rigs; on the simulated one it equals ``rig.world.sensor_pose(side, s2f)``, the
    pose the GelSight simulator pressed at (tests/hardware/test_hw_side_press.py checks it)."""
    g = rig.config.geometry
    F = nominal_finger_in_tcp(side, float(rig.gripper.position()), g.stroke_m, g.closing_axis)
    return rig.arm.tcp_pose() @ F @ np.asarray(rig.calibration.tactile[side].sensor_to_finger, dtype=np.float64)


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
    # Where each gel was during the press: poses the side-press profile in the table frame.
    out["sensor_poses"] = {s: sensor_pose_now(rig, s).tolist() for s in SIDES}
    if rig.world is not None and rig.world.grasped is not None:  # sim ground truth, for the report only
        fid = rig.world.grasped[0]
        out["sim_truth"] = {"fragment": fid, "pose": rig.world.scene.fragments[fid].pose.tolist()}
    rig.gripper.move_to(opening)
    rig.arm.move_l(above, m.linear_speed, m.linear_accel)
    return out


def reconstruct_profiles(rig: Rig, sample: dict[str, Any], log_: RunLog, contact: Any = None) -> dict[str, Any]:
    """reassembly.tactile.reconstruct on each side's frame; sides without contact are reported.

    ``contact`` is the optional exported contact U-Net (``models.contact_unet``, an
    OnnxContactSegmenter: (frame, reference) -> bool mask); None thresholds the difference image.
    With the press's sensor pose (``sample["sensor_poses"]``) each profile also gives its side-press
    touch points in table mm (``reassembly.side_press``, key ``touch``), which ``plan`` fuses.
    """
    from hardware.drivers.gelsight_mini import tactile_calibration
    from reassembly.side_press import side_press_points
    from reassembly.tactile import TactileInputError, reconstruct

    out = {}
    for s in SIDES:
        frame, ref = log_.load_image(sample["frames"][s]), log_.load_image(sample["references"][s])
        try:
            # The sensor's own calibration: gelsight_mini_real on a real Mini, the simulator's on the sim rig.
            prof = reconstruct(frame, ref, tactile_calibration(rig.tactile[s]),
                               contact_mask=None if contact is None else contact(frame, ref))
        except TactileInputError as e:
            out[s] = {"ok": False, "reason": str(e)}
            continue
        out[s] = {"ok": True, "contact_px": int(prof.contact_mask.sum()),
                  "mask_source": "threshold" if contact is None else "model",
                  "height_max_mm": float(np.nanmax(prof.height_mm)), "mm_per_px": float(prof.mm_per_px),
                  "height": log_.save_image(f"{sample['frames'][s].split('/')[-1][:-4]}_height.npy", prof.height_mm),
                  "contact": log_.save_image(f"{sample['frames'][s].split('/')[-1][:-4]}_contact.png",
                                             (prof.contact_mask * 255).astype(np.uint8))}
        pose = sample.get("sensor_poses", {}).get(s)
        if pose is None:
            out[s]["touch_reason"] = "no sensor pose logged"
            continue
        try:
            sp = side_press_points(prof, np.asarray(pose))
        except ValueError as e:
            out[s]["touch_reason"] = str(e)
            continue
        out[s]["touch"] = sp.to_json()
        if len(sp) == 0:
            log.info("%s %s: contact but no column above the touch threshold: vision only there",
                     sample["frames"][s], s)
    return out


def locate(rig: Rig, det: Detection, K: np.ndarray, cam_in_base: np.ndarray, sampling: np.ndarray,
           log_: RunLog, contact: Any = None) -> dict[str, Any]:
    """The locating grasp (``hardware.locating``) of one piece before its sampling grasp: planned across the
    camera outline at another angle than ``sampling``, pressed, reconstructed. Returns its pose, width,
    angle and touch records (table mm, as the piece lay after this grasp), or ``pose`` None and why."""
    from hardware.locating import plan_locating_grasp

    planned = plan_locating_grasp(table_contour_mm(det.mask, K, cam_in_base), sampling,
                                  rig.config.geometry.stroke_m * 1000.0)
    if planned is None:
        return {"pose": None, "reason": "no angle's extent under the pads fits the stroke"}
    pose, width, angle = planned
    sample = sample_edges(rig, pose, width, log_, f"{det.id}_locate")
    recon = reconstruct_profiles(rig, sample, log_, contact)
    return {"pose": pose, "width": width, "angle_deg": angle, "grip_state": sample["grip_state"],
            "touches": touches_from_log(recon), **({"sim_truth": sample["sim_truth"]} if "sim_truth" in sample else {}),
            "sides": {s: {k: recon[s].get(k) for k in ("ok", "reason", "touch_reason") if k in recon[s]}
                      for s in SIDES}}


def classify(classifier: Any, rgb: np.ndarray, det: Detection, tactile: np.ndarray | None) -> str | None:
    """The material label of ``det`` from the optional exported classifier (None without one)."""
    if classifier is None:
        return None
    # The full frame and the mask go to the classifier: its I/O contract (core.contracts.material, with
    # the margin read from the export's metadata) makes the crop, the same one training made.
    label, _ = classifier(rgb, det.mask, tactile)
    return label


def register(db: Any, det: Detection, mm_per_px: float, material: str | None, rgb: np.ndarray,
             source: str = "sim", contour_mm: np.ndarray | None = None, align_points: int = 480) -> dict[str, Any]:
    """Query the database with the visual mask (paper's fallback rule inside Retriever); insert when unknown.

    With ``contour_mm`` (the outline in table mm, ``table_contour_mm``) the query mask is that outline
    rasterised top-down at ``mm_per_px`` (column = x, row = y): the frame the reference scan and every
    record inserted here use; the raw camera mask is mirrored relative to it (image rows run against
    table y). ``align_points``: contour points of the retrieval's shape alignment
    (``RigConfig.registration.align_points``)."""
    from reassembly.database import FragmentRecord, SamplingInfo
    from reassembly.retrieval import RetrievalConfig, Retriever
    from reassembly.shape_align import AlignConfig

    mask = det.mask.astype(np.uint8) if contour_mm is None else rasterize_table(contour_mm, mm_per_px)
    cfg = RetrievalConfig(align=AlignConfig(n_points=align_points))
    result = Retriever(db, cfg).identify(mask, mm_per_px, classify_material=(lambda: material) if material else None) \
        if len(db) else None
    # The ranked candidates are logged whatever the status, so Top-1/Top-3 can be scored afterwards.
    # ``transform``: query mask mm -> stored mask mm; with ``query_origin_mm`` (table mm of the query
    # mask's pixel (0, 0)) it maps the outline as it lies into the stored record's frame.
    top = [] if result is None else [{"id": c.id, "score": float(c.score), "iou": float(c.iou),
                                      "mirrored": bool(c.mirrored), "angle_deg": float(c.angle_deg),
                                      "transform": np.round(np.asarray(c.transform, dtype=float), 6).tolist()}
                                     for c in result.candidates[:3]]
    fallback = bool(result is not None and result.fallback_used)
    frame = "camera_px" if contour_mm is None else "table_mm"
    origin = None if contour_mm is None else np.round(rasterize_origin_mm(contour_mm, mm_per_px), 6).tolist()
    if result is not None and result.status == "match":
        return {"status": "match", "id": result.best.id, "score": result.best.score, "candidates": top,
                "mirrored": bool(result.best.mirrored), "fallback_used": fallback, "frame": frame,
                "query_origin_mm": origin}
    db.insert(FragmentRecord(det.id, mask, mm_per_px, material,
                             sampling=SamplingInfo(source=source)))  # "sim" | "real": the rig kind
    return {"status": "inserted", "id": det.id, "query": None if result is None else result.status,
            "candidates": top, "fallback_used": fallback, "frame": frame, "query_origin_mm": origin}

def touches_from_log(recon: dict[str, Any]) -> list[dict[str, Any]]:
    """The side-press touch records of one fragment's ``reconstruct`` step (sides without contact,
    pose or touch points are left out: that side stays vision)."""
    return [recon[s]["touch"] for s in SIDES
            if recon.get(s, {}).get("ok") and recon[s].get("touch", {}).get("points_mm")]


def placement_order(plan_json: dict[str, Any], grasps: dict[str, dict[str, Any]],
                    clearance_mm: float | None = None,
                    area_mm: tuple[np.ndarray, np.ndarray] | None = None
                    ) -> tuple[list[dict[str, Any]], list[str], dict[str, dict[str, Any]]]:
    """``reassembly.planning.placement_order`` on the rig's grasps (``{"pose": TCP pose, "width"}``): a
    turned piece reflects about its pose's grasp line, a parked piece's pose moves with it."""
    from reassembly import planning

    return planning.placement_order(
        plan_json, grasps, planning.PLACE_CLEARANCE_MM if clearance_mm is None else clearance_mm, area_mm,
        grasp_line=lambda g: grasp_line(np.asarray(g["pose"])),
        move_grasp=lambda g, T: {**g, "pose": placement_target(np.asarray(g["pose"]), T)})


def execute_placements(rig: Rig, plan_json: dict[str, Any], grasps: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """Move every planned fragment by its placement transform (table mm), turning it over first when
    the plan says so; the anchor stays in place (it is turned over in place when it must be). Moves run
    in ``placement_order``: none lands on a piece that has not moved yet when that can be avoided."""
    m = rig.config.motion
    faces = plan_json.get("turn_over", {})
    can_turn = bool(getattr(rig.gripper, "supports_turn_over", False))
    done = []
    sf = rig.config.safety
    margin = 30.0  # mm: the gripper's jaws around a parked piece stay inside the workspace box
    area = (np.asarray(sf.workspace_min[:2]) * 1000.0 + margin, np.asarray(sf.workspace_max[:2]) * 1000.0 - margin)
    moves, warnings, _ = placement_order(plan_json, grasps, area_mm=area)
    for w in warnings:
        log.warning("execute: %s", w)
    failed_park: dict[str, np.ndarray] = {}  # id -> the park transform that did not happen
    for p in moves:
        turn = bool(faces.get(p["id"], False)) and not p.get("park", False)
        if turn and not can_turn:
            done.append({"id": p["id"], "skipped": "needs turn-over; this gripper has none (turn it by hand)",
                         "turn_over": True})
            continue
        g = p.get("grasp") or grasps[p["id"]]
        transform = np.asarray(p["transform"])
        if p["id"] in failed_park and not p.get("park"):  # still where it lay: the plan's own move
            g, transform = grasps[p["id"]], transform @ failed_park[p["id"]]
        pose = np.asarray(g["pose"])
        target = placement_target(pose, transform)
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
            done.append({"id": p["id"], "grip_state": GripState(state).name, "skipped": "not caught at pick",
                         **({"park": True} if p.get("park") else {})})
            if p.get("park"):
                failed_park[p["id"]] = np.asarray(p["transform"])
            continue
        rig.arm.move_l(above_src, m.linear_speed, m.linear_accel)
        if turn:
            rig.gripper.turn_over()
        rig.arm.move_l(above_dst, m.linear_speed, m.linear_accel)
        place = target.copy()
        place[2, 3] += m.place_clearance
        rig.arm.move_l(place, m.linear_speed, m.linear_accel)
        rig.gripper.move_to(opening)
        rig.arm.move_l(above_dst, m.linear_speed, m.linear_accel)
        done.append({"id": p["id"], "grip_state": GripState(state).name if state is not None else None,
                     "target_pose": target.tolist(), "turn_over": turn, **({"park": True} if p.get("park") else {})})
    return done


# --- the loop ---------------------------------------------------------------------------------------
def run(rig: Rig, segmenter: Any, classifier: Any = None, db: Any = None, runlog: RunLog | None = None,
        execute: bool = True, contact: Any = None, planner: Any = None, use_touch: bool = True,
        plan_options: dict[str, Any] | None = None) -> dict[str, Any]:
    """One reassembly run on ``rig``; returns the summary also written as the last step.

    ``use_touch=False`` plans on vision alone (the side-press points are still computed and logged);
    ``plan_options`` go to ``plan`` (``selection``, ``register``).

    ``planner(detections, K, cam_in_base, grasps) -> plan json`` replaces ``plan`` (the demo's
    ``--plan oracle`` passes hardware.sim.oracle.OraclePlanner to test everything after matching)."""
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
        touches: dict[str, list[dict[str, Any]]] = {}
        identities: dict[str, dict[str, Any]] = {}  # id -> the database step's result (retrieval)
        locating: dict[str, dict[str, Any]] = {}  # id -> its locating grasp (run.locating_grasp)
        # Only a planner that composes the locating grasp's centring with the sampling grasp's may have the
        # piece moved by it; any other would plan on where the piece was before.
        locate_on = cfg.run.locating_grasp and use_touch and bool(getattr(planner, "uses_locating", False))
        if cfg.run.locating_grasp and not locate_on:
            log.warning("run.locating_grasp: skipped (%s)", "touch is off" if not use_touch
                        else "this planner does not use locating grasps")
        for d in dets:
            def _grasp(d: Detection = d) -> dict[str, Any]:
                pose, width = plan_sampling(d, K, cam, rig)
                return {"pose": pose, "width": width}

            grasps[d.id] = runlog.step(f"grasp/{d.id}", _grasp)
            if locate_on:
                loc = runlog.step(f"locate/{d.id}", lambda d=d: locate(rig, d, K, cam, np.asarray(grasps[d.id]["pose"]),
                                                                      runlog, contact))
                if loc.get("pose") is not None:
                    locating[d.id] = loc
            sample = runlog.step(f"sample/{d.id}", lambda d=d: sample_edges(rig, np.asarray(grasps[d.id]["pose"]),
                                                                            grasps[d.id]["width"], runlog, d.id))
            recon = runlog.step(f"reconstruct/{d.id}", lambda s=sample: reconstruct_profiles(rig, s, runlog, contact))
            touches[d.id] = touches_from_log(recon)
            material = runlog.step(f"classify/{d.id}", lambda d=d, s=sample: {
                "material": classify(classifier, rgb, d, runlog.load_image(s["frames"]["left"]))})["material"]
            # The scale at the fragment itself, not at the image centre: retrieval compares outlines in
            # mm, and with a tilted camera the centre's scale is off by a few % at the image edge.
            identities[d.id] = runlog.step(f"database/{d.id}", lambda d=d, m=material: register(
                db, d, mm_per_px_on_table(K, cam, np.asarray(d.centroid_px)), m, rgb,
                "sim" if cfg.kind == "sim" else "real", table_contour_mm(d.mask, K, cam),
                cfg.registration.align_points))

        def _plan() -> dict[str, Any]:
            if planner is None:
                return plan(dets, K, cam, grasps, PAD_HALF_WIDTH_MM, touches=touches if use_touch else None,
                            **(plan_options or {}))
            if getattr(planner, "uses_identities", False):  # matches on what the database stored
                if locate_on:
                    return planner(dets, K, cam, grasps, identities=identities, touches=touches, locating=locating)
                if getattr(planner, "uses_touches", False):
                    return planner(dets, K, cam, grasps, identities=identities,
                                   touches=touches if use_touch else None)
                return planner(dets, K, cam, grasps, identities=identities)
            return planner(dets, K, cam, grasps)

        plan_json = runlog.step("plan", _plan)
        placed = runlog.step("execute", lambda: execute_placements(rig, plan_json, grasps)) if execute else []
        rig.arm.move_j(rig.observe_joints, cfg.motion.joint_speed, cfg.motion.joint_accel)
    final = [e for e in placed if not e.get("park")]  # parking moves are on the way, not placements
    summary = {"fragments": len(dets), "placed": sum(not e.get("skipped") for e in final),
               "turned_over": [e["id"] for e in final if e.get("turn_over") and not e.get("skipped")],
               "not_caught": sorted({e["id"] for e in final if e.get("skipped")}),
               "unplaced": plan_json.get("unplaced", []),
               "refused_commands": len(rig.commands.refused()), "dry_run": cfg.run.dry_run}
    return runlog.step("summary", lambda: summary)
