"""Is the material in the simulated GelSight frames at all? A diagnosis before any classifier is trained on them.

    python benchmarks/bench_tactile_material_signal.py --data TACTILE_ROOT [--data ...] [--folds 5] [--seed 0]

Each frame is reduced to a dozen hand-made features of its normalised difference image I/B - 1 inside the
true contact (contact area, peak, fill, band-passed texture at two scales relative to the peak, edge slope at
the contact boundary, texture anisotropy): what the simulator's material model changes (edge rounding,
fracture ripple, roughness and its grain, compliance; ``datagen.tactile_sim.material``). A linear
discriminant is fitted on them with folds split by fragment, and a fragment's frames vote by summed
log-likelihood. Reported for the five classes and for four (the two crystals merged: colour has no tactile
signature by construction), with the confusion matrix of the four. Chance is the majority share.

A high figure says the signal is there and a network should find it; a figure near chance for a pair of
classes says the frames cannot separate them as simulated, whatever network reads them.
Writes ``benchmarks/results/<name>.json``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from scipy import ndimage

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from common import write_result  # noqa: E402

from core.materials import MATERIALS  # noqa: E402
from reassembly.tactile.calibration import normalised_difference  # noqa: E402
from training.datamodules.tactile import discover_tactile, load_tactile  # noqa: E402

FEATURES = ("log_area", "peak", "fill", "texture_4px_rel", "texture_1px_rel", "texture_abs_rel", "edge_slope_rel",
            "slope_p90_rel", "half_peak_share", "texture_4px", "texture_1px", "texture_anisotropy")
MERGED = ("glass", "acrylic", "crystal", "plastic")


def frame_features(frame: np.ndarray, background: np.ndarray, contact: np.ndarray) -> np.ndarray | None:
    """The features of one frame (None when the true contact is too small to describe)."""
    if contact.sum() < 50:
        return None
    m = np.linalg.norm(normalised_difference(frame, background), axis=-1)
    m1 = cv2.GaussianBlur(m, (0, 0), 1.0)
    band = m1 - cv2.GaussianBlur(m1, (0, 0), 4.0)  # ripple-scale texture
    fine = m - m1  # pixel-scale texture and noise
    inside = ndimage.binary_erosion(contact, iterations=6)
    if inside.sum() < 50:
        inside = contact
    ring = ndimage.binary_dilation(contact, iterations=3) & ~ndimage.binary_erosion(contact, iterations=3)
    gy, gx = np.gradient(m1)
    slope = np.hypot(gx, gy)
    peak = max(float(np.percentile(m1[contact], 99)), 1e-6)
    by, bx = np.gradient(band)
    jxx, jyy, jxy = (float(np.mean(v[inside])) for v in (bx * bx, by * by, bx * by))
    ev = np.linalg.eigvalsh(np.array([[jxx, jxy], [jxy, jyy]]))
    return np.array([np.log(contact.sum() + 1.0), peak, m1[contact].mean() / peak, band[inside].std() / peak,
                     fine[inside].std() / peak, np.abs(band[inside]).mean() / peak, slope[ring].mean() / peak,
                     np.percentile(slope[contact], 90) / peak, (m1[contact] > 0.5 * peak).mean(),
                     band[inside].std(), fine[inside].std(), ev[1] / max(ev[0], 1e-12)], float)


def lda_fit(x: np.ndarray, y: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    mu = np.array([x[y == c].mean(0) for c in range(k)])
    cov = sum(np.cov((x[y == c] - mu[c]).T) * (y == c).sum() for c in range(k)) / len(x)
    return mu, np.linalg.inv(cov + 1e-6 * np.eye(x.shape[1]))


def lda_loglik(x: np.ndarray, mu: np.ndarray, prec: np.ndarray) -> np.ndarray:
    return np.stack([-0.5 * np.einsum("ij,jk,ik->i", x - m, prec, x - m) for m in mu], 1)


def cross_validate(x: np.ndarray, y: np.ndarray, groups: np.ndarray, k: int, folds: int,
                   rng: np.random.Generator) -> dict[str, Any]:
    """Fragment-disjoint folds: frame accuracy, fragment accuracy (summed log-likelihood) and the confusion."""
    frags = np.unique(groups)
    rng.shuffle(frags)
    frame_ok, frag_ok, conf = 0, 0, np.zeros((k, k), int)
    for fold in np.array_split(frags, folds):
        te = np.isin(groups, fold)
        mean, std = x[~te].mean(0), x[~te].std(0) + 1e-9
        mu, prec = lda_fit((x[~te] - mean) / std, y[~te], k)
        ll = lda_loglik((x[te] - mean) / std, mu, prec)
        frame_ok += int((ll.argmax(1) == y[te]).sum())
        for f in fold:
            sel = groups[te] == f
            truth, guess = int(y[te][sel][0]), int(ll[sel].sum(0).argmax())
            frag_ok += truth == guess
            conf[truth, guess] += 1
    counts = np.bincount([int(y[groups == f][0]) for f in frags], minlength=k)
    return {"frame_accuracy": frame_ok / len(y), "fragment_accuracy": frag_ok / len(frags),
            "fragments": len(frags), "frames": len(y), "chance_fragment": float(counts.max() / counts.sum()),
            "confusion_fragments": conf.tolist()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", action="append", required=True, help="a tactile dataset (make tactile-dataset)")
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--name", default="tactile_material_signal")
    args = ap.parse_args(argv)
    rows, labels, groups, skipped = [], [], [], 0
    for i, root in enumerate(args.data):
        for item in discover_tactile(root):
            frame, bg, contact = load_tactile(item)
            v = frame_features(frame, bg, contact)
            if v is None:
                skipped += 1
                continue
            rows.append(v)
            labels.append(MATERIALS.index(item.material))
            groups.append(f"{i}:{item.fragment}")  # fragment ids repeat across datasets
    x, y, g = np.nan_to_num(np.array(rows)), np.array(labels), np.array(groups)
    merged = np.array([MERGED.index("crystal" if "crystal" in MATERIALS[c] else MATERIALS[c]) for c in y])
    res = {"five_classes": {"classes": list(MATERIALS), **cross_validate(
               x, y, g, len(MATERIALS), args.folds, np.random.default_rng(args.seed))},
           "crystals_merged": {"classes": list(MERGED), **cross_validate(
               x, merged, g, len(MERGED), args.folds, np.random.default_rng(args.seed))},
           "features": list(FEATURES), "frames_skipped_small_contact": skipped, "data": args.data,
           "folds": args.folds, "seed": args.seed}
    write_result(args.name, res)
    for key in ("five_classes", "crystals_merged"):
        r = res[key]
        print(f"{key}: fragment accuracy {r['fragment_accuracy']:.3f} (chance {r['chance_fragment']:.3f}, "
              f"{r['fragments']} fragments), frame accuracy {r['frame_accuracy']:.3f}")
    print("confusion (crystals merged; rows truth, columns guess):", res["crystals_merged"]["confusion_fragments"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
