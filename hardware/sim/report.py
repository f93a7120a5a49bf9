"""Score a finished rig run against the simulator's ground truth and draw the final assembly.

Reads only the run log (``steps/*.json``, ``images/``) plus the SimWorld, so the same scoring
works on a resumed run.  Metrics (docs/hardware.md, "Demo"):

* detection: per true fragment the best mask IoU of any detection (missed = 0), and the IoU of
  the union masks;
* material: classifier label vs the generator's material, per detection matched to a fragment;
* retrieval: Top-1 / Top-3 of the database query against the reference scan (true ids);
* placement: each placed fragment's pose relative to its assembly's anchor vs the intact
  object's (``hardware.sim.evaluate``), share within 1 mm and 2 deg over every fragment that
  should have been placed; fragments still lying mirrored relative to the anchor are flagged
  (not turned over, or turned when they should not have been);
* time per step from the run log.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from hardware.sim.evaluate import relative_pose_errors
from hardware.sim.oracle import footprint
from hardware.sim.scene import SimScene
from hardware.transforms import invert, table_xy_mm

TOL_MM, TOL_DEG = 1.0, 2.0
_COLOURS = [(230, 25, 75), (60, 180, 75), (0, 130, 200), (245, 130, 48), (145, 30, 180), (70, 240, 240),
            (240, 50, 230), (210, 245, 60)]  # RGB


def load_steps(run_dir: str | Path) -> dict[str, dict[str, Any]]:
    """key -> step record (the last "done" record of each key)."""
    out = {}
    for p in sorted((Path(run_dir) / "steps").glob("*.json")):
        rec = json.loads(p.read_text())
        if rec.get("status") == "done":
            out[rec["key"]] = rec
    return out


def step_times(steps: dict[str, dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Per step kind (``sample/frag_00`` -> ``sample``): count, total and mean seconds."""
    acc: dict[str, list[float]] = defaultdict(list)
    for key, rec in steps.items():
        acc[key.split("/")[0]].append(float(rec["finished"]) - float(rec["started"]))
    return {k: {"count": len(v), "total_s": round(sum(v), 3), "mean_s": round(sum(v) / len(v), 3)}
            for k, v in acc.items()}


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    u = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / u) if u else 0.0


def detection_metrics(run_dir: Path, steps: dict[str, Any], instances: np.ndarray,
                      scene: SimScene) -> tuple[dict[str, Any], dict[str, str | None], dict[str, np.ndarray]]:
    """(metrics, detection id -> true fragment id or None, detection id -> mask)."""
    by_instance = {f.instance_id: fid for fid, f in scene.fragments.items()}
    dets = {f["id"]: cv2.imread(str(run_dir / f["mask"]), cv2.IMREAD_GRAYSCALE) > 0
            for f in steps["detect"]["result"]["fragments"]}
    truth = {by_instance[k]: instances == k for k in np.unique(instances) if k in by_instance}
    per_gt = {}
    for fid, m in truth.items():
        per_gt[fid] = max((_iou(m, d) for d in dets.values()), default=0.0)
    det_to_gt: dict[str, str | None] = {}
    for did, d in dets.items():  # the true fragment it overlaps most (None: spurious)
        best = max(truth.items(), key=lambda kv: np.logical_and(kv[1], d).sum(), default=(None, None))
        det_to_gt[did] = best[0] if best[0] is not None and _iou(best[1], d) > 0.1 else None
    union_pred = np.any(list(dets.values()), axis=0) if dets else np.zeros(instances.shape, bool)
    metrics = {"true_fragments": len(truth), "detections": len(dets),
               "mean_iou_per_fragment": round(float(np.mean(list(per_gt.values()))), 4) if per_gt else None,
               "foreground_iou": round(_iou(union_pred, instances > 0), 4),
               "detected_iou_gt_0.5": int(sum(v > 0.5 for v in per_gt.values())),
               "spurious": int(sum(v is None for v in det_to_gt.values())),
               "per_fragment_iou": {k: round(v, 4) for k, v in per_gt.items()}}
    return metrics, det_to_gt, dets


def material_metrics(steps: dict[str, Any], det_to_gt: dict[str, str | None], scene: SimScene) -> dict[str, Any]:
    rows = []
    for did, gid in det_to_gt.items():
        rec = steps.get(f"classify/{did}")
        if rec is None or gid is None:
            continue
        rows.append({"id": did, "true": scene.fragments[gid].material, "predicted": rec["result"]["material"]})
    judged = [r for r in rows if r["predicted"] is not None]
    if not rows:  # a classifier may have been given: nothing matched to a true fragment reached it
        return {"evaluated": False, "reason": "no detected fragment reached the classify step", "per_fragment": rows}
    if not judged:
        return {"evaluated": False, "reason": "no material classifier given (MATERIAL_MODEL=...)", "per_fragment": rows}
    acc = sum(r["true"] == r["predicted"] for r in judged) / len(judged)
    return {"evaluated": True, "accuracy": round(acc, 4), "n": len(judged), "per_fragment": rows}


def retrieval_metrics(steps: dict[str, Any], det_to_gt: dict[str, str | None]) -> dict[str, Any]:
    rows, statuses = [], defaultdict(int)
    for did, gid in det_to_gt.items():
        rec = steps.get(f"database/{did}")
        if rec is None:
            continue
        r = rec["result"]
        cands = [c["id"] for c in r.get("candidates", [])]
        status = r["status"] if r["status"] == "match" else f"inserted ({r.get('query')})"
        statuses[status] += 1
        rows.append({"id": did, "true": gid, "status": status, "top3": cands,
                     "top1_ok": bool(cands and cands[0] == gid), "top3_ok": gid in cands,
                     "fallback_used": bool(r.get("fallback_used"))})
    n = len(rows)
    return {"n": n, "top1": round(sum(r["top1_ok"] for r in rows) / n, 4) if n else None,
            "top3": round(sum(r["top3_ok"] for r in rows) / n, 4) if n else None,
            "status_counts": dict(statuses), "fallback_used": int(sum(r["fallback_used"] for r in rows)),
            "per_fragment": rows}


def _mirrored(scene: SimScene, anchor: str, fid: str) -> bool:
    """True when the fragment lies face-down relative to the anchor (vs the intact object)."""
    A, f = scene.fragments[anchor], scene.fragments[fid]
    D = invert(invert(A.to_parent) @ f.to_parent) @ (invert(A.pose) @ f.pose)
    return bool(D[2, 2] < 0.0)


def _executed(steps: dict[str, Any]) -> set[str]:
    """Ids whose planned move was carried out (parking moves on the way do not count)."""
    return {p["id"] for p in steps.get("execute", {}).get("result", []) if not p.get("skipped") and not p.get("park")}


def placement_metrics(steps: dict[str, Any], det_to_gt: dict[str, str | None], scene: SimScene) -> dict[str, Any]:
    plan = steps.get("plan", {}).get("result", {"assemblies": [], "unplaced": []})
    executed = _executed(steps)
    turned = plan.get("turn_over", {})
    rows, anchors = [], []
    for asm in plan["assemblies"]:
        anchor = det_to_gt.get(asm["anchor"])
        if anchor is None:
            continue
        anchors.append(anchor)
        errs = relative_pose_errors(scene, anchor)
        for p in asm["placements"]:
            gid = det_to_gt.get(p["id"])
            if p["order"] == 0 or gid is None or gid not in errs:
                continue
            e = errs[gid]
            rows.append({"id": p["id"], "true": gid, "anchor": anchor, "executed": p["id"] in executed,
                         "turn_over": bool(turned.get(p["id"], False)),
                         "translation_mm": round(e["translation_mm"], 3), "rotation_deg": round(e["rotation_deg"], 3),
                         "mirrored_vs_anchor": _mirrored(scene, anchor, gid),
                         "within_tol": e["translation_mm"] < TOL_MM and e["rotation_deg"] < TOL_DEG})
    # Every true fragment but one anchor per object should have been placed; unplaced count as misses.
    objects = {f.object_id for f in scene.fragments.values()}
    expected = len(scene.fragments) - len(objects)
    ok = sum(r["within_tol"] for r in rows)
    # Fragments lying mirrored relative to the (first) anchor cannot be re-formed without a flip motion:
    # the share over the others says what a perfect matcher could reach on this scene.
    ref = anchors[0] if anchors else None
    mirrored_all = [fid for fid, f in scene.fragments.items() if ref is not None and fid != ref
                    and f.object_id == scene.fragments[ref].object_id and _mirrored(scene, ref, fid)]
    reachable = expected - len(mirrored_all)
    ok_reach = sum(r["within_tol"] and not r["mirrored_vs_anchor"] for r in rows)
    return {"assemblies": len(plan["assemblies"]), "anchors": anchors, "placed": len(rows),
            "expected_placements": expected, "unplaced": plan.get("unplaced", []),
            "within_1mm_2deg": ok, "share_within_1mm_2deg": round(ok / expected, 4) if expected else None,
            "mirrored_fragments": mirrored_all, "reachable_placements": reachable,
            "share_within_1mm_2deg_of_reachable": round(ok_reach / reachable, 4) if reachable > 0 else None,
            "median_translation_mm": round(float(np.median([r["translation_mm"] for r in rows])), 3) if rows else None,
            "median_rotation_deg": round(float(np.median([r["rotation_deg"] for r in rows])), 3) if rows else None,
            "max_translation_mm": round(float(max(r["translation_mm"] for r in rows)), 3) if rows else None,
            "max_rotation_deg": round(float(max(r["rotation_deg"] for r in rows)), 3) if rows else None,
            "turned_over": sorted(k for k, v in turned.items() if v),
            "mirrored_vs_anchor": int(sum(r["mirrored_vs_anchor"] for r in rows)), "per_fragment": rows}


def _footprint_after_sampling(steps: dict[str, Any], did: str, gid: str, v: np.ndarray, initial_pose: np.ndarray,
                              shifts: dict[str, Any]) -> np.ndarray:
    """Vertices ``v`` (table mm, x-y) where fragment ``gid`` lay after detection ``did``'s sampling grasp
    centred it: the simulator's pose at that grasp (``sample/<id>`` ``sim_truth``), or, when that step
    held another fragment or logged no truth, the pose before the run moved by the plan's centring shift."""
    truth = steps.get(f"sample/{did}", {}).get("result", {}).get("sim_truth")
    if truth is not None and truth.get("fragment") == gid:
        return table_xy_mm(v, np.asarray(truth["pose"]))
    return table_xy_mm(v, initial_pose) + np.asarray(shifts.get(did, [0.0, 0.0]))


def _vertex_sample(f: Any) -> np.ndarray:
    """About 200 of the fragment's mesh vertices (m, fragment frame): enough for an RMS in mm."""
    return np.asarray(f.mesh.vertices)[:: max(1, len(f.mesh.vertices) // 200)]


def execution_metrics(steps: dict[str, Any], det_to_gt: dict[str, str | None], scene: SimScene,
                      initial_poses: dict[str, np.ndarray]) -> dict[str, Any]:
    """How faithfully the rig carried out the plan, separately from whether the plan was right.

    Each fragment's true vertices where they lay after its sampling grasp centred them
    (``_footprint_after_sampling``) are moved the way the plan's transform says (the turn-over reflection
    about the grasp line, then the table-mm placement transform); the RMS (x, y) distance to the same
    vertices after execution is the execution error. (Before session 12 the start was the pose before the
    run plus the plan's predicted centring shift, so an error of that prediction read as execution.)"""
    from hardware.table import reflect_about_grasp

    plan = steps.get("plan", {}).get("result", {})
    shifts, faces = plan.get("centring_shift_mm", {}), plan.get("turn_over", {})
    executed = _executed(steps)
    rows = []
    for asm in plan.get("assemblies", []):
        for p in asm["placements"]:
            gid = det_to_gt.get(p["id"])
            if gid is None or p["id"] not in executed:
                continue
            f = scene.fragments[gid]
            v = _vertex_sample(f)
            before = _footprint_after_sampling(steps, p["id"], gid, v, initial_poses[gid], shifts)
            if faces.get(p["id"]):
                before = reflect_about_grasp(before, np.asarray(steps[f"grasp/{p['id']}"]["result"]["pose"]),
                                             keep_order=True)
            after = table_xy_mm(v, f.pose)
            P = np.asarray(p["transform"])
            planned = before @ P[:2, :2].T + P[:2, 2]
            d = np.linalg.norm(planned - after, axis=1)
            rows.append({"id": p["id"], "rms_mm": round(float(np.sqrt(np.mean(d ** 2))), 3),
                         "max_mm": round(float(d.max()), 3), "turn_over": bool(faces.get(p["id"]))})
    return {"n": len(rows), "median_rms_mm": round(float(np.median([r["rms_mm"] for r in rows])), 3) if rows
            else None, "per_fragment": rows}


def alignment_metrics(steps: dict[str, Any], det_to_gt: dict[str, str | None], scene: SimScene,
                      initial_poses: dict[str, np.ndarray], index_to_object_mm: dict[str, np.ndarray]
                      ) -> dict[str, Any]:
    """How well the stored-data planner found each piece on the table from its record, before any move.

    The planner maps record mm to table mm (``alignment.record_to_table``: the camera outline fitted onto
    the record, then the sampling grasp's centring). The truth takes the fragment's vertices into the
    record's frame (``index_to_object_mm``, stage 1's truth, inverted) and onto the table where the piece
    lay after its sampling grasp centred it (``_footprint_after_sampling``: the simulator's pose then; before
    session 12, the pose before the run shifted by the plan's predicted centring). The RMS distance of the
    two, and the rotation between them, is the alignment error that every placement carries, the anchor's included."""
    from reassembly.geometry import invert_transform

    plan = steps.get("plan", {}).get("result", {})
    shifts = plan.get("centring_shift_mm", {})
    rows = []
    for did, a in sorted(plan.get("alignment", {}).items()):
        gid = det_to_gt.get(did)
        G = index_to_object_mm.get(a["record"])
        if gid is None or G is None or gid not in initial_poses:
            continue
        f = scene.fragments[gid]
        v = _vertex_sample(f)
        obj_mm = table_xy_mm(v, f.to_parent)
        rec = obj_mm @ invert_transform(G)[:2, :2].T + invert_transform(G)[:2, 2]
        truth = _footprint_after_sampling(steps, did, gid, v, initial_poses[gid], shifts)
        A = np.asarray(a["record_to_table"])
        est = rec @ A[:2, :2].T + A[:2, 2]
        d = np.linalg.norm(est - truth, axis=1)
        # The rotation between the two point sets about their centroid (Kabsch, reflection kept out).
        e, t = est - est.mean(axis=0), truth - truth.mean(axis=0)
        ang = float(np.degrees(np.arctan2((e[:, 0] * t[:, 1] - e[:, 1] * t[:, 0]).sum(), (e * t).sum())))
        rows.append({"id": did, "record": a["record"], "rms_mm": round(float(np.sqrt(np.mean(d ** 2))), 3),
                     "centroid_mm": round(float(np.linalg.norm(est.mean(axis=0) - truth.mean(axis=0))), 3),
                     "offset_mm": np.round(est.mean(axis=0) - truth.mean(axis=0), 3).tolist(),
                     "centre_mm": np.round(truth.mean(axis=0), 1).tolist(),
                     "rotation_deg": round(abs(ang), 3), "icp_rms_mm": a.get("icp_rms_mm"),
                     "touch_presses": (a.get("touch_alignment") or {}).get("presses"),
                     "locating_grasp": bool(a.get("locating_grasp", False))})
    return {"n": len(rows), "median_rms_mm": round(float(np.median([r["rms_mm"] for r in rows])), 3) if rows
            else None, "median_rotation_deg": round(float(np.median([r["rotation_deg"] for r in rows])), 3)
            if rows else None, "per_fragment": rows}


def pair_metrics(plan: dict[str, Any], index_frags: dict[str, Any]) -> dict[str, Any]:
    """Every record pair the stored-data planner scored, graded by the truth: what separates mates.

    ``index_frags``: record id -> its ``simworld`` fragment at the indexing station (``gt_pose``: index mm
    -> object mm). A pair is a *mate* when the two outlines share >= 8 mm in the intact object, a
    *stranger* under 1 mm (``simworld.scenes.shared_outline_mm``), else a near-mate; a pair's transform
    (B's record mm -> A's) is *right* within 1 mm / 2 deg at B's centroid. The AUCs are of the total
    score, mates against strangers, and (``auc_right_mates``) only the mates matched right: the first
    also pays for mates scored at a wrong pose."""
    from reassembly.geometry import transform_error
    from reassembly.metrics import roc_auc
    from simworld.scenes import MATE_MIN_SHARED_MM, gt_pair_transform, shared_outline_mm

    shared = shared_outline_mm(list(index_frags.values()))
    centre = {i: f.contour_mm(0.5).mean(axis=0) for i, f in index_frags.items()}  # where B's error is measured
    rows = []
    for key, m in sorted((plan.get("pairs") or {}).items()):
        a, b = key.split("|")
        if a not in index_frags or b not in index_frags:
            continue
        fa, fb = index_frags[a], index_frags[b]
        mm = shared.get(tuple(sorted((fa.id, fb.id))), 0.0)
        rot, tr = transform_error(np.asarray(m["transform"]), gt_pair_transform(fa, fb), at=centre[b])
        rows.append({"a": a, "b": b, "shared_mm": round(float(mm), 1),
                     "grade": "mate" if mm >= MATE_MIN_SHARED_MM else "stranger" if mm < 1.0 else "near",
                     "total": round(float(m["total"]), 4),
                     "face": None if m["face"] is None else round(float(m["face"]), 4),
                     "accepted": bool(m["accepted"]), "rotation_deg": round(float(rot), 2),
                     "translation_mm": round(float(tr), 2), "right": bool(tr < TOL_MM and rot < TOL_DEG)})
    mates = [r for r in rows if r["grade"] == "mate"]
    strangers = [r["total"] for r in rows if r["grade"] == "stranger"]
    auc = roc_auc([r["total"] for r in mates], strangers)
    auc_right = roc_auc([r["total"] for r in mates if r["right"]], strangers)
    return {"mates": len(mates), "strangers": len(strangers), "mates_right": sum(r["right"] for r in mates),
            "auc_mates_vs_strangers": None if np.isnan(auc) else round(auc, 4),
            "auc_right_mates_vs_strangers": None if np.isnan(auc_right) else round(auc_right, 4),
            "per_pair": rows}


def true_outline_mm(f: Any, pose: np.ndarray, mm_per_px: float = 0.05) -> np.ndarray:
    """The fragment's top-down footprint outline (table mm) at ``pose``: the silhouette of every
    triangle projected on the table, rasterised at ``mm_per_px``."""
    xy = table_xy_mm(f.mesh.vertices, pose)
    off = xy.min(axis=0) - 1.0
    shape = tuple(int(v) for v in np.ceil((xy.max(axis=0) - off + 1.0) / mm_per_px)[::-1] + 1)
    m = footprint(xy, np.asarray(f.mesh.faces), mm_per_px, off, shape)
    cs, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    c = max(cs, key=cv2.contourArea)[:, 0, :].astype(np.float64)
    return c * mm_per_px + off


def _stats(d: np.ndarray) -> dict[str, float] | None:
    if len(d) == 0:
        return None
    return {"n": int(len(d)), "median_mm": round(float(np.median(d)), 3), "mean_mm": round(float(np.mean(d)), 3),
            "p90_mm": round(float(np.quantile(d, 0.9)), 3), "max_mm": round(float(np.max(d)), 3)}


def contour_metrics(steps: dict[str, Any], det_to_gt: dict[str, str | None], scene: SimScene) -> dict[str, Any]:
    """Per fragment: distance (mm) of the plan's contour points to the true footprint outline where the
    fragment lay when it was pressed (``sample/<id>`` ``sim_truth``): the side-press touch points, the
    vision points they replaced (vision points whose nearest fused point is a touch point) and the
    whole vision outline."""
    from scipy.spatial import cKDTree

    from reassembly.geometry import resample_polyline

    contours = steps.get("plan", {}).get("result", {}).get("contours")
    if not contours:
        return {"evaluated": False, "reason": "the plan logged no contours (oracle plan or an older run)"}
    rows = []
    for did, c in sorted(contours.items()):
        truth = steps.get(f"sample/{did}", {}).get("result", {}).get("sim_truth")
        if truth is None or det_to_gt.get(did) is None:
            continue
        f = scene.fragments[truth["fragment"]]
        tree = cKDTree(resample_polyline(true_outline_mm(f, np.asarray(truth["pose"])), spacing=0.02))
        vision, fused = np.asarray(c["vision_mm"]), np.asarray(c["fused_mm"])
        touch = np.asarray(c["touch"], dtype=bool)
        dv = tree.query(vision)[0]
        seg = np.linalg.norm(np.diff(fused[touch], axis=0), axis=1) if touch.sum() > 1 else np.zeros(0)
        row = {"id": did, "true": det_to_gt[did], "pressed": truth["fragment"], "vision": _stats(dv),
               "touch": _stats(tree.query(fused[touch])[0]) if touch.any() else None,
               "touch_length_mm": round(float(seg[seg < 0.5].sum()), 2),
               "outline_length_mm": round(float(np.linalg.norm(np.diff(vision, axis=0), axis=1).sum()), 1),
               "vision_on_touched_arc": None, "fused_vision": _stats(tree.query(fused[~touch])[0]),
               "fused": _stats(tree.query(fused)[0])}
        if touch.any():
            dn, j = cKDTree(fused).query(vision)
            on_arc = touch[j] & (dn < 2.0)
            row["vision_on_touched_arc"] = _stats(dv[on_arc])
        rows.append(row)

    def med(key: str) -> float | None:
        vals = [r[key]["median_mm"] for r in rows if r[key] is not None]
        return round(float(np.median(vals)), 3) if vals else None

    return {"evaluated": True, "n": len(rows), "fragments_with_touch": sum(r["touch"] is not None for r in rows),
            "median_touch_mm": med("touch"), "median_vision_on_touched_arc_mm": med("vision_on_touched_arc"),
            "median_vision_mm": med("vision"), "median_fused_vision_mm": med("fused_vision"),
            "median_fused_mm": med("fused"),
            "touch_length_mm": round(float(sum(r["touch_length_mm"] for r in rows)), 1),
            "outline_length_mm": round(float(sum(r["outline_length_mm"] for r in rows)), 1), "per_fragment": rows}


def grasp_touch_metrics(steps: dict[str, Any], det_to_gt: dict[str, str | None], scene: SimScene) -> dict[str, Any]:
    """Per fragment and side: distance (mm) of the sampling grasp's touch points (``reconstruct/<id>``,
    table mm) to the true footprint outline where the simulator had the fragment during that grasp. What
    the stored-data planner's touch alignment can trust them to."""
    from scipy.spatial import cKDTree

    from reassembly.geometry import resample_polyline

    rows = []
    for key, step in sorted(steps.items()):
        if not key.startswith("reconstruct/"):
            continue
        did = key.split("/", 1)[1]
        truth = steps.get(f"sample/{did}", {}).get("result", {}).get("sim_truth")
        if truth is None or det_to_gt.get(did) is None:
            continue
        tree = cKDTree(resample_polyline(true_outline_mm(scene.fragments[truth["fragment"]],
                                                         np.asarray(truth["pose"])), spacing=0.02))
        for side, rec in sorted((step.get("result") or {}).items()):
            pts = (rec.get("touch") or {}).get("points_mm") if isinstance(rec, dict) else None
            if pts:
                rows.append({"id": did, "side": side, "points": len(pts),
                             **(_stats(tree.query(np.asarray(pts, dtype=float))[0]) or {})})
    return {"n": len(rows), "median_mm": round(float(np.median([r["median_mm"] for r in rows])), 3) if rows else None,
            "per_press": rows}


# --- picture -------------------------------------------------------------------------------------
def _outline(img: np.ndarray, mask: np.ndarray, colour: tuple[int, int, int], thickness: int = 2) -> None:
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(img, contours, -1, colour, thickness, cv2.LINE_AA)


def _text(img: np.ndarray, lines: list[str], colour: tuple[int, int, int] = (0, 0, 0)) -> None:
    for i, s in enumerate(lines):
        cv2.putText(img, s, (8, 18 + 18 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)


def render_report(path: str | Path, rgb: np.ndarray, instances: np.ndarray, dets: dict[str, np.ndarray],
                  scene: SimScene, anchor: str | None, title: list[str], size: int = 480,
                  errors: list[dict[str, Any]] | None = None) -> None:
    """Left: the camera image, true outlines green, detections red.  Right: top-down, the intact
    object re-posed on the final anchor (grey, filled) under the final fragment footprints
    (coloured outlines), each labelled with its detection id and placement error (``errors``: the
    per-fragment rows of ``placement_metrics``; T = turned over).  Written as RGB PNG."""
    by_true = {r["true"]: r for r in errors or []}
    h = size
    left = cv2.resize(rgb, (int(rgb.shape[1] * h / rgb.shape[0]), h), interpolation=cv2.INTER_AREA).copy()
    sx = left.shape[1] / rgb.shape[1]
    for k in np.unique(instances):
        if k:
            _outline(left, cv2.resize((instances == k).astype(np.uint8), left.shape[1::-1],
                                      interpolation=cv2.INTER_NEAREST), (0, 255, 0), 1)
    for did, m in dets.items():
        m2 = cv2.resize(m.astype(np.uint8), left.shape[1::-1], interpolation=cv2.INTER_NEAREST)
        _outline(left, m2, (255, 0, 0), 1)
        ys, xs = np.nonzero(m)
        if xs.size:
            cv2.putText(left, did[-2:], (int(xs.mean() * sx), int(ys.mean() * sx)), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                        (255, 255, 0), 1, cv2.LINE_AA)
    _text(left, ["camera: true (green) / detected (red)"], (255, 255, 255))
    right = np.full((h, h, 3), 255, np.uint8)
    if anchor is not None:
        A = scene.fragments[anchor]
        frags = [f for f in scene.fragments.values() if f.object_id == A.object_id]
        finals, truths = [], []
        for f in frags:
            v = np.asarray(f.mesh.vertices)
            G = A.pose @ invert(A.to_parent) @ f.to_parent  # where the intact object says it belongs
            truths.append(v @ G[:3, :3].T + G[:3, 3])
            finals.append(f.vertices_base())
        allxy = np.vstack(finals + truths)[:, :2] * 1000.0
        lo, hi = allxy.min(0), allxy.max(0)
        mmpp = max(float(np.max(hi - lo)), 1.0) / (0.85 * h)
        off = (lo + hi) / 2 - mmpp * h / 2
        for f, t in zip(frags, truths, strict=True):
            m = footprint(t[:, :2] * 1000.0, np.asarray(f.mesh.faces), mmpp, off, (h, h))
            right[m] = (205, 205, 205)
        lines = []
        for i, (f, fv) in enumerate(zip(frags, finals, strict=True)):
            m = footprint(fv[:, :2] * 1000.0, np.asarray(f.mesh.faces), mmpp, off, (h, h))
            colour = _COLOURS[i % len(_COLOURS)] if f.id != anchor else (0, 0, 0)
            _outline(right, m, colour, 2)
            ys, xs = np.nonzero(m)
            r = by_true.get(f.id)
            label = "anchor" if f.id == anchor else (r["id"][-2:] if r else "unplaced")
            if xs.size:
                cv2.putText(right, label, (int(xs.mean()) - 10, int(ys.mean()) + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                            colour, 1, cv2.LINE_AA)
            if r is not None:
                ok = "ok" if r["within_tol"] else "miss"
                lines.append((f"{r['id'][-2:]}: {r['translation_mm']:.1f} mm {r['rotation_deg']:.1f} deg"
                              f"{' T' if r.get('turn_over') else ''} {ok}", colour))
        for k, (txt, colour) in enumerate(lines):
            (tw, _), _ = cv2.getTextSize(txt, cv2.FONT_HERSHEY_SIMPLEX, 0.4, 1)
            cv2.putText(right, txt, (h - 6 - tw, h - 14 - 16 * (len(lines) - 1 - k)), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                        colour, 1, cv2.LINE_AA)
        bar = 10.0 / mmpp  # a 10 mm scale bar
        cv2.line(right, (10, h - 12), (10 + int(bar), h - 12), (0, 0, 0), 2)
        cv2.putText(right, "10 mm", (14 + int(bar), h - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    legend = ["grey: intact object on the anchor (black)", "colour: final fragment poses"] if anchor is not None \
        else ["no assembly was planned: nothing to compare"]
    _text(right, [*title, *legend])
    img = np.hstack([left, np.full((h, 4, 3), 255, np.uint8), right])
    cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
