"""Shard scaling of the generator: ``make dataset-shards`` with 1 and with 2 shards on the same images.

    python benchmarks/bench_shards.py [--images 16] [--preset fast] [--seed 0]

Each run is the README's command (``make dataset-shards SHARDS=n OUT=... ARGS="..."``: a Hydra multirun
with the joblib launcher, one render thread per shard, then ``datagen merge``), timed end to end, merge
included. The two merged datasets must hold the same images bit for bit (image *i* does not depend on the
shard layout); the benchmark checks that from the files' sha256. Efficiency = t(1 shard) / (2 x t(2 shards)):
1.0 is perfect use of the second core. How the same job is laid out on a Slurm cluster (shard size, array
size, merge) is in docs/datagen.md ("Sharded runs").

Writes benchmarks/results/shards.json with the machine, the command, both times and the efficiency.
"""
from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import write_result  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from core.cli import ArgumentParser  # noqa: E402


def image_hashes(root: Path) -> dict[str, str]:
    """sha256 of every rendered image and mask of a merged dataset, by path relative to it."""
    out = {}
    for sub in ("images", "masks", "instances"):
        for p in sorted((root / sub).glob("*")):
            out[f"{sub}/{p.name}"] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def run_shards(n: int, out: Path, args_text: str) -> float:
    cmd = ["make", "-s", "dataset-shards", f"SHARDS={n}", f"OUT={out}", f"ARGS={args_text}"]
    t0 = time.perf_counter()
    res = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        raise SystemExit(f"error: {' '.join(cmd)} failed (exit {res.returncode}): {res.stderr.strip()[-500:]}")
    return wall


def main(argv: list[str] | None = None) -> int:
    ap = ArgumentParser(prog="bench_shards", description=__doc__)
    ap.add_argument("--images", type=int, default=16)
    ap.add_argument("--preset", default="fast")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.images < 2:
        ap.error("--images: must be >= 2 (one per shard at least)")
    args_text = f"num_images={args.images} preset={args.preset} seed={args.seed}"
    load_before = [round(v, 2) for v in os.getloadavg()]
    with tempfile.TemporaryDirectory(prefix="bench_shards_") as tmp:
        walls, hashes = {}, {}
        for n in (1, 2):
            out = Path(tmp) / f"shards{n}"
            walls[n] = run_shards(n, out, args_text)
            hashes[n] = image_hashes(out)
            print(f"{n} shard(s): {walls[n]:.1f} s, {len(hashes[n])} files", flush=True)
    same = hashes[1] == hashes[2] and len(hashes[1]) > 0
    differing = sorted(k for k in set(hashes[1]) | set(hashes[2]) if hashes[1].get(k) != hashes[2].get(k))
    eff = walls[1] / (2 * walls[2])
    figures = {
        "images": args.images, "preset": args.preset, "seed": args.seed, "make_args": args_text,
        "render_threads_per_shard": 1,
        "seconds": {"1_shard": round(walls[1], 1), "2_shards": round(walls[2], 1)},
        "speedup": round(walls[1] / walls[2], 3), "efficiency": round(eff, 3),
        "seconds_per_image": {"1_shard": round(walls[1] / args.images, 2),
                              "2_shards": round(walls[2] / args.images, 2)},
        "identical_images": same, "files_compared": len(hashes[1]), "files_differing": differing[:20],
        "load_avg_before": load_before, "load_avg_after": [round(v, 2) for v in os.getloadavg()],
        "notes": "End to end, start-up (bpy import, scene prefetch) and merge included: a short run "
                 "understates the steady-state efficiency.",
    }
    print(f"speedup {figures['speedup']}, efficiency {figures['efficiency']}, identical images: {same}")
    print(write_result("shards", figures))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
