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

from hardware.geometry import SIDES, nominal_finger_in_tcp
from hardware.interfaces import GripState, RGBDFrame
from hardware.rig import Rig
from hardware.runlog import RunLog
from hardware.transforms import invert, make_pose, vector_to_pose

log = logging.getLogger(__name__)
TABLE_Z = 0.0  # table top in the robot base frame (conf: safety.workspace_min z is just above it)
PAD_HALF_WIDTH_MM = 9.3  # half the GelSight Mini's sensing area across the closing axis (18.6 x 14 mm)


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


# --- the table frame the planner works in ----------------------------------------------------------
# Contours, placements and database masks are in TABLE MM: (x, y) of the robot base frame in mm on the
# table plane.  The camera image is a perspective view whose (column, row) axes are mirrored relative
# to (x, y) (a camera looking down: det d(uv)/d(xy) < 0), and one mm/px scale does not make it metric
# (the overhead camera tilts up to 8 deg: ~0.9 mm RMS non-rigidity per placement).  Every mask point is
# therefore mapped through its own pixel ray onto the table before any matching.
GRASP_SEARCH_MM = 60.0  # half-length of the closing-axis strip searched for the fragment's extent


def table_contour_mm(mask: np.ndarray, K: np.ndarray, cam_in_base: np.ndarray, spacing_mm: float = 0.5) -> np.ndarray:
    """The mask's outer boundary on the table, (x, y) mm in the base frame, CCW in (x, y), resampled."""
    from reassembly.geometry import ensure_ccw, mask_to_contour, resample_polyline

    px = mask_to_contour(mask)
    pts = np.array([pixel_to_table(p, K, cam_in_base)[:2] for p in px]) * 1000.0
    return ensure_ccw(resample_polyline(pts, spacing=spacing_mm))


def rasterize_origin_mm(contour_mm: np.ndarray, mm_per_px: float, pad_px: int = 4) -> np.ndarray:
    """Table mm of pixel (0, 0) of ``rasterize_table``'s mask: its mask mm plus this is table mm."""
    return np.asarray(contour_mm, dtype=np.float64).min(axis=0) - pad_px * mm_per_px


def rasterize_table(contour_mm: np.ndarray, mm_per_px: float, pad_px: int = 4) -> np.ndarray:
    """A top-down (column = x, row = y) mask of a table-mm contour: the database / reference-scan frame."""
    import cv2

    lo = rasterize_origin_mm(contour_mm, mm_per_px, pad_px)
    size = np.ceil((contour_mm.max(axis=0) - lo) / mm_per_px).astype(int) + pad_px + 1
    img = np.zeros((int(size[1]), int(size[0])), np.uint8)
    px = np.round((contour_mm - lo) / mm_per_px * 16).astype(np.int32)
    cv2.fillPoly(img, [px.reshape(-1, 1, 2)], 1, lineType=cv2.LINE_8, shift=4)
    return img


def grasp_line(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(TCP foot on the table in mm, unit closing direction) of a tool-down TCP pose."""
    d = np.asarray(pose)[:2, 1]
    return np.asarray(pose)[:2, 3] * 1000.0, d / np.linalg.norm(d)


def centring_shift_mm(contour_mm: np.ndarray, pose: np.ndarray, pad_half_mm: float) -> np.ndarray:
    """Where a self-centring parallel gripper closing at ``pose`` pushes the fragment (mm, table).

    Both fingers close symmetrically, so the first to touch slides the fragment until both touch:
    the fragment's extent along the closing axis inside the pad strip ends centred on the TCP.  The
    image the plan uses was taken before the sampling grasp, so this shift is applied to the outline.
    """
    foot, d = grasp_line(pose)
    side = np.array([-d[1], d[0]])
    rel = np.asarray(contour_mm) - foot
    along, lateral = rel @ d, rel @ side
    near = (np.abs(lateral) < pad_half_mm) & (np.abs(along) < GRASP_SEARCH_MM)
    if near.sum() < 2:
        return np.zeros(2)
    return -0.5 * (along[near].min() + along[near].max()) * d


def reflect_about_grasp(contour_mm: np.ndarray, pose: np.ndarray, keep_order: bool = False) -> np.ndarray:
    """The footprint after ``TurnOver.turn_over`` at ``pose``: reflected about the grasp line (a
    contour comes back CCW again unless ``keep_order``, for point sets that must stay paired)."""
    from reassembly.geometry import ensure_ccw

    foot, d = grasp_line(pose)
    R = 2.0 * np.outer(d, d) - np.eye(2)
    out = (np.asarray(contour_mm) - foot) @ R.T + foot
    return out if keep_order else ensure_ccw(out)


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


def classify(classifier: Any, rgb: np.ndarray, det: Detection, tactile: np.ndarray | None) -> str | None:
    if classifier is None:
        return None
    # The full frame and the mask go to the classifier: its I/O contract (core.contracts.material, with
    # the margin read from the export's metadata) makes the crop, the same one training made.  A crop cut
    # here drifted from training's (tight box vs 0.1 margin, issue 14).
    label, _ = classifier(rgb, det.mask, tactile)
    return label


def register(db: Any, det: Detection, mm_per_px: float, material: str | None, rgb: np.ndarray,
             source: str = "sim", contour_mm: np.ndarray | None = None) -> dict[str, Any]:
    """Query the database with the visual mask (paper's fallback rule inside Retriever); insert when unknown.

    With ``contour_mm`` (the outline in table mm, ``table_contour_mm``) the query mask is that outline
    rasterised top-down at ``mm_per_px`` (column = x, row = y): the frame the reference scan and every
    record inserted here use.  The raw camera mask is mirrored relative to it (image rows run against
    table y), which made every correct candidate come back ``mirrored``."""
    from reassembly.database import FragmentRecord, SamplingInfo
    from reassembly.retrieval import RetrievalConfig, Retriever
    from reassembly.shape_align import AlignConfig

    mask = det.mask.astype(np.uint8) if contour_mm is None else rasterize_table(contour_mm, mm_per_px)
    # 480 contour points as in reassembly's exp. 6: with the default 160 the Chamfer between two
    # samplings of one outline (~0.6 mm) pushes true matches under the rejection score (docs/reassembly.md).
    cfg = RetrievalConfig(align=AlignConfig(n_points=480))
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


def _contour(pts: Any) -> Any:
    from reassembly.contour import FusedContour

    if isinstance(pts, FusedContour):
        return pts
    return FusedContour.from_points(np.asarray(pts, dtype=np.float64))


def reflect_fused_about_grasp(fc: Any, pose: np.ndarray) -> Any:
    """``reflect_about_grasp`` for a FusedContour: points and gradients reflected, order reversed so
    it stays CCW, per-point provenance kept."""
    from reassembly.contour import FusedContour

    foot, d = grasp_line(pose)
    R = 2.0 * np.outer(d, d) - np.eye(2)
    pts = (fc.points_mm - foot) @ R.T + foot
    return FusedContour(pts[::-1].copy(), fc.source[::-1].copy(), fc.height_mm[::-1].copy(),
                        (fc.gradient @ R.T)[::-1].copy(), fc.profile_index[::-1].copy(), list(fc.alignments))


# Which contour points the pairwise matcher uses once touch points are fused in: "outline" (the whole
# fused outline, touch where it was pressed) or "touch" (only the touched arcs: the reassembly default
# of ``edge_set_from_contour``). Measured on the demo, seeds 0-2 (docs/hardware.md): the presses cover
# ~1-20 mm of edge per side, too little for touch-only matching, so the outline is the default.
MATCH_SELECTION = "outline"


def fuse_touches(contour_mm: np.ndarray, touches: list[dict[str, Any]] | None, register: bool = True,
                 anchor_vision: bool = False) -> Any:
    """The fragment's table-mm contour with its side-press touch points spliced in (a FusedContour).

    ``touches``: the ``touch`` records of ``reconstruct_profiles`` (``SidePress.to_json``); None or
    empty gives the vision-only contour. The pose correction is bounded by the rig's uncertainty
    (0.5 mm / 1 deg, ``SidePressFusionConfig``); ``register=False`` trusts the press pose as it is;
    ``anchor_vision`` also shifts the vision points onto the touches (``vision_shift_to_touch``)."""
    from reassembly.side_press import SidePress, SidePressFusionConfig, fuse_side_presses

    presses = [SidePress.from_json(t) for t in (touches or [])]
    return fuse_side_presses(contour_mm, presses, SidePressFusionConfig(register=register,
                                                                        anchor_vision=anchor_vision))


def choose_turn_over(contours: dict[str, Any], flipped: dict[str, Any],
                     fracture: dict[str, np.ndarray] | None = None) -> tuple[dict[str, bool], list[dict[str, Any]]]:
    """Which fragments to turn over so that all lie the same face up (a pane's two faces both rest).

    Each pair is matched twice, as it lies and with the second fragment turned over
    (``reflect_about_grasp``); the better accepted match gives the pair's relative face.  A maximum
    spanning tree over those (weight S(T) x coverage) from the best-connected fragment fixes every
    fragment's face relative to it (the root is never turned; turning all over is the same
    assembly, mirrored).  Fragments in no accepted match are not turned.  Contours are point arrays or
    FusedContours; ``fracture`` (per id, a bool per point) selects the points matched (default: the
    matcher's own, touch points when present)."""
    from reassembly.matching.pairwise import match_pair

    ids = sorted(contours)
    base = {i: _contour(contours[i]) for i in ids}
    use = fracture or {}
    edges: list[dict[str, Any]] = []
    for k, a in enumerate(ids):
        for b in ids[k + 1:]:
            best = None
            for opposite, cb in ((False, contours[b]), (True, flipped[b])):
                m = match_pair(base[a], _contour(cb), a_use=use.get(a), b_use=use.get(b))
                if m.accepted and (best is None or m.confidence > best["confidence"]):
                    best = {"a": a, "b": b, "opposite": opposite, "confidence": float(m.confidence),
                            "total": float(m.scores.total)}
            if best is not None:
                edges.append(best)
    edges.sort(key=lambda e: -e["confidence"])
    if not edges:
        return dict.fromkeys(ids, False), edges
    root = max(ids, key=lambda i: (sum(e["confidence"] for e in edges if i in (e["a"], e["b"])), i))
    face = {root: False}
    while True:
        e = next((e for e in edges if (e["a"] in face) != (e["b"] in face)), None)
        if e is None:
            break
        known, new = (e["a"], e["b"]) if e["a"] in face else (e["b"], e["a"])
        face[new] = face[known] ^ e["opposite"]
        e["tree"] = True
    return {i: face.get(i, False) for i in ids}, edges


def _fusion_record(fc: Any, touches: list[dict[str, Any]] | None) -> dict[str, Any]:
    """Per press: accepted or why not, and the pose correction as the shift of its points' centroid."""
    from reassembly.geometry import apply_transform, invert_transform

    presses = []
    for a in fc.alignments:
        rec = {"accepted": bool(a.accepted), "reason": a.reason, "n_points": int(a.n_points)}
        mine = fc.points_mm[fc.touch & (fc.profile_index == a.index)]
        if a.accepted and len(mine):
            c = mine.mean(axis=0)
            before = apply_transform(invert_transform(a.correction), c[None])[0]
            rec.update({"correction_mm": round(float(np.linalg.norm(c - before)), 4),
                        "correction_deg": round(float(np.degrees(np.arctan2(a.correction[1, 0],
                                                                            a.correction[0, 0]))), 4)})
        presses.append(rec)
    return {"presses": presses, "touch_points": int(fc.touch.sum()), "n_touch_records": len(touches or []),
            "vision_shift_mm": np.round(fc.vision_shift_mm, 4).tolist()}


def plan(detections: list[Detection], K: np.ndarray, cam_in_base: np.ndarray,
         grasps: dict[str, dict[str, Any]], pad_half_mm: float, turn_over: bool = True,
         touches: dict[str, list[dict[str, Any]]] | None = None, selection: str | None = None,
         register: bool = True, anchor_vision: bool = False) -> dict[str, Any]:
    """Table-mm contours (vision; the sampling grasp's centring applied), with each fragment's
    side-press touch points fused in (``touches``: id -> ``touch`` records, see ``fuse_touches``) ->
    faces (turn-over) -> pairwise matches -> assembly plan.  Transforms map table mm (base x, y) to
    table mm.  ``selection`` ("outline" | "touch", default ``MATCH_SELECTION``) picks the points matched.
    A fragment without touch points (no contact on either pad, or no pose) is matched on vision alone,
    and the log says so."""
    from reassembly.assembly import plan_assembly

    selection = selection or MATCH_SELECTION
    if selection not in ("outline", "touch"):
        raise ValueError(f"plan.selection: must be 'outline' or 'touch', got {selection!r}")
    touches = touches or {}
    contours, shifts, fused, fusion = {}, {}, {}, {}
    for d in detections:
        c = table_contour_mm(d.mask, K, cam_in_base)
        sh = centring_shift_mm(c, np.asarray(grasps[d.id]["pose"]), pad_half_mm) if d.id in grasps else np.zeros(2)
        contours[d.id], shifts[d.id] = c + sh, sh
        fused[d.id] = fuse_touches(contours[d.id], touches.get(d.id), register, anchor_vision)
        fusion[d.id] = _fusion_record(fused[d.id], touches.get(d.id))
        if not fused[d.id].touch.any():
            why = "; ".join(p["reason"] for p in fusion[d.id]["presses"]) or "no touch records"
            log.info("plan: %s has no accepted touch points (%s): vision-only contour", d.id, why)
    flipped = {i: reflect_fused_about_grasp(c, np.asarray(grasps[i]["pose"])) for i, c in fused.items() if i in grasps}
    fracture = {i: np.ones(len(c.points_mm), dtype=bool) for i, c in fused.items()} if selection == "outline" \
        else None
    if turn_over and len(flipped) == len(fused) > 1:
        faces, face_pairs = choose_turn_over(fused, flipped, fracture)
    else:
        faces, face_pairs = dict.fromkeys(fused, False), []
    final = {i: flipped[i] if faces[i] else c for i, c in fused.items()}
    out = plan_assembly(final, fracture=fracture).to_json()
    out.update({"frame": "table_mm", "turn_over": faces, "face_pairs": face_pairs, "selection": selection,
                "centring_shift_mm": {i: np.round(v, 3).tolist() for i, v in shifts.items()},
                "fusion": fusion,
                # As the fragments lay before any turn-over: what the report scores against the truth.
                "contours": {i: {"vision_mm": np.round(contours[i], 3).tolist(),
                                 "fused_mm": np.round(fused[i].points_mm, 3).tolist(),
                                 "touch": fused[i].touch.astype(int).tolist()} for i in fused}})
    return out


def touches_from_log(recon: dict[str, Any]) -> list[dict[str, Any]]:
    """The side-press touch records of one fragment's ``reconstruct`` step (sides without contact,
    pose or touch points are left out: that side stays vision)."""
    return [recon[s]["touch"] for s in SIDES
            if recon.get(s, {}).get("ok") and recon[s].get("touch", {}).get("points_mm")]


def placement_target(pose: np.ndarray, P: np.ndarray) -> np.ndarray:
    """The TCP pose that puts the fragment held at ``pose`` where table-mm transform ``P`` moves it.

    The TCP's foot on the table and the closing direction are moved by P (both are fixed by a
    turn-over about the closing axis, so the same holds for a turned fragment); height is kept."""
    foot, d = grasp_line(pose)
    q = (P @ np.array([*foot, 1.0]))[:2] / 1000.0
    dq = P[:2, :2] @ d
    half = 0.01 * dq / np.linalg.norm(dq)
    return sampling_pose(np.array([*(q - half), TABLE_Z]), np.array([*(q + half), TABLE_Z]), pose[2, 3])


PLACE_CLEARANCE_MM = 8.0  # a target this close to a piece still lying there: the fingers would hit or grab it


def placement_order(plan_json: dict[str, Any], grasps: dict[str, dict[str, Any]],
                    clearance_mm: float = PLACE_CLEARANCE_MM,
                    area_mm: tuple[np.ndarray, np.ndarray] | None = None
                    ) -> tuple[list[dict[str, Any]], list[str], dict[str, dict[str, Any]]]:
    """The plan's moves in an order that never puts a piece onto (or within ``clearance_mm`` of) a piece
    that has not moved yet; returns (moves, warnings, grasps after the moves).

    The planned order (Prim's) ignores where the pieces lie now: a target can sit on a piece that is
    moved later, which the gripper then cannot pick alone. Moves whose targets are clear go first, in
    plan order. When every remaining move is blocked, the piece blocking most of them is first moved
    to a free spot inside ``area_mm`` (table-mm (min, max) corners; a ``park`` move, a pure
    translation), and its own move then starts from there (its transform composed with the park's
    inverse, its grasp moved with it). With no free spot the first blocked move is done anyway, with a
    warning. Footprints: the plan's fused table-mm contours (``contours``) or ``footprints_mm``
    (id -> outline as it lies); without them the plan order is kept."""
    from reassembly.geometry import apply_transform, outline_overlap

    faces = plan_json.get("turn_over", {})
    moves = [dict(p) for asm in plan_json["assemblies"] for p in asm["placements"]
             if p["order"] != 0 or faces.get(p["id"], False)]
    lying = {i: np.asarray(c["fused_mm"], dtype=float) for i, c in (plan_json.get("contours") or {}).items()}
    lying.update({i: np.asarray(c, dtype=float) for i, c in (plan_json.get("footprints_mm") or {}).items()})
    grasps = dict(grasps)
    if not all(p["id"] in lying for p in moves):
        return moves, [], grasps

    def target(p: dict[str, Any]) -> np.ndarray:
        c = lying[p["id"]]
        if faces.get(p["id"], False) and p["id"] in grasps:
            c = reflect_about_grasp(c, np.asarray(grasps[p["id"]]["pose"]))
        return apply_transform(np.asarray(p["transform"]), c)

    def near(a: np.ndarray, b: np.ndarray) -> bool:
        d = np.min(np.linalg.norm(a[:, None, :] - b[None, ::4, :], axis=2))
        return bool(d < clearance_mm or outline_overlap(a, b, 0.5) > 0)

    def blockers(p: dict[str, Any], unmoved: set[str]) -> list[str]:
        t = target(p)
        return [q for q in sorted(unmoved - {p["id"]}) if near(t, lying[q])]

    def park_spot(q: str, pending: list[dict[str, Any]], placed: list[np.ndarray]) -> np.ndarray | None:
        """A translation putting q clear of every piece lying, placed or still to be placed."""
        if area_mm is None:
            return None
        lo, hi = np.asarray(area_mm[0], float), np.asarray(area_mm[1], float)
        keep_out = [lying[i] for i in lying if i != q] + placed + [target(p) for p in pending]
        for r in np.arange(60.0, 301.0, 30.0):
            for a in np.radians(np.arange(0.0, 360.0, 45.0)):
                T = np.eye(3)
                T[:2, 2] = r * np.array([np.cos(a), np.sin(a)])
                fp = apply_transform(T, lying[q])
                if np.all(fp.min(axis=0) >= lo) and np.all(fp.max(axis=0) <= hi) and \
                        not any(near(fp, k) for k in keep_out):
                    return T
        return None

    pending, unmoved = list(moves), {p["id"] for p in moves}
    ordered, warnings, placed = [], [], []
    parked: set[str] = set()
    while pending:
        nxt = next((p for p in pending if not blockers(p, unmoved)), None)
        if nxt is None:
            counts: dict[str, int] = {}
            for p in pending:
                for q in blockers(p, unmoved):
                    counts[q] = counts.get(q, 0) + 1
            q = max(sorted(counts), key=lambda i: counts[i])
            T = park_spot(q, pending, placed) if q not in parked else None
            if T is not None and q in grasps:
                ordered.append({"id": q, "order": -1, "transform": T.tolist(), "park": True, "grasp": grasps[q]})
                parked.add(q)
                lying[q] = apply_transform(T, lying[q])
                g = np.asarray(grasps[q]["pose"])
                grasps[q] = {**grasps[q], "pose": placement_target(g, T)}
                for p in pending:
                    if p["id"] == q:
                        p["transform"] = (np.asarray(p["transform"]) @ np.linalg.inv(T)).tolist()
                continue
            nxt = pending[0]
            warnings.append(f"{nxt['id']}: target within {clearance_mm:g} mm of {', '.join(blockers(nxt, unmoved))}, "
                            "which still lie there and have no free parking spot; placed anyway")
        pending.remove(nxt)
        unmoved.discard(nxt["id"])
        placed.append(target(nxt))
        if nxt["id"] in grasps:
            nxt["grasp"] = grasps[nxt["id"]]  # where it is picked: its parking spot if it was parked
        ordered.append(nxt)
    return ordered, warnings, grasps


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


# --- stage 4: matching on the database's stored data (the paper's protocol) ------------------------
def reflection_about_grasp(pose: np.ndarray) -> np.ndarray:
    """3x3 table-mm reflection about a tool-down pose's grasp line (``reflect_about_grasp`` as a matrix)."""
    foot, d = grasp_line(pose)
    R = 2.0 * np.outer(d, d) - np.eye(2)
    M = np.eye(3)
    M[:2, :2], M[:2, 2] = R, foot - R @ foot
    return M


@dataclass
class StoredDataPlanner:
    """Plans on what the indexing stage stored, not on what this run's camera and one grasp saw.

    For every detection the database step identified (``register``: retrieval against the stored
    masks), the outline as it lies now (vision, the sampling grasp's centring applied) is aligned onto
    the stored record's outline (the retrieval's transform, refined by ICP); a record matched mirrored
    lies face down relative to its index pose and is turned over (about its grasp line) first. The
    pairwise matches and the assembly are then computed between the stored records: their outlines,
    broken-outline labels and face patches (``reassembly.face_store``; the face term is on when
    ``use_faces``). Each placement maps back to the table through the alignments:
    P_d = L_anchor^-1 G_r L_d, where G_r is record r's placement in the anchor record's frame and L_d
    takes detection d's footprint (after any turn-over) into its record's frame; L_anchor is the anchor as
    it lies, which is never turned: a piece lying the other face up from it is turned over instead.

    Detections that were not identified, or whose record has no stored edge profile, are left unplaced
    with the reason; two detections identified as one record keep the better-scored one."""

    db_path: str
    use_faces: bool = True
    icp_max_dist_mm: float = 3.0
    kind: str = "stored"
    uses_identities: bool = True

    @property
    def note(self) -> str:
        return ("stored-data plan: pairs matched on the database's index outlines, broken-outline labels"
                f"{' and face patches (face term on)' if self.use_faces else ' (face term off)'}, "
                "placements mapped to the table through each piece's alignment to its record")

    @staticmethod
    def assign(detections: list[Detection], identities: dict[str, dict[str, Any]]
               ) -> tuple[dict[str, tuple[str, float]], dict[str, str]]:
        """One record per piece, one piece per record: (record -> (detection, score), detection -> how).

        The pieces on the table are the indexed set, so identities are assigned one to one: matches first
        (best score first), then pieces the retrieval called ambiguous or unknown take their best-scored
        candidate (of its top 3) that no piece holds yet."""
        pairs = []
        for d in detections:
            ident = identities.get(d.id, {})
            matched = ident.get("status") == "match"
            for c in ident.get("candidates", []):
                if matched and c["id"] != ident["id"]:
                    continue
                pairs.append((not matched, -float(c["score"]), d.id, c["id"]))
        by_record: dict[str, tuple[str, float]] = {}
        how: dict[str, str] = {}
        for ambiguous, neg, did, r in sorted(pairs):
            if did in how or r in by_record:
                continue
            by_record[r] = (did, -neg)
            how[did] = "assigned (retrieval was not decisive)" if ambiguous else "match"
        return by_record, how

    def align(self, seen_mm: np.ndarray, ident: dict[str, Any], pose: np.ndarray,
              record_mm: np.ndarray) -> dict[str, Any]:
        """Where the piece lies, from its record: ``A`` (record mm -> table mm as the piece lies after the
        sampling grasp; a reflection when it lies face down relative to its index pose, ``mirrored``),
        ``icp_rms_mm``, ``shift`` (the grasp's centring, mm) and ``lying`` (the record's outline there).

        The camera's outline (``seen_mm``, before the grasp) is fitted onto the record by ICP from the
        retrieval's transform; the centring shift is then computed on the record's outline placed there
        (the index image is sharper than the table camera's, 0.25 vs ~0.6 mm/px)."""
        from reassembly.geometry import apply_transform, invert_transform
        from reassembly.icp import icp_2d

        c = next(c for c in ident["candidates"] if c["id"] == ident["id"])
        o = ident["query_origin_mm"]
        M0 = np.asarray(c["transform"], dtype=float) @ np.array([[1.0, 0.0, -o[0]], [0.0, 1.0, -o[1]], [0.0, 0.0, 1.0]])
        mirrored = bool(np.linalg.det(M0[:2, :2]) < 0)  # ICP keeps the parity of its start
        res = icp_2d(np.asarray(seen_mm, dtype=float), record_mm, init=M0, max_dist=self.icp_max_dist_mm,
                     trim_fraction=0.05)
        seen_from_record = invert_transform(np.asarray(res.transform))  # record mm -> table mm, before the grasp
        shift = centring_shift_mm(apply_transform(seen_from_record, record_mm), pose, PAD_HALF_WIDTH_MM)
        lying = np.eye(3)
        lying[:2, 2] = shift
        lying = lying @ seen_from_record  # record -> table, as the piece lies after the grasp
        return {"A": lying, "mirrored": mirrored, "icp_rms_mm": float(res.rmse), "shift": shift,
                "lying": apply_transform(lying, record_mm)}

    @staticmethod
    def seen_contour_mm(mask: np.ndarray, K: np.ndarray, cam_in_base: np.ndarray, height_mm: float) -> np.ndarray:
        """The mask's outline on the table, each pixel's ray cut at ``height_mm`` (half the piece's
        thickness): the camera sees the top edge on the side away from it and the bottom edge on the side
        towards it, so the plane z = 0 biases the outline away from the camera's nadir by ~r t / (2 h)."""
        from reassembly.geometry import ensure_ccw, mask_to_contour, resample_polyline

        z = TABLE_Z + height_mm / 1000.0
        pts = np.array([pixel_to_table(p, K, cam_in_base, z)[:2] for p in mask_to_contour(mask)]) * 1000.0
        return ensure_ccw(resample_polyline(pts, spacing=0.5))

    def __call__(self, detections: list[Detection], K: np.ndarray, cam_in_base: np.ndarray,
                 grasps: dict[str, dict[str, Any]], identities: dict[str, dict[str, Any]]) -> dict[str, Any]:
        from reassembly.assembly import compute_pair_matches, plan_assembly
        from reassembly.contour import FusedContour
        from reassembly.face_store import FaceStore
        from reassembly.geometry import invert_transform

        unplaced: dict[str, str] = {}
        lying, shifts = {}, {}
        dets = {d.id: d for d in detections}
        for d in detections:  # the vision footprint, for pieces that do not get a record's outline below
            c = table_contour_mm(d.mask, K, cam_in_base)
            sh = centring_shift_mm(c, np.asarray(grasps[d.id]["pose"]), PAD_HALF_WIDTH_MM) if d.id in grasps \
                else np.zeros(2)
            lying[d.id], shifts[d.id] = c + sh, sh
        by_record, how = self.assign(detections, identities)
        for d in detections:
            if d.id not in how:
                ident = identities.get(d.id, {})
                why = "; its candidates went to better-scored pieces" if ident.get("candidates") else ""
                unplaced[d.id] = f"not identified in the database ({ident.get('query') or ident.get('status')}{why})"
        identities = {did: {**identities[did], "id": r} for r, (did, _) in by_record.items()}
        stored, faces, align = {}, {}, {}
        with FaceStore(self.db_path) as fs:
            for r, (did, _) in sorted(by_record.items()):
                prof = fs.profile(r)
                if prof is None:
                    unplaced[did] = f"record {r} has no stored edge profile (not indexed)"
                    continue
                stored[r] = prof
                faces[r] = fs.patches(r) if self.use_faces else []
                half_t = 0.5 * float(prof.report.get("thickness_mm") or 0.0)
                seen = self.seen_contour_mm(dets[did].mask, K, cam_in_base, half_t)
                align[did] = {"record": r, **self.align(seen, identities[did], np.asarray(grasps[did]["pose"]),
                                                        prof.contour_mm)}
                lying[did], shifts[did] = align[did]["lying"], align[did]["shift"]
        contours = {r: FusedContour.from_points(p.contour_mm) for r, p in stored.items()}
        use = {r: p.broken for r, p in stored.items()}
        pairs = compute_pair_matches(contours, None, None, use, faces if self.use_faces else None) \
            if len(contours) > 1 else {}
        rec_plan = plan_assembly(contours, pairs, None, None, use) if len(contours) > 1 else None
        det_of = {r: did for r, (did, _) in by_record.items()}
        assemblies, turn = [], dict.fromkeys(align, False)
        for asm in (rec_plan.assemblies if rec_plan is not None else []):
            # The anchor stays as it lies; a piece lying the other face up from it (relative to their
            # records) is turned over about its grasp line first, so every move is a proper rigid one.
            da = det_of[asm.anchor]
            A_a = align[da]["A"]
            placements = []
            for p in asm.placements:
                dr = det_of[p.id]
                turn[dr] = align[dr]["mirrored"] != align[da]["mirrored"]
                A_d = reflection_about_grasp(np.asarray(grasps[dr]["pose"])) @ align[dr]["A"] if turn[dr] \
                    else align[dr]["A"]
                P = np.eye(3) if p.order == 0 else A_a @ p.transform @ invert_transform(A_d)
                placements.append({"id": dr, "order": p.order, "attached_to": det_of.get(p.attached_to),
                                   "score": float(p.score), "verified": bool(p.verified), "record": p.id,
                                   "transform": np.round(P, 6).tolist()})
            assemblies.append({"parent_object": asm.parent_object, "anchor": da, "placements": placements,
                               "loop_closures": [vars(lc) for lc in asm.loops]})
        if rec_plan is not None:
            unplaced.update({det_of[r]: why for r, why in rec_plan.unplaced.items()})
        return {"assemblies": assemblies, "unplaced": unplaced, "frame": "table_mm", "turn_over": turn,
                "centring_shift_mm": {i: np.round(v, 3).tolist() for i, v in shifts.items()},
                "footprints_mm": {i: np.round(c, 3).tolist() for i, c in lying.items()},
                "note": self.note, "planner": self.kind,
                "identified": how,
                "alignment": {did: {"record": a["record"], "mirrored_vs_record": a["mirrored"],
                                    "icp_rms_mm": round(a["icp_rms_mm"], 4),
                                    "record_to_table": np.round(a["A"], 6).tolist()} for did, a in align.items()},
                "record_plan": rec_plan.to_json() if rec_plan is not None else None,
                "pairs": {f"{a}|{b}": {"accepted": bool(m.accepted), "total": float(m.scores.total),
                                       "face": None if m.scores.face is None else float(m.scores.face),
                                       "transform": np.round(m.transform, 6).tolist()}
                          for (a, b), m in sorted(pairs.items())}}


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
        for d in dets:
            def _grasp(d: Detection = d) -> dict[str, Any]:
                pose, width = plan_sampling(d, K, cam, rig)
                return {"pose": pose, "width": width}

            grasps[d.id] = runlog.step(f"grasp/{d.id}", _grasp)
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
                "sim" if cfg.kind == "sim" else "real", table_contour_mm(d.mask, K, cam)))

        def _plan() -> dict[str, Any]:
            if planner is None:
                return plan(dets, K, cam, grasps, PAD_HALF_WIDTH_MM, touches=touches if use_touch else None,
                            **(plan_options or {}))
            if getattr(planner, "uses_identities", False):  # matches on what the database stored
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
