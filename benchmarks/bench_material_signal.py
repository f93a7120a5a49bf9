"""Is the material in the data at all? A diagnosis before any classifier is trained on it, for each modality.

    python benchmarks/bench_material_signal.py --tactile TACTILE_ROOT [--tactile ...]     # simulated touches
    python benchmarks/bench_material_signal.py --visual DATASET [--visual ...]            # rendered crops
        [--folds 5] [--seed 0] [--name NAME]

Touch: each frame is reduced to a dozen hand-made features of its normalised difference image I/B - 1 inside
the true contact (contact area, peak, fill, band-passed texture at two scales relative to the peak, edge slope
at the contact boundary, texture anisotropy): what the simulator's material model changes (edge rounding,
fracture ripple, roughness and its grain, compliance; ``datagen.tactile_sim.material``).
Vision: each fragment of a rendered image (its instance mask, at least 150 px) gives ten colour and texture
statistics: CIELAB lightness and both chroma channels inside against a ring around it (and their spread
inside), HSV saturation inside minus around, Laplacian energy of the interior and of the rim against the
surround, and the log area: what the renderer's materials change (tint and absorption, IOR and dispersion,
haze, frosting).

A linear discriminant is fitted on the features with folds split by fragment, and a fragment's frames (touch)
vote by summed log-likelihood. Reported for the five classes and for four (the two crystals merged: colour has
no tactile signature by construction), with the confusion matrices. Chance is the majority share.

A high figure says the signal is there and a network should find it; a figure near chance for a pair of
classes says the data cannot separate them as generated, whatever network reads them.
Writes ``benchmarks/results/<name>.json`` (default ``material_signal_tactile`` / ``material_signal_visual``).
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
VISUAL_FEATURES = ("L_in_minus_around", "L_spread", "a_in_minus_around", "a_spread", "b_in_minus_around", "b_spread",
                   "saturation_in_minus_around", "texture_interior_rel", "texture_rim_rel", "log_area")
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


def crop_features(image: np.ndarray, mask: np.ndarray) -> np.ndarray | None:
    """The colour and texture statistics of one rendered fragment (None when it is under 150 px)."""
    if mask.sum() < 150:
        return None
    lab = cv2.cvtColor(image, cv2.COLOR_RGB2LAB).astype(np.float64)
    sat = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)[..., 1].astype(np.float64)
    ring = ndimage.binary_dilation(mask, iterations=6) & ~ndimage.binary_dilation(mask, iterations=2)
    core = ndimage.binary_erosion(mask, iterations=2)
    if core.sum() < 20:
        core = mask
    rim = mask & ~core
    lap = np.abs(cv2.Laplacian(lab[..., 0], cv2.CV_64F))
    surround = lap[ring].mean() + 1e-6
    out = []
    for ch in range(3):
        out += [lab[..., ch][core].mean() - lab[..., ch][ring].mean(), lab[..., ch][core].std()]
    out += [sat[core].mean() - sat[ring].mean(), lap[core].mean() / surround,
            (lap[rim].mean() if rim.any() else lap[core].mean()) / surround, np.log(float(mask.sum()))]
    return np.array(out, float)


def visual_rows(root: str, tag: str) -> tuple[list[np.ndarray], list[int], list[str]]:
    """Features, labels and fragment groups of every rendered fragment of one dataset (``make dataset``)."""
    from datagen.writers.readers import read_gray_png
    from training.datamodules.datasets import discover, read_image

    rows, labels, groups = [], [], []
    for sample in discover(root, "ours"):
        image = read_image(sample.image)
        instances = read_gray_png(Path(root) / "instances" / f"{sample.stem}.png", np.uint16, "instance map")
        for frag in sample.meta.get("fragments") or []:
            v = crop_features(image, instances == int(frag["instance_id"]))
            if v is not None:
                rows.append(v)
                labels.append(MATERIALS.index(frag["material"]))
                groups.append(f"{tag}:{frag['fragment_id']}")
    return rows, labels, groups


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


def tactile_rows(root: str, tag: str) -> tuple[list[np.ndarray], list[int], list[str], int]:
    """Features, labels and fragment groups of every frame of one tactile dataset, and the frames skipped."""
    rows, labels, groups, skipped = [], [], [], 0
    for item in discover_tactile(root):
        frame, bg, contact = load_tactile(item)
        v = frame_features(frame, bg, contact)
        if v is None:
            skipped += 1
            continue
        rows.append(v)
        labels.append(MATERIALS.index(item.material))
        groups.append(f"{tag}:{item.fragment}")  # fragment ids repeat across datasets
    return rows, labels, groups, skipped


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--tactile", action="append", help="a tactile dataset (make tactile-dataset)")
    mode.add_argument("--visual", action="append", help="a rendered dataset (make dataset)")
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--name", default=None)
    args = ap.parse_args(argv)
    rows, labels, groups, skipped = [], [], [], 0
    for i, root in enumerate(args.tactile or args.visual):
        if args.tactile:
            r, lab, g, sk = tactile_rows(root, str(i))
            skipped += sk
        else:
            r, lab, g = visual_rows(root, str(i))
        rows, labels, groups = rows + r, labels + lab, groups + g
    if not rows:
        raise SystemExit("error: no frames or fragments to describe")
    x, y, g = np.nan_to_num(np.array(rows)), np.array(labels), np.array(groups)
    merged = np.array([MERGED.index("crystal" if "crystal" in MATERIALS[c] else MATERIALS[c]) for c in y])
    modality = "tactile" if args.tactile else "visual"
    res = {"modality": modality,
           "five_classes": {"classes": list(MATERIALS), **cross_validate(
               x, y, g, len(MATERIALS), args.folds, np.random.default_rng(args.seed))},
           "crystals_merged": {"classes": list(MERGED), **cross_validate(
               x, merged, g, len(MERGED), args.folds, np.random.default_rng(args.seed))},
           "features": list(FEATURES if args.tactile else VISUAL_FEATURES), "skipped_small": skipped,
           "data": args.tactile or args.visual, "folds": args.folds, "seed": args.seed}
    write_result(args.name or f"material_signal_{modality}", res)
    for key in ("five_classes", "crystals_merged"):
        r = res[key]
        print(f"{key}: fragment accuracy {r['fragment_accuracy']:.3f} (chance {r['chance_fragment']:.3f}, "
              f"{r['fragments']} fragments), frame accuracy {r['frame_accuracy']:.3f}")
        print(f"  confusion (rows truth {r['classes']}, columns guess): {r['confusion_fragments']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
