"""Tactile pipeline benchmark (issue 4): height error on analytic indenters with the contact mask from the
learned U-Net and from ground truth (and the threshold stand-in), milliseconds per stage, and the U-Net's
contact IoU per material on held-out simulated frames.

    python benchmarks/bench_tactile.py --model RUN/export/model.onnx --data TACTILE_ROOT \
        [--extra-data OTHER_TACTILE_ROOT] [--repeats 3] [--threads 2]

Held-out frames are the test fragments recorded in the model's own safetensors metadata (the split the
training used), so no training frame is scored. ``--extra-data`` scores every frame of another tactile
dataset (e.g. mesh presses from ``make tactile-dataset``), which the model never saw.
Writes benchmarks/results/tactile.json.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import write_result  # noqa: E402

from datagen.tactile_io import list_tactile_frames, read_tactile_frame  # noqa: E402
from datagen.tactile_sim import SimConfig, shapes, simulate_from_penetration  # noqa: E402
from reassembly.tactile import reconstruct  # noqa: E402
from reassembly.tactile.learned_mask import OnnxContactSegmenter  # noqa: E402

# Analytic indenters at the Mini's full 320x240 frame (mm): what a ball, a rod and a shard edge leave.
SHAPES = {
    "sphere_cap_r4_d0.8": lambda: shapes.sphere_cap(4.0, 0.8, (1.0, -0.5)),
    "cylinder_edge_r3_d0.6": lambda: shapes.cylinder_edge(3.0, 0.6, angle_rad=0.3, offset_mm=0.5),
    "wedge_120deg_d0.5": lambda: shapes.wedge(120.0, 0.5, angle_rad=0.5, offset_mm=-0.4),
}


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return 1.0 if union == 0 else float(np.logical_and(a, b).sum() / union)


def height_errors(rec: np.ndarray, gt: np.ndarray, contact: np.ndarray) -> dict[str, float]:
    err = rec - gt
    return {
        "rmse_mm": float(np.sqrt(np.mean(err**2))),
        "rmse_contact_mm": float(np.sqrt(np.mean(err[contact] ** 2))),
        "peak_error_mm": float(rec.max() - gt.max()),  # signed: < 0 means the dent comes out too shallow
        "max_abs_error_mm": float(np.abs(err).max()),
    }


def _mean(rows: list[dict[str, float]]) -> dict[str, float]:
    return {k: round(float(np.mean([r[k] for r in rows])), 5) for k in rows[0]}


def bench_shapes(seg: OnnxContactSegmenter, repeats: int, seed: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """Simulate each shape ``repeats`` times on the nominal sensor (the default calibration's) and
    reconstruct it with each mask source."""
    per_shape: dict[str, Any] = {}
    times: dict[str, list[float]] = defaultdict(list)
    for s_idx, (name, make) in enumerate(SHAPES.items()):
        rows: dict[str, list[dict[str, float]]] = defaultdict(list)
        ious = []
        for r in range(repeats):
            rng = np.random.default_rng([seed, s_idx, r])
            t = time.perf_counter()
            sample = simulate_from_penetration(make(), rng, SimConfig(optics_variation=0.0))
            times["simulate_ms"].append(1e3 * (time.perf_counter() - t))
            t = time.perf_counter()
            learned = seg.predict(sample.rgb, sample.background)
            times["segment_unet_ms"].append(1e3 * (time.perf_counter() - t))
            ious.append(iou(learned, sample.contact_mask))
            for source, mask in (("ground_truth", sample.contact_mask), ("learned_unet", learned),
                                 ("threshold", None)):
                if mask is not None and not mask.any():
                    rows[source].append({"rmse_mm": float("nan"), "rmse_contact_mm": float("nan"),
                                         "peak_error_mm": float("nan"), "max_abs_error_mm": float("nan")})
                    continue
                t = time.perf_counter()
                prof = reconstruct(sample.rgb, sample.background, contact_mask=mask)
                total = 1e3 * (time.perf_counter() - t)
                if source == "learned_unet":
                    for k, v in prof.meta["timings"].items():
                        times[k].append(v)
                    times["reconstruct_total_ms"].append(total)
                if source == "threshold":
                    # The stand-in thresholds inside the normalise stage; timed together.
                    times["threshold_normalise_plus_segment_ms"].append(prof.meta["timings"]["normalise_ms"])
                rows[source].append(height_errors(prof.height_mm, sample.height_mm, sample.contact_mask))
        per_shape[name] = {
            "true_peak_mm": round(float(sample.height_mm.max()), 4),
            "contact_px": int(sample.contact_mask.sum()),
            "unet_contact_iou": round(float(np.mean(ious)), 4),
            **{src: _mean(v) for src, v in rows.items()},
        }
        res = per_shape[name]
        print(f"{name:24s} iou {res['unet_contact_iou']:.3f}  " + "  ".join(
            f"{s}: rmse {res[s]['rmse_mm']:.4f} peak {res[s]['peak_error_mm']:+.4f}"
            for s in ("ground_truth", "learned_unet", "threshold")), flush=True)
    timing = {k: {"median": round(float(np.median(v)), 2), "n": len(v)} for k, v in sorted(times.items())}
    return per_shape, timing


def held_out_ids(onnx_path: Path) -> list[str] | None:
    """Test fragments of the training split, from the safetensors written next to the ONNX file."""
    st = onnx_path.with_suffix(".safetensors")
    if not st.is_file():
        return None
    from safetensors import safe_open

    with safe_open(str(st), framework="numpy") as f:
        hp = json.loads((f.metadata() or {}).get("hyper_parameters", "{}"))
    return ((hp.get("data_meta") or {}).get("fragments") or {}).get("test")


def bench_iou(seg: OnnxContactSegmenter, root: Path, fragments: list[str] | None) -> dict[str, Any]:
    """Contact IoU at the frame's full resolution, per material (and per shape when the meta has one)."""
    by_mat: dict[str, list[float]] = defaultdict(list)
    by_shape: dict[str, list[float]] = defaultdict(list)
    ms, area_ratio = [], []
    for fid in list_tactile_frames(root):
        rgb, bg, mask, _h, _g, meta = read_tactile_frame(root, fid)
        if fragments is not None and meta.get("fragment_id") not in fragments:
            continue
        if seg.frame_hw is not None and rgb.shape[:2] != seg.frame_hw:
            raise SystemExit(f"error: {root} frames are {rgb.shape[1]}x{rgb.shape[0]}, model expects {seg.frame_hw}")
        t = time.perf_counter()
        pred = seg.predict(rgb, bg)
        ms.append(1e3 * (time.perf_counter() - t))
        v = iou(pred, mask)
        area_ratio.append(float(pred.sum() / max(mask.sum(), 1)))
        by_mat[str(meta.get("material", "unknown"))].append(v)
        if "shape" in meta:
            by_shape[str(meta["shape"])].append(v)
    if not ms:
        raise SystemExit(f"error: no frames to score under {root}")
    allv = [v for vs in by_mat.values() for v in vs]

    def summary(g: dict[str, list[float]]) -> dict[str, Any]:
        return {k: {"mean_iou": round(float(np.mean(v)), 4), "min_iou": round(float(np.min(v)), 4),
                    "n_frames": len(v)} for k, v in sorted(g.items())}

    out = {"root": str(root), "n_frames": len(allv), "mean_iou": round(float(np.mean(allv)), 4),
           "predicted_over_true_area_median": round(float(np.median(area_ratio)), 3),
           "per_material": summary(by_mat), "segment_ms_median": round(float(np.median(ms)), 2)}
    if by_shape:
        out["per_shape"] = summary(by_shape)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", type=Path, required=True, help="exported model.onnx of a tactile_unet run")
    ap.add_argument("--data", type=Path, required=True, help="the tactile dataset the model was trained on")
    ap.add_argument("--extra-data", type=Path, default=None, help="another tactile dataset, scored entirely")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = args.threads
    seg = OnnxContactSegmenter(args.model)
    seg.session = ort.InferenceSession(str(args.model), so, providers=["CPUExecutionProvider"])
    side = args.model.with_suffix(".json")
    model_meta = json.loads(side.read_text()) if side.is_file() else {}
    per_shape, timing = bench_shapes(seg, args.repeats, args.seed)
    fragments = held_out_ids(args.model)
    held = bench_iou(seg, args.data, fragments)
    held["fragments"] = fragments
    print(f"held-out IoU {held['mean_iou']:.4f} over {held['n_frames']} frames: {held['per_material']}", flush=True)
    figures: dict[str, Any] = {
        "model": {"onnx": str(args.model), "sha256": hashlib.sha256(args.model.read_bytes()).hexdigest(),
                  "architecture": model_meta.get("model"), "input_size_hw": list(seg.input_hw),
                  "frame_size_hw": list(seg.frame_hw or []), "use_difference": seg.use_difference,
                  "threshold": seg.threshold, "training_seed": model_meta.get("seed"),
                  "source_checkpoint": model_meta.get("source_checkpoint")},
        "seed": args.seed, "repeats": args.repeats, "onnxruntime_threads": args.threads,
        "height_error_mm": per_shape,
        "ms_per_frame": timing,
        "contact_iou_held_out": held,
        "notes": "analytic shapes on the nominal sensor (optics_variation=0, matching the default calibration), "
                 "320x240, noise 0.8-2 DN; errors vs the simulator's gel height; peak_error = max(rec) - max(gt)",
    }
    if args.extra_data is not None:
        figures["contact_iou_extra"] = bench_iou(seg, args.extra_data, None)
        print(f"extra-data IoU {figures['contact_iou_extra']['mean_iou']:.4f}", flush=True)
    print(f"wrote {write_result('tactile', figures)}")


if __name__ == "__main__":
    main()
