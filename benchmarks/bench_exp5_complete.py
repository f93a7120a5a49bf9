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

Usage: python benchmarks/bench_exp5_complete.py [--quick] [--seed S]
Writes benchmarks/results/exp5_complete.json and exp5_complete.png (``_quick`` with --quick).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import RESULTS, verification_summary, write_result  # noqa: E402

from reassembly.assembly import assembly_errors, compute_pair_matches, plan_assembly  # noqa: E402
from reassembly.assembly_render import render_assembly  # noqa: E402
from reassembly.sim_scenes import (  # noqa: E402
    MATERIAL_MODELS,
    SimObject,
    TactileSampling,
    break_object,
    degrade_mask,
    fused_contour,
    gt_pair_transform,
    pose_error,
    sample_edge_profiles,
    true_neighbours,
    vision_contour,
)
from reassembly.types import MATERIALS  # noqa: E402

PAPER = {"total_range": [0.852, 0.892],
         "rows": {"glass_pair1": [0.857, 0.814, 0.913, 0.859], "glass_pair2": [0.887, 0.908, 0.891, 0.892],
                  "acrylic": [0.844, 0.880, 0.917, 0.865], "colored_crystal": [0.836, 0.932, 0.818, 0.852],
                  "plastic": [0.846, 0.870, 0.936, 0.869], "colorless_crystal": [0.887, 0.884, 0.906, 0.890]},
         "columns": ["edge", "gradient", "height", "total"]}
ROT_TOL, TRANS_TOL = 2.0, 1.0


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


def evaluate_object(obj: SimObject, contours: dict, use: dict | None) -> dict:
    """Pairwise scores on true neighbours, transform errors, and the assembly's placement errors."""
    frags = {f.id: f for f in obj.fragments}
    t0 = time.perf_counter()
    pairs = compute_pair_matches(contours, None, None, use)
    pair_s = (time.perf_counter() - t0) / max(len(pairs), 1)
    neighbours = set(true_neighbours(obj.fragments))
    rows, false_totals = [], []
    for (a, b), m in sorted(pairs.items()):
        if (a, b) not in neighbours:
            false_totals.append(m.scores.total if m.accepted else 0.0)
            continue
        r, t = pose_error(m.transform, gt_pair_transform(frags[a], frags[b]), frags[b])
        rows.append({"a": a, "b": b, "accepted": m.accepted, "edge": m.scores.edge, "gradient": m.scores.grad,
                     "height": m.scores.height, "total": m.scores.total, "coverage": m.scores.coverage,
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
    }, plan, best


def degraded_pass(obj: SimObject, profiles: dict, noise_px: float, rng: np.random.Generator) -> dict:
    """Both runs again with segmentation-like visual masks; the presses (and their pose errors) are kept."""
    from dataclasses import replace

    frags = [replace(f, mask=degrade_mask(f.mask, rng, noise_px)) for f in obj.fragments]
    tol = 2 + int(np.ceil(2 * noise_px))  # the noisy outline wanders off the true broken outline
    fused = {f.id: fused_contour(f, profiles[f.id]) for f in frags}
    fused_use = {f.id: f.fracture_flags(fused[f.id].points_mm, tol) for f in frags}
    vis = {f.id: vision_contour(f)[0] for f in frags}
    vis_use = {f.id: f.fracture_flags(vis[f.id].points_mm, tol) for f in frags}
    out = {}
    for run, contours, use in (("visual_tactile", fused, fused_use), ("vision_only", vis, vis_use)):
        res, _, _ = evaluate_object(obj, contours, use)  # ground truth (neighbours, poses) from the clean object
        out[run] = {k: v for k, v in res.items() if k not in ("pairs", "placement_errors")}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="2 materials, 4 pieces (< 1 min)")
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--mm-per-px", type=float, default=0.25)
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--mask-noise-mm", type=float, default=0.75, help="boundary noise of the degraded pass (0: skip)")
    args = ap.parse_args(argv)
    materials = MATERIALS[:2] if args.quick else MATERIALS
    pieces = (4, 4) if args.quick else (5, 5)
    sampling = TactileSampling()
    args.out.mkdir(parents=True, exist_ok=True)
    per_material, tiles = {}, []
    t_start = time.perf_counter()
    for k, material in enumerate(materials):
        rng = np.random.default_rng([args.seed, k])  # one stream per material: results do not shift with --quick
        obj = break_object(f"{material}_dish", "dish", material, rng, "complete", args.mm_per_px, pieces)
        t0 = time.perf_counter()
        profiles = {f.id: sample_edge_profiles(f, rng, sampling) for f in obj.fragments}
        fused = {f.id: fused_contour(f, profiles[f.id]) for f in obj.fragments}
        t_tactile = time.perf_counter() - t0
        vis = {f.id: vision_contour(f) for f in obj.fragments}
        # Ground-truth broken-outline labels on the fused contour too (as for the vision-only baseline):
        # the matcher needs the whole broken outline, of which the presses touch only part.
        fused_use = {f.id: f.fracture_flags(fused[f.id].points_mm) for f in obj.fragments}
        fused_res, plan, best = evaluate_object(obj, fused, fused_use)
        vis_res, _, _ = evaluate_object(obj, {i: v[0] for i, v in vis.items()}, {i: v[1] for i, v in vis.items()})
        degraded = None
        if args.mask_noise_mm > 0:
            degraded = degraded_pass(obj, profiles, args.mask_noise_mm / args.mm_per_px,
                                     np.random.default_rng([args.seed, k, 99]))
        n_prof = sum(len(p) for p in profiles.values())
        accepted = sum(a.accepted for c in fused.values() for a in c.alignments)
        per_material[material] = {
            "object": {"kind": obj.kind, "n_fragments": len(obj.fragments), **{kk: obj.meta[kk] for kk in
                                                                                 ("params", "jagged_amplitude_m")}},
            "material_model": vars(MATERIAL_MODELS[material]),
            "fragments": {f.id: {"flipped": f.flipped, "tilt_deg": f.tilt_deg, "planar_rms_mm": f.planar_rms_mm}
                          for f in obj.fragments},
            "tactile": {"presses": n_prof, "accepted_by_fusion": accepted,
                        "touch_share_of_contour": float(np.mean([c.touch.mean() for c in fused.values()])),
                        "seconds": t_tactile},
            "visual_tactile": fused_res, "vision_only": vis_res,
        }
        if degraded is not None:
            per_material[material]["degraded_masks"] = degraded
        path = args.out / f"exp5_{material}.png"
        gt = {f.id: f.gt_pose for f in obj.fragments}
        if best is not None:
            from reassembly.assembly import AssemblyPlan
            img = render_assembly(AssemblyPlan([best], plan.unplaced, {}), fused, path, gt, size_px=400)
            cv2.putText(img, material, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
            tiles.append(img)
            path.unlink()
    name = "exp5_complete_quick" if args.quick else "exp5_complete"  # a quick run never overwrites the full one
    if tiles:
        cv2.imwrite(str(args.out / f"{name}.png"), np.hstack(tiles))
    vt = [m["visual_tactile"] for m in per_material.values()]
    vo = [m["vision_only"] for m in per_material.values()]
    summary = {
        "total_per_material": {m: r["visual_tactile"]["mean_scores_true_pairs"]["total"]
                               for m, r in per_material.items()},
        "visual_tactile": {
            "mean_total_true_pairs": _mean([r["mean_scores_true_pairs"]["total"] for r in vt]),
            "mean_total_other_pairs": _mean([r["mean_total_other_pairs"] for r in vt]),
            "true_pairs_correct_transform": _mean([r["true_pairs_correct_transform"] for r in vt]),
            "placed_within_1mm_2deg": _mean([r["placed_within_1mm_2deg"] for r in vt]),
            "placed_within_1mm_2deg_excluding_anchor": _mean([r["placed_within_1mm_2deg_excluding_anchor"]
                                                              for r in vt]),
            "seconds_per_pair": _mean([r["seconds_per_pair"] for r in vt]),
        },
        "vision_only": {
            "mean_total_true_pairs": _mean([r["mean_scores_true_pairs"]["total"] for r in vo]),
            "true_pairs_correct_transform": _mean([r["true_pairs_correct_transform"] for r in vo]),
            "placed_within_1mm_2deg": _mean([r["placed_within_1mm_2deg"] for r in vo]),
            "placed_within_1mm_2deg_excluding_anchor": _mean([r["placed_within_1mm_2deg_excluding_anchor"]
                                                              for r in vo]),
            "seconds_per_pair": _mean([r["seconds_per_pair"] for r in vo]),
        },
    }
    if args.mask_noise_mm > 0:
        summary["degraded_masks"] = {"mask_noise_mm": args.mask_noise_mm, **{
            run: {key: _mean([m["degraded_masks"][run][key] for m in per_material.values()])
                  for key in ("true_pairs_correct_transform", "placed_within_1mm_2deg",
                              "placed_within_1mm_2deg_excluding_anchor")}
            for run in ("vision_only", "visual_tactile")}}
        for run in ("vision_only", "visual_tactile"):
            summary["degraded_masks"][run]["mean_total_true_pairs"] = _mean(
                [m["degraded_masks"][run]["mean_scores_true_pairs"]["total"] for m in per_material.values()])
    for run, rows in (("visual_tactile", vt), ("vision_only", vo)):
        summary[run]["placements_on_consistent_loops"] = _pool_verification(
            [r["placements_on_consistent_loops"] for r in rows])
    figures = {
        "seed": args.seed, "mask_noise_mm": args.mask_noise_mm, "quick": args.quick, "mm_per_px": args.mm_per_px,
        "tolerance": {"rot_deg": ROT_TOL, "trans_mm": TRANS_TOL},
        "tactile_sampling": {k: v for k, v in vars(sampling).items() if k != "sim"},
        "notes": ("The GelSight simulator models a rigid indenter: material enters only through the fracture "
                  "geometry (jag amplitude / scale, thickness; MATERIAL_MODELS, an assumption). Scores are "
                  "those of the transform the matcher returns for each truly adjacent pair, right or wrong."),
        "paper": PAPER, "summary": summary, "per_material": per_material,
        "wall_seconds": time.perf_counter() - t_start,
    }
    out = write_result(name, figures, args.out)
    print(out)
    for m, r in per_material.items():
        s = r["visual_tactile"]
        sc = s["mean_scores_true_pairs"]
        print(f"{m:18s} total {sc['total']:.3f} (edge {sc['edge']:.3f}) "
              f"correct pairs {s['true_pairs_correct_transform']:.2f} placed {s['placed_within_1mm_2deg']:.2f} | "
              f"vision-only correct {r['vision_only']['true_pairs_correct_transform']:.2f} "
              f"placed {r['vision_only']['placed_within_1mm_2deg']:.2f}")
        if "degraded_masks" in r:
            d = r["degraded_masks"]
            print(f"{'':18s} degraded masks: visual-tactile placed "
                  f"{d['visual_tactile']['placed_within_1mm_2deg']:.2f}, "
                  f"vision-only placed {d['vision_only']['placed_within_1mm_2deg']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
