"""Retrieval cost as the fragment database grows: the in-memory index against the SQL path, side by side.

Synthetic random-polygon fragments (reassembly.synth) fill a SQLite database per size (10, 100,
1000; 10000 with --large; 100000 with --huge). Fragment i is drawn from its own seeded generator,
so a database of n fragments is the first n of any larger one; each database is built once and
cached under benchmarks/results/cache/ ($TRANSFRAG_BENCH_RESULTS/cache when that is set; ignored by
git through a .gitignore written there), the next size extending a copy of the previous one.

At each size a set of queries (stored fragments re-rasterised at a random rotation, half of them
mirrored) runs through both paths of ``Retriever``: ``use_index=False`` (the original: SQL
prefilter, each candidate's contour decoded and resampled on first use, one raster per target) and
``use_index=True`` (reassembly.retrieval_index). Each query is timed on both paths back to back, in
alternating order, so both see the same machine load; the answers must be identical (status,
candidates, scores, transforms), else the benchmark fails. Each repeat starts both paths cold
(a fresh Retriever for the old path, a fresh index for the new one); after the first repeat the old
path is also timed warm (its template cache filled by that repeat). Cold start is timed separately: opening the
database, building the index, loading every template (from the stored table, and the old way from
the contours), and the first query of each path.

The brute-force pass (prefilter windows opened wide) and the pairwise matcher's per-pair cost (two
halves of a jagged-cut disc; independent of the database size) are kept from the earlier version.

Usage: python benchmarks/bench_retrieval_scaling.py [--large] [--huge] [--sizes N ...] [--queries N]
       [--repeats R] [--seed S] [--cache-dir DIR] [--out FILE]
Writes benchmarks/results/retrieval_scaling.json.
"""
from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import RESULTS, machine  # noqa: E402

from core.cli import ArgumentParser, report  # noqa: E402
from core.materials import MATERIALS  # noqa: E402
from reassembly.database import SCHEMA_VERSION, TEMPLATE_POINTS, FragmentDB, FragmentRecord  # noqa: E402
from reassembly.geometry import make_transform  # noqa: E402
from reassembly.matching import match_pair  # noqa: E402
from reassembly.retrieval import RetrievalConfig, RetrievalResult, Retriever  # noqa: E402
from reassembly.retrieval_index import RetrievalIndex, index_for  # noqa: E402
from reassembly.shape_align import ShapeTemplate  # noqa: E402
from reassembly.synth import cut_disc, polygon_mask, random_polygon  # noqa: E402

MPP = 0.25
GENERATOR = "g1"  # bump when the synthetic fragments change: the cached databases are then rebuilt


def fragment_polygon(seed: int, i: int) -> np.ndarray:
    r = np.random.default_rng([seed, i])
    return random_polygon(r, r.uniform(8.0, 25.0), n_vertices=int(r.integers(6, 12)))


def fragment_id(i: int) -> str:
    return f"f{i:06d}"


def _cache_path(cache: Path, seed: int, n: int) -> Path:
    return cache / f"retrieval_{GENERATOR}_v{SCHEMA_VERSION}_seed{seed}_n{n}.sqlite"


def _insert_range(db: FragmentDB, seed: int, start: int, stop: int, label: str) -> None:
    try:
        from tqdm import tqdm
        it = tqdm(range(start, stop), desc=label, unit="frag", mininterval=2.0, file=sys.stderr)
    except ImportError:  # progress is a convenience, not a requirement
        it = range(start, stop)
    for i in it:
        mask, _ = polygon_mask(fragment_polygon(seed, i), MPP)
        db.insert(FragmentRecord(id=fragment_id(i), mask=mask, mm_per_px=MPP, material=MATERIALS[i % 5]))


def cached_database(cache: Path, seed: int, n: int) -> tuple[Path, float | None]:
    """The database of fragments 0..n-1 (built if absent); the build's ms per inserted fragment, None if cached."""
    cache.mkdir(parents=True, exist_ok=True)
    ignore = cache / ".gitignore"
    if not ignore.exists():  # databases are hundreds of MB: never committed
        ignore.write_text("*\n")
    path = _cache_path(cache, seed, n)
    if path.exists():
        with FragmentDB(path) as db:
            if len(db) == n and db.ids()[-1] == fragment_id(n - 1):
                return path, None
        path.unlink()
    # Extend the largest smaller cached database; write to a temporary name, rename when complete.
    cached = {int(p.stem.rsplit("_n", 1)[1]): p
              for p in cache.glob(f"retrieval_{GENERATOR}_v{SCHEMA_VERSION}_seed{seed}_n*.sqlite")}
    base = max((m for m in cached if m < n), default=None)
    fd, tmp_name = tempfile.mkstemp(prefix=path.stem + ".", suffix=".partial", dir=cache)
    os.close(fd)
    tmp = Path(tmp_name)  # an empty file is an empty SQLite database
    try:
        if base is not None:
            shutil.copyfile(cached[base], tmp)
        t0 = time.perf_counter()
        with FragmentDB(tmp) as db:
            start = len(db)
            _insert_range(db, seed, start, n, f"building {n} fragments")
        ms = 1e3 * (time.perf_counter() - t0) / max(n - start, 1)
        os.replace(tmp, path)
    except BaseException:
        for p in (tmp, Path(f"{tmp}-wal"), Path(f"{tmp}-shm")):
            p.unlink(missing_ok=True)
        raise
    return path, ms


def _queries(seed: int, n: int, k: int) -> list[tuple[str, np.ndarray]]:
    rng = np.random.default_rng([seed, n, 1])
    out = []
    for j, i in enumerate(sorted(rng.choice(n, size=min(k, n), replace=False))):
        T = make_transform(rng.uniform(-np.pi, np.pi), 0.0, 0.0, mirror=bool(j % 2))
        mask, _ = polygon_mask(fragment_polygon(seed, int(i)), MPP, T=T)
        out.append((fragment_id(int(i)), mask))
    return out


def _same(a: RetrievalResult, b: RetrievalResult) -> bool:
    """Identical answers: status, reason, counts and every candidate's fields (floats exactly)."""
    if (a.status, a.reason, a.n_prefiltered, a.n_aligned, len(a.candidates)) != \
            (b.status, b.reason, b.n_prefiltered, b.n_aligned, len(b.candidates)):
        return False
    return all((x.id, x.material, x.score, x.iou, x.chamfer_mm, x.angle_deg, x.mirrored)
               == (y.id, y.material, y.score, y.iou, y.chamfer_mm, y.angle_deg, y.mirrored)
               and np.array_equal(x.transform, y.transform) for x, y in zip(a.candidates, b.candidates, strict=True))


def _stats(ms: list[float]) -> dict[str, float]:
    t = np.array(ms)
    return {"mean": float(t.mean()), "p95": float(np.percentile(t, 95)), "max": float(t.max())}


def _timed(fn: Any, *args: Any) -> tuple[Any, float]:
    """(result, wall ms); the process CPU ms of the last call is left in ``_LAST_CPU_MS``."""
    global _LAST_CPU_MS
    c0, t0 = time.process_time(), time.perf_counter()
    out = fn(*args)
    wall = 1e3 * (time.perf_counter() - t0)
    _LAST_CPU_MS = 1e3 * (time.process_time() - c0)
    return out, wall


_LAST_CPU_MS = 0.0


def measure_size(path: Path, n: int, queries: list[tuple[str, np.ndarray]], repeats: int,
                 brute: bool) -> dict[str, Any]:
    # The machine may be shared: the load when this size starts, next to its timings.
    row: dict[str, Any] = {"n_fragments": n, "db_mb": round(path.stat().st_size / 2**20, 1),
                           "load_average_at_start": list(os.getloadavg())}
    # Cold start: what a fresh process pays before its first answer.
    db, open_ms = _timed(FragmentDB, path)
    index, index_ms = _timed(RetrievalIndex, db)
    row["cold_start_ms"] = {"open_db": open_ms, "build_index": index_ms}
    # Loading every template up front (neither path does: both load a query's candidates on demand),
    # from the v2 table and, the old way, by decoding and resampling each stored contour.
    ids = index.ids
    row["cold_start_ms"]["all_templates_stored"] = _timed(db.stored_templates, ids)[1]
    if n <= 10000:  # about a minute at 100000 on a quiet core; the per-fragment cost is the same
        def from_contours() -> None:
            for f in ids:
                ShapeTemplate.from_contour(db.contour(f), TEMPLATE_POINTS)
        row["cold_start_ms"]["all_templates_from_contours"] = _timed(from_contours)[1]
    del index
    reps: list[dict[str, Any]] = []
    mismatches: list[str] = []
    warm: list[float] = []
    for rep in range(repeats):
        old = Retriever(db, use_index=False)  # fresh: its template cache starts empty
        new = Retriever(db)
        index_for(db).clear_cache()  # templates load afresh; the descriptor arrays' build is the cold start above
        t_old, t_new, top1_old, top1_new, pre = [], [], 0, 0, []
        c_old, c_new = [], []  # process CPU time: less sensitive than wall time to other jobs on the machine
        for j, (fid, mask) in enumerate(queries):
            # Alternate which path goes first, so neither always runs right after the other warmed a cache.
            if (j + rep) % 2:
                r_new, ms_new = _timed(new.query, mask, MPP)
                c_new.append(_LAST_CPU_MS)
                r_old, ms_old = _timed(old.query, mask, MPP)
                c_old.append(_LAST_CPU_MS)
            else:
                r_old, ms_old = _timed(old.query, mask, MPP)
                c_old.append(_LAST_CPU_MS)
                r_new, ms_new = _timed(new.query, mask, MPP)
                c_new.append(_LAST_CPU_MS)
            t_old.append(ms_old)
            t_new.append(ms_new)
            top1_old += bool(r_old.candidates) and r_old.candidates[0].id == fid
            top1_new += bool(r_new.candidates) and r_new.candidates[0].id == fid
            pre.append(r_new.n_prefiltered)
            if not _same(r_old, r_new):
                mismatches.append(f"n={n} repeat {rep} query {fid}")
        if rep == 0:  # the old path once more, its templates now cached (a reference, not the baseline)
            for _, mask in queries:
                warm.append(_timed(old.query, mask, MPP)[1])
        so, sn = _stats(t_old), _stats(t_new)
        co, cn = _stats(c_old), _stats(c_new)
        reps.append({"old": so, "new": sn, "ratio_mean": sn["mean"] / so["mean"], "ratio_p95": sn["p95"] / so["p95"],
                     "cpu_old": co, "cpu_new": cn, "cpu_ratio_mean": cn["mean"] / co["mean"],
                     "cpu_ratio_p95": cn["p95"] / co["p95"],
                     "top1_old": top1_old / len(queries), "top1_new": top1_new / len(queries),
                     "prefiltered_mean": float(np.mean(pre))})
        if rep == 0:
            row["first_query_ms"] = {"old": t_old[0], "new": t_new[0]}
    db.close()

    def agg(key: str, sub: str | None = None) -> dict[str, float]:
        v = [r[key][sub] if sub else r[key] for r in reps]
        return {"min": float(np.min(v)), "median": float(np.median(v))}

    row.update({
        "queries": len(queries), "repeats": repeats,
        "prefiltered_mean": reps[0]["prefiltered_mean"],
        "top1_old": reps[0]["top1_old"], "top1_new": reps[0]["top1_new"],
        "identical_answers": not mismatches, "mismatches": mismatches[:10],
        "old_ms": {"mean": agg("old", "mean"), "p95": agg("old", "p95")},
        "old_warm_ms": _stats(warm),  # one pass, after repeat 0
        "new_ms": {"mean": agg("new", "mean"), "p95": agg("new", "p95")},
        "ratio_new_old": {"mean": agg("ratio_mean"), "p95": agg("ratio_p95")},
        "ratio_new_p95_median_to_warm_old_p95": float(np.median([r["new"]["p95"] for r in reps])) / _stats(warm)["p95"],
        "cpu_old_ms": {"mean": agg("cpu_old", "mean"), "p95": agg("cpu_old", "p95")},
        "cpu_new_ms": {"mean": agg("cpu_new", "mean"), "p95": agg("cpu_new", "p95")},
        "cpu_ratio_new_old": {"mean": agg("cpu_ratio_mean"), "p95": agg("cpu_ratio_p95")},
        "per_repeat": reps,
    })
    if brute:  # every fragment passes the prefilter: what the prefilter saves
        wide = RetrievalConfig(area_tol=1e6, hu1_tol=1e6, max_candidates=10**9)
        with FragmentDB(path) as db2:
            few = queries[: max(len(queries) // 4, 3)]
            for name, use in (("old", False), ("new", True)):
                retr = Retriever(db2, wide, use_index=use)
                row[f"brute_force_{name}_ms_mean"] = float(np.mean([_timed(retr.query, m, MPP)[1] for _, m in few]))
    return row


def main(argv: list[str] | None = None) -> int:
    ap = ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--large", action="store_true", help="also measure 10000 fragments")
    ap.add_argument("--huge", action="store_true", help="also measure 100000 fragments (first build: ~15 min)")
    ap.add_argument("--sizes", type=int, nargs="+", help="exactly these sizes (overrides the defaults)")
    ap.add_argument("--queries", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--pairs", type=int, default=5, help="pairwise-matching timings (0: skip)")
    ap.add_argument("--cache-dir", type=Path, default=RESULTS / "cache")
    ap.add_argument("--out", type=Path, default=RESULTS / "retrieval_scaling.json")
    args = ap.parse_args(argv)
    for name in ("queries", "repeats"):
        if getattr(args, name) < 1:
            return report(f"--{name} must be at least 1, got {getattr(args, name)}")
    sizes = args.sizes or [10, 100, 1000] + ([10000] if args.large else []) + ([100000] if args.huge else [])
    if min(sizes) < 1:
        return report(f"--sizes must be positive, got {sizes}")
    rows = []
    load_at_start = list(os.getloadavg())
    for n in sorted(set(sizes)):
        path, insert_ms = cached_database(args.cache_dir, args.seed, n)
        row = measure_size(path, n, _queries(args.seed, n, args.queries), args.repeats, brute=n <= 1000)
        row["insert_ms_per_fragment"] = insert_ms  # None: the cached database was reused
        rows.append(row)
        print(json.dumps({k: v for k, v in row.items() if k != "per_repeat"}), flush=True)
    pair_t = []
    for k in range(args.pairs):
        scene = cut_disc(np.random.default_rng(args.seed + 100 + k), n_pieces=2)
        pair_t.append(_timed(match_pair, scene.fragments["p0"], scene.fragments["p1"])[1])
    result = {"benchmark": "retrieval_scaling", "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
              "command": " ".join([Path(sys.executable).name, *sys.argv]), "machine": machine(),
              "load_average_at_start": load_at_start, "load_average_at_end": list(os.getloadavg()),
              "seed": args.seed, "mm_per_px": MPP,
              "queries_per_size": args.queries, "repeats": args.repeats,
              "paths": {"old": "Retriever(use_index=False): SQL prefilter, per-candidate npz decode, per-target raster",
                        "new": "Retriever(use_index=True): reassembly.retrieval_index"},
              "sizes": rows,
              "pairwise_match": None if not pair_t else {
                  "fragments": "two halves of a 40 mm-radius disc, jagged cut, 0.25 mm contour spacing",
                  "ms_per_pair_mean": float(np.mean(pair_t)), "ms_per_pair_max": float(np.max(pair_t))}}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".json.partial")
    tmp.write_text(json.dumps(result, indent=2))
    os.replace(tmp, args.out)
    bad = [r["n_fragments"] for r in rows if not r["identical_answers"]]
    if bad:
        print(f"error: the index path answered differently from the SQL path at sizes {bad}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
