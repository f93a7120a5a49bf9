"""Is there a signal in touch that pairs mates? Side presses on fracture faces, mates against strangers.

Diagnosis before building (issue 12, item 2): every fragment of ``--objects`` broken objects (six kinds,
five materials) is side-pressed along its broken outline with the simulated GelSight Mini
(``simworld.face_presses``: the gel vertical against the fracture face, the frame rendered and then
reconstructed as a real one would be, the robot's pose error 0.3 mm / 1 deg). Each press becomes a
face patch (high-passed relief, ``reassembly.face_match``). Then:

* **press pairs of mates**: two presses on the two sides of the same break, overlapping at the true
  pair transform; scored with the small slide search the pose error needs (``at_truth``) and with the
  free face-to-face search a stranger gets (``free``);
* **press pairs of strangers**: presses of fragments that do not touch (same object and other objects),
  placed face to face with the free search (both ways up, any slide up to 8 mm): the best a stranger
  can reach;
* **fragment pairs of mates**: the face score at the true transform (overlap-weighted mean over every
  facing press pair; 0 under 30 mm2 of facing relief). Fragment pairs against strangers are scored at the
  matcher's own transforms in ``bench_exp5_complete.py --faces`` (ROC AUC of true against false pairs).

Controls on the first ``--controls`` objects: the same presses with no face relief (the generator's
smooth sheets only), with half the relief amplitude, and the simulator's ground-truth height (no optics
or reconstruction). ROC AUCs carry 95 % intervals from a bootstrap over objects (pairs of one object are
not independent).

    .venv/bin/python benchmarks/bench_face_signal.py            # 40 objects, JSON + PNG in benchmarks/results/
    .venv/bin/python benchmarks/bench_face_signal.py --quick    # 3 objects, no controls (< 2 min)
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import RESULTS, bootstrap_auc, write_result  # noqa: E402
from core.materials import MATERIALS  # noqa: E402
from reassembly.face_agreement import best_free_agreement, face_score  # noqa: E402
from simworld.face_presses import FacePressConfig, sample_face_presses  # noqa: E402
from simworld.scenes import break_object, gt_pair_transform, true_neighbours  # noqa: E402

KINDS = ("dish", "pane", "bowl", "lid", "cup", "beaker", "wine_glass")


def _stats(xs: list[float]) -> dict:
    a = np.asarray(xs, float)
    if len(a) == 0:
        return {"n": 0}
    return {"n": int(len(a)), "mean": float(a.mean()), "median": float(np.median(a)),
            "p10": float(np.percentile(a, 10)), "p90": float(np.percentile(a, 90))}


def measure(objects: list, presses: dict, rng: np.random.Generator, strangers_per_object: int) -> dict:
    """Scores of mates and strangers over the given objects (index, SimObject) and their presses.

    Strangers come from *other* objects: two fragments of one object that are not listed as neighbours
    may still share a short wall (under ``true_neighbours``' 8 mm), which a 20 mm press can reach.
    """
    keys = ("mate_truth", "mate_free", "stranger_free", "frag_mate_truth")
    out: dict[str, list] = {k: [] for k in keys}
    frag = {f.id: f for _, obj in objects for f in obj.fragments}
    owner = {f.id: oi for oi, obj in objects for f in obj.fragments}
    pressed = [fid for fid in frag if presses[fid]]
    for oi, obj in objects:
        for a, b in true_neighbours(obj.fragments):
            T = gt_pair_transform(frag[a], frag[b])
            fs = face_score(presses[a], presses[b], T)
            if fs.n_pairs:
                out["frag_mate_truth"].append((oi, fs.score if fs.overlap_mm2 >= 30.0 else 0.0))
            for i, j, ag in fs.agreements:
                out["mate_truth"].append((oi, ag.ncc))
                free = best_free_agreement(presses[a][i], presses[b][j])
                if free is not None:
                    out["mate_free"].append((oi, free.ncc))
    for oi, obj in objects:
        own = [f.id for f in obj.fragments if presses[f.id]]
        others = [fid for fid in pressed if owner[fid] != oi]
        if not own or not others:
            continue
        n_done, tries = 0, 0
        while n_done < strangers_per_object and tries < 20 * strangers_per_object:
            tries += 1
            a, b = own[int(rng.integers(len(own)))], others[int(rng.integers(len(others)))]
            ag = best_free_agreement(presses[a][int(rng.integers(len(presses[a])))],
                                     presses[b][int(rng.integers(len(presses[b])))])
            if ag is not None:
                out["stranger_free"].append((oi, ag.ncc))
                n_done += 1
    return out


def summarise(scores: dict, rng: np.random.Generator) -> dict:
    return {
        "press_pairs_at_truth_vs_strangers": bootstrap_auc(scores["mate_truth"], scores["stranger_free"], rng),
        "press_pairs_free_vs_strangers": bootstrap_auc(scores["mate_free"], scores["stranger_free"], rng),

        "ncc": {k: _stats([s for _, s in v]) for k, v in scores.items()},
    }


def press_all(objects: list, rng: np.random.Generator, cfg: FacePressConfig, desc: str,
              coverage: dict | None = None) -> dict:
    frags = [f for _, obj in objects for f in obj.fragments]
    out = {}
    for f in tqdm(frags, desc=desc, unit="frag"):
        rep: dict = {}
        out[f.id] = sample_face_presses(f, rng, cfg, report=rep)
        if coverage is not None:
            coverage[f.id] = rep
    return out


def _coverage_summary(coverage: dict) -> dict:
    """Edge-sampling plan and touched share of the broken outline over all fragments."""
    reps = [r for r in coverage.values() if r.get("broken_length_mm", 0) > 0]
    if not reps:
        return {"fragments": 0}
    meas = np.array([r["measured_coverage"] for r in reps])
    w = np.array([r["broken_length_mm"] for r in reps])
    return {"fragments": len(reps), "planned_coverage_mean": float(np.mean([r["planned_coverage"] for r in reps])),
            "measured_coverage_mean": float(meas.mean()), "measured_coverage_length_weighted": float((meas * w).sum()
                                                                                                     / w.sum()),
            "measured_coverage_p10": float(np.percentile(meas, 10)),
            "fragments_at_or_above_80pct": float((meas >= 0.8).mean()),
            "grasps_per_fragment": float(np.mean([r["grasps"] for r in reps])),
            "presses_per_fragment": float(np.mean([r["presses"] for r in reps])),
            "rig_seconds_per_fragment": float(np.mean([r["rig_seconds"] for r in reps]))}


def _hist_panel(groups: list[tuple[str, list[float], tuple[int, int, int]]], xlabel: str,
                size: tuple[int, int] = (520, 360)) -> np.ndarray:
    """Overlaid normalised histograms on [-0.2, 1] drawn with OpenCV (no plotting dependency)."""
    import cv2

    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    x0, x1, y0, y1 = 40, w - 10, h - 40, 30
    bins = np.linspace(-0.2, 1.0, 49)
    hists = [np.histogram(v, bins)[0] / max(len(v), 1) for _, v, _ in groups]
    top = max((hh.max() for hh in hists), default=1.0) or 1.0
    for (_, _, col), hh in zip(groups, hists, strict=True):
        pts = [(int(x0 + (x1 - x0) * (i + 0.5) / len(hh)), int(y0 - (y0 - y1) * c / top)) for i, c in enumerate(hh)]
        cv2.polylines(img, [np.array(pts, np.int32)], False, col, 2, cv2.LINE_AA)
    cv2.line(img, (x0, y0), (x1, y0), (0, 0, 0), 1)
    for t in (-0.2, 0.0, 0.2, 0.4, 0.6, 0.8, 1.0):
        x = int(x0 + (x1 - x0) * (t + 0.2) / 1.2)
        cv2.line(img, (x, y0), (x, y0 + 4), (0, 0, 0), 1)
        cv2.putText(img, f"{t:.1f}", (x - 12, y0 + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, xlabel, (x0, h - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    for k, (label, vals, col) in enumerate(groups):
        cv2.putText(img, f"{label} (n={len(vals)})", (x0 + 5, y1 + 14 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.42, col, 1,
                    cv2.LINE_AA)
    return img


def plot(scores: dict, path: Path, title: str) -> None:
    import cv2

    red, green, blue = (40, 40, 200), (40, 150, 40), (200, 90, 30)
    left = _hist_panel([("mates, true transform", [s for _, s in scores["mate_truth"]], green),
                        ("mates, free search", [s for _, s in scores["mate_free"]], blue),
                        ("strangers, free search", [s for _, s in scores["stranger_free"]], red)],
                       "NCC of relief A with -relief B, press pairs")
    right = _hist_panel([("mate pairs, true transform", [s for _, s in scores["frag_mate_truth"]], green)],
                        "fragment-pair face score (0: under 30 mm2 of facing relief)")
    img = np.concatenate([left, right], axis=1)
    img = np.concatenate([np.full((24, img.shape[1], 3), 255, np.uint8), img], axis=0)
    cv2.putText(img, title, (10, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    tmp = path.with_suffix(".tmp.png")
    if not cv2.imwrite(str(tmp), img):
        raise OSError(f"could not write {path}")
    tmp.replace(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", type=int, default=40)
    ap.add_argument("--seed", type=int, default=2026, help="benchmark seed (tuning used seed 5; keep them apart)")
    ap.add_argument("--strangers", type=int, default=100, help="stranger press pairs per object")
    ap.add_argument("--controls", type=int, default=8, help="objects re-pressed for the control conditions")
    ap.add_argument("--quick", action="store_true", help="3 objects, no controls")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    n_obj, n_ctrl = (3, 0) if args.quick else (args.objects, args.controls)
    rng = np.random.default_rng(args.seed)
    objects = []
    for k in tqdm(range(n_obj), desc="break", unit="obj"):
        kind, material = KINDS[k % len(KINDS)], MATERIALS[k % len(MATERIALS)]
        obj = break_object(f"{kind}_{material}_{k}", kind, material, rng, "complete", 0.25, (4, 6),
                           orientation="flat")
        objects.append((k, obj))
    cfg = FacePressConfig()
    coverage: dict = {}
    presses = press_all(objects, rng, cfg, "side presses", coverage)
    scores = measure(objects, presses, rng, args.strangers)
    figures: dict = {
        "seed": args.seed, "objects": n_obj,
        "kinds": sorted({obj.kind for _, obj in objects}), "materials": sorted({obj.material for _, obj in objects}),
        "fragments": sum(len(obj.fragments) for _, obj in objects),
        "presses": sum(len(v) for v in presses.values()),
        "press_config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(cfg).items()
                         if k not in ("sim", "face", "plan")},
        "edge_sampling": vars(cfg.plan), "coverage": _coverage_summary(coverage),
        "face_config": vars(cfg.face),
        "relief": {"model": "datagen.geometry.relief (an assumption: hackle / rib marks)",
                   "amplitude_mm": {obj.material: obj.meta["relief"]["amplitude_mm"] for _, obj in objects}},
        "main": summarise(scores, np.random.default_rng(args.seed + 1)),
    }
    out_dir = args.out or RESULTS
    out_dir.mkdir(parents=True, exist_ok=True)
    name = "face_signal_quick" if args.quick else "face_signal"
    plot(scores, out_dir / f"{name}.png", f"face relief NCC, {n_obj} objects, seed {args.seed}")
    if n_ctrl:
        ctrl_objs = objects[:n_ctrl]
        controls = {}
        conditions = (("no_relief", replace(cfg, relief=False)),
                      ("ground_truth_height", replace(cfg, reconstruct=False)))
        for label, c in conditions:
            pr = press_all(ctrl_objs, np.random.default_rng(args.seed + 7), c, label)
            controls[label] = summarise(measure(ctrl_objs, pr, np.random.default_rng(args.seed + 8), args.strangers),
                                        np.random.default_rng(args.seed + 1))
        # Half the relief amplitude on the same fragments (same meshes and poses).
        for _, obj in ctrl_objs:
            half = replace(obj.fragments[0].meta["relief"], amplitude_mm=0.5 * obj.meta["relief"]["amplitude_mm"])
            for f in obj.fragments:
                f.meta["relief"] = half
        pr = press_all(ctrl_objs, np.random.default_rng(args.seed + 7), cfg, "half relief")
        controls["half_relief_amplitude"] = summarise(measure(ctrl_objs, pr, np.random.default_rng(args.seed + 8),
                                                              args.strangers), np.random.default_rng(args.seed + 1))
        # The same control objects with the main condition, for a side-by-side reading.
        sub = {k: [(o, s) for o, s in v if o < n_ctrl] for k, v in scores.items()}
        controls["main_on_control_objects"] = summarise(sub, np.random.default_rng(args.seed + 1))
        figures["controls"] = {"objects": n_ctrl, **controls}
    path = write_result(name, figures, out_dir)
    m = figures["main"]
    print(f"wrote {path}")
    for k in ("press_pairs_at_truth_vs_strangers", "press_pairs_free_vs_strangers"):
        print(f"  {k}: AUC {m[k]['auc']:.3f} [{m[k]['ci95'][0]:.3f}, {m[k]['ci95'][1]:.3f}] "
              f"({m[k]['n_pos']} vs {m[k]['n_neg']})")
    for label, c in figures.get("controls", {}).items():
        if isinstance(c, dict):
            print(f"  control {label}: press AUC {c['press_pairs_at_truth_vs_strangers']['auc']:.3f}, "
                  f"free AUC {c['press_pairs_free_vs_strangers']['auc']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
