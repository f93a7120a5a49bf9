"""Segmentation speed, side by side: training throughput (images/s) and CPU inference latency per
image with and without TTA, for TransFragNet and the table-I baselines, at a small input size.

    python benchmarks/bench_segmentation.py [--size 96] [--batch 4] [--steps 3] [--threads 2]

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

MODELS: dict[str, dict[str, Any]] = {
    "transfragnet_swin_tiny": {"name": "transfragnet", "backbone": "swin_tiny_patch4_window7_224"},
    "reference_fpn_swin_tiny": {"name": "reference_fpn", "backbone": "swin_tiny_patch4_window7_224"},
    "efficientnet_b0": {"name": "plain_seg", "backbone": "efficientnet_b0"},
    "mobilenetv3_large": {"name": "plain_seg", "backbone": "mobilenetv3_large_100"},
}


def _time(fn: Any, reps: int) -> float:
    fn()  # warm-up (allocator, oneDNN kernels)
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t0) / reps


def bench(name: str, cfg: dict[str, Any], size: int, batch: int, steps: int, reps: int) -> dict[str, Any]:
    torch.manual_seed(0)
    net = build_model({**cfg, "img_size": size})
    params = sum(p.numel() for p in net.parameters())
    opt = torch.optim.Adam(net.parameters(), lr=1e-4)
    loss_fn = TverskyLoss()
    x = torch.randn(batch, 3, size, size)
    y = (torch.rand(batch, 1, size, size) > 0.7).float()

    def train_step() -> None:
        opt.zero_grad(set_to_none=True)
        loss_fn(net(x), y).backward()
        opt.step()

    net.train()
    t_step = _time(train_step, steps)
    net.eval()
    x1 = torch.randn(1, 3, size, size)
    with torch.no_grad():
        t_inf = _time(lambda: torch.sigmoid(net(x1)), reps)
        t_tta = _time(lambda: tta_predict(net, x1), max(reps // 3, 1))
    res = {
        "params_M": round(params / 1e6, 3),
        "train_images_per_s": round(batch / t_step, 3),
        "infer_ms_per_image": round(1e3 * t_inf, 2),
        "infer_tta_ms_per_image": round(1e3 * t_tta, 2),
        "tta_passes": 7,
    }
    print(f"{name:26s} {res}", flush=True)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=96)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--reps", type=int, default=6)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "segmentation.json"))
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    results = {n: bench(n, c, args.size, args.batch, args.steps, args.reps) for n, c in MODELS.items()}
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
