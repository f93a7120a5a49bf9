"""Table-I style evaluation: ``python -m training.evaluate --model NAME=CKPT ... --test-set NAME=DIR ...
--out DIR [--tta]``, or over the suite that ``benchmarks/make_seg_testsets.py`` renders:

    python -m training.evaluate --suite data/seg_budget --model transfragnet=a.ckpt --model reference=b.ckpt \
        [--models-from benchmarks/results/seg_budget.json] --out reports/table1 [--max-images N]

For each model and test set: mask IoU per image and its mean, and the corner-distance error (px) between
predicted and ground-truth longest-chord endpoints of matched fragments, at the original image size.
``--suite ROOT`` reads ``ROOT/testsets.json`` and adds the sets ``synthetic`` (held-out scenes),
``backgrounds`` (held-out backgrounds) and ``illum_<lux>`` (one per illumination level), pooled into the
column ``illumination``; ``--group NAME=SET,SET`` pools any sets the same way (all their images together).
Writes report.json (with per-image records, each set's generator seeds and lux) and report.md (table I,
then one sub-table per group, e.g. IoU and corner error per lux level).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from core import cli
from core.postprocess import PostprocessParams, extract_fragments
from training import fileio
from training.datamodules.datasets import discover, load_sample, split_samples
from training.errors import TransFragInputError
from training.metrics import corner_errors, mask_iou

# make_seg_testsets.py set names -> report column names (the train set is never evaluated)
SUITE_NAMES = {"test_synthetic": "synthetic", "test_backgrounds": "backgrounds"}
ILLUM_PREFIX = "test_illum_"


def _pairs(items: list[str], flag: str) -> dict[str, str]:
    out = {}
    for it in items:
        if "=" not in it:
            raise TransFragInputError(f"{flag} {it!r}: expected NAME=PATH")
        k, v = it.split("=", 1)
        out[k] = v
    return out


def evaluate_set(predictor: Any, root: str, split: str | None, layout: str, seed: int,
                 max_images: int | None = None) -> dict[str, Any]:
    samples = discover(root, layout)
    if split:  # evaluate only the held-out part of a dataset that was also used for training
        samples = split_samples(samples, seed=seed)[split]
    if max_images:  # the first N in sorted-stem order, so a quick run sees the same images every time
        samples = samples[:max_images]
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
        records.append({"stem": s.stem, "iou": iou, "corner_px": cm.errors, "missed": cm.missed,
                        "spurious": cm.spurious, "scene": s.meta.get("scene"),
                        "mean_brightness": (s.meta.get("render") or {}).get("mean_brightness")})
    return summarize(records)


def summarize(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean IoU over images and corner error over all matched fragments of ``records``.

    Also used to pool several sets (a group), so that a group's figure weighs every image equally.
    """
    ious = [r["iou"] for r in records]
    corner = [e for r in records for e in r["corner_px"]]
    return {
        "n_images": len(records),
        "mean_iou": float(np.mean(ious)) if ious else float("nan"),
        "corner_px_mean": float(np.mean(corner)) if corner else float("nan"),
        "corner_px_median": float(np.median(corner)) if corner else float("nan"),
        "fragments_matched": len(corner),
        "fragments_missed": int(sum(r.get("missed", 0) for r in records)),
        "fragments_spurious": int(sum(r.get("spurious", 0) for r in records)),
        "per_image": records,
    }


def suite_sets(root: str | Path) -> tuple[dict[str, str], dict[str, list[str]], dict[str, dict[str, Any]]]:
    """Test sets, groups and per-set info from ``ROOT/testsets.json`` (written by make_seg_testsets.py).

    Illumination levels are ordered dim to bright and pooled into the group ``illumination``.
    """
    root = Path(root)
    path = root / "testsets.json"
    if not path.is_file():
        raise TransFragInputError(f"--suite {root}: no testsets.json (render it with benchmarks/make_seg_testsets.py)")
    doc = _read_json(path, "--suite")
    entries = doc.get("sets") or {}
    if not isinstance(entries, dict) or not all(isinstance(e, dict) for e in entries.values()):
        raise TransFragInputError(f"--suite {path}: 'sets' must map set names to objects")
    for name, e in entries.items():
        if name.startswith(ILLUM_PREFIX) and not _is_number(e.get("lux")):
            raise TransFragInputError(f"--suite {path}: sets.{name}.lux must be a number, got {e.get('lux')!r}")
    sets: dict[str, str] = {}
    info: dict[str, dict[str, Any]] = {}
    for name in ("test_synthetic", "test_backgrounds"):
        if name in entries:
            sets[SUITE_NAMES[name]] = str(root / name)
            info[SUITE_NAMES[name]] = entries[name]
    illum = sorted((n for n in entries if n.startswith(ILLUM_PREFIX)), key=lambda n: float(entries[n].get("lux", 0)))
    for name in illum:
        col = f"illum_{int(float(entries[name]['lux']))}"
        sets[col] = str(root / name)
        info[col] = entries[name]
    if not sets:
        raise TransFragInputError(f"{path}: lists no test sets")
    groups = {"illumination": [f"illum_{int(float(entries[n]['lux']))}" for n in illum]} if illum else {}
    return sets, groups, info


def _is_number(v: Any) -> bool:
    if isinstance(v, bool) or not isinstance(v, int | float | str):
        return False
    try:
        return math.isfinite(float(v))
    except ValueError:
        return False


def _read_json(path: Path, flag: str) -> dict[str, Any]:
    """A JSON object from ``path``, or one line naming the flag and file."""
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as e:
        raise TransFragInputError(f"{flag} {path}: cannot be read ({e})") from None
    except json.JSONDecodeError as e:
        raise TransFragInputError(f"{flag} {path}: invalid JSON ({e.msg} at line {e.lineno})") from None
    if not isinstance(doc, dict):
        raise TransFragInputError(f"{flag} {path}: expected a JSON object, got {type(doc).__name__}")
    return doc


def models_from_results(path: str | Path) -> dict[str, str]:
    """NAME -> checkpoint from a ``benchmarks/bench_seg_budget.py`` result file (paths relative to the repo)."""
    p = Path(path)
    if not p.is_file():
        raise TransFragInputError(f"--models-from {p}: no such file")
    results = (_read_json(p, "--models-from").get("figures") or {}).get("results") or {}
    if not isinstance(results, dict) or not all(isinstance(r, dict) for r in results.values()):
        raise TransFragInputError(f"--models-from {p}: figures.results must map model names to objects")
    repo = Path(__file__).resolve().parents[1]
    out = {}
    for name, res in results.items():
        if "checkpoint" not in res:
            raise TransFragInputError(f"--models-from {p}: results.{name} has no checkpoint")
        ck = Path(res["checkpoint"])
        out[name] = str(ck if ck.is_absolute() else repo / ck)
    return out


def _dataset_seeds(root: str) -> list[int]:
    """Generator seeds of a rendered set (from its meta files), for the report's provenance."""
    seeds = set()
    for p in Path(root).glob("meta/*.json"):
        try:
            seeds.add(int(json.loads(p.read_text()).get("global_seed")))
        except (TypeError, ValueError):
            continue
    return sorted(seeds)


def _num(v: Any, fmt: str) -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def _matched(res: dict[str, Any]) -> str:
    """' (matched/ground-truth fragments)': a corner error over 2 of 30 fragments means little."""
    if "fragments_matched" not in res:
        return ""
    m = int(res["fragments_matched"])
    return f" ({m}/{m + int(res.get('fragments_missed', 0))})"


def _table(report: dict[str, Any], cols: list[str], labels: dict[str, str]) -> list[str]:
    lines = [
        "| Model | " + " | ".join(f"{labels.get(s, s)} (IoU)" for s in cols) + " | "
        + " | ".join(f"{labels.get(s, s)} (corner px)" for s in cols) + " |",
        "|---" * (1 + 2 * len(cols)) + "|",
    ]
    for m, res in report["results"].items():
        ious = " | ".join(_num(res[s]["mean_iou"], ".4f") for s in cols)
        corners = " | ".join(_num(res[s]["corner_px_mean"], ".2f") + _matched(res[s]) for s in cols)
        lines.append(f"| {m} | {ious} | {corners} |")
    return lines


def to_markdown(report: dict[str, Any]) -> str:
    """Table I (ungrouped sets, then one pooled column per group), then one sub-table per group."""
    sets, groups = report["test_sets"], report.get("groups") or {}
    members = {s for g in groups.values() for s in g}
    info = report.get("test_set_info") or {}
    labels = {s: f"{s} ({info[s]['lux']:g} lx)" for s in sets if isinstance(info.get(s, {}).get("lux"), int | float)}
    main_cols = [s for s in sets if s not in members] + list(groups)
    lines = _table(report, main_cols, {})
    for g, cols in groups.items():
        lines += ["", f"**{g}** (per set; the `{g}` column above pools their images)", ""]
        lines += _table(report, cols, labels)
    notes = []
    for s in sets:
        i = info.get(s, {})
        bits = [f"{i.get('n_images_evaluated', '?')} images", f"generator seeds {i.get('dataset_seeds', '?')}"]
        if i.get("mean_brightness") is not None:
            bits.append(f"mean brightness {i['mean_brightness']:.3f}")
        notes.append(f"- {s}: " + ", ".join(bits))
    for m, src in (report.get("models") or {}).items():
        notes.append(f"- {m}: training seed {src.get('seed')}, checkpoint sha256 {str(src.get('sha256'))[:12]}")
    if notes:
        lines += ["", f"IoU: mean over images; corner px: mean over matched fragments (matched/ground-truth "
                      "fragments; n/a: none matched); "
                      f"TTA {'on' if report.get('tta') else 'off'}.", "", *notes]
    return "\n".join(lines) + "\n"


def finite_json(obj: Any) -> Any:
    """NaN -> None, so that report.json is strict JSON (a set where no fragment matched has no corner error)."""
    if isinstance(obj, float) and math.isnan(obj):
        return None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [finite_json(v) for v in obj]
    return obj


def main(argv: list[str] | None = None) -> int:
    ap = cli.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", action="append", default=[], help="NAME=CHECKPOINT (repeat)")
    ap.add_argument("--models-from", action="append", default=[],
                    help="a benchmarks/bench_seg_budget.py result JSON: evaluate its checkpoints (repeat)")
    ap.add_argument("--test-set", action="append", default=[], help="NAME=DIR (repeat)")
    ap.add_argument("--suite", default=None, help="a make_seg_testsets.py root: its test sets and groups")
    ap.add_argument("--group", action="append", default=[], help="NAME=SET,SET: pool these sets into a column")
    ap.add_argument("--max-images", type=int, default=None, help="evaluate at most N images per set")
    ap.add_argument("--split", default=None, choices=["train", "val", "test"],
                    help="evaluate only this seeded split of each dir (default: all samples)")
    ap.add_argument("--split-seed", type=int, default=1234)
    ap.add_argument("--layout", default="auto")
    ap.add_argument("--out", required=True)
    ap.add_argument("--tta", action="store_true")
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args(argv)
    out: Path | None = None
    created = False
    try:
        from training.infer.predictor import Predictor

        if args.max_images is not None and args.max_images < 1:
            # 0 used to mean "all" and -1 silently dropped the last image of every set
            raise TransFragInputError(f"--max-images={args.max_images}: must be >= 1 (omit it for all images)")

        models: dict[str, str] = {}
        for path in args.models_from:
            models.update(models_from_results(path))
        models.update(_pairs(args.model, "--model"))  # an explicit --model wins over --models-from
        sets, groups, info = suite_sets(args.suite) if args.suite else ({}, {}, {})
        sets = {**sets, **_pairs(args.test_set, "--test-set")}
        for g, spec in _pairs(args.group, "--group").items():
            groups[g] = [s for s in spec.split(",") if s]
        if not models:
            raise TransFragInputError("no model: give --model NAME=CHECKPOINT or --models-from RESULT.json")
        if not sets:
            raise TransFragInputError("no test set: give --test-set NAME=DIR or --suite ROOT")
        for g, members in groups.items():
            unknown = [s for s in members if s not in sets]
            if unknown or not members:
                raise TransFragInputError(f"--group {g}: unknown test set {unknown[0] if unknown else '(empty)'!r}")
            if g in sets:
                raise TransFragInputError(f"--group {g}: the name is already a test set")
        if args.split_seed < 0:
            raise TransFragInputError(f"--split-seed={args.split_seed}: must be an integer >= 0")
        for sname, d in sets.items():  # before any model is loaded: a typo must not cost an evaluation
            if not Path(d).is_dir():
                raise TransFragInputError(f"--test-set {sname}={d}: no such directory")
            try:
                discover(d, args.layout)
            except TransFragInputError as e:  # the data module's message names data.root; say which set
                raise TransFragInputError(f"--test-set {sname}: {e}") from None
        for mname, ckpt in models.items():
            if not Path(ckpt).expanduser().is_file():
                raise TransFragInputError(f"--model {mname}={ckpt}: no such file")
        out, created = fileio.ensure_dir(args.out, "--out")
        set_info = {s: {"dir": d, "dataset_seeds": _dataset_seeds(d),
                        **{k: v for k, v in info.get(s, {}).items() if k in ("role", "lux", "environment.strength",
                                                                             "lights.power", "background_ids",
                                                                             "environment_ids")}}
                    for s, d in sets.items()}
        report: dict[str, Any] = {"test_sets": list(sets), "groups": groups, "test_set_info": set_info,
                                  "tta": args.tta, "split": args.split, "split_seed": args.split_seed,
                                  "max_images": args.max_images, "models": {}, "results": {}}
        for mname, ckpt in models.items():
            pred = Predictor.from_checkpoint(ckpt, tta=args.tta, device=args.device)
            report["models"][mname] = pred.source
            report["results"][mname] = {}
            for sname, root in sets.items():
                t0 = time.perf_counter()
                res = evaluate_set(pred, root, args.split, args.layout, args.split_seed, args.max_images)
                res["seconds"] = time.perf_counter() - t0
                report["results"][mname][sname] = res
                set_info[sname]["n_images_evaluated"] = res["n_images"]
                bright = [r["mean_brightness"] for r in res["per_image"] if r.get("mean_brightness") is not None]
                set_info[sname]["mean_brightness"] = float(np.mean(bright)) if bright else None
                print(f"{mname} on {sname}: IoU {res['mean_iou']:.4f}, corner {res['corner_px_mean']:.2f} px",
                      flush=True)
            for g, members in groups.items():
                pooled = summarize([r for s in members for r in report["results"][mname][s]["per_image"]])
                pooled.pop("per_image")  # already under each member set
                pooled["members"] = members
                report["results"][mname][g] = pooled
                print(f"{mname} on {g} (pooled): IoU {pooled['mean_iou']:.4f}, "
                      f"corner {pooled['corner_px_mean']:.2f} px", flush=True)
        # Both files or neither: staged next to their final names, renamed only once both are written.
        report_json = fileio.json_text(finite_json(report), str(out / "report.json"), indent=1, default=str)
        staged = [fileio.stage_bytes(out / "report.json", report_json.encode())]
        try:
            staged.append(fileio.stage_bytes(out / "report.md", to_markdown(report).encode()))
            fileio.commit(staged[0], out / "report.json")
            fileio.commit(staged[1], out / "report.md")
        except TransFragInputError:
            fileio.discard(*staged)
            raise
    except TransFragInputError as e:
        if out is not None and created:
            fileio.remove_if_empty(out)
        return cli.report(e)
    return 0


if __name__ == "__main__":
    sys.exit(main())
