"""Retrieval and pairwise-matching cost as the fragment database grows.

Synthetic random-polygon fragments (reassembly.synth) are inserted into a fresh SQLite database
in steps (10, 100, 1000; 10000 with --large). At each size a set of queries (stored fragments,
re-rasterised at a random rotation, half of them mirrored) is timed through the full retrieval
(prefilter + sweep + refinement), and the prefilter's effect is measured by also timing a
brute-force pass (prefilter windows opened wide) on the smaller sizes. The per-pair cost of the
pairwise contour matcher (two halves of a jagged-cut disc) is timed separately: it does not
depend on the database size.

Usage: python benchmarks/bench_retrieval_scaling.py [--large] [--queries N] [--seed S]
Writes benchmarks/results/retrieval_scaling.json.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from reassembly.database import FragmentDB, FragmentRecord
from reassembly.geometry import make_transform
from reassembly.matching import match_pair
from reassembly.retrieval import RetrievalConfig, Retriever
from reassembly.synth import cut_disc, polygon_mask, random_polygon
from reassembly.types import MATERIALS

MPP = 0.25


def _machine() -> dict:
    return {"platform": platform.platform(), "python": sys.version.split()[0], "processor": platform.processor(),
            "cpu_count": os.cpu_count(), "numpy": np.__version__}


def _time_queries(retr: Retriever, polys: dict[str, np.ndarray], ids: list[str],
                  rng: np.random.Generator) -> dict:
    times, top1, n_pre, n_al = [], 0, [], []
    for i, fid in enumerate(ids):
        T = make_transform(rng.uniform(-np.pi, np.pi), 0.0, 0.0, mirror=bool(i % 2))
        mask, _ = polygon_mask(polys[fid], MPP, T=T)
        t0 = time.perf_counter()
        res = retr.query(mask, MPP)
        times.append(time.perf_counter() - t0)
        top1 += bool(res.candidates) and res.candidates[0].id == fid
        n_pre.append(res.n_prefiltered)
        n_al.append(res.n_aligned)
    t = np.array(times)
    return {"query_ms_mean": 1e3 * float(t.mean()), "query_ms_p95": 1e3 * float(np.percentile(t, 95)),
            "top1_accuracy": top1 / len(ids), "prefiltered_mean": float(np.mean(n_pre)),
            "aligned_mean": float(np.mean(n_al)),
            "ms_per_prefiltered_candidate": 1e3 * float(t.sum() / max(np.sum(n_pre), 1))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--large", action="store_true", help="also measure 10000 fragments")
    ap.add_argument("--queries", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "retrieval_scaling.json")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    sizes = [10, 100, 1000] + ([10000] if args.large else [])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        db = FragmentDB(Path(tmp) / "bench.sqlite")
        polys: dict[str, np.ndarray] = {}
        for size in sizes:
            t0 = time.perf_counter()
            n_new = size - len(polys)
            for _ in range(n_new):  # incremental: grow the same database
                fid = f"f{len(polys):05d}"
                poly = random_polygon(rng, rng.uniform(8.0, 25.0), n_vertices=int(rng.integers(6, 12)))
                polys[fid] = poly
                mask, _ = polygon_mask(poly, MPP)
                db.insert(FragmentRecord(id=fid, mask=mask, mm_per_px=MPP, material=MATERIALS[len(polys) % 5]))
            insert_ms = 1e3 * (time.perf_counter() - t0) / max(n_new, 1)
            ids = list(rng.choice(sorted(polys), size=min(args.queries, size), replace=False))
            row = {"n_fragments": size, "insert_ms_per_fragment": insert_ms,
                   **_time_queries(Retriever(db), polys, ids, rng)}
            if size <= 1000:  # brute force: every fragment passes the prefilter
                wide = RetrievalConfig(area_tol=1e6, hu1_tol=1e6, max_candidates=10**9)
                bf = _time_queries(Retriever(db, wide), polys, ids[: max(args.queries // 4, 3)], rng)
                row["brute_force"] = {k: bf[k] for k in ("query_ms_mean", "top1_accuracy", "prefiltered_mean")}
            rows.append(row)
            print(json.dumps(row), flush=True)
        db.close()
    # Pairwise matching cost (independent of the database size).
    pair_t = []
    for k in range(5):
        scene = cut_disc(np.random.default_rng(args.seed + 100 + k), n_pieces=2)
        t0 = time.perf_counter()
        match_pair(scene.fragments["p0"], scene.fragments["p1"])
        pair_t.append(time.perf_counter() - t0)
    result = {"benchmark": "retrieval_scaling", "command": " ".join([Path(sys.executable).name, *sys.argv]),
              "machine": _machine(), "seed": args.seed, "mm_per_px": MPP, "queries_per_size": args.queries,
              "sizes": rows,
              "pairwise_match": {"fragments": "two halves of a 40 mm-radius disc, jagged cut, 0.25 mm contour spacing",
                                 "ms_per_pair_mean": 1e3 * float(np.mean(pair_t)),
                                 "ms_per_pair_max": 1e3 * float(np.max(pair_t))}}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    print(json.dumps(result["pairwise_match"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
