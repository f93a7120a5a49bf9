"""Planners: the runtime's detections, grasps and touches -> a placement plan (JSON, table mm).

``plan`` matches on this run's camera outlines with each fragment's side-press touch points fused in;
``StoredDataPlanner`` matches on what the indexing stage stored in the database (the paper's protocol).
Both return the same plan layout, which ``runtime.execute_placements`` carries out.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hardware.detection import Detection
from hardware.table import (
    PAD_HALF_WIDTH_MM,
    TABLE_Z,
    centring_shift_mm,
    grasp_line,
    pixel_to_table,
    reflect_fused_about_grasp,
    reflection_about_grasp,
    table_contour_mm,
)
from hardware.touch_alignment import TouchAlignConfig

log = logging.getLogger(__name__)

# Which contour points the pairwise matcher uses once touch points are fused in: "outline" (the whole
# fused outline, touch where it was pressed) or "touch" (only the touched arcs: the reassembly default
# of ``edge_set_from_contour``). The presses cover too little of each edge for touch-only matching
# (docs/hardware.md, "Side-press touch"), so the outline is the default.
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
    from reassembly.planning import choose_turn_over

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



def stored_match_config() -> Any:
    """The MatchConfig the stored-data planner matches record pairs with (``StoredDataPlanner.match_config``)."""
    from reassembly.matching.config import MatchConfig

    # face_turned_away_min_touched: a pose that brings pressed faces together with none of them facing gets
    # face score 0. Screened by re-planning the demo tuning runs (benchmarks/replan_demo_runs.py, session 15):
    # clean pair AUC 0.965 -> 0.978 (seeds 100-109) and 0.923 -> 0.938 (fresh seeds 110-119), noisy unchanged,
    # the same pieces placed within 1 mm / 2 deg in the record frame (0.3 and 0.6 alike on 100-109).
    return MatchConfig(face_refine_by_misfit=True, face_turned_away_min_touched=0.3)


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
    # The camera fit refined onto the sampling grasp's touch points (hardware.touch_alignment); None: off.
    touch_align: TouchAlignConfig | None = field(default_factory=TouchAlignConfig)
    # The record pairs' MatchConfig: the reassembly defaults with the face refinement kept when it lowers
    # the reliefs' misfit (face_refine_by_misfit), chosen on the demo's tuning seeds 100-109 (clean 29 -> 31,
    # 0.75 mm noise 24 -> 26 of 33 within 1 mm / 2 deg). exp5's tuning objects did not gain from it (52 -> 51,
    # 50 -> 49 of 58), so the library default stays off; docs/hardware.md, session 12.
    match_config: Any = field(default_factory=stored_match_config)
    kind: str = "stored"
    uses_identities: bool = True
    uses_touches: bool = True
    uses_locating: bool = True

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
              record_mm: np.ndarray, touches: list[dict[str, Any]] | None = None,
              record_sigma_mm: np.ndarray | None = None, locate: dict[str, Any] | None = None) -> dict[str, Any]:
        """Where the piece lies, from its record: ``A`` (record mm -> table mm as the piece lies after the
        sampling grasp; a reflection when it lies face down relative to its index pose, ``mirrored``),
        ``icp_rms_mm``, ``shift`` (the grasp's centring, mm) and ``lying`` (the record's outline there).

        The camera's outline (``seen_mm``, before the grasp) is fitted onto the record by ICP from the
        retrieval's transform; the centring shift is then computed on the record's outline placed there
        (the index image is sharper than the table camera's). With ``touches`` (the sampling grasp's
        touch records, table mm, taken after the centring) and ``touch_align`` on, the result is moved
        onto the touched edge (``hardware.touch_alignment``); ``touch_alignment`` says how far.

        With ``locate`` (the piece's locating grasp, ``hardware.locating``: its ``pose`` and ``touches``,
        taken before the sampling grasp) the piece is moved by that grasp's centring first, then by the
        sampling grasp's; its touches are carried through the second centring and fitted with the others."""
        from hardware.touch_alignment import refine_with_touches
        from reassembly.geometry import apply_transform, invert_transform, make_transform
        from reassembly.icp import icp_2d

        c = next(c for c in ident["candidates"] if c["id"] == ident["id"])
        o = ident["query_origin_mm"]
        M0 = np.asarray(c["transform"], dtype=float) @ np.array([[1.0, 0.0, -o[0]], [0.0, 1.0, -o[1]], [0.0, 0.0, 1.0]])
        mirrored = bool(np.linalg.det(M0[:2, :2]) < 0)  # ICP keeps the parity of its start
        res = icp_2d(np.asarray(seen_mm, dtype=float), record_mm, init=M0, max_dist=self.icp_max_dist_mm,
                     trim_fraction=0.05)
        seen_from_record = invert_transform(np.asarray(res.transform))  # record mm -> table mm, before the grasp
        before = seen_from_record
        locate_shift = np.zeros(2)
        if locate is not None:  # the locating grasp came first and centred the piece between its pads
            locate_shift = centring_shift_mm(apply_transform(before, record_mm), np.asarray(locate["pose"]),
                                             PAD_HALF_WIDTH_MM)
            before = make_transform(0.0, *locate_shift) @ before
        shift = centring_shift_mm(apply_transform(before, record_mm), pose, PAD_HALF_WIDTH_MM)
        lying = make_transform(0.0, *shift) @ before  # record -> table, as the piece lies after the sampling grasp
        refined = None
        if touches and self.touch_align is not None:
            pts = [np.asarray(t["points_mm"], dtype=float) for t in touches if t.get("points_mm")]
            n_sampling = len(pts)
            # The locating grasp's touches were taken before the sampling grasp's centring moved the piece
            # along its closing axis; the predicted amount carries the camera's error there, a shared unknown.
            pts += [np.asarray(t["points_mm"], dtype=float) + shift
                    for t in (locate or {}).get("touches", []) if t.get("points_mm")]
            # The fit's error scales with its residual (measured ratio ~0.6-0.7, hardware.touch_alignment).
            refined = refine_with_touches(apply_transform(lying, record_mm), pts, self.touch_align,
                                          outline_sigma_mm=record_sigma_mm, camera_sigma_mm=0.7 * float(res.rmse),
                                          slide_axis=grasp_line(pose)[1],
                                          sliding=[k >= n_sampling for k in range(len(pts))])
            lying = refined.correction @ lying
        return {"A": lying, "mirrored": mirrored, "icp_rms_mm": float(res.rmse), "shift": shift + locate_shift,
                "lying": apply_transform(lying, record_mm),
                "touch_alignment": None if refined is None else refined.to_json()}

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
                 grasps: dict[str, dict[str, Any]], identities: dict[str, dict[str, Any]],
                 touches: dict[str, list[dict[str, Any]]] | None = None,
                 locating: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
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
                                                        prof.contour_mm, (touches or {}).get(did),
                                                        prof.report.get("outline_sigma_mm"),
                                                        (locating or {}).get(did))}
                lying[did], shifts[did] = align[did]["lying"], align[did]["shift"]
        contours = {r: FusedContour.from_points(p.contour_mm) for r, p in stored.items()}
        use = {r: p.broken for r, p in stored.items()}
        pairs = compute_pair_matches(contours, None, self.match_config, use, faces if self.use_faces else None) \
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
                                    "locating_grasp": did in (locating or {}),
                                    "icp_rms_mm": round(a["icp_rms_mm"], 4),
                                    "touch_alignment": a["touch_alignment"],
                                    "record_to_table": np.round(a["A"], 6).tolist()} for did, a in align.items()},
                "record_plan": rec_plan.to_json() if rec_plan is not None else None,
                "pairs": {f"{a}|{b}": {"accepted": bool(m.accepted), "total": float(m.scores.total),
                                       "face": None if m.scores.face is None else float(m.scores.face),
                                       "transform": np.round(m.transform, 6).tolist()}
                          for (a, b), m in sorted(pairs.items())}}
