"""Segmentation speed, side by side: training throughput (images/s) and CPU inference latency per
image with and without TTA, for TransFragNet and the table-I baselines, at a small input size.

    python benchmarks/bench_segmentation.py [--size 96] [--batch 4] [--steps 3] [--threads 2] [--models a,b]

Times are the fastest of the repeats; with the authors' network in the run, every model also gets its
train-step and inference time as a ratio to it (issue 14's goal: at most 2x and 1.5x at 224^2).

Writes benchmarks/results/segmentation.json (machine info, the command, the figures). Random init:
speed does not depend on the weights. The full-size (224^2, 100-epoch) accuracy run needs a GPU:
python -m training.train experiment=paper data.root=... trainer=gpu
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from training.infer.tta import tta_predict  # noqa: E402
from training.losses import TverskyLoss  # noqa: E402
from training.models import build_model  # noqa: E402

SWIN_T = "swin_tiny_patch4_window7_224"
FULL_DECODER = {"decoder_dims": [64, 32], "deform_impl": "torchvision", "deform_at": "fine"}
MODELS: dict[str, dict[str, Any]] = {
    "transfragnet_swin_tiny": {"name": "transfragnet", "backbone": SWIN_T},
    # The decoder's changes one at a time, from the first (literal) decoder to the default lean one:
    "transfragnet_full_decoder": {"name": "transfragnet", "backbone": SWIN_T, **FULL_DECODER},
    "transfragnet_full_grid_sample": {"name": "transfragnet", "backbone": SWIN_T,
                                      **{**FULL_DECODER, "deform_impl": "grid_sample"}},
    "transfragnet_coarse_deform": {"name": "transfragnet", "backbone": SWIN_T,
                                   **{**FULL_DECODER, "deform_impl": "grid_sample", "deform_at": "coarse"}},
    "reference_fpn_swin_tiny": {"name": "reference_fpn", "backbone": "swin_tiny_patch4_window7_224"},
    "efficientnet_b0": {"name": "plain_seg", "backbone": "efficientnet_b0"},
    "mobilenetv3_large": {"name": "plain_seg", "backbone": "mobilenetv3_large_100"},
}


class _Subject:
    """One model with its optimiser and inputs, and the fastest time seen for each measurement."""

    def __init__(self, name: str, cfg: dict[str, Any], size: int, batch: int) -> None:
        torch.manual_seed(0)
        self.name, self.batch = name, batch
        self.net = build_model({**cfg, "img_size": size})
        self.params = sum(p.numel() for p in self.net.parameters())
        self.opt = torch.optim.Adam(self.net.parameters(), lr=1e-4)
        self.loss_fn = TverskyLoss()
        self.x = torch.randn(batch, 3, size, size)
        self.y = (torch.rand(batch, 1, size, size) > 0.7).float()
        self.x1 = torch.randn(1, 3, size, size)
        self.best: dict[str, float] = {}

    def train_step(self) -> None:
        self.net.train()
        self.opt.zero_grad(set_to_none=True)
        self.loss_fn(self.net(self.x), self.y).backward()
        self.opt.step()

    def infer(self) -> None:
        self.net.eval()
        with torch.no_grad():
            torch.sigmoid(self.net(self.x1))

    def infer_tta(self) -> None:
        self.net.eval()
        with torch.no_grad():
            tta_predict(self.net, self.x1)

    def timed(self, what: str) -> None:
        t0 = time.perf_counter()
        getattr(self, what)()
        self.best[what] = min(self.best.get(what, float("inf")), time.perf_counter() - t0)

    def result(self) -> dict[str, Any]:
        return {
            "params_M": round(self.params / 1e6, 3),
            "train_images_per_s": round(self.batch / self.best["train_step"], 3),
            "infer_ms_per_image": round(1e3 * self.best["infer"], 2),
            "infer_tta_ms_per_image": round(1e3 * self.best["infer_tta"], 2),
            "tta_passes": 7,
        }


def bench_all(models: dict[str, dict[str, Any]], size: int, batch: int, steps: int, reps: int
              ) -> dict[str, dict[str, Any]]:
    """Time every model in interleaved rounds, keeping each one's fastest time.

    Round-robin rather than model after model: on a shared machine the load drifts over minutes, and a
    model timed in a quiet minute would look faster than its neighbour for no reason of its own.
    """
    subjects = [_Subject(n, c, size, batch) for n, c in models.items()]
    for s in subjects:  # warm-up (allocator, oneDNN kernels); not timed
        s.train_step()
        s.infer()
    plan = [("train_step", steps), ("infer", reps), ("infer_tta", max(reps // 3, 1))]
    for what, n in plan:
        for _ in range(n):
            for s in subjects:
                s.timed(what)
    out = {}
    for s in subjects:
        out[s.name] = s.result()
        print(f"{s.name:30s} {out[s.name]}", flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=96)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--reps", type=int, default=6)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--models", default=",".join(MODELS), help=f"comma-separated subset of {', '.join(MODELS)}")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "segmentation.json"))
    args = ap.parse_args()
    names = [m.strip() for m in args.models.split(",") if m.strip()]
    unknown = sorted(set(names) - set(MODELS))
    if unknown or not names:
        raise SystemExit(f"error: --models: unknown {unknown} (choose from {', '.join(MODELS)})")
    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    results = bench_all({n: MODELS[n] for n in names}, args.size, args.batch, args.steps, args.reps)
    ref = results.get("reference_fpn_swin_tiny")
    if ref:  # side-by-side ratios against the authors' network, measured in this run
        for r in results.values():
            r["train_step_vs_reference"] = round(ref["train_images_per_s"] / r["train_images_per_s"], 3)
            r["infer_vs_reference"] = round(r["infer_ms_per_image"] / ref["infer_ms_per_image"], 3)
    doc = {
        "command": " ".join([os.path.basename(sys.executable), *sys.argv]),
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(),
            "load_avg_1_5_15": [round(v, 2) for v in os.getloadavg()],  # shared CPUs skew timings
            "torch_threads": torch.get_num_threads(),
            "torch": torch.__version__,
            "python": platform.python_version(),
            "device": "cpu",
        },
        "settings": {"img_size": args.size, "train_batch": args.batch, "train_steps": args.steps,
                     "infer_batch": 1, "seed": 0, "init": "random", "loss": "tversky", "optimizer": "adam"},
        "results": results,
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=2))
    print(f"wrote {out} in {doc['wall_s']} s")


if __name__ == "__main__":
    main()
