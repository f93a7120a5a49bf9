"""Experiment 5 in simulation: complete-fracture reassembly with visual-tactile fusion, per material.

One plate-like dish per material is broken completely (5 pieces each: 25 fragments, as in the paper),
every fragment laid face up on the table and its silhouette rendered (the visual mask). GelSight
presses along the broken outline are simulated and reconstructed (photometric stereo + Poisson,
with the simulator's contact mask standing in for the learned one), fused with the visual contour,
and every pair of fragments of the dish is matched. The pairs that really touch in the intact
object give the paper's edge / gradient / height / total scores; the recovered transforms are
compared with the ground truth, and the assembly plan gives the share of fragments placed within
1 mm and 2 degrees. A vision-only run (ground-truth broken-outline labels, no touch) is the baseline.

The rendered silhouettes are exact, which no segmentation network delivers; a second pass
(``--mask-noise-mm``, default 0.75 mm = exp4's 1.5 px at 2 px/mm, fixed a priori) degrades every
visual mask with smooth boundary noise (``degrade_mask``) and repeats both runs on the same presses.

Usage: python benchmarks/bench_exp5_complete.py [--quick] [--seed S] [--objects N --kinds dish,pane,lid]
                                                [--runs vision_only,visual_tactile_faces]
Writes benchmarks/results/exp5_complete.json and exp5_complete.png (``_quick`` with --quick).
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (  # noqa: E402
    RESULTS,
    ObjectParts,
    bootstrap_auc,
    bootstrap_share,
    source_fingerprint,
    verification_summary,
    write_result,
)

from core.cli import ArgumentParser, report  # noqa: E402
from core.materials import MATERIALS  # noqa: E402
from reassembly.assembly import assembly_errors, compute_pair_matches, plan_assembly  # noqa: E402
from reassembly.assembly_render import render_assembly  # noqa: E402
from reassembly.matching.config import MatchConfig, with_overrides  # noqa: E402
from simworld.face_presses import FacePressConfig, sample_face_presses  # noqa: E402
from simworld.scenes import (  # noqa: E402
    MATE_MIN_SHARED_MM,
    MATERIAL_MODELS,
    SimObject,
    TactileSampling,
    break_object,
    degrade_mask,
    fused_contour,
    gt_pair_transform,
    pose_error,
    sample_edge_profiles,
    shared_outline_mm,
    vision_contour,
)

PAPER = {"total_range": [0.852, 0.892],
         "rows": {"glass_pair1": [0.857, 0.814, 0.913, 0.859], "glass_pair2": [0.887, 0.908, 0.891, 0.892],
                  "acrylic": [0.844, 0.880, 0.917, 0.865], "colored_crystal": [0.836, 0.932, 0.818, 0.852],
                  "plastic": [0.846, 0.870, 0.936, 0.869], "colorless_crystal": [0.887, 0.884, 0.906, 0.890]},
         "columns": ["edge", "gradient", "height", "total"]}
ROT_TOL, TRANS_TOL = 2.0, 1.0
# Pairs by the outline they share in the intact object: mates share a break of at least MATE_MM (the
# pairs the matcher must find); strangers under STRANGER_MM (at most a point at a corner). Between the
# two lie near-mates, which meet over a few mm, across a dish's wall or a corner: they do have
# complementary faces there, so counting them as false pairs would charge the score for finding them.
MATE_MM, STRANGER_MM = MATE_MIN_SHARED_MM, 1.0


def _mean(xs: list[float | None]) -> float | None:
    v = [x for x in xs if x is not None]
    return float(np.mean(v)) if v else None


def _pool_verification(blocks: list[dict]) -> dict:
    """Per-object verification summaries pooled over objects (counts summed, shares re-weighted)."""
    out: dict = {}
    for key in ("verified", "unverified"):
        n = sum(b[key] for b in blocks)
        ok = sum(b[key] * b[f"{key}_within_tol"] for b in blocks if b[key])
        out[key], out[f"{key}_within_tol"] = n, (ok / n if n else None)
    return out


TERMS = ("total", "edge", "gradient", "height", "face")
ALL_RUNS = ("visual_tactile", "vision_only", "visual_tactile_faces")


def _terms(m) -> dict:
    """A match's score terms (0 for a rejected match; None for a term with no data)."""
    sc = m.scores
    vals = {"total": sc.total, "edge": sc.edge, "gradient": sc.grad, "height": sc.height, "face": sc.face}
    return {k: (0.0 if not m.accepted else v) for k, v in vals.items()}


def evaluate_object(obj: SimObject, contours: dict, use: dict | None, faces: dict | None = None,
                    config: MatchConfig | None = None) -> dict:
    """Pairwise scores on true neighbours, transform errors, and the assembly's placement errors.
    ``config``: the matcher's settings (default: the library's)."""
    frags = {f.id: f for f in obj.fragments}
    t0 = time.perf_counter()
    pairs = compute_pair_matches(contours, None, config, use, faces)
    pair_s = (time.perf_counter() - t0) / max(len(pairs), 1)
    shared = shared_outline_mm(obj.fragments)
    rows, false_totals, false_terms = [], [], []
    for (a, b), m in sorted(pairs.items()):
        if shared[(a, b)] < MATE_MM:
            false_totals.append(m.scores.total if m.accepted else 0.0)
            false_terms.append({**_terms(m), "shared_mm": shared[(a, b)], "coverage": m.scores.coverage,
                                "contact_mm": m.scores.contact_mm})
            continue
        r, t = pose_error(m.transform, gt_pair_transform(frags[a], frags[b]), frags[b])
        rows.append({"a": a, "b": b, "accepted": m.accepted, "edge": m.scores.edge, "gradient": m.scores.grad,
                     "height": m.scores.height, "total": m.scores.total, "coverage": m.scores.coverage,
                     "face": m.scores.face, "terms": _terms(m), "shared_mm": shared[(a, b)],
                     "contact_mm": m.scores.contact_mm,
                     "rot_err_deg": r, "trans_err_mm": t, "correct": bool(r <= ROT_TOL and t <= TRANS_TOL)})
    plan = plan_assembly(contours, pairs, None, None, use)
    gt = {f.id: f.gt_pose for f in obj.fragments}
    errs: dict[str, tuple[float, float]] = {}
    best = max(plan.assemblies, key=lambda a: len(a.placements)) if plan.assemblies else None
    if best is not None:
        errs = assembly_errors(best, gt, contours)
    n = len(obj.fragments)
    within = sum(1 for r, t in errs.values() if r <= ROT_TOL and t <= TRANS_TOL)
    return {
        "n_fragments": n, "n_pairs": len(pairs), "n_true_pairs": len(rows), "seconds_per_pair": pair_s,
        "mean_scores_true_pairs": {k: _mean([r[k] for r in rows]) for k in ("edge", "gradient", "height", "total")},
        "mean_total_other_pairs": _mean(false_totals),
        "true_pairs_correct_transform": float(np.mean([r["correct"] for r in rows])) if rows else None,
        "median_pair_rot_err_deg": float(np.median([r["rot_err_deg"] for r in rows])) if rows else None,
        "median_pair_trans_err_mm": float(np.median([r["trans_err_mm"] for r in rows])) if rows else None,
        # The anchor is exact by construction; the share counts it as placed, as the robot would.
        "placed_within_1mm_2deg": within / n,
        "placed_within_1mm_2deg_excluding_anchor": (within - 1) / (n - 1) if best is not None and n > 1 else 0.0,
        "largest_assembly": len(best.placements) if best is not None else 0,
        "placements_on_consistent_loops": verification_summary([best] if best is not None else [], errs, ROT_TOL,
                                                               TRANS_TOL),
        "unplaced": sorted(plan.unplaced),
        "placement_errors": {k: {"rot_deg": r, "trans_mm": t} for k, (r, t) in errs.items()},
        "pairs": rows,
        "false_pair_terms": false_terms,
    }, plan, best


@dataclass
class BuiltObject:
    """One benchmark object as every run sees it: the fragments, their presses, fused contours, broken-outline
    labels and side-press face patches (None without the faces run)."""

    obj: SimObject
    profiles: dict
    fused: dict
    fused_use: dict
    faces: dict | None
    cover: dict
    t_tactile: float
    t_faces: float


def build_object(name: str, kind: str, material: str, seed: int, k: int, mm_per_px: float,
                 pieces: tuple[int, int], sampling: TactileSampling,
                 face_cfg: FacePressConfig | None) -> BuiltObject:
    """Object ``k`` of a run with ``seed``, from its own streams (also for diagnostics that rebuild it)."""
    rng = np.random.default_rng([seed, k])  # one stream per object: results do not shift with --quick
    obj = break_object(name, kind, material, rng, "complete", mm_per_px, pieces)
    t0 = time.perf_counter()
    profiles = {f.id: sample_edge_profiles(f, rng, sampling) for f in obj.fragments}
    fused = {f.id: fused_contour(f, profiles[f.id]) for f in obj.fragments}
    t_tactile = time.perf_counter() - t0
    faces, t_faces, cover = None, 0.0, {}
    if face_cfg is not None:
        t0 = time.perf_counter()
        frng = np.random.default_rng([seed, k, 7])  # its own stream: the other runs are unchanged by it
        faces = {f.id: sample_face_presses(f, frng, face_cfg, report=cover.setdefault(f.id, {}))
                 for f in obj.fragments}
        t_faces = time.perf_counter() - t0
    # Ground-truth broken-outline labels on the fused contour too (as for the vision-only baseline):
    # the matcher needs the whole broken outline, of which the presses touch only part.
    fused_use = {f.id: f.fracture_flags(fused[f.id].points_mm) for f in obj.fragments}
    return BuiltObject(obj, profiles, fused, fused_use, faces, cover, t_tactile, t_faces)


def object_name(k: int, kinds: list[str]) -> tuple[str, str, str]:
    """(name, material, kind) of object ``k``: materials cycle, kinds change every len(MATERIALS) objects."""
    material, kind = MATERIALS[k % len(MATERIALS)], kinds[(k // len(MATERIALS)) % len(kinds)]
    name = f"{material}_{kind}" if k < len(MATERIALS) * len(kinds) else f"{material}_{kind}_{k}"
    return name, material, kind


def _run_blocks(entry: dict) -> list[dict]:
    """The per-run result blocks of an object's entry, clean and noisy masks."""
    blocks = [entry[r] for r in ALL_RUNS if r in entry]
    return blocks + [entry["degraded_masks"][r] for r in ALL_RUNS if r in entry.get("degraded_masks", {})]


def _needs_labels(entry: dict) -> bool:
    return any("shared_mm" not in row for b in _run_blocks(entry) for row in b["pairs"] + b["false_pair_terms"])


def _label_resumed(entry: dict, obj: SimObject) -> None:
    """Add the shared outline length to each pair of a checkpoint written before pairs carried it.

    Geometry only (the object is rebuilt from its own seeded stream): the matches are the checkpoint's.
    False pairs were stored in sorted pair order, which is the order of the non-mates here.
    """
    shared = shared_outline_mm(obj.fragments)
    others = [mm for mm in shared.values() if mm < MATE_MM]
    for block in _run_blocks(entry):
        if len(block["false_pair_terms"]) != len(others):
            raise SystemExit(f"error: checkpoint of {obj.name}: {len(block['false_pair_terms'])} false pairs, "
                             f"the object has {len(others)}; delete the checkpoint to recompute it")
        for row in block["pairs"]:
            row["shared_mm"] = shared[(row["a"], row["b"])]
        for t, mm in zip(block["false_pair_terms"], others, strict=True):
            t["shared_mm"] = mm


def degraded_fragments(obj: SimObject, noise_px: float, rng: np.random.Generator) -> tuple[list, int]:
    """The fragments with segmentation-like masks, and the broken-outline label tolerance (px) that goes with
    them: the noisy outline wanders off the true broken outline."""
    from dataclasses import replace

    return ([replace(f, mask=degrade_mask(f.mask, rng, noise_px)) for f in obj.fragments],
            2 + int(np.ceil(2 * noise_px)))


def degraded_fused(frags: list, profiles: dict, tol: int) -> tuple[dict, dict]:
    """Fused contours of the degraded fragments (the same presses) and their broken-outline labels."""
    fused = {f.id: fused_contour(f, profiles[f.id]) for f in frags}
    return fused, {f.id: f.fracture_flags(fused[f.id].points_mm, tol) for f in frags}


def degraded_pass(obj: SimObject, profiles: dict, noise_px: float, rng: np.random.Generator,
                  faces: dict | None = None, wanted: list[str] | tuple[str, ...] = ALL_RUNS,
                  config: MatchConfig | None = None) -> dict:
    """The runs again with segmentation-like visual masks; the presses (and their pose errors) are kept."""
    frags, tol = degraded_fragments(obj, noise_px, rng)
    fused, fused_use = degraded_fused(frags, profiles, tol)
    vis = {f.id: vision_contour(f)[0] for f in frags}
    vis_use = {f.id: f.fracture_flags(vis[f.id].points_mm, tol) for f in frags}
    out = {}
    runs = [("visual_tactile", fused, fused_use, None), ("vision_only", vis, vis_use, None)]
    if faces is not None:
        runs.append(("visual_tactile_faces", fused, fused_use, faces))
    for run, contours, use, fc in runs:
        if run not in wanted:
            continue
        res, _, _ = evaluate_object(obj, contours, use, fc, config)  # truth (neighbours, poses): the clean object
        out[run] = {k: v for k, v in res.items() if k not in ("placement_errors",)}
    return out


def _auc_block(results: list[tuple[int, dict]], positives: str = "mates", negatives: str = "false") -> dict:
    """ROC AUC of true pairs against false pairs, per score term, pooled over objects (bootstrap by object).

    True pairs are scored at the transform the matcher returned for them, false pairs at theirs: the
    question is whether the score the planner sees tells a mate from a stranger. ``positives``:
    "mates" (every pair sharing >= MATE_MM) or "right_mates" (those the matcher also put within
    tolerance: the score's separation where the search found the pose). ``negatives``: "false" (every
    other pair, near-mates included) or "strangers" (pairs sharing < STRANGER_MM).
    """
    rng = np.random.default_rng(0)
    out = {}
    for term in TERMS:
        pos = [(oi, r["terms"][term]) for oi, res in results for r in res["pairs"]
               if r["terms"][term] is not None and (positives == "mates" or r["correct"])]
        neg = [(oi, t[term]) for oi, res in results for t in res["false_pair_terms"]
               if t[term] is not None and (negatives == "false" or t["shared_mm"] < STRANGER_MM)]
        if pos and neg:
            out[term] = bootstrap_auc(pos, neg, rng)
    return out


def _auc_summary(rows: list[dict]) -> dict:
    """The AUC blocks of one run: against every other pair (as before), against strangers only, and for
    the mates the matcher placed right against strangers; with the near-mates' count and mean score."""
    res = list(enumerate(rows))
    near = [t["total"] for r in rows for t in r["false_pair_terms"] if t["shared_mm"] >= STRANGER_MM]
    return {"auc_true_vs_false_pairs": _auc_block(res),
            "auc_mates_vs_strangers": _auc_block(res, negatives="strangers"),
            "auc_right_mates_vs_strangers": _auc_block(res, positives="right_mates", negatives="strangers"),
            "near_mates": {"n": len(near), "mean_total": _mean(near),
                           "definition": f"{STRANGER_MM} <= shared outline < {MATE_MM} mm"}}


def _run_summary(rows: list[dict]) -> dict:
    keys = ("true_pairs_correct_transform", "placed_within_1mm_2deg", "placed_within_1mm_2deg_excluding_anchor",
            "seconds_per_pair")
    out = {k: _mean([r[k] for r in rows]) for k in keys}
    out["mean_total_true_pairs"] = _mean([r["mean_scores_true_pairs"]["total"] for r in rows])
    out["mean_total_other_pairs"] = _mean([r["mean_total_other_pairs"] for r in rows])
    placed = [r["placed_within_1mm_2deg"] for r in rows]
    n = [r["n_fragments"] for r in rows]
    out["placed_pieces"] = f"{round(sum(p * k for p, k in zip(placed, n, strict=True)))} of {sum(n)}"
    if len(rows) > 1:  # bootstrap over objects of the pooled placed share
        w = np.array(n, float)
        v = np.array(placed, float) * w
        out["placed_share_pooled"] = float(v.sum() / w.sum())
        out["placed_share_ci95"] = bootstrap_share({i: (v[i], w[i]) for i in range(len(rows))},
                                                   np.random.default_rng(1))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="2 materials, 4 pieces (< 1 min)")
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--mm-per-px", type=float, default=0.25)
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--mask-noise-mm", type=float, default=0.75, help="boundary noise of the degraded pass (0: skip)")
    ap.add_argument("--objects", type=int, default=5,
                    help="broken objects; materials cycle, kinds change every 5 (default: one dish per material)")
    ap.add_argument("--kinds", default="dish", help="comma-separated flat kinds, in turn per 5 objects (dish,pane,lid)")
    ap.add_argument("--no-faces", action="store_true", help="skip the side presses on the fracture faces and their run")
    ap.add_argument("--runs", default="visual_tactile,vision_only,visual_tactile_faces",
                    help="comma-separated runs to score (visual_tactile, vision_only, visual_tactile_faces)")
    ap.add_argument("--shard", default=None, metavar="I/N",
                    help="compute only objects k with k %% N == I into the checkpoints and stop; a run without "
                         "--shard then takes every checkpoint and writes the result (parallel runs on one machine)")
    ap.add_argument("--match-set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a MatchConfig setting for every run (repeatable; part of the checkpoints' settings)")
    ap.add_argument("--trust-checkpoints", action="store_true",
                    help="take checkpoints written by other code (their source fingerprint is not compared): "
                         "for merging shards that were started before an unrelated edit")
    args = ap.parse_args(argv)
    try:
        match_cfg = with_overrides(MatchConfig(), args.match_set) if args.match_set else None
    except ValueError as e:
        return report(f"--match-set: {e}")
    shard = None
    if args.shard is not None:
        try:
            i, n = (int(x) for x in args.shard.split("/"))
            if not 0 <= i < n:
                raise ValueError
        except ValueError:
            return report(f"--shard: expected I/N with 0 <= I < N, got {args.shard!r}")
        shard = (i, n)
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    wanted = [r.strip() for r in args.runs.split(",") if r.strip()]
    bad = sorted(set(wanted) - set(ALL_RUNS))
    if bad or not wanted:
        return report(f"--runs: unknown run(s) {bad} (choose from {', '.join(ALL_RUNS)})")
    if args.no_faces:
        wanted = [r for r in wanted if r != "visual_tactile_faces"]
    n_obj = 2 if args.quick else args.objects
    pieces = (4, 4) if args.quick else (5, 5)
    sampling = TactileSampling()
    face_cfg = FacePressConfig()
    args.out.mkdir(parents=True, exist_ok=True)
    run_name = "exp5_complete_quick" if args.quick else "exp5_complete"  # a quick run never overwrites the full one
    if not args.quick:  # other sets than the default get their own file
        run_name += (f"_{args.objects}obj" if args.objects != 5 else "") + (f"_seed{args.seed}" if args.seed != 5
                                                                            else "")
    # An object's result depends on its own stream [seed, k], not on how many objects the run has: the
    # checkpoints of a 30-object run serve a 40-object one with the same settings (hence one folder per seed).
    parts_name = "exp5_complete_quick" if args.quick else f"exp5_complete_seed{args.seed}"
    if args.match_set:  # a screened setting: its own result file and checkpoints
        tag = "_" + "_".join(x.replace("=", "-") for x in args.match_set)
        run_name, parts_name = run_name + tag, parts_name + tag
    # (an empty --match-set stays out of the settings: checkpoints written before the option still serve)
    settings = {k: v for k, v in vars(args).items()
                if k not in ("out", "shard", "objects", "trust_checkpoints") and not (k == "match_set" and not v)}
    settings["code"] = source_fingerprint("core", "datagen", "reassembly", "simworld", Path(__file__))
    parts = ObjectParts(args.out / f".{parts_name}.parts", settings, ("code",) if args.trust_checkpoints else ())
    per_object, tiles = {}, []
    t_start = time.perf_counter()
    for k in range(n_obj):
        name, material, kind = object_name(k, kinds)
        if shard is not None and k % shard[1] != shard[0]:
            continue
        done = parts.load(k)
        if done is not None:  # finished by an earlier, interrupted run with the same settings
            per_object[name], tile = done
            if _needs_labels(per_object[name]):
                _label_resumed(per_object[name], break_object(name, kind, material, np.random.default_rng(
                    [args.seed, k]), "complete", args.mm_per_px, pieces))
            if tile is not None and len(tiles) < 10:
                tiles.append(tile)
            print(f"[{k + 1}/{n_obj}] {name}: resumed", flush=True)
            continue
        built = build_object(name, kind, material, args.seed, k, args.mm_per_px, pieces, sampling,
                             face_cfg if "visual_tactile_faces" in wanted else None)
        obj, profiles, fused, fused_use, faces = built.obj, built.profiles, built.fused, built.fused_use, built.faces
        t_tactile, t_faces, cover = built.t_tactile, built.t_faces, built.cover
        vis = {f.id: vision_contour(f) for f in obj.fragments}
        res_by_run: dict = {}
        plan = best = None
        if "visual_tactile" in wanted:
            res_by_run["visual_tactile"], plan, best = evaluate_object(obj, fused, fused_use, None, match_cfg)
        if "vision_only" in wanted:
            res_by_run["vision_only"], plan_v, best_v = evaluate_object(
                obj, {i: v[0] for i, v in vis.items()}, {i: v[1] for i, v in vis.items()}, None, match_cfg)
            plan, best = (plan, best) if plan is not None else (plan_v, best_v)
        if faces is not None and "visual_tactile_faces" in wanted:
            res_by_run["visual_tactile_faces"], plan, best = evaluate_object(obj, fused, fused_use, faces, match_cfg)
            # the picture shows the run with every cue
        degraded = None
        if args.mask_noise_mm > 0:
            degraded = degraded_pass(obj, profiles, args.mask_noise_mm / args.mm_per_px,
                                     np.random.default_rng([args.seed, k, 99]), faces, wanted, match_cfg)
        n_prof = sum(len(p) for p in profiles.values())
        accepted = sum(a.accepted for c in fused.values() for a in c.alignments)
        per_object[name] = {
            "material": material,
            "object": {"kind": obj.kind, "n_fragments": len(obj.fragments), **{kk: obj.meta[kk] for kk in
                                                                                 ("params", "jagged_amplitude_m",
                                                                                  "relief")}},
            "material_model": vars(MATERIAL_MODELS[material]),
            "fragments": {f.id: {"flipped": f.flipped, "tilt_deg": f.tilt_deg, "planar_rms_mm": f.planar_rms_mm}
                          for f in obj.fragments},
            "tactile": {"presses": n_prof, "accepted_by_fusion": accepted,
                        "touch_share_of_contour": float(np.mean([c.touch.mean() for c in fused.values()])),
                        "seconds": t_tactile,
                        "side_presses": None if faces is None else sum(len(v) for v in faces.values()),
                        "edge_sampling": None if faces is None else cover,
                        "side_press_seconds": t_faces},
            **res_by_run,
        }
        if degraded is not None:
            per_object[name]["degraded_masks"] = degraded
        path = args.out / f"exp5_{name}.png"
        gt = {f.id: f.gt_pose for f in obj.fragments}
        tile = None
        if best is not None and len(tiles) < 10:
            from reassembly.assembly import AssemblyPlan
            img = render_assembly(AssemblyPlan([best], plan.unplaced, {}), fused, path, gt, size_px=400)
            cv2.putText(img, name, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
            tiles.append(img)
            tile = img
            path.unlink()
        parts.save(k, per_object[name], tile)
        print(f"[{k + 1}/{n_obj}] {name}: {time.perf_counter() - t_start:.0f} s", flush=True)
    if shard is not None:
        print(f"shard {args.shard}: checkpoints in {parts.folder}; run again without --shard to write the result")
        return 0
    name = run_name
    if tiles:
        rows_img = [np.hstack(tiles[i:i + 5] + [np.full_like(tiles[0], 255)] * (5 - len(tiles[i:i + 5])))
                    for i in range(0, len(tiles), 5)]
        cv2.imwrite(str(args.out / f"{name}.png"), np.vstack(rows_img))
    runs = [r for r in ALL_RUNS if r in wanted]
    objs = list(per_object.values())
    summary: dict = {"total_per_object": {m: r["visual_tactile"]["mean_scores_true_pairs"]["total"]
                                          for m, r in per_object.items() if "visual_tactile" in r}}
    for run in runs:
        rows = [o[run] for o in objs]
        summary[run] = _run_summary(rows)
        summary[run].update(_auc_summary(rows))
        summary[run]["placements_on_consistent_loops"] = _pool_verification(
            [r["placements_on_consistent_loops"] for r in rows])
    if args.mask_noise_mm > 0:
        summary["degraded_masks"] = {"mask_noise_mm": args.mask_noise_mm}
        for run in runs:
            rows = [o["degraded_masks"][run] for o in objs]
            summary["degraded_masks"][run] = _run_summary(rows)
            summary["degraded_masks"][run].update(_auc_summary(rows))
    figures = {
        "seed": args.seed, "mask_noise_mm": args.mask_noise_mm, "quick": args.quick, "mm_per_px": args.mm_per_px,
        "objects": n_obj, "kinds": kinds, "match_set": args.match_set,
        "tolerance": {"rot_deg": ROT_TOL, "trans_mm": TRANS_TOL},
        "tactile_sampling": {k: v for k, v in vars(sampling).items() if k != "sim"},
        "side_presses": None if "visual_tactile_faces" not in wanted else {**{k: v for k, v in vars(face_cfg).items()
                                                       if k not in ("sim", "face", "plan")},
                                                    "plan": vars(face_cfg.plan)},
        "notes": ("The GelSight simulator models a rigid indenter: material enters only through the fracture "
                  "geometry (jag amplitude / scale, thickness, face relief amplitude; MATERIAL_MODELS and "
                  "RELIEF_AMPLITUDE_MM, assumptions). Scores are those of the transform the matcher returns for "
                  "each pair, right or wrong. visual_tactile_faces adds side presses on the fracture faces and "
                  "the face term (reassembly/matching/face.py)."),
        "paper": PAPER, "summary": summary, "per_object": per_object,
        "wall_seconds": time.perf_counter() - t_start,
    }
    out = write_result(name, figures, args.out)
    # The checkpoints are kept (benchmarks/results/.*.parts is ignored): a larger run with the same
    # settings reuses them. Delete the folder to recompute.
    print(out)
    for run in runs:
        sm = summary[run]
        auc = sm["auc_true_vs_false_pairs"].get("total", {}).get("auc", float("nan"))
        line = (f"{run:22s} pairs right {sm['true_pairs_correct_transform']:.2f} placed {sm['placed_pieces']} "
                f"AUC(total) {auc:.3f}")
        if "degraded_masks" in summary:
            d = summary["degraded_masks"][run]
            line += f" | noisy masks: placed {d['placed_pieces']}, pairs right {d['true_pairs_correct_transform']:.2f}"
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
