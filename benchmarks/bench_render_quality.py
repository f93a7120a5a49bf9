"""Render quality per second (issue 17, target 1): PSNR / SSIM against a 1024-spp reference, per setting.

    python benchmarks/bench_render_quality.py [--scenes 4] [--resolution 320 240] [--threads 1] [--quick]

The same seeded scenes (the generator's own sampling, with the material forced per scene so glass and
both crystals appear; every support plane is a procedural texture) are rendered at a 1024-spp reference
without denoiser, the authors' 256 spp (no denoiser, the paper preset's adaptive threshold), the
project's presets (16 spp + OIDN default, 8 spp + OIDN fast), 32 / 64 spp + OIDN, and Cycles options
at 16 spp (adaptive sampling, denoiser prefilter and guiding passes, light tree, path guiding, clamping,
bounce limits; the optional ``render.*`` keys of datagen/blender/render.py).

Scoring is on the 8-bit display RGB the dataset stores. Every setting of a scene is shown with the
exposure solved on the reference (the generator solves it per image from its own noisy pixels; a
shared exposure keeps brightness differences out of the noise figures). The reference is rendered
with another Cycles seed than the other settings (all seed 0, like the generator): with the same seed
its first 256 samples would be those of the 256-spp image, and that image would look closer to it
than it is.

Each render is cached under ``<results>/.render_quality.parts/`` keyed by its settings, so a rerun
after an interruption renders only what is missing. Writes ``<results>/render_quality.json`` and
``render_quality.png`` (PSNR against seconds; copied to docs/images/ on a full run).
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import RESULTS, compose_dataset_config, write_result  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CACHE_VERSION = 1
REFERENCE_CYCLES_SEED = 1  # every other setting renders with the generator's seed 0
MATERIALS = ("glass", "colored_crystal", "colorless_crystal", "acrylic", "plastic")
# Scene k forces material k (cycling); seeds are arbitrary but fixed, so the scenes are too.
SCENE_SEED_BASE = 1700
PSNR_CAP = 100.0  # dB reported for identical images (MSE 0)


@dataclass(frozen=True)
class Setting:
    name: str
    label: str
    render: dict[str, Any] = field(default_factory=dict)  # overrides of cfg["render"]
    cycles_seed: int = 0


REFERENCE = Setting("ref_1024", "reference 1024 spp, no denoiser",
                    {"samples": 1024, "denoiser": "NONE", "adaptive_threshold": 0.0}, REFERENCE_CYCLES_SEED)
AUTHORS = Setting("authors_256", "authors 256 spp, no denoiser (paper preset)",
                  {"samples": 256, "denoiser": "NONE", "adaptive_threshold": 0.01})
SETTINGS: tuple[Setting, ...] = (
    AUTHORS,
    Setting("default_16", "default preset: 16 spp + OIDN", {}),
    Setting("fast_8", "fast preset: 8 spp + OIDN", {"samples": 8, "adaptive_threshold": 0.1}),
    Setting("oidn_32", "32 spp + OIDN", {"samples": 32}),
    Setting("oidn_64", "64 spp + OIDN", {"samples": 64}),
    Setting("16_no_adaptive", "16 spp + OIDN, adaptive sampling off", {"adaptive_threshold": 0.0}),
    Setting("16_prefilter_fast", "16 spp + OIDN, prefilter FAST", {"denoise_prefilter": "FAST"}),
    Setting("16_passes_rgb", "16 spp + OIDN, no albedo/normal guiding", {"denoise_passes": "RGB"}),
    Setting("16_no_light_tree", "16 spp + OIDN, light tree off", {"light_tree": False}),
    Setting("16_path_guiding", "16 spp + OIDN, path guiding on", {"path_guiding": True}),
    Setting("16_clamp_1", "16 spp + OIDN, clamp indirect 1", {"clamp_indirect": 1.0}),
    Setting("16_low_bounces", "16 spp + OIDN, bounces 8/8/4/8",
            {"max_bounces": 8, "transmission_bounces": 8, "glossy_bounces": 4, "transparent_max_bounces": 8}),
    Setting("32_path_guiding", "32 spp + OIDN, path guiding on", {"samples": 32, "path_guiding": True}),
)
QUICK_REFERENCE = Setting("ref_1024", "quick reference 32 spp", {"samples": 32, "denoiser": "NONE",
                                                                  "adaptive_threshold": 0.0},
                          REFERENCE_CYCLES_SEED)
QUICK_SETTINGS: tuple[Setting, ...] = (
    Setting("authors_256", "quick stand-in for 256 spp: 8 spp, no denoiser",
            {"samples": 8, "denoiser": "NONE", "adaptive_threshold": 0.01}),
    Setting("default_16", "default preset: 16 spp + OIDN", {}),
    Setting("16_no_light_tree", "16 spp + OIDN, light tree off", {"light_tree": False}),
)
# Tiny scenes for --quick (and the test): one object, few pieces.
QUICK_SCENE = ("objects.per_scene=[1,1]", "fragments.per_image=[1,3]", "fracture.seed_count=[4,6]")


# ---------------------------------------------------------------- scoring (pure numpy, tested)

def psnr(reference: np.ndarray, image: np.ndarray, data_range: float = 255.0) -> float:
    """Peak signal-to-noise ratio in dB; ``PSNR_CAP`` for identical images."""
    a, b = np.asarray(reference, np.float64), np.asarray(image, np.float64)
    if a.shape != b.shape:
        raise ValueError(f"psnr: shapes differ, {a.shape} vs {b.shape}")
    mse = float(np.mean((a - b) ** 2))
    if mse == 0.0:
        return PSNR_CAP
    return float(min(PSNR_CAP, 10.0 * np.log10(data_range**2 / mse)))


def _gaussian_kernel(sigma: float, radius: int) -> np.ndarray:
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    k = np.exp(-0.5 * (x / sigma) ** 2)
    return k / k.sum()


def _blur(img: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Separable filter of a 2-D array, valid part only (no padding: borders are left out of the mean)."""
    r = len(kernel) // 2
    h, w = img.shape
    rows = sum(kernel[i] * img[:, i:w - 2 * r + i] for i in range(len(kernel)))
    return sum(kernel[i] * rows[i:h - 2 * r + i, :] for i in range(len(kernel)))


def ssim(reference: np.ndarray, image: np.ndarray, data_range: float = 255.0, sigma: float = 1.5) -> float:
    """Mean structural similarity (Wang et al. 2004: 11x11 Gaussian window, sigma 1.5, K1 0.01, K2 0.03),
    averaged over channels; 1.0 for identical images."""
    a, b = np.asarray(reference, np.float64), np.asarray(image, np.float64)
    if a.shape != b.shape:
        raise ValueError(f"ssim: shapes differ, {a.shape} vs {b.shape}")
    if a.ndim == 2:
        a, b = a[..., None], b[..., None]
    radius = int(3.5 * sigma + 0.5)
    if min(a.shape[:2]) <= 2 * radius:
        raise ValueError(f"ssim: image {a.shape[:2]} smaller than the {2 * radius + 1}-pixel window")
    kernel = _gaussian_kernel(sigma, radius)
    c1, c2 = (0.01 * data_range) ** 2, (0.03 * data_range) ** 2
    scores = []
    for ch in range(a.shape[2]):
        x, y = a[..., ch], b[..., ch]
        mx, my = _blur(x, kernel), _blur(y, kernel)
        vx = _blur(x * x, kernel) - mx * mx
        vy = _blur(y * y, kernel) - my * my
        cxy = _blur(x * y, kernel) - mx * my
        s = ((2 * mx * my + c1) * (2 * cxy + c2)) / ((mx * mx + my * my + c1) * (vx + vy + c2))
        scores.append(float(s.mean()))
    return float(np.mean(scores))


def summarise(per_scene: dict[str, dict[str, dict[str, float]]], names: list[str],
              baseline: str = "authors_256") -> dict[str, dict[str, float]]:
    """Mean seconds / PSNR / SSIM over scenes per setting, and time ratios to ``baseline``."""
    scenes = list(per_scene)
    out: dict[str, dict[str, float]] = {}
    for name in names:
        rows = [per_scene[s][name] for s in scenes]
        out[name] = {"seconds": float(np.mean([r["seconds"] for r in rows])),
                     "psnr": float(np.mean([r["psnr"] for r in rows])),
                     "ssim": float(np.mean([r["ssim"] for r in rows]))}
    if baseline in out:
        base = out[baseline]
        for name, row in out.items():
            ratios = [per_scene[s][name]["seconds"] / per_scene[s][baseline]["seconds"] for s in scenes]
            row["time_ratio_to_256"] = row["seconds"] / base["seconds"]
            row["time_ratio_to_256_median_over_scenes"] = float(np.median(ratios))
            row["psnr_minus_256"] = row["psnr"] - base["psnr"]
            row["ssim_minus_256"] = row["ssim"] - base["ssim"]
    return out


# ---------------------------------------------------------------- scenes and rendering

def scene_overrides(k: int, quick: bool) -> tuple[int, list[str]]:
    """Global seed and Hydra overrides of scene ``k``: material k (cycling) forced on every object."""
    forced = MATERIALS[k % len(MATERIALS)]
    weights = [f"materials.weights.{m}={1.0 if m == forced else 0.0}" for m in MATERIALS]
    return SCENE_SEED_BASE + k, [*weights, *(QUICK_SCENE if quick else ())]


compose = compose_dataset_config  # conf/dataset.yaml with overrides (benchmarks/common.py)


def render_cfg(base: dict, setting: Setting, threads: int) -> dict:
    out = {**base, **setting.render, "threads": threads, "device": "CPU"}
    return out


def cache_key(scene: dict, rcfg: dict, setting: Setting, resolution: tuple[int, int], blender: str) -> str:
    doc = {"v": CACHE_VERSION, "scene": scene, "render": rcfg, "cycles_seed": setting.cycles_seed,
           "resolution": list(resolution), "blender": blender}
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:20]


def load_cached(path: Path) -> tuple[np.ndarray, float, dict] | None:
    """Linear RGB, render seconds and the Cycles setup of a cached render; None if absent or torn."""
    try:
        with np.load(path) as z:
            setup = json.loads(str(z["setup"])) if "setup" in z.files else {}  # files of the first version
            return z["linear"].astype(np.float32), float(z["seconds"]), setup
    except (OSError, ValueError, KeyError):
        return None  # absent or a torn file: render again


def save_cached(path: Path, linear: np.ndarray, seconds: float, setup: dict) -> None:
    """Written beside ``path`` and moved in, so an interrupted run never leaves half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez_compressed(buf, linear=linear.astype(np.float32), seconds=np.float64(seconds),
                        setup=np.array(json.dumps(setup, default=str)))
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_bytes(buf.getvalue())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def render_linear(br: Any, spec: Any, log_path: Path) -> tuple[np.ndarray, float]:
    """Scene-linear RGB of ``spec`` with the Cycles setup in place, and the generator's render seconds."""
    import tempfile

    from datagen.blender.scene import build_scene

    br.clear_scene()
    build_scene(spec)
    with tempfile.TemporaryDirectory(prefix="transfrag_rq_") as tmp:
        seconds = br._render_to(Path(tmp), log_path)  # the generator's own timing of the Cycles call
        exr = sorted(Path(tmp).glob("frame_passes*.exr"))
        if not exr:
            raise RuntimeError(f"scene {spec.stem}: Blender wrote no pass EXR")
        linear, _, _ = br.read_passes(exr[0], spec.width, spec.height)
    br.clear_scene()
    return linear, seconds


def cost(setting: Setting, base_samples: int) -> float:
    """Rough relative cost for the ETA: samples plus a fixed part (scene sync, denoising)."""
    return float(setting.render.get("samples", base_samples)) + 8.0


# ---------------------------------------------------------------- plot

def plot(mean: dict[str, dict[str, float]], labels: dict[str, str], path: Path, title: str) -> None:
    """PSNR against mean seconds per image (log x), with the goal lines; cv2 (matplotlib is not installed)."""
    import cv2

    w, h, m, legend = 1220, 560, 70, 370  # plot area on the left, a numbered legend on the right
    img = np.full((h, w, 3), 255, np.uint8)
    names = [n for n in mean if n != "ref_1024"]
    xs = np.log10([mean[n]["seconds"] for n in names])
    ys = np.array([mean[n]["psnr"] for n in names])
    x0, x1 = xs.min() - 0.1, xs.max() + 0.1
    y0, y1 = ys.min() - 1.0, ys.max() + 1.0

    def px(x: float, y: float) -> tuple[int, int]:
        return (int(m + (x - x0) / (x1 - x0) * (w - legend - 2 * m)),
                int(h - m - (y - y0) / (y1 - y0) * (h - 2 * m)))

    cv2.rectangle(img, (m, m), (w - legend - m, h - m), (0, 0, 0), 1)
    for dec in range(int(np.floor(x0)), int(np.ceil(x1)) + 1):
        for f in (1, 2, 5):
            x = dec + np.log10(f)
            if x0 <= x <= x1:
                p = px(x, y0)
                cv2.line(img, (p[0], h - m), (p[0], h - m + 5), (0, 0, 0), 1)
                cv2.putText(img, f"{10 ** x:g}", (p[0] - 10, h - m + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    for y in range(int(np.ceil(y0)), int(np.floor(y1)) + 1):
        p = px(x0, y)
        cv2.putText(img, f"{y}", (m - 30, p[1] + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    if "authors_256" in mean:  # goal: at least this PSNR in at most 1/10 of this time
        a = mean["authors_256"]
        cv2.line(img, px(x0, a["psnr"]), px(x1, a["psnr"]), (0, 0, 220), 1)
        gx = np.log10(a["seconds"] / 10)
        if x0 <= gx <= x1:
            cv2.line(img, px(gx, y0), px(gx, y1), (0, 0, 220), 1)
            cv2.putText(img, "1/10 of 256-spp time", (px(gx, y1)[0] + 4, m + 14), cv2.FONT_HERSHEY_SIMPLEX,
                        0.4, (0, 0, 220), 1)
    for i, (n, x, y) in enumerate(zip(names, xs, ys, strict=True), 1):
        colour = (0, 0, 220) if n == "authors_256" else (200, 90, 0) if n.startswith(("default", "fast")) \
            else (60, 140, 60)
        p = px(x, y)
        cv2.circle(img, p, 5, colour, -1)
        cv2.putText(img, str(i), (p[0] + 6, p[1] - 6 - 10 * (i % 2)), cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, 1)
        row = f"{i:>2} {n:<18} {mean[n]['seconds']:6.2f} s {mean[n]['psnr']:5.2f} dB"
        cv2.putText(img, row, (w - legend + 5, m + 14 + 20 * (i - 1)), cv2.FONT_HERSHEY_PLAIN, 0.95, colour, 1)
    cv2.putText(img, title, (m, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    cv2.putText(img, "mean render seconds per image (log)", (w // 2 - 140, h - 20), cv2.FONT_HERSHEY_SIMPLEX,
                0.45, (0, 0, 0), 1)
    cv2.putText(img, "PSNR dB vs 1024 spp", (5, m - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.png")
    cv2.imwrite(str(tmp), img)
    os.replace(tmp, path)


# ---------------------------------------------------------------- main

def main(argv: list[str] | None = None) -> int:
    from core.cli import ArgumentParser

    ap = ArgumentParser(prog="bench_render_quality", description=__doc__)
    ap.add_argument("--scenes", type=int, default=None, help="number of scenes (default 4; 2 with --quick)")
    ap.add_argument("--resolution", type=int, nargs=2, default=[320, 240], metavar=("W", "H"))
    ap.add_argument("--threads", type=int, default=1, help="Cycles render threads (render.threads)")
    ap.add_argument("--quick", action="store_true", help="seconds-long smoke run: 64x48, 2 scenes, few spp")
    args = ap.parse_args(argv)
    if args.quick:
        args.resolution = [64, 48]
    if args.scenes is None:
        args.scenes = 2 if args.quick else 4
    if args.scenes < 1:
        ap.error("--scenes: must be >= 1")
    if not all(8 <= v <= 4096 for v in args.resolution):
        ap.error(f"--resolution: expected W H in 8..4096, got {args.resolution}")
    if args.threads < 0:
        ap.error("--threads: must be >= 0 (0 = all cores)")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    name = "render_quality_quick" if args.quick else "render_quality"
    reference, settings = (QUICK_REFERENCE, QUICK_SETTINGS) if args.quick else (REFERENCE, SETTINGS)
    resolution = (int(args.resolution[0]), int(args.resolution[1]))
    parts = RESULTS / f".{name}.parts"

    import bpy
    from tqdm import tqdm

    from datagen.assets import load_assets
    from datagen.blender import render as br
    from datagen.pipeline import _sample_with_retries
    from datagen.tonemap import exposure_for_mean, to_display

    scenes = []
    for k in range(args.scenes):
        seed, overrides = scene_overrides(k, args.quick)
        cfg = compose(f"seed={seed}", f"resolution=[{resolution[0]},{resolution[1]}]", *overrides)
        lib = load_assets(cfg["assets_manifest"])
        spec, image_seed, attempt = _sample_with_retries(cfg, 0, lib)
        scenes.append({"name": f"s{k}_{MATERIALS[k % len(MATERIALS)]}", "cfg": cfg, "spec": spec,
                       "desc": {"seed": seed, "index": 0, "image_seed": image_seed, "attempt": attempt,
                                "overrides": overrides,
                                "materials": sorted({f.material["class"] for f in spec.fragments}),
                                "fragments": len(spec.fragments),
                                "background": {k2: v for k2, v in spec.background.items()
                                               if k2 in ("source", "id", "kind", "family", "name")}}})
    base_render = scenes[0]["cfg"]["render"]
    all_settings = (reference, *settings)
    total = sum(cost(s, int(base_render["samples"])) for s in all_settings) * len(scenes)
    linear: dict[tuple[str, str], np.ndarray] = {}
    seconds: dict[tuple[str, str], float] = {}
    info: dict[str, dict] = {}
    log_path = parts / "blender.log"
    parts.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    bar = tqdm(total=total, desc="rendering", unit="cost", bar_format="{l_bar}{bar}| {elapsed}<{remaining}")
    # Scene by scene, all settings of a scene back to back: the load of this shared machine drifts, and
    # the time ratios are between renders made minutes apart rather than a whole run apart.
    for sc in scenes:
        for setting in all_settings:
            rcfg = render_cfg(base_render, setting, args.threads)
            key = cache_key(sc["desc"], rcfg, setting, resolution, bpy.app.version_string)
            path = parts / f"{sc['name']}__{setting.name}__{key}.npz"
            cached = load_cached(path)
            if cached is None:
                br.reset_blender()  # a fresh Blender per render: no option leaks into the next setting
                setup = {**br.configure(rcfg, *resolution), "cycles_seed": setting.cycles_seed}
                bpy.context.scene.cycles.seed = setting.cycles_seed
                lin, secs = render_linear(br, sc["spec"], log_path)
                save_cached(path, lin, secs, setup)
                how = "rendered"
            else:
                lin, secs, setup = cached
                how = "cached"
            info[setting.name] = setup
            linear[sc["name"], setting.name], seconds[sc["name"], setting.name] = lin, secs
            bar.update(cost(setting, int(base_render["samples"])))
            bar.write(f"{sc['name']:>22} {setting.name:<18} {secs:7.1f} s ({how}); "
                      f"elapsed {time.perf_counter() - t_start:.0f} s")
    bar.close()

    per_scene: dict[str, dict[str, dict[str, float]]] = {}
    exposures = {}
    for sc in scenes:
        ref = linear[sc["name"], reference.name]
        target = sc["spec"].brightness_target
        exposure = exposure_for_mean(ref, target) if target is not None else 0.0
        exposures[sc["name"]] = exposure
        ref_rgb = to_display(ref, exposure)
        per_scene[sc["name"]] = {}
        for setting in all_settings:
            rgb = to_display(linear[sc["name"], setting.name], exposure)
            per_scene[sc["name"]][setting.name] = {"seconds": seconds[sc["name"], setting.name],
                                                   "psnr": psnr(ref_rgb, rgb), "ssim": ssim(ref_rgb, rgb)}
    names = [s.name for s in all_settings]
    mean = summarise(per_scene, names)
    base = mean["authors_256"]
    meets = [n for n in names if n not in ("ref_1024", "authors_256")
             and mean[n]["psnr"] >= base["psnr"] and mean[n]["time_ratio_to_256"] <= 0.1]
    within = [n for n in names if n not in ("ref_1024", "authors_256") and mean[n]["time_ratio_to_256"] <= 0.1]
    closest = max(within, key=lambda n: mean[n]["psnr"]) if within else None
    settings_doc = {}
    for s in all_settings:
        r = render_cfg(base_render, s, args.threads)
        settings_doc[s.name] = {"label": s.label, "overrides": s.render, "spp": int(r["samples"]),
                                "adaptive_threshold": float(r["adaptive_threshold"]),
                                "denoiser": str(r["denoiser"]), "cycles_seed": s.cycles_seed,
                                "cycles_setup": info.get(s.name)}
    figures = {
        "quick": bool(args.quick),
        "resolution": list(resolution),
        "resolution_note": ("320x240, not the dataset's 640x480, to fit the compute budget on this shared "
                            "2-core machine: a 1024-spp reference at 640x480 takes ~15 min per scene here. "
                            "Ratios of times between settings carry over; absolute PSNR does not."
                            if resolution == (320, 240) and not args.quick else
                            "smoke run at a tiny size; figures are not meaningful" if args.quick else
                            f"{resolution[0]}x{resolution[1]} (set with --resolution)"),
        "render_threads": args.threads,
        "device": "CPU",
        "blender": bpy.app.version_string,
        "scoring": ("PSNR (dB, 8-bit, capped at 100) and SSIM (Gaussian 11x11, sigma 1.5, mean over RGB, "
                    "own numpy code; scikit-image is not installed) of the display RGB against the reference "
                    "rendered with Cycles seed 1, all images shown with the exposure solved on the reference"),
        "seconds": "the generator's render_seconds: wall time of the Cycles render call (sync, sampling, "
                   "denoising), scene building excluded",
        "settings": settings_doc,
        "scenes": {sc["name"]: {**sc["desc"], "exposure": exposures[sc["name"]]} for sc in scenes},
        "per_scene": per_scene,
        "mean": mean,
        "goal": {"text": "a default preset reaching at least the 256-spp PSNR in at most 1/10 of its time",
                 "default_16_met": "default_16" in meets, "settings_meeting_it": meets,
                 "closest_within_0.1x_time": closest,
                 "closest_psnr_minus_256": mean[closest]["psnr_minus_256"] if closest else None},
        "load_avg_end": [round(v, 2) for v in os.getloadavg()],
        "wall_seconds": time.perf_counter() - t_start,
    }
    print(f"{'setting':<18} {'spp':>5} {'denoise':>8} {'s/img':>7} {'x256':>6} {'PSNR':>6} {'SSIM':>6}")
    for n in names:
        r = mean[n]
        print(f"{n:<18} {settings_doc[n]['spp']:>5} {settings_doc[n]['denoiser'][:8]:>8} {r['seconds']:7.2f} "
              f"{r['time_ratio_to_256']:6.3f} {r['psnr']:6.2f} {r['ssim']:6.4f}")
    out = write_result(name, figures)
    png = RESULTS / f"{name}.png"
    plot(mean, {s.name: s.label for s in all_settings}, png,
         f"{len(scenes)} scenes, {resolution[0]}x{resolution[1]}, {args.threads} thread(s), Blender "
         f"{bpy.app.version_string}")
    if not args.quick and not os.environ.get("TRANSFRAG_BENCH_RESULTS"):
        shutil.copyfile(png, ROOT / "docs" / "images" / "render_quality.png")
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
