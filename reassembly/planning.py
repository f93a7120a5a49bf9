"""Planning on table-mm outlines: which pieces to turn over, and in which order to move them.

Pure 2D planning (mm, no rig): the runtime (hardware/runtime.py) hands in the outlines as the pieces lie
and how each one is held, and gets back decisions it then executes.

* ``choose_turn_over``: the face each piece must lie on so that all lie the same face up.
* ``placement_order``: the plan's moves in an order that never puts a piece onto one that has not
  moved yet, parking a blocking piece when needed.

A *grasp line* is where a tool-down parallel gripper holds a piece: the foot of its TCP on the table
(mm) and the unit closing direction. Turning a piece over about the closing axis reflects its footprint
about that line (``reflect_about_line``).
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from reassembly.geometry import apply_transform, ensure_ccw, outline_overlap

PLACE_CLEARANCE_MM = 8.0  # a target this close to a piece still lying there: the fingers would hit or grab it

GraspLine = tuple[np.ndarray, np.ndarray]  # (foot of the TCP on the table in mm, unit closing direction)


def reflect_about_line(points_mm: np.ndarray, foot_mm: np.ndarray, direction: np.ndarray,
                       keep_order: bool = False) -> np.ndarray:
    """Points reflected about the line through ``foot_mm`` along unit ``direction`` (a contour comes back
    CCW again unless ``keep_order``, for point sets that must stay paired)."""
    d = np.asarray(direction)
    R = 2.0 * np.outer(d, d) - np.eye(2)
    out = (np.asarray(points_mm) - foot_mm) @ R.T + foot_mm
    return out if keep_order else ensure_ccw(out)


def _contour(pts: Any) -> Any:
    from reassembly.contour import FusedContour

    if isinstance(pts, FusedContour):
        return pts
    return FusedContour.from_points(np.asarray(pts, dtype=np.float64))


def choose_turn_over(contours: Mapping[str, Any], flipped: Mapping[str, Any],
                     fracture: Mapping[str, np.ndarray] | None = None
                     ) -> tuple[dict[str, bool], list[dict[str, Any]]]:
    """Which fragments to turn over so that all lie the same face up (a pane's two faces both rest).

    Each pair is matched twice, as it lies and with the second fragment turned over (``flipped``: its
    outline reflected about its grasp line); the better accepted match gives the pair's relative face.
    A maximum spanning tree over those (weight S(T) x coverage, the match's confidence) from the best-connected fragment
    fixes every fragment's face relative to it (the root is never turned; turning all over is the same
    assembly, mirrored). Fragments in no accepted match are not turned. Contours are point arrays or
    FusedContours; ``fracture`` (per id, a bool per point) selects the points matched (default: the
    matcher's own, touch points when present). Returns (id -> turn over, the matched pairs; those of the
    tree carry ``tree: True``)."""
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


def _line_of_pair(grasp: Any) -> GraspLine:
    """The default grasp representation: a (foot mm, unit direction) pair."""
    return np.asarray(grasp[0], dtype=float), np.asarray(grasp[1], dtype=float)


def _move_pair(grasp: Any, T: np.ndarray) -> Any:
    foot, d = _line_of_pair(grasp)
    return apply_transform(T, foot[None])[0], T[:2, :2] @ d


def placement_order(plan_json: dict[str, Any], grasps: Mapping[str, Any],
                    clearance_mm: float = PLACE_CLEARANCE_MM,
                    area_mm: tuple[np.ndarray, np.ndarray] | None = None, *,
                    grasp_line: Callable[[Any], GraspLine] = _line_of_pair,
                    move_grasp: Callable[[Any, np.ndarray], Any] = _move_pair
                    ) -> tuple[list[dict[str, Any]], list[str], dict[str, Any]]:
    """The plan's moves in an order that never puts a piece onto (or within ``clearance_mm`` of) a piece
    that has not moved yet; returns (moves, warnings, grasps after the moves).

    The planned order (Prim's) ignores where the pieces lie now: a target can sit on a piece that is
    moved later, which the gripper then cannot pick alone. Moves whose targets are clear go first, in
    plan order. When every remaining move is blocked, the piece blocking most of them is first moved
    to a free spot inside ``area_mm`` (table-mm (min, max) corners; a ``park`` move, a pure
    translation), and its own move then starts from there (its transform composed with the park's
    inverse, its grasp moved with it). With no free spot the first blocked move is done anyway, with a
    warning. Footprints: the plan's fused table-mm contours (``contours``) or ``footprints_mm``
    (id -> outline as it lies); without them the plan order is kept.

    ``grasps`` (id -> how the piece is held) are opaque here: ``grasp_line(g)`` gives a grasp's line (a
    piece the plan turns over is reflected about it) and ``move_grasp(g, T)`` the grasp moved by a
    table-mm transform (a parked piece). The default grasp is a (foot mm, direction) pair. Each move
    carries the grasp it is picked with (``grasp``) when ``grasps`` has one."""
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
            c = reflect_about_line(c, *grasp_line(grasps[p["id"]]))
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
                grasps[q] = move_grasp(grasps[q], T)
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
