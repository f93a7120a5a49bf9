"""Table-I style evaluation: ``python -m training.evaluate --model NAME=CKPT ... --test-set NAME=DIR ...
--out DIR [--tta]``.

For each model and test set: mask IoU per image and its mean, and the corner-distance error (px) between
predicted and ground-truth longest-chord endpoints of matched fragments, at the original image size.
Writes report.json (with per-image records) and report.md (the table).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from training.datamodules.datasets import discover, load_sample, split_samples
from training.errors import TransFragInputError
from training.metrics import corner_errors, mask_iou
from training.postprocess import PostprocessParams, extract_fragments


def _pairs(items: list[str], flag: str) -> dict[str, str]:
    out = {}
    for it in items:
        if "=" not in it:
            raise TransFragInputError(f"{flag} {it!r}: expected NAME=PATH")
        k, v = it.split("=", 1)
        out[k] = v
    return out


def evaluate_set(predictor: Any, root: str, split: str | None, layout: str, seed: int) -> dict[str, Any]:
    samples = discover(root, layout)
    if split:  # evaluate only the held-out part of a dataset that was also used for training
        samples = split_samples(samples, seed=seed)[split]
    gt_params = PostprocessParams(min_fragment_area=1, min_speck_area=0, min_hole_area=0)
    records, corner, missed, spurious = [], [], 0, 0
    for s in samples:
        img, gt = load_sample(s)
        res = predictor(img)
        iou = mask_iou(res.mask, gt)
        gt_frags = extract_fragments(gt, gt_params)
        cm = corner_errors([f.mask for f in res.fragments], [f.mask for f in gt_frags])
        corner += cm.errors
        missed, spurious = missed + cm.missed, spurious + cm.spurious
        records.append({"stem": s.stem, "iou": iou, "corner_px": cm.errors, "scene": s.meta.get("scene")})
    ious = [r["iou"] for r in records]
    return {
        "n_images": len(records),
        "mean_iou": float(np.mean(ious)) if ious else float("nan"),
        "corner_px_mean": float(np.mean(corner)) if corner else float("nan"),
        "corner_px_median": float(np.median(corner)) if corner else float("nan"),
        "fragments_matched": len(corner),
        "fragments_missed": missed,
        "fragments_spurious": spurious,
        "per_image": records,
    }


def to_markdown(report: dict[str, Any]) -> str:
    sets = report["test_sets"]
    lines = [
        "| Model | " + " | ".join(f"{s} (IoU)" for s in sets) + " | " + " | ".join(f"{s} (corner px)" for s in sets)
        + " |",
        "|---" * (1 + 2 * len(sets)) + "|",
    ]
    for m, res in report["results"].items():
        ious = " | ".join(f"{res[s]['mean_iou']:.4f}" for s in sets)
        corners = " | ".join(f"{res[s]['corner_px_mean']:.2f}" for s in sets)
        lines.append(f"| {m} | {ious} | {corners} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", action="append", required=True, help="NAME=CHECKPOINT (repeat)")
    ap.add_argument("--test-set", action="append", required=True, help="NAME=DIR (repeat)")
    ap.add_argument("--split", default=None, choices=["train", "val", "test"],
                    help="evaluate only this seeded split of each dir (default: all samples)")
    ap.add_argument("--split-seed", type=int, default=1234)
    ap.add_argument("--layout", default="auto")
    ap.add_argument("--out", required=True)
    ap.add_argument("--tta", action="store_true")
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args(argv)
    try:
        from training.infer.predictor import Predictor

        models, sets = _pairs(args.model, "--model"), _pairs(args.test_set, "--test-set")
        report: dict[str, Any] = {"test_sets": list(sets), "tta": args.tta, "models": {}, "results": {}}
        for mname, ckpt in models.items():
            pred = Predictor.from_checkpoint(ckpt, tta=args.tta, device=args.device)
            report["models"][mname] = pred.source
            report["results"][mname] = {}
            for sname, root in sets.items():
                t0 = time.perf_counter()
                res = evaluate_set(pred, root, args.split, args.layout, args.split_seed)
                res["seconds"] = time.perf_counter() - t0
                report["results"][mname][sname] = res
                print(f"{mname} on {sname}: IoU {res['mean_iou']:.4f}, corner {res['corner_px_mean']:.2f} px")
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "report.json").write_text(json.dumps(report, indent=1, default=str))
        (out / "report.md").write_text(to_markdown(report))
    except TransFragInputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
