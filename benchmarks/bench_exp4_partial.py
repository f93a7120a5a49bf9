"""Experiment 4 in simulation: partial-fracture reassembly from visual masks alone.

Six flat objects (2 panes, 2 plate-like dishes, 2 lids) lose 1-2 pieces each (the data
generator's partial fracture). The body lies as in the intact object; each detached piece lies on
its most stable face (it may be upside down: the sweep includes the mirror). Silhouettes are
rendered top-down at --px-per-mm. The gap is found from the body mask alone against an expected
outline (a fitted ellipse or rectangle, re-fitted by least squares to the outline points on it, or the
convex hull, chosen by a fixed rule below); ``reassemble_partial`` then fills the gaps (rotation sweep,
each piece tried first in a shared gap), grows each gap into the body by the slanted break's overhang
band (to the pieces' area), fills again and re-fits every piece against its gap less the others.
Reported per pair: IoU and Chamfer (px) as in the paper's table (the sweep's definition, against the
gap the piece was placed in), the rotation and translation error of the recovered placement, the IoU
against the piece at its true place, and the IoU the ground-truth placement itself reaches against the
detected gap; per scene the detected gaps' IoU against the true missing region. A second pass degrades
the masks with smooth boundary noise (``degrade_mask``, amplitude fixed a priori) as a stand-in for a
segmentation network's masks. Seed 4 (default) is the tuning seed; report with another (e.g. 40).

Usage: python benchmarks/bench_exp4_partial.py [--quick] [--seed S | --seeds A-B]
Writes benchmarks/results/exp4_partial.json and exp4_partial.png (``_quick`` with --quick, ``_seedS``
for a seed other than 4). ``--seeds A-B`` pools the six objects of every seed in A..B
(``exp4_partial_seedsA_B``, without the before-widening pass) with 95 % intervals from resampling the
objects (one object of one seed is one cluster: its pieces share its gap detection).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import RESULTS, bootstrap_share, parse_seeds, write_result  # noqa: E402

from reassembly.geometry import apply_transform, iou, mask_to_contour  # noqa: E402
from reassembly.partial import gap_fit, reassemble_partial, refit_primitive  # noqa: E402
from simworld.scenes import (  # noqa: E402
    SimFragment,
    break_object,
    degrade_mask,
    place_fragment,
    render_silhouette,  # noqa: E402
)

PAPER = {"iou": [0.82, 0.79, 0.85, 0.81, 0.74, 0.82], "chamfer_px": [4.3, 5.1, 3.8, 2.4, 4.5, 5.2],
         "iou_range": [0.74, 0.85], "chamfer_px_range": [2.4, 5.2]}
CASES = [("pane", "glass"), ("pane", "acrylic"), ("dish", "acrylic"), ("dish", "glass"), ("lid", "plastic"),
         ("lid", "colorless_crystal")]
NOISE_PX = 1.5  # boundary noise of the degraded-mask pass; fixed before any run, not tuned


def expected_outline(body: np.ndarray) -> tuple[str, np.ndarray]:
    """The intact outline guessed from the body mask alone: a fitted ellipse or rectangle, else the hull.

    A notch cuts rim off a round body and a corner off a rectangular one; the convex hull closes
    either by a chord and misses that part of the gap. The primitive (ellipse from ``fitEllipse``,
    rectangle from ``minAreaRect``, both fitted to the hull) that overlaps the hull best is used when
    the hull's vertices lie on its boundary (mean distance <= 1 % of the size), else the hull itself.
    The rule is fixed a priori, not tuned on these scenes.
    """
    hull = cv2.convexHull(mask_to_contour(body).astype(np.float32))
    masks = {}
    for name in ("hull", "ellipse", "rectangle"):
        m = np.zeros(body.shape, np.uint8)
        if name == "hull":
            cv2.fillPoly(m, [np.round(hull).astype(np.int32)], 1)
        elif name == "ellipse":
            cv2.ellipse(m, cv2.fitEllipse(hull), 1, thickness=-1)
        else:
            cv2.fillPoly(m, [np.round(cv2.boxPoints(cv2.minAreaRect(hull))).astype(np.int32)], 1)
        masks[name] = m.astype(bool)
    # The hull's vertices are body outline points (the chords bridge the gaps), so the right primitive
    # passes through all of them: mean distance to its boundary under 1 % of the body's size.
    tol = 0.01 * np.sqrt(float(masks["hull"].sum()))
    fits = {}
    for k in ("ellipse", "rectangle"):
        edge = mask_to_contour(masks[k])
        fits[k] = float(cKDTree(edge).query(hull.reshape(-1, 2), k=1)[0].mean())
    best = min(fits, key=fits.get)
    if fits[best] > tol:
        return "hull", masks["hull"]
    # Re-fitted by least squares to the outline points on it (the hull rides on a noisy mask's bulges).
    params = cv2.fitEllipse(hull) if best == "ellipse" else cv2.minAreaRect(hull)
    return best, refit_primitive(body, best, params)


def _paste(mask: np.ndarray, T: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Warp a fragment mask by a px -> body-px transform (mirror allowed) into the body image."""
    return cv2.warpAffine(mask.astype(np.uint8), T[:2], (shape[1], shape[0]), flags=cv2.INTER_NEAREST).astype(bool)


def _pose_err(T_est: np.ndarray, T_true: np.ndarray, centre: np.ndarray) -> tuple[float, float]:
    D = np.linalg.inv(T_true) @ T_est
    rot = abs(np.degrees(np.arctan2(D[1, 0], D[0, 0])))
    p = np.append(centre, 1.0)
    return float(rot), float(np.linalg.norm((T_est @ p - T_true @ p)[:2]))


def run_case(idx: int, kind: str, material: str, seed: int, mpp: float, noise_px: float,
             improved: bool = True) -> tuple[dict, np.ndarray]:
    rng = np.random.default_rng([seed, idx])
    obj = break_object(f"P{idx + 1}", kind, material, rng, "partial", mpp, (1, 2), orientation="upright")
    body, pieces = obj.fragments[0], obj.fragments[1:]
    nrng = np.random.default_rng([seed, idx, 1])
    # Detached pieces dropped on their most stable face (re-rendered from the in-object mesh frame).
    views: list[SimFragment] = []
    for p in pieces:
        local = p.mesh_table  # any frame works: place_fragment re-poses it
        placed = place_fragment(local, np.eye(4), rng, mpp, orientation="most_stable")
        v = np.asarray(placed["table"].vertices) * 1000.0
        mask, off = render_silhouette(v, placed["table"].faces, mpp)
        # ground truth px -> body px: new view mm -> old view mm -> object mm -> body mm, in px units
        old = np.asarray(local.vertices)[:, :2] * 1000.0 - p.offset_mm
        from simworld.scenes import _fit_rigid_2d
        flip = bool(placed["pose"][2, 2] < 0)
        to_old, _ = _fit_rigid_2d(v[:, :2] - off, old, allow_reflection=flip)
        S, Si = np.diag([mpp, mpp, 1.0]), np.diag([1 / mpp, 1 / mpp, 1.0])
        gt_px = Si @ np.linalg.inv(body.gt_pose) @ p.gt_pose @ to_old @ S
        views.append(SimFragment(p.id, p.parent, p.material, kind, False, placed["table"], mask, np.zeros_like(mask),
                                 mpp, off, gt_px, flip, placed["tilt_deg"], 0.0))
    # Pad the body image: the intact outline reaches beyond the body's bounding box where a corner is gone.
    pad = max(body.mask.shape) // 3
    body_mask = np.pad(degrade_mask(body.mask, nrng, noise_px), pad)
    shift = np.array([[1.0, 0, pad], [0, 1.0, pad], [0, 0, 1.0]])
    for v in views:
        v.gt_pose = shift @ v.gt_pose
    frag_masks = [degrade_mask(v.mask, nrng, noise_px) for v in views]
    t0 = time.perf_counter()
    method, outline = expected_outline(body_mask)
    res = reassemble_partial(body_mask, frag_masks, outline, widen=improved, refine=improved, place_all=improved)
    gaps, matches, unassigned = res.gaps, res.matches, res.unassigned
    seconds = time.perf_counter() - t0
    rows = []
    # The ground-truth missing region: every detached piece at its true place (the overhang band included).
    true_missing = np.logical_or.reduce([_paste(fm, v.gt_pose, body_mask.shape)
                                         for v, fm in zip(views, frag_masks, strict=True)])
    all_gaps = np.logical_or.reduce(gaps) if gaps else np.zeros_like(body_mask)
    all_body_gaps = np.logical_or.reduce(res.body_gaps) if res.body_gaps else np.zeros_like(body_mask)
    vis = np.dstack([body_mask * 180] * 3).astype(np.uint8)
    for g in gaps:
        vis[g] = (60, 60, 230)
    for v, fm in zip(views, frag_masks, strict=True):
        gt_mask = _paste(fm, v.gt_pose, body_mask.shape)
        cnt, _ = cv2.findContours(gt_mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(vis, cnt, -1, (230, 120, 0), 1)
    for m in matches:
        v = views[m.fragment]
        a = m.alignment
        centre = mask_to_contour(frag_masks[m.fragment]).mean(axis=0)
        r, t = _pose_err(a.transform, v.gt_pose, centre)
        gt_mask = _paste(frag_masks[m.fragment], v.gt_pose, body_mask.shape)
        on_body_gap = gap_fit(frag_masks[m.fragment], res.body_gaps[m.gap], a.transform)
        right_gap = int(np.argmax([np.count_nonzero(gt_mask & g) for g in gaps]))
        rows.append({"fragment": v.id, "gap": m.gap, "correct_gap": m.gap == right_gap, "iou": a.iou,
                     "chamfer_px": a.chamfer, "score": a.score, "mirrored": a.mirrored, "fragment_flipped": v.flipped,
                     "rot_err_deg": r, "trans_err_px": t, "trans_err_mm": t * mpp,
                     "gt_placement_iou_vs_gap": iou(gt_mask, gaps[m.gap]),
                     # Beside the paper's figures (which compare with the detected gap, so a wrong gap can
                     # score well): the placed piece against the piece at its true place, full resolution.
                     "iou_vs_true_placement": iou(_paste(frag_masks[m.fragment], a.transform, body_mask.shape),
                                                  gt_mask),
                     # The sweep's figures against the gap as the body mask gives it (before widening).
                     "iou_vs_body_gap": on_body_gap.iou, "chamfer_px_vs_body_gap": on_body_gap.chamfer,
                     "fragment_area_px": int(frag_masks[m.fragment].sum())})
        pts = apply_transform(a.transform, mask_to_contour(frag_masks[m.fragment]))
        cv2.polylines(vis, [np.round(pts).astype(np.int32).reshape(-1, 1, 2)], True, (0, 200, 0), 2)
    result = {"object": obj.name, "kind": kind, "material": material, "gap_method": method, "n_gaps": len(gaps),
              "gap_iou_vs_true_missing": iou(all_gaps, true_missing),
              "body_gap_iou_vs_true_missing": iou(all_body_gaps, true_missing),
              "n_detached": len(views), "unassigned": [views[i].id for i in unassigned], "seconds": seconds,
              "matches": rows, "body_mask_px": list(body_mask.shape)}
    return result, vis


def _tile(imgs: list[np.ndarray], h: int = 360) -> np.ndarray:
    out = []
    for im in imgs:
        s = h / im.shape[0]
        out.append(cv2.resize(im, (max(1, int(im.shape[1] * s)), h), interpolation=cv2.INTER_AREA))
    return np.hstack(out)


def _summary(cases: list[dict]) -> dict:
    rows = [r for c in cases for r in c["matches"]]
    if not rows:
        return {"n_matches": 0}
    ok = [r for r in rows if r["rot_err_deg"] <= 2.0 and r["trans_err_mm"] <= 1.0]
    return {
        "n_detached": sum(c["n_detached"] for c in cases), "n_matches": len(rows),
        "correct_gap_share": float(np.mean([r["correct_gap"] for r in rows])),
        "iou_mean": float(np.mean([r["iou"] for r in rows])), "iou_range": [min(r["iou"] for r in rows),
                                                                            max(r["iou"] for r in rows)],
        "chamfer_px_mean": float(np.mean([r["chamfer_px"] for r in rows])),
        "chamfer_px_range": [min(r["chamfer_px"] for r in rows), max(r["chamfer_px"] for r in rows)],
        # Medians beside the means: one misplaced piece of 8-10 moves a mean Chamfer by 1 px or more.
        "iou_median": float(np.median([r["iou"] for r in rows])),
        "chamfer_px_median": float(np.median([r["chamfer_px"] for r in rows])),
        "rot_err_deg_median": float(np.median([r["rot_err_deg"] for r in rows])),
        "trans_err_mm_median": float(np.median([r["trans_err_mm"] for r in rows])),
        "within_1mm_2deg_share": len(ok) / len(rows),
        "gt_placement_iou_vs_gap_mean": float(np.mean([r["gt_placement_iou_vs_gap"] for r in rows])),
        "iou_vs_true_placement_mean": float(np.mean([r["iou_vs_true_placement"] for r in rows])),
        "iou_vs_body_gap_mean": float(np.mean([r["iou_vs_body_gap"] for r in rows])),
        "chamfer_px_vs_body_gap_mean": float(np.mean([r["chamfer_px_vs_body_gap"] for r in rows])),
        "gap_iou_vs_true_missing_mean": float(np.mean([c["gap_iou_vs_true_missing"] for c in cases])),
        "body_gap_iou_vs_true_missing_mean": float(np.mean([c["body_gap_iou_vs_true_missing"] for c in cases])),
    }


def pooled_intervals(cases: list[dict], rng: np.random.Generator) -> dict:
    """95 % intervals of the pooled IoU and Chamfer means and the within-1 mm / 2 deg share, resampling the
    object cases (a pooled mean is a ratio of sums, as a share is: ``bootstrap_share`` serves both)."""
    def per_case(value: Any) -> dict:
        return {k: (sum(value(r) for r in c["matches"]), len(c["matches"])) for k, c in enumerate(cases)}

    return {"iou_mean_ci95": bootstrap_share(per_case(lambda r: r["iou"]), rng),
            "chamfer_px_mean_ci95": bootstrap_share(per_case(lambda r: r["chamfer_px"]), rng),
            "within_1mm_2deg_ci95": bootstrap_share(
                per_case(lambda r: float(r["rot_err_deg"] <= 2.0 and r["trans_err_mm"] <= 1.0)), rng)}


def main_seeds(seeds: list[int], mpp: float, px_per_mm: float) -> int:
    """Every seed's six objects, clean and noisy, pooled with intervals (see the module docstring)."""
    from tqdm import tqdm

    t0 = time.perf_counter()
    name = f"exp4_partial_seeds{seeds[0]}_{seeds[-1]}"
    out: dict[str, dict] = {}
    bar = tqdm(total=2 * len(seeds) * len(CASES), desc="exp4 cases", unit="case")
    for pname, noise in {"clean": 0.0, "noisy_masks": NOISE_PX}.items():
        cases, per_seed = [], {}
        for seed in seeds:
            mine = []
            for i, (kind, material) in enumerate(CASES):
                r, _ = run_case(i, kind, material, seed, mpp, noise)
                mine.append({**r, "seed": seed})
                bar.update(1)
            cases += mine
            sm = _summary(mine)
            per_seed[str(seed)] = {k: sm.get(k) for k in ("n_matches", "iou_mean", "chamfer_px_mean",
                                                          "within_1mm_2deg_share", "correct_gap_share")}
        out[pname] = {"noise_px": noise, "summary": {**_summary(cases),
                                                     **pooled_intervals(cases, np.random.default_rng(0))},
                      "per_seed": per_seed, "cases": cases}
    bar.close()
    figures = {"seeds": seeds, "px_per_mm": px_per_mm, "paper": PAPER, "boot_seed": 0, **out,
               "wall_seconds": time.perf_counter() - t0}
    print(write_result(name, figures))
    for pname, o in out.items():
        s = o["summary"]
        print(pname, {k: s[k] for k in ("n_matches", "iou_mean", "iou_mean_ci95", "chamfer_px_mean",
                                        "chamfer_px_mean_ci95", "within_1mm_2deg_share", "within_1mm_2deg_ci95")})
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="2 cases, clean masks only (< 1 min)")
    ap.add_argument("--seed", type=int, default=4)
    ap.add_argument("--seeds", help="N-M or a comma list: pool these seeds' objects with intervals (report seeds)")
    ap.add_argument("--px-per-mm", type=float, default=2.0, help="camera scale of the rendered masks")
    args = ap.parse_args(argv)
    mpp = 1.0 / args.px_per_mm
    if args.seeds:
        if args.quick:
            raise SystemExit("--seeds: not with --quick")
        return main_seeds(parse_seeds(args.seeds), mpp, args.px_per_mm)
    cases = CASES[:2] if args.quick else CASES
    passes = {"clean": 0.0} if args.quick else {"clean": 0.0, "noisy_masks": NOISE_PX}
    name = "exp4_partial_quick" if args.quick else "exp4_partial"
    if args.seed != 4:  # the tuning seed keeps the plain name; a report seed gets its own file
        name += f"_seed{args.seed}"
    t0 = time.perf_counter()
    out: dict[str, dict] = {}
    pngs = []
    for pname, noise in passes.items():
        results, before = [], []
        for i, (kind, material) in enumerate(cases):
            r, vis = run_case(i, kind, material, args.seed, mpp, noise)
            results.append(r)
            # The same scene without the band widening and the re-fit (fill order search and the least-squares
            # outline kept): what those two add.
            if not args.quick:  # --quick stays quick (the CI smoke test runs it)
                before.append(run_case(i, kind, material, args.seed, mpp, noise, improved=False)[0])
            if pname == "clean":
                pngs.append(vis)
        out[pname] = {"noise_px": noise, "summary": _summary(results), "cases": results}
        if before:
            out[pname]["summary_without_widening_and_refinement"] = _summary(before)
    RESULTS.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(RESULTS / f"{name}.png"), _tile(pngs))
    figures = {"seed": args.seed, "quick": args.quick, "px_per_mm": args.px_per_mm, "paper": PAPER,
               "notes": ("Grey: body; red: detected gap; blue: fragment at ground truth; green: recovered placement. "
                         "Chamfer in px scales with --px-per-mm (the paper's camera scale is not given)."),
               **out, "wall_seconds": time.perf_counter() - t0}
    print(write_result(name, figures))
    for pname, o in out.items():
        s = o["summary"]
        print(pname, {k: (np.round(v, 3).tolist() if isinstance(v, (float, list)) else v) for k, v in s.items()})
        if "summary_without_widening_and_refinement" in o:
            s = o["summary_without_widening_and_refinement"]
            print("  before:", {k: (np.round(v, 3).tolist() if isinstance(v, (float, list)) else v)
                                for k, v in s.items()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
