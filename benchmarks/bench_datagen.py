"""Data-generator benchmarks: s/image at the default and fast presets, pipeline overhead over Cycles,
fracture time per object, and resident memory over many frames in one process.

    python benchmarks/bench_datagen.py [--default-images 4] [--fast-images 8] [--rss-frames 200]

Writes benchmarks/results/datagen.json (+ datagen_rss.png).
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import RESULTS, compose_dataset_config, write_result  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


compose = compose_dataset_config  # conf/dataset.yaml with overrides (benchmarks/common.py)


def bench_dataset(label: str, n: int, *overrides: str) -> dict:
    from datagen.pipeline import run

    out = Path(tempfile.mkdtemp(prefix=f"bench_{label}_"))
    try:
        cfg = compose(f"num_images={n}", f"output_dir={out}", "finalize=false", *overrides)
        start = time.perf_counter()
        summary = run(cfg, progress=True)
        total = time.perf_counter() - start
    finally:
        shutil.rmtree(out, ignore_errors=True)
    per_image_wall = summary["wall_seconds"] / n
    per_image_cycles = summary["render_seconds"] / n
    return {"images": n, "resolution": cfg["resolution"], "samples": cfg["render"]["samples"],
            "denoiser": cfg["render"]["denoiser"], "seconds_per_image": per_image_wall,
            "cycles_seconds_per_image": per_image_cycles,
            "overhead_ratio": per_image_wall / per_image_cycles, "job_seconds_incl_startup": total}


def bench_fracture(repeats: int) -> dict:
    from datagen.geometry.fracture import FractureConfig, fracture_object
    from datagen.geometry.objects import OBJECT_KINDS, make_object

    rng = np.random.default_rng(0)
    out = {}
    for jagged in (0.0, 0.0008):
        times = {}
        for kind in OBJECT_KINDS:
            ts = []
            for _ in range(repeats):
                obj = make_object(kind, rng)
                cfg = FractureConfig(seed_count=(8, 8), jagged_amplitude=jagged)
                t = time.perf_counter()
                fracture_object(obj, cfg, rng)
                ts.append(time.perf_counter() - t)
            times[kind] = float(np.median(ts))
        out["jagged" if jagged else "planar"] = {"median_seconds_per_object": times,
                                                  "mean_over_kinds": float(np.mean(list(times.values())))}
    return out


def bench_rss(frames: int) -> dict:
    from datagen.pipeline import run

    out = Path(tempfile.mkdtemp(prefix="bench_rss_"))
    try:
        cfg = compose(f"num_images={frames}", f"output_dir={out}", "finalize=false", "resolution=[64,48]",
                      "render.samples=1", "render.denoiser=NONE", "render.adaptive_threshold=0")
        summary = run(cfg, progress=True)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    rss = np.asarray(summary["rss_mb"])
    half = len(rss) // 2
    slope = float(np.polyfit(np.arange(half, len(rss)), rss[half:], 1)[0]) if len(rss) > 4 else 0.0
    try:
        import cv2

        h, w = 240, 640
        img = np.full((h, w, 3), 255, np.uint8)
        lo, hi = rss.min(), max(rss.max(), rss.min() + 1)
        pts = np.stack([np.linspace(20, w - 20, len(rss)), h - 20 - (rss - lo) / (hi - lo) * (h - 40)], 1)
        cv2.polylines(img, [pts.astype(np.int32)], False, (200, 60, 0), 2)
        cv2.putText(img, f"RSS {lo:.0f}-{hi:.0f} MiB over {len(rss)} frames", (20, 20),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
        cv2.imwrite(str(RESULTS / "datagen_rss.png"), img)
    except Exception:  # the PNG is a convenience; the JSON carries the numbers
        pass
    return {"frames": len(rss), "rss_mb_first": float(rss[0]), "rss_mb_last": float(rss[-1]),
            "rss_mb_peak": float(rss.max()), "slope_mb_per_frame_second_half": slope,
            "rss_mb_every_10": rss[::10].round(1).tolist()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--default-images", type=int, default=4)
    parser.add_argument("--fast-images", type=int, default=8)
    parser.add_argument("--rss-frames", type=int, default=200)
    parser.add_argument("--fracture-repeats", type=int, default=3)
    parser.add_argument("--name", default="datagen", help="results file stem")
    args = parser.parse_args()
    figures: dict = {}
    if args.fracture_repeats:
        figures["fracture"] = bench_fracture(args.fracture_repeats)
    if args.default_images:
        # the same frames with and without scene prefetch, side by side
        figures["default"] = bench_dataset("default", args.default_images)
        figures["default_no_prefetch"] = bench_dataset("default_np", args.default_images, "prefetch=0")
    if args.fast_images:
        figures["fast"] = bench_dataset("fast", args.fast_images, "preset=fast")
    if args.rss_frames:
        figures["memory"] = bench_rss(args.rss_frames)
    print(write_result(args.name, figures))


if __name__ == "__main__":
    main()
