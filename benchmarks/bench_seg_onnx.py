"""Segmenter latency as the rig sees it: each network exported to ONNX and run by ONNX Runtime on the CPU.

    python benchmarks/bench_seg_onnx.py [--size 224] [--reps 10] [--threads 2] [--models a,b]

Every model is built with random weights (seed 0; latency does not depend on them), exported with torch's
dynamo exporter at a static 1x3xHxW input (the rig feeds one image at a time, and static shapes let ONNX
Runtime fold and fuse more), and timed through an ``onnxruntime.InferenceSession`` with all graph
optimisations on. The models are timed in interleaved rounds and each keeps its fastest run, so a drift in
the shared machine's load does not favour one of them. Each exported graph is checked against PyTorch on
the same seeded input: the largest probability difference must stay within ``--atol`` (1e-4).

Writes benchmarks/results/seg_onnx.json with the machine, the command, per model the latency, its ratio to
the authors' network, the parity figures and the ops in the graph.
"""
from __future__ import annotations

import sys
import tempfile
import time
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import write_result  # noqa: E402

from core.cli import ArgumentParser  # noqa: E402

SWIN_T = "swin_tiny_patch4_window7_224"
MODELS: dict[str, dict[str, Any]] = {
    "reference_fpn_swin_tiny": {"name": "reference_fpn", "backbone": SWIN_T},
    "transfragnet_swin_tiny": {"name": "transfragnet", "backbone": SWIN_T},
    "transfragnet_full_decoder": {"name": "transfragnet", "backbone": SWIN_T, "decoder_dims": [64, 32],
                                  "deform_impl": "torchvision", "deform_at": "fine"},
    "efficientnet_b0": {"name": "plain_seg", "backbone": "efficientnet_b0"},
    "mobilenetv3_large": {"name": "plain_seg", "backbone": "mobilenetv3_large_100"},
}
REFERENCE = "reference_fpn_swin_tiny"


def export_and_check(name: str, cfg: dict[str, Any], size: int, out_dir: Path, threads: int, atol: float
                     ) -> tuple[Any, np.ndarray, dict[str, Any]]:
    """Export one model; return its ORT session, the input and the parity/graph figures."""
    import onnx
    import onnxruntime as ort
    import torch

    from training.models import build_model

    torch.manual_seed(0)
    net = build_model({**cfg, "img_size": size}).eval()
    x = np.random.default_rng(0).normal(0, 1, (1, 3, size, size)).astype(np.float32)
    path = out_dir / f"{name}.onnx"
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prog = torch.onnx.export(net, (torch.from_numpy(x),), dynamo=True, opset_version=19, input_names=["image"],
                                 output_names=["logits"], external_data=False, verbose=False)
        prog.save(str(path))
    export_s = time.perf_counter() - t0
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    with torch.no_grad():
        ref = torch.sigmoid(net(torch.from_numpy(x))).numpy()
    got = 1.0 / (1.0 + np.exp(-sess.run(None, {"image": x})[0]))
    diff = float(np.abs(ref - got).max())
    ops = Counter(n.op_type for n in onnx.load(str(path)).graph.node)
    info = {"export_s": round(export_s, 1), "onnx_mb": round(path.stat().st_size / 2**20, 1),
            "max_abs_prob_diff": diff, "parity_atol": atol, "parity_passed": bool(diff <= atol),
            "graph_nodes": int(sum(ops.values())),
            "ops_of_note": {k: ops[k] for k in ("DeformConv", "GridSample", "ConvTranspose", "Resize") if ops[k]}}
    return sess, x, info


def main(argv: list[str] | None = None) -> int:
    ap = ArgumentParser(prog="bench_seg_onnx", description=__doc__)
    ap.add_argument("--size", type=int, default=224)
    ap.add_argument("--reps", type=int, default=10)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--atol", type=float, default=1e-4)
    ap.add_argument("--models", default=",".join(MODELS), help=f"comma-separated subset of {', '.join(MODELS)}")
    ap.add_argument("--name", default="seg_onnx", help="result file benchmarks/results/<name>.json")
    args = ap.parse_args(argv)
    names = [m.strip() for m in args.models.split(",") if m.strip()]
    unknown = sorted(set(names) - set(MODELS))
    if unknown or not names:
        ap.error(f"--models: unknown {unknown} (choose from {', '.join(MODELS)})")
    import torch

    torch.set_num_threads(args.threads)
    t_start = time.perf_counter()
    results: dict[str, dict[str, Any]] = {}
    sessions = {}
    with tempfile.TemporaryDirectory() as tmp:
        for n in names:
            sess, x, info = export_and_check(n, MODELS[n], args.size, Path(tmp), args.threads, args.atol)
            sessions[n] = (sess, x)
            results[n] = info
            print(f"exported {n}: {info}", flush=True)
        best = {n: float("inf") for n in names}
        for sess, x in sessions.values():  # warm-up (allocations, kernel choice)
            sess.run(None, {"image": x})
        for _ in range(args.reps):
            for n, (sess, x) in sessions.items():
                t0 = time.perf_counter()
                sess.run(None, {"image": x})
                best[n] = min(best[n], time.perf_counter() - t0)
    for n in names:
        results[n]["onnx_ms_per_image"] = round(1e3 * best[n], 2)
    if REFERENCE in results:
        for n in names:
            results[n]["vs_reference"] = round(best[n] / best[REFERENCE], 3)
    for n in names:
        print(f"{n:28s} {results[n]['onnx_ms_per_image']:8.1f} ms  x{results[n].get('vs_reference', float('nan')):.2f}"
              f"  parity {results[n]['max_abs_prob_diff']:.1e}", flush=True)
    figures = {"size": args.size, "reps": args.reps, "threads": args.threads, "seed": 0, "init": "random",
               "batch": 1, "static_shapes": True, "opset": 19, "exporter": "dynamo",
               "results": results, "wall_s": round(time.perf_counter() - t_start, 1)}
    print(write_result(args.name, figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
