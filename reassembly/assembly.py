"""Global assembly planning from pairwise matches (paper section IV.E, experiments 5-6).

Per parent object: a maximum spanning tree over accepted pairwise matches (weight = S(T) x
coverage), grown from the best-connected fragment (Prim), which gives both the composition of
pairwise transforms and the placement order (each fragment is placed against one already
placed). Non-tree matches are loop closures: their measured transform is compared with the one
the tree implies; consistent ones then refine the poses by a few rounds of weighted pose
averaging (a tiny pose-graph relaxation), inconsistent ones are reported. Fragments in no
accepted match are reported as unplaced.
"""
from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from reassembly import _validate as v
from reassembly.contour import FusedContour
from reassembly.face_match import FacePatch
from reassembly.geometry import apply_transform, invert_transform, make_transform, outline_overlap, transform_error
from reassembly.matching.config import MatchConfig
from reassembly.matching.face import FaceEvidence
from reassembly.matching.junctions import find_junctions
from reassembly.matching.pairwise import PairMatch, match_pair


@dataclass
class AssemblyConfig:
    min_total: float = 0.65  # pairwise S(T) below this is not trusted (true mates score ~0.8-0.9)
    loop_rot_tol_deg: float = 3.0
    loop_trans_tol_mm: float = 2.0
    relax_iterations: int = 10
    # Matches re-fitted to the intact outline are preferred in the tree: their pose comes from the
    # rim, not from pushing slanted silhouettes into contact.
    junction_weight: float = 2.0
    # A junction pose is not pushed into contact, so its S(T) over the 0.6 mm contact is lower than a
    # contact fit's (~0.6-0.8 on true mates of tuning seeds 101/102): its own acceptance threshold.
    min_total_junction: float = 0.55
    # Segment-window matches between two fragments that both mate through junctions are a last
    # resort in the tree: on rim pieces they are the ambiguous fits the junctions exist to avoid.
    segment_weight_rim: float = 0.1
    exclusive_junctions: bool = True  # a junction mates with one fragment only (greedy, best first)
    # A fragment may not be placed where it interpenetrates any fragment already placed (the pairwise
    # check only sees its partner): overlap area / smaller area above this rejects the tree edge, and
    # the next-best edge is tried. Looser than the pairwise 5 %: true neighbours' silhouettes of slanted
    # breaks overlap by their band (at 5 % exp. 5 vision-only placements fell 72 % -> 60 %); a wrong
    # placement on top of a piece overlaps by far more. None disables the check.
    max_global_overlap: float | None = 0.2
    # Touch before shape: a pair whose fracture faces interlock (face score >= this) ranks above every
    # pair without that confirmation in the spanning tree, whatever their outline weights. The outline
    # terms alone do not tell mates from strangers (exp5 vision-only AUC 0.40), the face term does (0.95);
    # without the tier, a junction pose meeting over 1-4 mm with no facing patches outranked a mate
    # whose faces interlock at 0.84 (the rim-segment weight, demo tuning seeds 103, 105, 109; docs/
    # reassembly.md, session 11). None: one tier (the weights alone), as before.
    face_confirm: float | None = 0.5
    match: MatchConfig = field(default_factory=MatchConfig)

    def __post_init__(self) -> None:
        v.unit_interval(self, "min_total", "min_total_junction")
        v.positive(self, "loop_rot_tol_deg", "loop_trans_tol_mm", "junction_weight", "segment_weight_rim")
        v.non_negative(self, "relax_iterations")
        if self.max_global_overlap is not None:
            v.unit_interval(self, "max_global_overlap")
        if self.face_confirm is not None:
            v.unit_interval(self, "face_confirm")


@dataclass
class Placement:
    id: str
    transform: np.ndarray  # fragment frame -> assembly (anchor) frame
    order: int  # 0 = anchor
    attached_to: str | None  # the placed fragment it was matched against
    score: float  # S(T) of that match (1.0 for the anchor)
    # On a cycle of accepted matches that closes within the loop tolerance: an independent chain of
    # matches agrees with this placement. Unverified placements rest on one match alone.
    verified: bool = False


@dataclass
class LoopCheck:
    a: str
    b: str
    rot_err_deg: float
    trans_err_mm: float
    consistent: bool


@dataclass
class Assembly:
    parent_object: str | None
    anchor: str
    placements: list[Placement]  # in placement order
    loops: list[LoopCheck]


@dataclass
class AssemblyPlan:
    assemblies: list[Assembly]
    unplaced: dict[str, str]  # id -> reason
    pair_scores: dict[tuple[str, str], dict]

    def to_json(self) -> dict:
        return {
            "assemblies": [{
                "parent_object": a.parent_object, "anchor": a.anchor,
                "placements": [{"id": p.id, "order": p.order, "attached_to": p.attached_to, "score": p.score,
                                "verified": p.verified, "transform": np.round(p.transform, 6).tolist()}
                               for p in a.placements],
                "loop_closures": [vars(lc) for lc in a.loops],
            } for a in self.assemblies],
            "unplaced": [{"id": k, "reason": r} for k, r in sorted(self.unplaced.items())],
            "pairs": [{"a": a, "b": b, **s} for (a, b), s in sorted(self.pair_scores.items())],
        }

    def write_json(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_json(), indent=2, default=float))

    def poses(self) -> dict[str, np.ndarray]:
        return {p.id: p.transform for a in self.assemblies for p in a.placements}


def compute_pair_matches(fragments: Mapping[str, FusedContour], parents: Mapping[str, str | None] | None = None,
                         config: MatchConfig | None = None,
                         fracture: Mapping[str, np.ndarray] | None = None,
                         faces: Mapping[str, Sequence[FacePatch]] | None = None) -> dict[tuple[str, str], PairMatch]:
    """All pairwise matches (a < b) within each parent object. The transform maps b into a.

    ``faces``: side-press face patches per fragment (``reassembly.face_match``); pairs where both have
    some are scored with the face term too (``matching/face.py``).
    """
    cfg = config or MatchConfig()
    ids = sorted(fragments)
    out = {}
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            if parents is not None and parents.get(a) != parents.get(b):
                continue
            ev = FaceEvidence(faces.get(a, []), faces.get(b, []), propose_slide_mm=cfg.face_propose_slide_mm) \
                if faces is not None else None
            out[(a, b)] = match_pair(fragments[a], fragments[b], cfg,
                                     None if fracture is None else fracture.get(a),
                                     None if fracture is None else fracture.get(b), ev)
    return out


def _average_pose(Ts: Sequence[np.ndarray], w: Sequence[float]) -> np.ndarray:
    w = np.asarray(w, dtype=float) / np.sum(w)
    ang = np.array([np.arctan2(T[1, 0], T[0, 0]) for T in Ts])
    theta = np.arctan2(np.sum(w * np.sin(ang)), np.sum(w * np.cos(ang)))
    t = np.sum(w[:, None] * np.array([T[:2, 2] for T in Ts]), axis=0)
    return make_transform(theta, *t)


def _edge(pairs: Mapping[tuple[str, str], PairMatch], u: str, w: str) -> np.ndarray:
    """Measured transform w -> u from the stored (a, b) match, inverting when needed."""
    if (u, w) in pairs:
        return pairs[(u, w)].transform
    return invert_transform(pairs[(w, u)].transform)


def _face_confirmed(m: PairMatch, face_confirm: float | None) -> bool:
    return face_confirm is not None and m.scores.face is not None and m.scores.face >= face_confirm


def exclusive_junction_matches(good: Mapping[tuple[str, str], PairMatch],
                               face_confirm: float | None = None) -> dict[tuple[str, str], PairMatch]:
    """Drop junction matches that reuse a junction already taken by a better match.

    Where a break meets the intact outline exactly two fragments meet, so each junction of a
    fragment has at most one mate. Pie-like pieces of a round plate fit on either side of each
    other almost equally well; this global rule lets the better-scoring neighbour claim the side.
    With ``face_confirm``, matches whose faces interlock (``AssemblyConfig.face_confirm``) claim first.
    """
    used: set[tuple[str, int]] = set()
    out = {k: m for k, m in good.items() if m.method != "junctions"}
    for (a, b), m in sorted(((k, m) for k, m in good.items() if m.method == "junctions"),
                            key=lambda km: (not _face_confirmed(km[1], face_confirm), -km[1].confidence)):
        slots = {(a, ia) for ia, _ in m.junction_pairs} | {(b, ib) for _, ib in m.junction_pairs}
        if slots & used:
            continue
        used |= slots
        out[(a, b)] = m
    return out


def _collides(fragments: Mapping[str, FusedContour], poses: Mapping[str, np.ndarray], w: str, pose_w: np.ndarray,
              cfg: AssemblyConfig) -> bool:
    """Does fragment ``w`` at ``pose_w`` interpenetrate any fragment already placed?"""
    if cfg.max_global_overlap is None:
        return False
    ow = apply_transform(pose_w, fragments[w].points_mm)
    raster = cfg.match.overlap_raster_mm
    return any(outline_overlap(apply_transform(T, fragments[p].points_mm), ow, raster) > cfg.max_global_overlap
               for p, T in poses.items())


def _mark_verified(placements: Sequence[Placement], consistent_loops: Sequence[tuple[str, str]]) -> None:
    """Set ``verified`` on every placement of a cycle closed by a consistent loop edge (a, b): the tree
    paths from a and b up to their common ancestor, both ends included (the ancestor only anchors it)."""
    parent = {p.id: p.attached_to for p in placements}
    by_id = {p.id: p for p in placements}

    def chain(i: str) -> list[str]:
        out = [i]
        while parent[out[-1]] is not None:
            out.append(parent[out[-1]])
        return out

    for a, b in consistent_loops:
        ca, cb = chain(a), chain(b)
        common = next(x for x in ca if x in set(cb))
        for i in ca[:ca.index(common)] + cb[:cb.index(common)]:
            by_id[i].verified = True


def plan_assembly(fragments: Mapping[str, FusedContour], pairs: Mapping[tuple[str, str], PairMatch] | None = None,
                  parents: Mapping[str, str | None] | None = None, config: AssemblyConfig | None = None,
                  fracture: Mapping[str, np.ndarray] | None = None) -> AssemblyPlan:
    """Build the global assembly; pairwise matches are computed unless given."""
    cfg = config or AssemblyConfig()
    if pairs is None:
        pairs = compute_pair_matches(fragments, parents, cfg.match, fracture)
    good = {k: m for k, m in pairs.items() if m.accepted
            and m.scores.total >= (cfg.min_total_junction if m.method == "junctions" else cfg.min_total)}
    if cfg.exclusive_junctions:
        good = exclusive_junction_matches(good, cfg.face_confirm)
    # Rim pieces: fragments whose labelled outline has junctions (whether or not a match was accepted).
    rim = {i for i in fragments if fracture is not None and i in fracture
           and find_junctions(fragments[i].points_mm, fracture[i])[0]}
    adj: dict[str, dict[str, float]] = {i: {} for i in fragments}  # the tree's ranking
    weight: dict[str, dict[str, float]] = {i: {} for i in fragments}  # the pose averaging's
    for (a, b), m in good.items():
        both_rim = a in rim and b in rim
        w = cfg.junction_weight if m.method == "junctions" else (cfg.segment_weight_rim if both_rim else 1.0)
        weight[a][b] = weight[b][a] = m.confidence * w
        # A weight is at most max(junction_weight, 1) (confidence <= 1): a tier one above that puts every
        # face-confirmed pair ahead of every other one in the tree (the pose averaging keeps the weight).
        tier = max(cfg.junction_weight, 1.0) + 1.0 if _face_confirmed(m, cfg.face_confirm) else 0.0
        adj[a][b] = adj[b][a] = weight[a][b] + tier

    groups: dict[str | None, list[str]] = {}
    for i in sorted(fragments):
        groups.setdefault(None if parents is None else parents.get(i), []).append(i)

    assemblies, unplaced = [], {}
    for parent, members in groups.items():
        remaining = set(members)
        while remaining:
            # Anchor: the best-connected fragment left; Prim grows its component.
            anchor = max(sorted(remaining), key=lambda i: (sum(adj[i].values()), -len(i)))
            if not adj[anchor] or not (set(adj[anchor]) & remaining):
                for i in sorted(remaining):
                    unplaced[i] = "no accepted pairwise match" if not adj[i] else "no match within its group"
                break
            poses = {anchor: np.eye(3)}
            placements = [Placement(anchor, np.eye(3), 0, None, 1.0)]
            tree_edges = set()
            blocked: set[tuple[str, str]] = set()
            while True:
                best = None
                for u in poses:
                    for w, wt in adj[u].items():
                        if (w in remaining and w not in poses and (u, w) not in blocked
                                and (best is None or wt > best[0])):
                            best = (wt, u, w)
                if best is None:
                    break
                _, u, w = best
                pose_w = poses[u] @ _edge(good, u, w)
                if _collides(fragments, poses, w, pose_w, cfg):
                    blocked.add((u, w))
                    continue
                poses[w] = pose_w
                tree_edges.add(frozenset((u, w)))
                key = (u, w) if (u, w) in good else (w, u)
                placements.append(Placement(w, poses[w], len(placements), u, good[key].scores.total))
            placed = set(poses)
            loops, consistent = [], []
            for (a, b), _m in good.items():
                if a in placed and b in placed and frozenset((a, b)) not in tree_edges:
                    pred = invert_transform(poses[a]) @ poses[b]
                    r, t = transform_error(_edge(good, a, b), pred, at=fragments[b].points_mm.mean(axis=0))
                    ok = r <= cfg.loop_rot_tol_deg and t <= cfg.loop_trans_tol_mm
                    loops.append(LoopCheck(a, b, r, t, ok))
                    if ok:
                        consistent.append((a, b))
            _mark_verified(placements, consistent)
            # Relaxation over tree + consistent loop edges; the anchor stays fixed.
            edges = [tuple(e) for e in tree_edges] + consistent
            if consistent:
                for _ in range(cfg.relax_iterations):
                    for p in placements[1:]:
                        preds, wts = [], []
                        for a, b in edges:
                            if p.id in (a, b):
                                other = b if p.id == a else a
                                preds.append(poses[other] @ _edge(good, other, p.id))
                                wts.append(weight[p.id][other])
                        poses[p.id] = _average_pose(preds, wts)
                for p in placements:
                    p.transform = poses[p.id]
            assemblies.append(Assembly(parent, anchor, placements, loops))
            remaining -= placed
    pair_scores = {k: {**m.scores.as_dict(), "accepted": k in good, "method": m.method,
                       "reason": m.reason or ("" if k in good else "junction taken by a better match")}
                   for k, m in pairs.items()}
    return AssemblyPlan(assemblies, unplaced, pair_scores)


def assembly_errors(assembly: Assembly, gt_poses: Mapping[str, np.ndarray],
                    fragments: Mapping[str, FusedContour]) -> dict[str, tuple[float, float]]:
    """(rotation deg, translation mm at the fragment centroid) error per placed fragment against
    ground-truth poses (fragment frame -> world); the assembly frame is tied to the world through
    the anchor."""
    world_from_anchor = gt_poses[assembly.anchor]
    return {p.id: transform_error(world_from_anchor @ p.transform, gt_poses[p.id],
                                  at=fragments[p.id].points_mm.mean(axis=0))
            for p in assembly.placements if p.id in gt_poses}
