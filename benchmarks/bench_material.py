"""Material-classifier ablation (paper IV.C): visual-only, tactile-only and fused, trained side by side from
the same code and configs (``training.train_material.run`` on conf/train_material.yaml), then scored per
fragment on the shared test split.

    python benchmarks/bench_material.py --data DIR [--tactile-root DIR] [--epochs 30] [--visual-size 112]
        [--experiment material_scratch]

Writes benchmarks/results/material.json (accuracy, per-class precision/recall, confusion matrices, data
counts, seeds, timings) and benchmarks/results/material_confusion.png.

Scoring: one prediction per test fragment, as the fragment database's fallback would make it (the probabilities
of every tactile frame of the fragment are averaged). ``paired`` = test fragments with a crop and at least one
frame, where all three variants can answer (the fair comparison); ``all`` = every test fragment the variant
can classify (fused falls back to has_tactile=0 without a frame); ``train_paired`` = the same scoring on the
training fragments (eval mode, no augmentation): whether each variant fits its own training data at all.

``--experiment material_scratch`` (default) is the paper network with the two from-scratch options measured in
docs/training.md (per-part lr 1e-3, per-frame tactile standardisation); ``material_paper`` is the paper as written.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import RESULTS, write_result  # noqa: E402

from core.materials import MATERIALS  # noqa: E402
from training.checkpoint_io import model_from_checkpoint  # noqa: E402
from training.datamodules.material import (  # noqa: E402
    MaterialSample,
    load_tactile,
    load_visual,
    tactile_transform,
    visual_transform,
)
from training.lit.material import classification_report, confusion_matrix  # noqa: E402

VARIANTS = ("visual", "tactile", "fused", "fused_staged")
# fused_staged: the fused network started from the visual-only and tactile-only runs' best checkpoints, branches
# frozen, only the fusion head trained (needs both single-modality variants earlier in --variants).
CONF_DIR = Path(__file__).resolve().parents[1] / "conf"


def _net_variant(variant: str) -> str:
    return "fused" if variant == "fused_staged" else variant


def compose(args: argparse.Namespace, variant: str, out_dir: Path, extra: list[str] | None = None) -> Any:
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    overrides = [
        f"experiment={args.experiment}", "trainer=cpu", "logger=csv", f"model.variant={_net_variant(variant)}",
        f"data.root={args.data}", f"visual_size={args.visual_size}", f"tactile_size={args.tactile_size}",
        f"trainer.max_epochs={args.epochs}", f"data.batch_size={args.batch}", "data.num_workers=0",
        f"seed={args.seed}", f"data.split=[{','.join(str(f) for f in args.split)}]", "export.after_fit=false",
        "test_after_fit=false", "++trainer.enable_progress_bar=false", f"paths.output_dir={out_dir}",
    ]
    if args.tactile_root:
        overrides.append(f"data.tactile_root={args.tactile_root}")
    if args.tactile_keep_fraction is not None:
        overrides.append(f"data.tactile_keep_fraction={args.tactile_keep_fraction}")
    if args.weights:
        overrides.append(f"model.weights={args.weights}")
    overrides += extra or []
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return hydra_compose(config_name="train_material", overrides=overrides)


@torch.no_grad()
def fragment_probs(net: torch.nn.Module, variant: str, rec: MaterialSample, dm: Any) -> np.ndarray | None:
    """Class probabilities of one fragment, or None when the variant cannot classify it."""
    vtf, ttf = visual_transform(False, mean=dm.visual_mean, std=dm.visual_std), tactile_transform(
        False, mean=dm.tactile_mean, std=dm.tactile_std)

    def chw(img: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(img)).permute(2, 0, 1)

    vis = None
    if rec.visual and variant != "tactile":
        vis = vtf(chw(load_visual(rec.visual[0], dm.visual_size, dm.crop_margin, dm.mask_background)))[None]
    tac = torch.stack([ttf(chw(load_tactile(p, dm.tactile_size))) for p in rec.tactile]) if rec.tactile else None
    if variant == "visual":
        return None if vis is None else torch.softmax(net(vis), 1)[0].numpy()
    if variant == "tactile":
        return None if tac is None else torch.softmax(net(tactile=tac), 1).mean(0).numpy()
    if vis is None:
        return None
    if tac is None:
        t0 = torch.zeros(1, 3, dm.tactile_size, dm.tactile_size)
        return torch.softmax(net(vis, t0, torch.zeros(1)), 1)[0].numpy()
    n = tac.shape[0]
    return torch.softmax(net(vis.expand(n, -1, -1, -1), tac, torch.ones(n)), 1).mean(0).numpy()


def draw_confusions(reports: dict[str, dict[str, Any]], path: Path, cell: int = 64) -> Path:
    """Row-normalised confusion matrices side by side (cv2 only: matplotlib is not a dependency)."""
    short = ["glass", "acryl", "col.cr", "clr.cr", "plast"]
    k = len(MATERIALS)
    left, top = 70, 60
    panel_w = left + k * cell + 20
    img = np.full((top + k * cell + 40, panel_w * len(reports), 3), 255, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for p, (name, rep) in enumerate(reports.items()):
        cm = np.asarray(rep["confusion"], float)
        rate = cm / np.maximum(cm.sum(1, keepdims=True), 1)
        x0 = p * panel_w
        acc = rep["accuracy"]
        title = f"{name}: acc {acc:.2f} (n={rep['n']})" if acc is not None else f"{name}: no data"
        cv2.putText(img, title, (x0 + 10, 22), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        for i in range(k):
            cv2.putText(img, short[i], (x0 + 4, top + i * cell + cell // 2 + 4), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
            cv2.putText(img, short[i], (x0 + left + i * cell + 6, top - 8), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
            for j in range(k):
                shade = int(255 * (1 - rate[i, j]))
                y, x = top + i * cell, x0 + left + j * cell
                cv2.rectangle(img, (x, y), (x + cell - 1, y + cell - 1), (255, shade, shade), -1)
                colour = (255, 255, 255) if rate[i, j] > 0.5 else (0, 0, 0)
                cv2.putText(img, str(int(cm[i, j])), (x + cell // 3, y + cell // 2 + 5), font, 0.5, colour, 1,
                            cv2.LINE_AA)
        cv2.putText(img, "rows: true, columns: predicted", (x0 + left, top + k * cell + 25), font, 0.4, (0, 0, 0),
                    1, cv2.LINE_AA)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), img[..., ::-1])
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="visual dataset root (make dataset) or real folder layout")
    ap.add_argument("--tactile-root", default=None, help="default <data>/tactile")
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--visual-size", type=int, default=112, help="paper: 224 (4x the CPU time)")
    ap.add_argument("--tactile-size", type=int, default=128)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--split", type=float, nargs=3, default=[0.6, 0.2, 0.2])
    ap.add_argument("--tactile-keep-fraction", type=float, default=None, help="e.g. 0.33 for the paper's imbalance")
    ap.add_argument("--weights", default=None, help="local ImageNet ResNet-18 weights (random init otherwise)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    ap.add_argument("--staged-epochs", type=int, default=None, help="epochs of fused_staged (default --epochs)")
    ap.add_argument("--experiment", default="material_scratch", help="conf/experiment/<name>.yaml")
    ap.add_argument("--keep-work", action="store_true",
                    help="keep the variants' checkpoints and logs (a temporary folder, ~1 GB; deleted otherwise)")
    args = ap.parse_args()
    if "fused_staged" in args.variants and not {"visual", "tactile"} <= set(
            args.variants[: args.variants.index("fused_staged")]):
        ap.error("--variants: fused_staged needs visual and tactile before it")
    torch.set_num_threads(args.threads)
    work = Path(tempfile.mkdtemp(prefix="bench_material_"))
    try:
        _run_variants(args, work)
    finally:
        # Each run's checkpoints are ~1 GB: ten runs of this benchmark once filled /tmp (28 GB).
        if args.keep_work:
            print(f"kept the work folder {work}")
        else:
            shutil.rmtree(work, ignore_errors=True)


def _run_variants(args: argparse.Namespace, work: Path) -> None:
    """Train, evaluate and report every variant of ``args.variants`` under ``work``."""
    from training.train_material import run

    figures: dict[str, Any] = {"config": {**vars(args), "work_dir": str(work)}, "variants": {}}
    reports_png: dict[str, dict[str, Any]] = {}
    test_ids: list[str] | None = None
    best: dict[str, Path] = {}
    for variant in args.variants:
        extra = None
        if variant == "fused_staged":
            extra = [f"model.visual_init={best['visual']}", f"model.tactile_init={best['tactile']}",
                     "model.freeze_init=true"]
            if args.staged_epochs:
                extra.append(f"trainer.max_epochs={args.staged_epochs}")
        cfg = compose(args, variant, work / variant, extra)
        t0 = time.perf_counter()
        metrics = run(cfg)
        train_s = time.perf_counter() - t0
        ckpts = sorted((work / variant / "checkpoints").glob("epoch*.ckpt"))
        best[variant] = ckpts[-1]
        net, hp = model_from_checkpoint(ckpts[-1])
        from hydra.utils import instantiate

        dm = instantiate(cfg.data)
        dm.setup()
        test = dm.splits["test"]
        ids = [r.fragment_id for r in test]
        assert test_ids is None or ids == test_ids, "variants must share the test split"
        test_ids = ids
        rows: dict[str, list[tuple[int, int]]] = {"paired": [], "all": [], "train_paired": []}
        for key, recs in (("all", test), ("train_paired", dm.splits["train"])):
            for rec in recs:
                p = fragment_probs(net, _net_variant(variant), rec, dm)
                if p is None:
                    continue
                pred = (rec.label, int(np.argmax(p)))
                if key == "all":
                    rows["all"].append(pred)
                if rec.visual and rec.tactile:
                    rows["paired" if key == "all" else key].append(pred)
        res: dict[str, Any] = {"train_seconds": round(train_s, 1), "checkpoint": ckpts[-1].name,
                               "best_val_acc_items": metrics.get("val/acc_best"), "seed": hp.get("seed")}
        for key, pairs in rows.items():
            yt, yp = ([a for a, _ in pairs], [b for _, b in pairs])
            res[key] = classification_report(confusion_matrix(yt, yp, len(MATERIALS)), MATERIALS)
        figures["variants"][variant] = res
        figures.setdefault("data", hp["data_meta"]["splits"])
        reports_png[variant] = res["paired"]
        print(f"{variant:8s} paired acc {res['paired']['accuracy']}  all acc {res['all']['accuracy']} "
              f"(n={res['paired']['n']}/{res['all']['n']}, {train_s:.0f} s); "
              f"train fit {res['train_paired']['accuracy']} (n={res['train_paired']['n']})", flush=True)
    accs = {v: figures["variants"][v]["paired"]["accuracy"] for v in figures["variants"]}
    for fused in ("fused", "fused_staged"):
        if {fused, "visual", "tactile"} <= set(accs):
            key = "fusion_beats_both_on_paired" + ("" if fused == "fused" else "_staged")
            figures[key] = bool(accs[fused] > max(accs["visual"], accs["tactile"]))
    figures["confusion_png"] = str(draw_confusions(reports_png, RESULTS / "material_confusion.png").name)
    out = write_result("material", figures)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
