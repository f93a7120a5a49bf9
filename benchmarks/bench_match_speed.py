"""Seconds per pair of exp5 matching, this checkout against an earlier revision, on the same built objects.

    python benchmarks/bench_match_speed.py --before b6af8bb --objects 'outputs/exp5_objects/seed5_k0_*' \\
        'outputs/exp5_objects/seed5_k5_*' [--rounds 2] [--name match_speed]

Each object (a pickled ``bench_exp5_complete.BuiltObject`` from ``screen_exp5_match.py``'s cache) is matched
and assembled as the benchmark's faces run does (``evaluate_object``, clean masks), once per revision per
round, the revisions alternating so that a change in the machine's load falls on both. The figure is the
ratio of CPU seconds, with each side's pair results compared to 1e-12 (a speed change must not change them).
The earlier revision runs from a temporary git worktree, removed afterwards.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import write_result  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

# Run inside each revision's tree: its own bench_exp5_complete and library.
_WORKER = r"""
import glob, json, pickle, sys, time
root = sys.argv[1]
sys.path[:0] = [root, root + "/benchmarks"]
from bench_exp5_complete import evaluate_object
from reassembly.matching.config import MatchConfig
out = {}
for pattern in sys.argv[2:]:
    paths = sorted(glob.glob(pattern))
    if not paths:
        sys.exit(f"error: --objects {pattern!r}: no cached object matches")
    with open(paths[0], "rb") as f:
        b = pickle.load(f)
    c0, w0 = time.process_time(), time.perf_counter()
    res, _, _ = evaluate_object(b.obj, b.fused, b.fused_use, b.faces, MatchConfig())
    out[pattern] = {"cpu_s": time.process_time() - c0, "wall_s": time.perf_counter() - w0,
                    "n_pairs": res["n_pairs"], "placed": res["placed_within_1mm_2deg"],
                    "pairs": [[r["a"], r["b"], round(r["total"], 12), round(r["rot_err_deg"], 9),
                               round(r["trans_err_mm"], 9)] for r in res["pairs"]],
                    "false": [round(t["total"], 12) for t in res["false_pair_terms"]]}
print(json.dumps(out))
"""


def run_side(tree: Path, objects: list[str]) -> dict:
    """One revision's timings and pair results for ``objects`` (glob patterns, repository-relative ok)."""
    pats = [str((ROOT / p) if not Path(p).is_absolute() else p) for p in objects]
    r = subprocess.run([sys.executable, "-c", _WORKER, str(tree), *pats], cwd=tree, capture_output=True, text=True,
                       check=False)
    if r.returncode != 0:
        raise SystemExit(f"error: matching in {tree} failed: {(r.stderr or r.stdout).strip().splitlines()[-1:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def compare(before: dict, after: dict) -> list[dict]:
    """Per object: CPU seconds on each side, their ratio, and whether the pair results are identical."""
    rows = []
    for pat, a in before.items():
        b = after[pat]
        rows.append({"object": Path(pat).name, "pairs": a["n_pairs"], "cpu_s_before": round(a["cpu_s"], 2),
                     "cpu_s_after": round(b["cpu_s"], 2), "ratio": round(a["cpu_s"] / max(b["cpu_s"], 1e-9), 3),
                     "cpu_s_per_pair_after": round(b["cpu_s"] / max(b["n_pairs"], 1), 3),
                     "identical_pair_results": a["pairs"] == b["pairs"] and a["false"] == b["false"]})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--before", required=True, help="git revision to compare against")
    ap.add_argument("--objects", nargs="+", required=True, help="glob patterns of cached exp5 objects (.pkl)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--name", default="match_speed")
    a = ap.parse_args(argv)
    rev = subprocess.run(["git", "rev-parse", "--short", a.before], cwd=ROOT, capture_output=True, text=True)
    if rev.returncode != 0:
        raise SystemExit(f"error: --before {a.before!r}: not a git revision here")
    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "before"
        subprocess.run(["git", "worktree", "add", "-f", "--detach", str(tree), a.before], cwd=ROOT, check=True,
                       capture_output=True)
        try:
            for r in range(a.rounds):
                before, after = run_side(tree, a.objects), run_side(ROOT, a.objects)
                rows += [{"round": r + 1, **row} for row in compare(before, after)]
                for row in rows[-len(before):]:
                    print(f"round {r + 1} {row['object']}: {row['cpu_s_before']} -> {row['cpu_s_after']} CPU s "
                          f"(x{row['ratio']}), identical {row['identical_pair_results']}")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, check=False,
                           capture_output=True)
    figures = {"before": rev.stdout.strip(), "objects": a.objects, "rounds": a.rounds, "rows": rows,
               "ratio_range": [min(r["ratio"] for r in rows), max(r["ratio"] for r in rows)],
               "all_identical": all(r["identical_pair_results"] for r in rows)}
    print(f"wrote {write_result(a.name, figures)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
