"""`make demo` over many seeds, clean and with mask noise: the issue-12 demo figures as one resumable script.

    python benchmarks/bench_demo_seeds.py --seeds 0-4 [--modes clean noisy] [--work outputs/bench_demo]
                                          [--name demo_seeds] [--demo-arg=--match-set --demo-arg=F=V ...]

Each seed's scene is generated once (``python -m hardware.demo --oracle --seed N --out WORK/scenes/sN``: the
Blender render and the sim rig's ground truth); every mode then reruns the demo on that scene
(``--dataset WORK/scenes/sN/scene``, into ``WORK/NAME/MODE/sN``), ``noisy`` with ``--mask-noise-mm 0.75``
on the index image and the table.
A run whose ``report.json`` exists with the same demo arguments is kept, so a killed job resumes where it
stopped; a run of other arguments is redone.  Nothing here is timed: the demo's own stage times are in each
report.

Figures per mode, from the runs' ``report.json`` (``hardware.sim.report``): pieces within 1 mm / 2 deg of the
truth, the same for matching alone (stored records against the truth in the index frame), each piece's
alignment to its record, and the pair-score AUC of mates against strangers; every share with a 95 % interval
from resampling seeds (a cluster bootstrap: the pieces of one scene are not independent).  Writes
``benchmarks/results/<name>.json`` and ``<name>.png`` (every run's report picture, a row per seed).

``--pool NAME ...`` runs nothing and pools earlier results (say one per ``--index-relief-draw``) into ``--name``:
a seed's runs stay one cluster of the bootstrap, since they share the scene's geometry.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import RESULTS, bootstrap_auc, bootstrap_share, parse_seeds, write_result  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MODES: dict[str, list[str]] = {"clean": [], "noisy": ["--mask-noise-mm", "0.75"]}


def _demo(args: list[str], log: Path) -> None:
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("w") as fh:
        rc = subprocess.run([sys.executable, "-m", "hardware.demo", "--oracle", "-q", *args], cwd=ROOT,
                            stdout=fh, stderr=subprocess.STDOUT, check=False).returncode
    if rc != 0:
        raise SystemExit(f"error: demo run failed (exit {rc}), see {log}")


def check_scene_args(work: Path, scene_args: list[str]) -> None:
    """WORK's scenes are made with one set of ``--scene-arg``s: record it, or refuse another."""
    stamp = work / "scenes" / "scene_args.json"
    if stamp.is_file():
        made = json.loads(stamp.read_text())
    else:  # scenes made before the stamp existed were made without arguments
        made = [] if any((work / "scenes").glob("s*/scene")) else scene_args
    if made != scene_args:
        raise SystemExit(f"error: --work {work}: its scenes were made with --scene-arg {made}, not {scene_args}; "
                         "use another --work")
    stamp.parent.mkdir(parents=True, exist_ok=True)
    stamp.write_text(json.dumps(scene_args))


def run_one(work: Path, name: str, seed: int, mode: str, demo_args: list[str],
            scene_args: list[str] | None = None) -> dict[str, Any]:
    """The report of one demo run (``WORK/NAME/MODE/sN``), reused when it exists with the same arguments.
    ``scene_args``: passed to the run that makes the seed's scene (``check_scene_args`` keeps WORK to one set)."""
    scene = work / "scenes" / f"s{seed}"
    if not (scene / "scene").is_dir() or not (scene / "report.json").is_file():
        shutil.rmtree(scene, ignore_errors=True)  # a killed run's half folder: the demo wants a fresh database
        _demo(["--seed", str(seed), "--out", str(scene), *(scene_args or [])], work / "scenes" / f"s{seed}.log")
    out = work / name / mode / f"s{seed}"
    args = ["--dataset", str(scene / "scene"), "--seed", str(seed), "--out", str(out), *MODES[mode], *demo_args]
    stamp = out / "bench_args.json"
    if (out / "report.json").is_file() and stamp.is_file() and json.loads(stamp.read_text()) == args:
        return json.loads((out / "report.json").read_text())
    shutil.rmtree(out, ignore_errors=True)
    _demo(args, work / name / mode / f"s{seed}.log")
    stamp.write_text(json.dumps(args))  # last: a run killed before this is redone
    return json.loads((out / "report.json").read_text())


def seed_row(rep: dict[str, Any]) -> dict[str, Any]:
    """One run's figures: placement and matching-alone counts, alignment, and its graded pairs."""
    p, m = rep["placement"], rep.get("matching_in_index_frame") or {}
    pairs = (rep.get("pairs") or {}).get("per_pair") or []
    return {"within": int(p["within_1mm_2deg"]), "expected": int(p["expected_placements"]),
            "matching_within": int(m.get("within_1mm_2deg", 0)), "placeable": int(m.get("placeable", 0)),
            "alignment_median_rms_mm": (rep.get("alignment") or {}).get("median_rms_mm"),
            # every placed piece's error against the truth: how near the tolerance the misses lie
            "errors": [[float(q["translation_mm"]), float(q["rotation_deg"])] for q in p.get("per_fragment") or []],
            "mates": [float(q["total"]) for q in pairs if q.get("grade") == "mate"],
            "strangers": [float(q["total"]) for q in pairs if q.get("grade") == "stranger"]}


def summarise(rows: dict[int, dict[str, Any]], rng: np.random.Generator) -> dict[str, Any]:
    """Pooled shares over the seeds with seed-cluster bootstrap intervals."""
    seeds = sorted(rows)
    placed = {s: (rows[s]["within"], rows[s]["expected"]) for s in seeds}
    matched = {s: (rows[s]["matching_within"], rows[s]["placeable"]) for s in seeds}
    # Placed within the tolerance against the pieces anyone could place: a piece none of whose mates is on
    # the table (the generator drops pieces under its 20 mm minimum) is in "expected" but has no mate.
    of_placeable = {s: (min(rows[s]["within"], rows[s]["placeable"]), rows[s]["placeable"]) for s in seeds}
    own_rng = np.random.default_rng(rng.bit_generator.seed_seq.spawn(1)[0])
    w, n = sum(v[0] for v in placed.values()), sum(v[1] for v in placed.values())
    mw, mn = sum(v[0] for v in matched.values()), sum(v[1] for v in matched.values())
    pw = sum(v[0] for v in of_placeable.values())
    al = [rows[s]["alignment_median_rms_mm"] for s in seeds if rows[s]["alignment_median_rms_mm"] is not None]
    pos = [(s, v) for s in seeds for v in rows[s]["mates"]]
    neg = [(s, v) for s in seeds for v in rows[s]["strangers"]]
    return {
        "placed": f"{w} of {n}", "placed_share": w / n if n else None, "placed_ci95": bootstrap_share(placed, rng),
        "placed_of_placeable": f"{pw} of {mn}", "placed_of_placeable_share": pw / mn if mn else None,
        # its own stream (spawned: the other intervals' draws, and so the earlier results, stay as they were)
        "placed_of_placeable_ci95": bootstrap_share(of_placeable, own_rng),
        "matching_alone": f"{mw} of {mn}", "matching_alone_share": mw / mn if mn else None,
        "matching_alone_ci95": bootstrap_share(matched, rng),
        "alignment_median_rms_mm_per_seed": {"median": float(np.median(al)) if al else None,
                                             "min": min(al) if al else None, "max": max(al) if al else None},
        "pair_auc_mates_vs_strangers": bootstrap_auc(pos, neg, rng) if pos and neg else None,
        "placement_error": _error_quantiles([e for s in seeds for e in rows[s]["errors"]]),
        "per_seed": {str(s): {k: v for k, v in rows[s].items() if k not in ("mates", "strangers", "errors")}
                     for s in seeds},
        "pairs": {"mates": len(pos), "strangers": len(neg)},
    }


def _error_quantiles(errors: list[list[float]]) -> dict[str, Any] | None:
    """Quantiles of the placed pieces' errors, and the shares within the tolerance and within twice it."""
    if not errors:
        return None
    e = np.asarray(errors, float)
    q = {f"p{k}": [float(np.percentile(e[:, 0], k)), float(np.percentile(e[:, 1], k))] for k in (25, 50, 75)}
    return {"n": len(e), "quantiles_mm_deg": q,
            "share_within_1mm_2deg": float(np.mean((e[:, 0] <= 1.0) & (e[:, 1] <= 2.0))),
            "share_within_2mm_4deg": float(np.mean((e[:, 0] <= 2.0) & (e[:, 1] <= 4.0)))}


def merge_rows(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """One seed's runs of several relief draws (or settings) as one cluster: counts summed, pair scores
    pooled, the alignment the median of the runs' medians."""
    al = [r["alignment_median_rms_mm"] for r in rows if r["alignment_median_rms_mm"] is not None]
    out: dict[str, Any] = {k: sum(r[k] for r in rows) for k in ("within", "expected", "matching_within", "placeable")}
    out["alignment_median_rms_mm"] = float(np.median(al)) if al else None
    out["errors"] = [v for r in rows for v in r["errors"]]
    out["mates"] = [v for r in rows for v in r["mates"]]
    out["strangers"] = [v for r in rows for v in r["strangers"]]
    out["runs"] = len(rows)
    return out


def pool(names: list[str], modes: list[str]) -> tuple[list[int], dict[str, dict[int, dict[str, Any]]]]:
    """The runs of earlier results (``RESULTS/<name>.json``), merged per seed: a seed's scene is one cluster
    whatever relief draws ran on it."""
    per: dict[str, dict[int, list[dict[str, Any]]]] = {m: {} for m in modes}
    for name in names:
        path = RESULTS / f"{name}.json"
        if not path.is_file():
            raise SystemExit(f"error: --pool: {path} does not exist (run bench_demo_seeds.py --name {name} first)")
        fig = json.loads(path.read_text())["figures"]
        for m in modes:
            if m not in fig["modes"]:
                raise SystemExit(f"error: --pool: {path} has no {m!r} runs")
            for s in fig["seeds"]:
                rep = Path(fig["runs"]) / m / f"s{s}" / "report.json"
                if not rep.is_file():
                    raise SystemExit(f"error: --pool: {rep} is missing (its runs were moved or deleted)")
                per[m].setdefault(int(s), []).append(seed_row(json.loads(rep.read_text())))
    seeds = sorted({s for m in modes for s in per[m]})
    return seeds, {m: {s: merge_rows(v) for s, v in per[m].items()} for m in modes}


def contact_sheet(runs: Path, seeds: list[int], modes: list[str], png: Path, tile_w: int = 480) -> Path | None:
    """Every run's report picture, a row per seed and a column per mode."""
    import cv2

    rows = []
    for s in seeds:
        tiles = []
        for mode in modes:
            img = cv2.imread(str(runs / mode / f"s{s}" / "report.png"), cv2.IMREAD_COLOR)
            if img is None:
                img = np.full((tile_w * 3 // 4, tile_w, 3), 255, np.uint8)
            img = cv2.resize(img, (tile_w, max(1, round(img.shape[0] * tile_w / img.shape[1]))))
            cv2.putText(img, f"seed {s} {mode}", (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 200), 2)
            tiles.append(img)
        h = max(t.shape[0] for t in tiles)
        rows.append(np.hstack([np.pad(t, ((0, h - t.shape[0]), (0, 0), (0, 0)), constant_values=255)
                               for t in tiles]))
    if not rows:
        return None
    png.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(png), np.vstack(rows))
    return png


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="0-4", help="N-M or a comma list (default 0-4, the report seeds)")
    ap.add_argument("--modes", nargs="+", default=list(MODES), choices=list(MODES))
    ap.add_argument("--work", type=Path, default=ROOT / "outputs" / "bench_demo",
                    help="WORK/scenes/sN: each seed's scene, shared by every mode and --name; "
                         "WORK/NAME/MODE/sN: the runs")
    ap.add_argument("--name", default="demo_seeds", help="result file name (benchmarks/results/<name>.json)")
    ap.add_argument("--demo-arg", action="append", default=[], dest="demo_args",
                    help="passed to every demo run, e.g. --demo-arg=--match-set --demo-arg=face_propose_slide_mm=6")
    ap.add_argument("--scene-arg", action="append", default=[], dest="scene_args",
                    help="passed to the run that makes each seed's scene, e.g. --scene-arg=--fragments "
                         "--scene-arg=5 --scene-arg=9 (a WORK holds scenes of one set only)")
    ap.add_argument("--boot-seed", type=int, default=0, help="the bootstrap's generator")
    ap.add_argument("--pool", nargs="+", metavar="NAME",
                    help="run nothing: pool the runs of these earlier results (e.g. one per relief draw) into "
                         "--name, a seed's runs one cluster")
    a = ap.parse_args(argv)
    if a.pool:
        seeds, rows = pool(a.pool, a.modes)
        source: dict[str, Any] = {"pooled_from": a.pool}
    else:
        seeds = parse_seeds(a.seeds)
        a.work = a.work.resolve()  # the demo runs from the repository root
        rows = {m: {} for m in a.modes}
        check_scene_args(a.work, a.scene_args)
        jobs = [(s, m) for s in seeds for m in a.modes]
        for s, m in tqdm(jobs, desc="demo runs", unit="run"):
            rows[m][s] = seed_row(run_one(a.work, a.name, s, m, a.demo_args, a.scene_args))
        source = {"demo_args": a.demo_args, "scene_args": a.scene_args, "runs": str(a.work / a.name)}
    rng = np.random.default_rng(a.boot_seed)
    figures: dict[str, Any] = {"seeds": seeds, **source, "boot_seed": a.boot_seed, "tolerance": "1 mm / 2 deg",
                               "modes": {m: {"demo_flags": MODES[m], **summarise(rows[m], rng)} for m in a.modes}}
    if not a.pool:
        png = contact_sheet(a.work / a.name, seeds, a.modes, RESULTS / f"{a.name}.png")
        figures["picture"] = str(png) if png else None
    out = write_result(a.name, figures)
    for m in a.modes:
        f = figures["modes"][m]
        print(f"{m}: placed {f['placed']} CI95 {f['placed_ci95']} ({f['placed_of_placeable']} placeable); "
              f"matching alone {f['matching_alone']} "
              f"CI95 {f['matching_alone_ci95']}; per seed "
              + ", ".join(f"{s}: {r['within']}/{r['expected']}" for s, r in f["per_seed"].items()))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
