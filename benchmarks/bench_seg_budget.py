"""IoU reached under a fixed CPU wall-clock budget: TransFragNet versus the authors' network.

    python benchmarks/bench_seg_budget.py [--data data/seg_budget/train] [--test-set NAME=DIR ...]
        [--budget-min 8] [--size 96] [--batch 4] [--experiments paper paper_reference] [--sequential]
        [--quick] [--generate 60]

Each experiment (default: ``paper`` = TransFragNet + Tversky, ``paper_reference`` = Swin + plain FPN + BCE)
is trained from scratch by the project's own entry point (``python -m training.train experiment=...``) for
the same wall-clock budget, enforced by Lightning's ``trainer.max_time``. Only what a CPU cannot afford is
changed from the paper settings, and identically for every model: the input size (``--size``, 96x96 by
default), the batch size (``--batch``, 4, so that a few minutes still give a few dozen optimiser steps),
``trainer=cpu`` and one data-loading process. The best checkpoint by validation IoU (what training keeps)
is then evaluated with ``training.evaluate.evaluate_set`` on the held-out ``test`` split of ``--data`` and on
every ``--test-set``: mean mask IoU and corner-distance error at the original image size.

By default the jobs run at the same time, each with ``cores / jobs`` threads: the CPUs here are shared, so
running them side by side gives every model the same outside load (``--sequential`` runs them one after
the other with all cores). ``--quick`` is a ~1 minute per model smoke check.

Writes ``benchmarks/results/seg_budget.json`` (``--name``) through ``benchmarks.common.write_result``,
with the seeds (training, split, dataset generator), the budget, images/s and the load average.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from common import write_result  # noqa: E402

LABELS = {"paper": "transfragnet", "paper_reference": "reference_fpn", "paper_efficientnet": "efficientnet",
          "paper_mobilenet": "mobilenet", "paper_full_decoder": "transfragnet_full_decoder"}


def train_command(exp: str, args: argparse.Namespace, run_dir: Path, budget_s: int) -> list[str]:
    """The ``training.train`` command of one experiment; every CPU-driven change is the same for all."""
    hh, rem = divmod(budget_s, 3600)
    mm, ss = divmod(rem, 60)
    return [
        sys.executable, "-m", "training.train", f"experiment={exp}", "trainer=cpu", "logger=csv",
        f"data.root={args.data}", f"img_size={args.size}", f"data.batch_size={args.batch}",
        "data.num_workers=0",  # worker processes would only compete for the same two cores
        f"seed={args.seed}", f"data.split_seed={args.seed}",
        f'+trainer.max_time="00:{hh:02d}:{mm:02d}:{ss:02d}"',  # the budget: Lightning stops fit() here
        "trainer.max_epochs=100000",  # so that only the time budget ends training
        "trainer.log_every_n_steps=1",  # the CSV log then counts every optimiser step
        "test_after_fit=false", f"hydra.run.dir={run_dir}",
    ]


def _checkpoint(run_dir: Path) -> tuple[Path | None, str]:
    best = sorted(p for p in (run_dir / "checkpoints").glob("*.ckpt") if p.name != "last.ckpt")
    if best:
        return best[-1], "best val/iou"
    last = run_dir / "checkpoints" / "last.ckpt"
    return (last, "last (no validated epoch)") if last.is_file() else (None, "none")


def _progress(ckpt: Path) -> dict[str, int]:
    import torch

    # weights_only: only plain types and tensors, as every checkpoint of this project
    ck = torch.load(ckpt, map_location="cpu", weights_only=True)
    return {"global_step": int(ck.get("global_step", 0)), "epoch": int(ck.get("epoch", 0))}


def _steps_from_csv(run_dir: Path) -> int:
    """Optimiser steps actually taken (the last checkpoint may predate the time-out)."""
    import csv

    best = 0
    for p in run_dir.glob("csv/**/metrics.csv"):
        with open(p) as fh:
            for row in csv.DictReader(fh):
                if row.get("step"):
                    best = max(best, int(float(row["step"])))
    return best


def _dataset_seeds(root: str) -> list[int]:
    seeds = set()
    for p in sorted(Path(root).glob("meta/*.json")):
        seeds.add(int(json.loads(p.read_text()).get("global_seed", -1)))
    return sorted(seeds)


def _pairs(items: list[str]) -> dict[str, str]:
    out = {}
    for it in items:
        name, _, path = it.partition("=")
        if not path:
            raise SystemExit(f"error: --test-set {it!r}: expected NAME=DIR")
        out[name] = path
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="data/seg_budget/train", help="training set (a `make dataset` dir)")
    ap.add_argument("--test-set", action="append", default=[], help="NAME=DIR evaluated as well (repeat)")
    ap.add_argument("--experiments", nargs="+", default=["paper", "paper_reference"])
    ap.add_argument("--budget-min", type=float, default=8.0, help="wall-clock training budget per model")
    ap.add_argument("--size", type=int, default=96, help="square input size (paper: 224)")
    ap.add_argument("--batch", type=int, default=4, help="batch size (paper: 16)")
    ap.add_argument("--seed", type=int, default=1234, help="training and split seed")
    ap.add_argument("--sequential", action="store_true", help="one job after the other, all cores each")
    ap.add_argument("--threads", type=int, default=0, help="torch threads per job (0: cores / parallel jobs)")
    ap.add_argument("--quick", action="store_true", help="1 minute per model, a smoke check")
    ap.add_argument("--generate", type=int, default=0,
                    help="render this many images into --data first if it has fewer (320x240, 8 samples)")
    ap.add_argument("--runs-dir", default="outputs/seg_budget")
    ap.add_argument("--name", default="seg_budget", help="result file benchmarks/results/<name>.json")
    args = ap.parse_args()
    if args.quick:
        args.budget_min = 1.0
    budget_s = int(round(args.budget_min * 60))
    tests = _pairs(args.test_set)

    if args.generate and len(list(Path(args.data).glob("meta/*.json"))) < args.generate:
        subprocess.run([sys.executable, "-m", "datagen.generate", f"num_images={args.generate}",
                        "resolution=[320,240]", "render.samples=8", f"seed={args.seed}", f"output_dir={args.data}"],
                       cwd=REPO, check=True)
    if not list(Path(args.data).glob("meta/*.json")):
        raise SystemExit(f"error: --data {args.data}: no rendered samples (meta/*.json); see --generate")

    cores = os.cpu_count() or 1
    jobs = 1 if args.sequential else len(args.experiments)
    threads = args.threads or max(1, cores // jobs)
    stamp = time.strftime("%Y-%m-%d_%H-%M-%S")
    runs = {exp: REPO / args.runs_dir / stamp / LABELS.get(exp, exp) for exp in args.experiments}
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    load_before = [round(v, 2) for v in os.getloadavg()]

    procs: dict[str, tuple[subprocess.Popen, float]] = {}
    walls: dict[str, float] = {}
    for exp in args.experiments:
        runs[exp].mkdir(parents=True, exist_ok=True)
        log = open(runs[exp] / "train.log", "w")  # noqa: SIM115 - closed with the process below
        p = subprocess.Popen(train_command(exp, args, runs[exp], budget_s), cwd=REPO, env=env, stdout=log,
                             stderr=subprocess.STDOUT)
        procs[exp] = (p, time.perf_counter())
        print(f"started {exp} (pid {p.pid}, {threads} threads, budget {budget_s} s) -> {runs[exp]}", flush=True)
        if args.sequential:
            p.wait()
            walls[exp] = time.perf_counter() - procs[exp][1]
    for exp, (p, t0) in procs.items():
        if p.wait() != 0:
            tail = (runs[exp] / "train.log").read_text()[-2000:]
            raise SystemExit(f"error: training {exp} failed (exit {p.returncode}):\n{tail}")
        walls.setdefault(exp, time.perf_counter() - t0)
    load_after = [round(v, 2) for v in os.getloadavg()]

    import torch

    from training.evaluate import evaluate_set
    from training.infer.predictor import Predictor

    torch.set_num_threads(cores)
    results: dict[str, Any] = {}
    for exp in args.experiments:
        label = LABELS.get(exp, exp)
        ckpt, which = _checkpoint(runs[exp])
        if ckpt is None:
            raise SystemExit(f"error: {exp}: no checkpoint in {runs[exp]}/checkpoints (budget too short?)")
        meta = json.loads((runs[exp] / "run_meta.json").read_text())
        last = runs[exp] / "checkpoints" / "last.ckpt"
        steps = max(_steps_from_csv(runs[exp]), _progress(last)["global_step"] if last.is_file() else 0)
        pred = Predictor.from_checkpoint(ckpt)
        evals: dict[str, Any] = {}
        sets = {"split_test": (args.data, "test"), **{k: (v, None) for k, v in tests.items()}}
        for sname, (root, split) in sets.items():
            t0 = time.perf_counter()
            res = evaluate_set(pred, root, split, "auto", args.seed)
            res.pop("per_image")  # the per-image records belong in the evaluate report, not here
            res["eval_s"] = round(time.perf_counter() - t0, 1)
            res["dataset_seeds"] = _dataset_seeds(root)
            evals[sname] = res
            print(f"{label:14s} {sname:18s} IoU {res['mean_iou']:.4f}  corner {res['corner_px_mean']:.2f} px "
                  f"({res['n_images']} images)", flush=True)
        results[label] = {
            "experiment": exp,
            "loss": meta["config"]["loss"]["name"],
            "model": meta["config"]["model"]["name"],
            "backbone": meta["config"]["model"].get("backbone"),
            "checkpoint": str(ckpt.relative_to(REPO)),
            "checkpoint_kind": which,
            "best_epoch": _progress(ckpt)["epoch"],
            "optimizer_steps": steps,
            "train_images_seen": steps * args.batch,  # drop_last=True on the training loader
            "train_images_per_s": round(steps * args.batch / budget_s, 3),  # over the budget, validation included
            "job_wall_s": round(walls[exp], 1),  # budget + start-up (imports, model build) + last checkpoint
            "n_train": meta["data"]["n_train"],
            "n_val": meta["data"]["n_val"],
            "seed": meta["seed"],
            "eval": evals,
        }
    figures = {
        "settings": {"budget_s_per_model": budget_s, "img_size": args.size, "batch": args.batch,
                     "parallel": not args.sequential, "torch_threads_per_job": threads, "cpu_count": cores,
                     "train_seed": args.seed, "split_seed": args.seed, "split": [0.8, 0.1, 0.1],
                     "train_data": args.data, "train_dataset_seeds": _dataset_seeds(args.data),
                     "init": "random (no pretrained weights)", "quick": args.quick,
                     "load_avg_before": load_before, "load_avg_after": load_after,
                     "runs_dir": str((REPO / args.runs_dir / stamp).relative_to(REPO))},
        "results": results,
    }
    from training.evaluate import finite_json

    out = write_result(args.name, finite_json(figures))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
