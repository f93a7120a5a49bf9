"""Contact-mask IoU of an exported contact U-Net against the threshold mask, on held-out tactile frames.

    python benchmarks/bench_contact_unet.py --model RUN/export/model.onnx --data NAME=TACTILE_ROOT [...]
        [--split-of RUN] [--name contact_unet] [--boot 1000] [--seed 0]

Each ``--data`` is a tactile dataset (``make tactile-dataset`` layout or a folder of real frames). With
``--split-of RUN`` the frames of that training run's *test* fragments (``run_meta.json``) are the only ones
scored in a ``--data`` root that is the run's own training root, so a figure never includes a frame the
network trained on. Every frame is scored twice: the learned mask (``OnnxContactSegmenter``, the rig's
path) and the threshold mask that the reconstruction uses without a model (``threshold_contact`` on the
denoised I/B - 1, as ``reassembly.tactile.reconstruct`` does). IoU is per frame; the mean comes with a 95 %
interval from resampling fragments (frames of one fragment are alike), per material too.

Writes ``benchmarks/results/<name>.json`` and ``<name>.png`` (worst and median frames, both masks).
"""
from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from common import RESULTS, write_result  # noqa: E402

from reassembly.tactile.calibration import normalised_difference  # noqa: E402
from reassembly.tactile.learned_mask import OnnxContactSegmenter  # noqa: E402
from reassembly.tactile.masks import threshold_contact  # noqa: E402
from training.datamodules.tactile import TactileItem, discover_tactile, load_tactile  # noqa: E402
from training.metrics import mask_iou as iou  # noqa: E402


def threshold_mask(frame: np.ndarray, background: np.ndarray, denoise_sigma_px: float = 0.7) -> np.ndarray:
    """The mask the reconstruction falls back to without a model (same denoising as ``reconstruct``)."""
    diff = cv2.GaussianBlur(normalised_difference(frame, background), (0, 0), denoise_sigma_px)
    return threshold_contact(diff)


def fragment_bootstrap(values: dict[str, list[float]], rng: np.random.Generator, n_boot: int) -> dict[str, Any]:
    """Mean over frames with a 95 % interval from resampling fragments (cluster bootstrap)."""
    groups = [np.asarray(v, float) for v in values.values() if v]
    if not groups:
        return {"mean": None, "ci95": [None, None], "frames": 0, "fragments": 0}
    allv = np.concatenate(groups)
    boots = []
    for _ in range(n_boot):
        pick = rng.integers(0, len(groups), len(groups))
        boots.append(float(np.concatenate([groups[i] for i in pick]).mean()))
    lo, hi = np.percentile(boots, [2.5, 97.5])
    return {"mean": float(allv.mean()), "ci95": [float(lo), float(hi)], "frames": int(allv.size),
            "fragments": len(groups), "share_ge_0.95": float((allv >= 0.95).mean())}


def run_split(run_dir: Path) -> tuple[Path, set[str]]:
    """(training root, test fragments) recorded in a ``train_tactile`` run's ``run_meta.json``."""
    meta_path = run_dir / "run_meta.json"
    if not meta_path.is_file():
        raise SystemExit(f"error: --split-of {run_dir}: no run_meta.json")
    data = json.loads(meta_path.read_text()).get("data") or {}
    if "test" not in (data.get("fragments") or {}) or "root" not in data:
        raise SystemExit(f"error: {meta_path}: no data.root / data.fragments.test recorded")
    return Path(data["root"]), set(data["fragments"]["test"])


def score_root(seg: OnnxContactSegmenter, items: list[TactileItem]) -> tuple[list[dict[str, Any]], list[tuple]]:
    rows, shown = [], []
    for it in items:
        frame, bg, truth = load_tactile(it)
        learned = seg.predict(frame, bg)
        thresh = threshold_mask(frame, bg)
        rows.append({"frame": it.frame_id, "fragment": it.fragment, "material": it.material,
                     "iou_learned": iou(learned, truth), "iou_threshold": iou(thresh, truth),
                     "contact_px": int(truth.sum())})
        shown.append((frame, truth, learned, thresh))
    return rows, shown


def summarise(rows: list[dict[str, Any]], rng: np.random.Generator, n_boot: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in ("iou_learned", "iou_threshold"):
        by_frag: dict[str, list[float]] = defaultdict(list)
        by_mat: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
        for r in rows:
            by_frag[r["fragment"]].append(r[key])
            by_mat[r["material"]][r["fragment"]].append(r[key])
        out[key] = fragment_bootstrap(by_frag, rng, n_boot)
        out[key]["per_material"] = {m: fragment_bootstrap(v, rng, n_boot)["mean"] for m, v in sorted(by_mat.items())}
    return out


def figure(shown: list[tuple], rows: list[dict[str, Any]], path: Path) -> None:
    """Worst, median and best learned-mask frames: frame with truth (green), learned (red), threshold (blue)."""
    order = np.argsort([r["iou_learned"] for r in rows])
    picks = list(dict.fromkeys([int(order[0]), int(order[len(order) // 4]), int(order[len(order) // 2]),
                                int(order[-1])]))
    tiles = []
    for i in picks:
        frame, truth, learned, thresh = shown[i]
        tile = cv2.cvtColor(frame, cv2.COLOR_RGB2BGR).copy()
        for mask, colour in ((truth, (0, 200, 0)), (learned, (0, 0, 255)), (thresh, (255, 0, 0))):
            contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            cv2.drawContours(tile, contours, -1, colour, 1)
        r = rows[i]
        cv2.putText(tile, f"{r['material']} U-Net {r['iou_learned']:.3f} thr {r['iou_threshold']:.3f}", (4, 14),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(tile)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.hstack(tiles))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", type=Path, required=True, help="exported contact U-Net (model.onnx)")
    ap.add_argument("--data", action="append", required=True, metavar="NAME=ROOT", help="a tactile dataset to score")
    ap.add_argument("--split-of", type=Path, default=None,
                    help="a train_tactile run dir: in its own training root, score only its test fragments")
    ap.add_argument("--name", default="contact_unet")
    ap.add_argument("--boot", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    seg = OnnxContactSegmenter(args.model)
    train_root, keep = run_split(args.split_of) if args.split_of else (None, None)
    rng = np.random.default_rng(args.seed)
    sets: dict[str, Any] = {}
    for spec in args.data:
        name, sep, root = spec.partition("=")
        if not sep:
            raise SystemExit(f"error: --data {spec!r}: expected NAME=ROOT")
        items = discover_tactile(root)
        own = train_root is not None and Path(root).resolve() == train_root.resolve()
        if own and keep is not None:
            items = [it for it in items if it.fragment in keep]
        if not items:
            raise SystemExit(f"error: --data {name}={root}: no frames to score")
        rows, shown = score_root(seg, items)
        sets[name] = {"root": root, "only_run_test_fragments": own, **summarise(rows, rng, args.boot)}
        figure(shown, rows, RESULTS / f"{args.name}_{name}.png")
        print(f"{name}: {len(rows)} frames, U-Net IoU {sets[name]['iou_learned']['mean']:.4f} "
              f"{sets[name]['iou_learned']['ci95']}, threshold {sets[name]['iou_threshold']['mean']:.4f}")
    write_result(args.name, {"model": str(args.model), "model_meta": {k: seg.meta.get(k) for k in
                 ("input_size_hw", "use_difference", "threshold", "seed")}, "bootstrap": args.boot,
                 "seed": args.seed, "sets": sets})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
