"""Render the segmentation training set and the three table-I test sets with the data generator.

    python benchmarks/make_seg_testsets.py [--root data/seg_budget] [--n-train 60] [--n-test 20]
        [--n-illum 10] [--lux 400 1000 2500 6000] [--resolution 320 240] [--samples 8] [--only NAME ...]
        [--dry-run]

Sets written under ``--root`` (each a `make dataset` output dir, layout `ours`):

- ``train``: background catalogue ids 0-139, environment ids 0-99, brightness normalised (the generator's
  default ``brightness.target_mean``), seed 0.
- ``test_synthetic``: the same distribution as ``train`` with another seed (1): held-out scenes.
- ``test_backgrounds``: support-plane textures 140-159 and environments 100-119, which the training set
  never draws (the catalogue sub-range is the only difference; seed 2).
- ``test_illum_<lux>``: one small set per illumination level, training backgrounds/environments, with
  exposure normalisation OFF (``brightness.target_mean=null``) so the light level reaches the pixels.

Lux mapping (the paper swept 400 to 6000 lux on the rig; the renderer has no lux unit, so it is calibrated):
the camera gets a fixed exposure of 0 stops, and light is scaled linearly with lux. Cycles is linear and the
generator's exposure multiplies radiance by 2**stops, so a training scene rendered with exposure ``e`` looks
the same as one with every emitter scaled by ``2**e`` and exposure 0. We take ``f_ref`` = the median of
``2**exposure`` over the rendered training set and declare that ``--lux-ref`` (default 1550 lux, the geometric
middle of 400..6000) is the illuminance at which the median training scene reaches its normalised brightness.
A level of ``L`` lux then draws

    environment.strength = env_mid * f_ref * L / lux_ref * [1/k, k]
    lights.power         = power_mid * f_ref * L / lux_ref * [1/k, k]       (watts)

with ``env_mid``/``power_mid`` the geometric middles of the training ranges ([0.3, 1.5] and [5, 80] W) and
``k = --level-spread`` (1.25: each level spans about +-25 %). ``f_ref`` is calibrated on the first
``--calib-images`` (12) training images in stem order, or pinned with ``--f-ref``. The values used, and the
mean displayed brightness each set reached, go to ``<root>/testsets.json``.

The render settings are the same for every set (resolution, samples); a set already complete is skipped and
a partial one resumes (the generator skips images whose meta exists).
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]

TRAIN_BG, HELD_BG = (0, 139), (140, 159)  # background catalogue: 160 procedural textures
TRAIN_ENV, HELD_ENV = (0, 99), (100, 119)  # environment catalogue: 120 procedural environments
ENV_RANGE, POWER_RANGE = (0.3, 1.5), (5.0, 80.0)  # generator defaults (conf/dataset.yaml)


def _geo_mid(r: tuple[float, float]) -> float:
    return math.sqrt(r[0] * r[1])


def _fmt(r: tuple[float, float]) -> str:
    return f"[{r[0]:.6g},{r[1]:.6g}]"


def _metas(root: Path) -> list[dict[str, Any]]:
    return [json.loads(p.read_text()) for p in sorted((root / "meta").glob("*.json"))]


def _mean_brightness(metas: list[dict[str, Any]]) -> float | None:
    vals = [m["render"]["mean_brightness"] for m in metas if "mean_brightness" in m.get("render", {})]
    return round(statistics.fmean(vals), 4) if vals else None


def exposure_reference(train_root: Path, n: int) -> float:
    """Median linear exposure factor 2**e of the first ``n`` training scenes in stem order (f_ref).

    A fixed ``n`` keeps the mapping independent of how far a training render running alongside has got.
    """
    exps = [m["render"]["exposure"] for m in _metas(train_root)[:n] if "exposure" in m.get("render", {})]
    if len(exps) < n:
        raise SystemExit(f"error: {train_root}/meta: {len(exps)} rendered training images, the lux calibration "
                         f"needs {n} (--calib-images)")
    return float(statistics.median(2.0 ** e for e in exps))


def illumination_ranges(lux: float, f_ref: float, lux_ref: float, spread: float) -> dict[str, tuple[float, float]]:
    """Environment strength and light power ranges of one lux level (see the module docstring)."""
    scale = f_ref * lux / lux_ref
    env, power = _geo_mid(ENV_RANGE) * scale, _geo_mid(POWER_RANGE) * scale
    return {"environment.strength": (env / spread, env * spread), "lights.power": (power / spread, power * spread)}


def base_overrides(args: argparse.Namespace, out: Path, n: int, seed: int) -> list[str]:
    return [f"num_images={n}", f"resolution=[{args.resolution[0]},{args.resolution[1]}]",
            f"render.samples={args.samples}", f"seed={seed}", f"output_dir={out}"]


def plan(args: argparse.Namespace, f_ref: float | None) -> list[tuple[str, list[str], dict[str, Any]]]:
    """(name, generator overrides, metadata) per set; illumination sets need the calibration f_ref."""
    root = Path(args.root)
    bg, env = f"background.ids=[{TRAIN_BG[0]},{TRAIN_BG[1]}]", f"environment.ids=[{TRAIN_ENV[0]},{TRAIN_ENV[1]}]"
    sets: list[tuple[str, list[str], dict[str, Any]]] = [
        ("train", base_overrides(args, root / "train", args.n_train, args.seed) + [bg, env],
         {"role": "train", "background_ids": TRAIN_BG, "environment_ids": TRAIN_ENV}),
        ("test_synthetic", base_overrides(args, root / "test_synthetic", args.n_test, args.seed + 1) + [bg, env],
         {"role": "held-out scenes", "background_ids": TRAIN_BG, "environment_ids": TRAIN_ENV}),
        ("test_backgrounds", base_overrides(args, root / "test_backgrounds", args.n_test, args.seed + 2)
         + [f"background.ids=[{HELD_BG[0]},{HELD_BG[1]}]", f"environment.ids=[{HELD_ENV[0]},{HELD_ENV[1]}]"],
         {"role": "held-out backgrounds and environments", "background_ids": HELD_BG, "environment_ids": HELD_ENV}),
    ]
    for i, lux in enumerate(args.lux):
        name = f"test_illum_{int(lux)}"
        meta: dict[str, Any] = {"role": "illumination sweep", "lux": lux, "background_ids": TRAIN_BG,
                                "environment_ids": TRAIN_ENV}
        ov = base_overrides(args, root / name, args.n_illum, args.seed + 10 + i)
        ov += [bg, env, "brightness.target_mean=null"]  # exposure normalisation would undo the light level
        if f_ref is not None:
            rng = illumination_ranges(lux, f_ref, args.lux_ref, args.level_spread)
            ov += [f"environment.strength={_fmt(rng['environment.strength'])}",
                   f"lights.power={_fmt(rng['lights.power'])}"]
            meta.update({k: list(v) for k, v in rng.items()})
            meta.update({"f_ref": f_ref, "lux_ref": args.lux_ref, "level_spread": args.level_spread})
        sets.append((name, ov, meta))
    return sets


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", default="data/seg_budget")
    ap.add_argument("--n-train", type=int, default=60)
    ap.add_argument("--n-test", type=int, default=20)
    ap.add_argument("--n-illum", type=int, default=10, help="images per illumination level")
    ap.add_argument("--lux", type=float, nargs="+", default=[400.0, 1000.0, 2500.0, 6000.0])
    ap.add_argument("--lux-ref", type=float, default=1550.0,
                    help="lux at which the median training scene reaches its normalised brightness")
    ap.add_argument("--level-spread", type=float, default=1.25)
    ap.add_argument("--calib-images", type=int, default=12,
                    help="calibrate f_ref on the first N training images (stem order)")
    ap.add_argument("--f-ref", type=float, default=None, help="use this f_ref instead of calibrating")
    ap.add_argument("--resolution", type=int, nargs=2, default=[320, 240], metavar=("W", "H"))
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0, help="train seed; test sets use seed+1, +2, +10+i")
    ap.add_argument("--only", nargs="+", default=None, help="render only these sets (names as below)")
    ap.add_argument("--python", default=sys.executable)
    ap.add_argument("--dry-run", action="store_true", help="print the generator commands only")
    args = ap.parse_args(argv)

    root = Path(args.root)
    train = root / "train"
    manifest: dict[str, Any] = {"seed": args.seed, "resolution": args.resolution, "samples": args.samples,
                                "sets": {}}
    # The train set goes first: the illumination sets are calibrated on its exposures.
    for pass_ in ("train", "rest"):
        todo_illum = any(n.startswith("test_illum_") and (not args.only or n in args.only)
                         for n, _, _ in plan(args, None))
        f_ref = None
        if pass_ == "rest" and todo_illum and not args.dry_run:
            f_ref = args.f_ref if args.f_ref is not None else exposure_reference(train, args.calib_images)
            manifest.update({"f_ref": f_ref, "calib_images": None if args.f_ref is not None else args.calib_images})
        for name, overrides, meta in plan(args, f_ref if pass_ == "rest" else None):
            if (name == "train") != (pass_ == "train") or (args.only and name not in args.only):
                continue
            cmd = [args.python, "-m", "datagen.generate", *overrides]
            print(" ".join(cmd), flush=True)
            if args.dry_run:
                continue
            t0 = time.perf_counter()
            rc = subprocess.run(cmd, cwd=REPO, check=False).returncode
            if rc:
                print(f"error: rendering {name} failed (exit {rc})", file=sys.stderr)
                return rc
            out = root / name
            metas = _metas(out)
            meta.update({"dir": str(out), "overrides": overrides, "n_images": len(metas),
                         "wall_s_this_run": round(time.perf_counter() - t0, 1),  # ~0 when all were done
                         "cycles_s_total": round(sum(m["render"].get("render_seconds", 0.0) for m in metas), 1),
                         "mean_brightness": _mean_brightness(metas)})
            manifest["sets"][name] = meta
    if not args.dry_run:
        path = root / "testsets.json"
        old = json.loads(path.read_text()) if path.is_file() else {}
        old.update({k: v for k, v in manifest.items() if k != "sets"})
        old.setdefault("sets", {}).update(manifest["sets"])  # --only keeps the other sets' records
        path.write_text(json.dumps(old, indent=2))
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
