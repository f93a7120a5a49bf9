"""Real GelSight Mini touch (issue 13): calibrate on half of Taxim's ball presses, score the other half.

    python benchmarks/bench_tactile_real.py [--ship]

The 24 presses of the MIT-licensed taxim 1.4.1 wheel (fetched and cached by
``reassembly.tactile.taxim_data``, never committed) are resized to 320x240 as the reader delivers them.
Split (fixed): even press indices calibrate, odd ones test; nothing is tuned on the test half.  The
calibration is made with the project's own command (``python -m reassembly.tactile.calibrate``) on the
calibration half written to a temp folder, with the annotated circles given.  Scored on the test half
against the annotated circles: contact IoU, peak depth / spherical-cap depth (ball radius 2 mm, Taxim's
"~4 mm" sphere), and whether the height maximum lies inside the annotated contact.  Also scored: the
old linear calibration and the shipped simulator default, and an annotation-consistency ceiling (near
identical frames whose annotated circles disagree).  ``--ship`` also writes
reassembly/tactile/gelsight_mini_real.json.  Writes benchmarks/results/tactile_real.json and
tactile_real.png (real frame | contact vs annotation | height, for several test presses).
"""
from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import RESULTS, write_result  # noqa: E402

from reassembly.tactile import Calibration, default_calibration, reconstruct  # noqa: E402
from reassembly.tactile.calibrate import main as calibrate_main  # noqa: E402
from reassembly.tactile.figure import height_image  # noqa: E402
from reassembly.tactile.taxim_data import (  # noqa: E402
    CALIB_SPLIT,
    PROVENANCE,
    TEST_SPLIT,
    TaximDataUnavailable,
    load_mini_presses,
)

SHIP = Path(__file__).resolve().parents[1] / "reassembly" / "tactile" / "gelsight_mini_real.json"
# Chosen by two-fold cross-validation inside the calibration half (presses 0,4,8,.. vs 2,6,10,..).
POLY_ARGS = ["--model", "poly", "--degree", "3", "--position-degree", "1", "--inner-fraction", "0.9",
             "--fit-contact"]
LINEAR_ARGS = ["--model", "linear"]
# Presses 5-11 are one series at one ball position and nearly one depth (frames ~2 DN RMS apart).
SAME_PRESS = (5, 6, 7, 8, 9, 10, 11)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def calibrate(presses, extra: list[str], out: Path, given_circles: bool = True) -> Calibration:
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "frames").mkdir()
        circles = {}
        for i in CALIB_SPLIT:
            name = f"press_{i:02d}.png"
            cv2.imwrite(str(root / "frames" / name), presses.frames[i][..., ::-1])
            circles[name] = list(presses.circle(i))
        cv2.imwrite(str(root / "bg.png"), presses.background[..., ::-1])
        (root / "circles.json").write_text(json.dumps(circles))
        argv = ["--frames", str(root / "frames"), "--background", str(root / "bg.png"),
                "--radius-mm", str(presses.ball_radius_mm), "--mm-per-px", str(presses.mm_per_px),
                *(["--circles", str(root / "circles.json")] if given_circles else []), *extra, "--out", str(out)]
        if calibrate_main(argv) != 0:
            raise SystemExit("calibrate failed")
    return Calibration.load(out)


def score(presses, cal: Calibration, idx) -> dict[str, Any]:
    rows = []
    for i in idx:
        truth = presses.circle_mask(i)
        try:
            prof = reconstruct(presses.frames[i], presses.background, cal)
        except ValueError as exc:
            rows.append({"press": i, "error": str(exc)})
            continue
        peak = np.unravel_index(int(np.argmax(prof.height_mm)), truth.shape)
        # Self-consistency, free of the annotation: the cap depth the *detected* contact's radius implies.
        a_mm = float(np.sqrt(prof.contact_mask.sum() / np.pi)) * presses.mm_per_px
        r_ball = presses.ball_radius_mm
        cap_detected = r_ball - np.sqrt(max(r_ball**2 - a_mm**2, 0.0))
        rows.append({
            "press": i,
            "contact_iou": round(_iou(prof.contact_mask, truth), 4),
            "peak_depth_mm": round(float(prof.height_mm.max()), 4),
            "cap_depth_mm": round(presses.cap_depth_mm(i), 4),
            "depth_ratio": round(float(prof.height_mm.max()) / presses.cap_depth_mm(i), 4),
            "extremum_inside_contact": bool(truth[peak]),
            "contact_area_over_annotated": round(float(prof.contact_mask.sum() / truth.sum()), 3),
            "depth_ratio_to_detected_contact_cap": round(float(prof.height_mm.max()) / cap_detected, 4),
        })
    ok = [r for r in rows if "error" not in r]
    ratios = np.array([r["depth_ratio"] for r in ok])
    return {
        "mean_contact_iou": round(float(np.mean([r["contact_iou"] for r in ok])), 4) if ok else None,
        "min_contact_iou": round(float(np.min([r["contact_iou"] for r in ok])), 4) if ok else None,
        "mean_depth_ratio": round(float(ratios.mean()), 4) if ok else None,
        "median_depth_ratio": round(float(np.median(ratios)), 4) if ok else None,
        "presses_depth_within_10pct": int(np.sum(np.abs(ratios - 1) <= 0.1)),
        "mean_depth_ratio_to_detected_contact_cap": round(float(np.mean(
            [r["depth_ratio_to_detected_contact_cap"] for r in ok])), 4) if ok else None,
        "extremum_inside_contact": f"{sum(r['extremum_inside_contact'] for r in ok)}/{len(rows)}",
        "errors": len(rows) - len(ok),
        "per_press": rows,
    }


def annotation_ceiling(presses) -> dict[str, Any]:
    """Best mean IoU any single circle reaches against the annotations of near-identical presses."""
    cx0, cy0 = np.mean([presses.centres[i] for i in SAME_PRESS], axis=0)
    # A 100 x 100 px window holds every candidate circle: 30x faster than whole frames, same IoUs.
    x0, y0 = int(cx0) - 50, int(cy0) - 50
    masks = [presses.circle_mask(i)[y0:y0 + 100, x0:x0 + 100] for i in SAME_PRESS]
    yy, xx = np.mgrid[y0:y0 + 100, x0:x0 + 100]
    best = (0.0, None)
    for dx, dy, r in itertools.product(np.arange(-6, 6.1, 0.5), np.arange(-6, 6.1, 0.5), np.arange(20, 30.1, 0.5)):
        m = np.hypot(xx - cx0 - dx, yy - cy0 - dy) <= r
        s = float(np.mean([_iou(m, t) for t in masks]))
        if s > best[0]:
            best = (s, [round(cx0 + dx, 2), round(cy0 + dy, 2), float(r)])
    bg = presses.background.astype(np.float64)
    frame_rms = [float(np.sqrt(np.mean((presses.frames[a].astype(float) - presses.frames[b]) ** 2)))
                 for a, b in itertools.combinations(SAME_PRESS, 2)]
    signal_rms = [float(np.sqrt(np.mean((presses.frames[i].astype(float) - bg)[presses.circle_mask(i)] ** 2)))
                  for i in SAME_PRESS]
    pair_iou = [_iou(presses.circle_mask(a), presses.circle_mask(b)) for a, b in itertools.combinations(SAME_PRESS, 2)]
    return {
        "presses": list(SAME_PRESS),
        "frame_to_frame_rms_dn_max": round(max(frame_rms), 2),
        "press_signal_rms_dn_in_contact_min": round(min(signal_rms), 1),
        "annotated_radius_px_range": [float(presses.radii[list(SAME_PRESS)].min()),
                                      float(presses.radii[list(SAME_PRESS)].max())],
        "annotation_pairwise_iou_mean": round(float(np.mean(pair_iou)), 3),
        "best_single_circle_mean_iou": round(best[0], 3),
        "best_circle_px": best[1],
    }


def sim_optics(presses) -> dict[str, Any]:
    """Simulator optics against the real presses at the annotated geometry: per-channel residual of D."""
    from datagen.tactile_sim import TaximTableOptics
    from datagen.tactile_sim.fit_real import RatioLambertian, ball_press_gradient, channel_residual, fit_lambertian
    from reassembly.tactile.calibration import normalised_difference
    from reassembly.tactile.taxim_data import fetch_taxim_mini

    diffs = [normalised_difference(f, presses.background) for f in presses.frames]
    shape = presses.background.shape[:2]
    bg_dn = presses.background.astype(np.float64)
    test_d = [diffs[i] for i in TEST_SPLIT]
    test_c = [presses.circle(i) for i in TEST_SPLIT]

    def grad(k: int, sigma: float) -> np.ndarray:
        return ball_press_gradient(shape, presses.circle(TEST_SPLIT[k]), presses.ball_radius_mm, presses.mm_per_px,
                                   sigma)

    fitted, sigma, fit_rms = fit_lambertian([diffs[i] for i in CALIB_SPLIT], [presses.circle(i) for i in CALIB_SPLIT],
                                            presses.ball_radius_mm, presses.mm_per_px)
    nominal = RatioLambertian.from_vector(RatioLambertian.nominal_vector())
    taxim = TaximTableOptics(calib_dir=fetch_taxim_mini())
    tb = taxim.background()
    out = {
        "compared_on": "test half, within 2.5 annotated contact radii, D = I/B - 1 (and DN = D x real background)",
        "no_model_signal": channel_residual(lambda k: np.zeros(shape + (3,)), test_d, test_c, bg_dn),
        "lambertian_nominal_gel_sigma_0.12": channel_residual(lambda k: nominal.ratio(grad(k, 0.12)), test_d, test_c,
                                                              bg_dn),
        "lambertian_fitted_on_calibration_half": channel_residual(lambda k: fitted.ratio(grad(k, sigma)), test_d,
                                                                  test_c, bg_dn),
        "taxim_tables_gel_sigma_fitted": channel_residual(lambda k: taxim.render(grad(k, sigma)) / tb - 1.0, test_d,
                                                          test_c, bg_dn),
        "fitted": {"gel_sigma_mm": sigma, "fit_rms_ratio": round(fit_rms, 4),
                   "azimuth_deg": np.round(fitted.azimuth_deg, 1).tolist(),
                   "elevation_deg": np.round(fitted.elevation_deg, 1).tolist(),
                   "ambient": np.round(fitted.ambient, 3).tolist(), "intensity": np.round(fitted.intensity, 3).tolist(),
                   "crosstalk": np.round(fitted.crosstalk, 3).tolist()},
    }
    return out


def panel(presses, cal: Calibration, idx, path: Path) -> None:
    rows = []
    for i in idx:
        prof = reconstruct(presses.frames[i], presses.background, cal)
        rgb = np.ascontiguousarray(presses.frames[i][..., ::-1])
        con = np.zeros_like(rgb)
        con[prof.contact_mask] = (200, 200, 200)
        cx, cy, r = presses.circle(i)
        cv2.circle(con, (round(cx), round(cy)), round(r), (0, 0, 255), 1, cv2.LINE_AA)
        hgt = height_image(np.clip(prof.height_mm, 0, None))
        # A 2x view of the 120 x 120 px around the press: the whole frame makes the contact tiny.
        x0 = int(np.clip(round(cx) - 60, 0, rgb.shape[1] - 120))
        y0 = int(np.clip(round(cy) - 60, 0, rgb.shape[0] - 120))
        rgb, con, hgt = (cv2.resize(np.ascontiguousarray(im[y0:y0 + 120, x0:x0 + 120]), (240, 240),
                                    interpolation=cv2.INTER_NEAREST) for im in (rgb, con, hgt))
        for img, text in ((rgb, f"press {i}"), (con, "contact / annotated (red)"),
                          (hgt, f"max {prof.height_mm.max():.2f} mm, cap {presses.cap_depth_mm(i):.2f}")):
            cv2.putText(img, text, (5, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        rows.append(np.concatenate([rgb, con, hgt], axis=1))
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), np.concatenate(rows, axis=0)):
        raise OSError(f"{path}: could not write")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ship", action="store_true", help=f"also write {SHIP.name} (the shipped real calibration)")
    args = ap.parse_args(argv)
    try:
        presses = load_mini_presses()
    except TaximDataUnavailable as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        poly = calibrate(presses, POLY_ARGS, Path(tmp) / "poly.json")
        # The old model as main ran it (issue 13's "before"): linear, circles detected.
        linear = calibrate(presses, LINEAR_ARGS, Path(tmp) / "linear.json", given_circles=False)
    poly.meta.update({"source": PROVENANCE, "split": {"calibration": list(CALIB_SPLIT)},
                      "frame_size": [320, 240], "command": "python benchmarks/bench_tactile_real.py --ship"})
    sim_default = dataclasses.replace(default_calibration(), mm_per_px=presses.mm_per_px)
    figures = {
        "data": PROVENANCE,
        "frame_size": [320, 240],
        "mm_per_px": presses.mm_per_px,
        "ball_radius_mm": presses.ball_radius_mm,
        "split": {"calibration": list(CALIB_SPLIT), "test": list(TEST_SPLIT), "rule": "even index / odd index"},
        "calibrate_args": POLY_ARGS,
        "poly_fit_residual": poly.residual,
        "poly_contact_level": poly.contact_level,
        "poly_contact_fit_iou_calibration_half": poly.meta.get("contact_fit_iou"),
        "linear_fit_residual": linear.residual,
        "test_poly": score(presses, poly, TEST_SPLIT),
        "test_linear": score(presses, linear, TEST_SPLIT),
        "test_sim_default_calibration": score(presses, sim_default, TEST_SPLIT),
        "annotation_ceiling": annotation_ceiling(presses),
        "sim_optics": sim_optics(presses),
    }
    out = write_result("tactile_real", figures)
    panel(presses, poly, TEST_SPLIT[::2], RESULTS / "tactile_real.png")
    if args.ship:
        poly.save(SHIP)
    t = figures["test_poly"]
    print(f"{out}\npoly: IoU {t['mean_contact_iou']}, depth ratio mean {t['mean_depth_ratio']}, "
          f"extremum inside {t['extremum_inside_contact']}; linear IoU {figures['test_linear']['mean_contact_iou']}, "
          f"depth {figures['test_linear']['mean_depth_ratio']}; ceiling {figures['annotation_ceiling']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
