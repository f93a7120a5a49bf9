"""Re-plan finished demo runs with other matcher settings, on what each run logged.

A demo run (``python -m hardware.demo``, e.g. under ``bench_demo_seeds.py``'s WORK/NAME/MODE/sN) keeps its
database (the index records: outlines, broken labels, face patches) and every rig step's result (masks,
grasps, touches, identities). The stored-data plan depends on nothing else, so this script calls the
planner again on those inputs with ``--match-set FIELD=VALUE`` over its MatchConfig, and scores the new
plan where it is made, between the records (``matching_in_index_frame``), and its record pairs (pair AUC
of mates against strangers, mates matched right). The grades come from the run's own report (stage 1's
truth). It takes the plan step's seconds per run, not the index stage's minute, so a matcher setting can
be screened on many runs before a full ``bench_demo_seeds.py`` run measures it on the table.

Usage: python benchmarks/replan_demo_runs.py RUNS_DIR [RUNS_DIR ...] --name NAME [--match-set F=V ...]
RUNS_DIR holds MODE/sN/report.json (one bench_demo_seeds name). Writes benchmarks/results/NAME.json.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import bootstrap_auc, bootstrap_share, write_result  # noqa: E402

TOL_MM, TOL_DEG = 1.0, 2.0


def replan(run_dir: Path, match_config: Any) -> dict[str, Any]:
    """The stored-data plan of ``run_dir`` made again with ``match_config`` (the run's own inputs)."""
    from hardware.detection import Detection
    from hardware.planners import StoredDataPlanner
    from hardware.runlog import RunLog
    from hardware.runtime import touches_from_log
    from hardware.sim.report import load_steps

    rig = run_dir / "rig"
    steps = load_steps(rig)
    if "detect" not in steps or "observe" not in steps:
        raise ValueError(f"{rig}: no detect/observe step logged (not a finished demo run)")
    log = RunLog(rig, resume=True)
    dets = [Detection(f["id"], log.load_image(f["mask"]) > 0, np.asarray(f["points_px"]), tuple(f["centroid_px"]),
                      f["area"]) for f in steps["detect"]["result"]["fragments"]]
    obs = steps["observe"]["result"]
    grasps = {d.id: steps[f"grasp/{d.id}"]["result"] for d in dets}
    touches = {d.id: touches_from_log(steps[f"reconstruct/{d.id}"]["result"]) for d in dets}
    identities = {d.id: steps[f"database/{d.id}"]["result"] for d in dets}
    planner = StoredDataPlanner(str(rig / "fragments.sqlite"), match_config=match_config)
    return planner(dets, np.asarray(obs["K"]), np.asarray(obs["cam_in_base"]), grasps, identities=identities,
                   touches=touches)


def record_centres(run_dir: Path) -> dict[str, np.ndarray]:
    """Each record's stored-outline centroid (record mm), from the run's database: where errors are measured."""
    from reassembly.face_store import FaceStore

    out = {}
    with FaceStore(str(run_dir / "rig" / "fragments.sqlite")) as fs:
        for r in fs.ids():
            prof = fs.profile(r)
            if prof is not None:
                out[r] = np.asarray(prof.contour_mm, dtype=float).mean(axis=0)
    return out


def score(plan: dict[str, Any], report: dict[str, Any], centres: dict[str, np.ndarray]) -> dict[str, Any]:
    """The plan's record-frame placements and record pairs against the run's truth (its report's stage 1)."""
    from reassembly.geometry import invert_transform, transform_error

    G = {f["fragment"]: np.asarray(f["sim_truth_index_to_object_mm"]) for f in report["index"]["fragments"]}
    grade = {(r["a"], r["b"]): r["grade"] for r in report["pairs"]["per_pair"]}
    placed = []
    for asm in (plan.get("record_plan") or {}).get("assemblies", []):
        A = G.get(asm["anchor"])
        for p in asm["placements"]:
            if p["order"] == 0 or A is None or p["id"] not in G or p["id"] not in centres:
                continue
            rot, tr = transform_error(A @ np.asarray(p["transform"]), G[p["id"]], at=centres[p["id"]])
            placed.append({"record": p["id"], "rotation_deg": round(float(rot), 3),
                           "translation_mm": round(float(tr), 3), "within_tol": bool(tr < TOL_MM and rot < TOL_DEG)})
    pairs = []
    for key, m in sorted((plan.get("pairs") or {}).items()):
        a, b = key.split("|")
        g = grade.get((a, b))
        if g is None or a not in G or b not in G or b not in centres:
            continue
        rot, tr = transform_error(np.asarray(m["transform"]), invert_transform(G[a]) @ G[b], at=centres[b])
        pairs.append({"a": a, "b": b, "grade": g, "total": round(float(m["total"]), 4), "face": m["face"],
                      "accepted": bool(m["accepted"]), "right": bool(tr < TOL_MM and rot < TOL_DEG)})
    mi = report["matching_in_index_frame"]
    return {"within": sum(r["within_tol"] for r in placed), "placeable": mi.get("placeable", mi.get("expected")),
            "placed": placed, "pairs": pairs}


def pooled(rows: dict[str, dict[str, Any]], rng: np.random.Generator) -> dict[str, Any]:
    """Pooled figures over runs (a run's seed is one cluster of the intervals)."""
    per = {k: (r["within"], r["placeable"]) for k, r in rows.items()}
    seed_of = {k: int(k.split("/")[-1][1:]) for k in rows}
    pos = [(seed_of[k], p["total"]) for k, r in rows.items() for p in r["pairs"] if p["grade"] == "mate"]
    neg = [(seed_of[k], p["total"]) for k, r in rows.items() for p in r["pairs"] if p["grade"] == "stranger"]
    within, n = sum(w for w, _ in per.values()), sum(n for _, n in per.values())
    mates = [p for r in rows.values() for p in r["pairs"] if p["grade"] == "mate"]
    strangers = [p for r in rows.values() for p in r["pairs"] if p["grade"] == "stranger"]
    return {"matching_within": f"{within} of {n}", "matching_share": within / n if n else None,
            "matching_ci95": bootstrap_share(per, rng), "pair_auc": bootstrap_auc(pos, neg, rng),
            "mates_right": f"{sum(p['right'] for p in mates)} of {len(mates)}",
            "strangers_accepted_over_0.6": sum(p["accepted"] and p["total"] > 0.6 for p in strangers),
            "strangers": len(strangers)}


def main(argv: list[str] | None = None) -> int:
    from hardware.demo import match_config_from

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path, help="bench_demo_seeds run folders (holding MODE/sN)")
    ap.add_argument("--name", required=True, help="result file name (benchmarks/results/<name>.json)")
    ap.add_argument("--match-set", action="append", default=[], metavar="FIELD=VALUE")
    ap.add_argument("--modes", nargs="+", default=["clean", "noisy"])
    a = ap.parse_args(argv)
    cfg = match_config_from(a.match_set)
    from tqdm import tqdm

    todo = sorted(p.parent for r in a.runs for m in a.modes for p in (r / m).glob("s*/report.json"))
    if not todo:
        raise SystemExit(f"runs: no MODE/sN/report.json under {', '.join(map(str, a.runs))}")
    by_mode: dict[str, dict[str, dict[str, Any]]] = {m: {} for m in a.modes}
    for run in tqdm(todo, desc="re-plan", unit="run"):
        report = json.loads((run / "report.json").read_text())
        by_mode[run.parent.name][f"{run.parent.parent.name}/{run.parent.name}/{run.name}"] = score(
            replan(run, cfg), report, record_centres(run))
    figures = {"runs": [str(r) for r in a.runs], "match_set": a.match_set, "boot_seed": 0,
               "modes": {m: {"pooled": pooled(rows, np.random.default_rng(0)), "per_run": rows}
                         for m, rows in by_mode.items() if rows}}
    print(write_result(a.name, figures))
    for m, f in figures["modes"].items():
        print(m, {k: v for k, v in f["pooled"].items()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
