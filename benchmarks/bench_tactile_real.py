"""Real GelSight Mini touch (issue 13): calibrate on half of Taxim's ball presses, score the other half.

    python benchmarks/bench_tactile_real.py [--ship] [--no-unet] [--unet-sims 500 --unet-steps 450 --finetune-steps 150]

The 24 presses of the MIT-licensed taxim 1.4.1 wheel (fetched and cached by
``reassembly.tactile.taxim_data``, never committed) are resized to 320x240 as the reader delivers them.
Split (fixed): even press indices calibrate, odd ones test; nothing is tuned on the test half.  The
calibration is made with the project's own command (``python -m reassembly.tactile.calibrate``) on the
calibration half written to a temp folder, with the annotated circles given.  Scored on the test half
against the annotated circles: contact IoU, peak depth / spherical-cap depth (ball radius 2 mm, Taxim's
"~4 mm" sphere), and whether the height maximum lies inside the annotated contact.  Also scored: the
old linear calibration and the shipped simulator default, and an annotation-consistency ceiling (near
identical frames whose annotated circles disagree).  The contact U-Net (about 15 min of CPU;
``--no-unet`` skips it) is trained on simulated ball presses only (``datagen.tactile_sim.ball_press``,
optics fitted on the calibration half), scored on the test half, then fine-tuned on the calibration half
and scored again, beside a U-Net trained on the calibration half alone and the threshold masks of the
same run.  ``--ship`` also writes reassembly/tactile/gelsight_mini_real.json.  Writes
benchmarks/results/tactile_real.json and tactile_real.png (real frame | contact vs annotation | height |
U-Net contact, for several test presses).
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

from core.cli import ArgumentParser, report  # noqa: E402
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


def fit_optics(presses):
    """(Lambertian optics, gel sigma, RMS) fitted on the calibration half (``fit_lambertian``)."""
    from datagen.tactile_sim.fit_real import fit_lambertian
    from reassembly.tactile.calibration import normalised_difference

    return fit_lambertian([normalised_difference(presses.frames[i], presses.background) for i in CALIB_SPLIT],
                          [presses.circle(i) for i in CALIB_SPLIT], presses.ball_radius_mm, presses.mm_per_px)


def sim_optics(presses, fit) -> dict[str, Any]:
    """Simulator optics against the real presses at the annotated geometry: per-channel residual of D."""
    from datagen.tactile_sim import TaximTableOptics
    from datagen.tactile_sim.fit_real import RatioLambertian, ball_press_gradient, channel_residual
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

    fitted, sigma, fit_rms = fit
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


# --------------------------------------------------------------------------- contact U-Net, sim -> real
# Half resolution (160 x 120, contact radii 5-17 px): the U-Net sees the whole press at a fraction of the
# CPU cost; its probability map is resized back to 320 x 240 for scoring, as OnnxContactSegmenter does.
UNET_HW = (120, 160)
UNET_CHANNELS = (8, 16, 32, 64)  # the paper's topology at 1/8 width: trains on a CPU in minutes
CROP = 48  # training crops (half-res px): one press with its halo and some untouched gel


def _unet_input(frame: np.ndarray, background: np.ndarray) -> np.ndarray:
    from reassembly.tactile.learned_mask import default_mean_std, resize_pair, stack_channels

    mean, std = default_mean_std(True)
    f, b = resize_pair(frame, background, UNET_HW)
    return stack_channels(f, b, True, mean, std)


def _crop_around(x: np.ndarray, y: np.ndarray, cx: float, cy: float, rng: np.random.Generator,
                 jitter: float = 12.0) -> tuple[np.ndarray, np.ndarray]:
    """A CROP x CROP window of (C, H, W) input and (H, W) label near half-res point (cx, cy)."""
    h, w = UNET_HW
    x0 = int(np.clip(round(cx - CROP / 2 + rng.uniform(-jitter, jitter)), 0, w - CROP))
    y0 = int(np.clip(round(cy - CROP / 2 + rng.uniform(-jitter, jitter)), 0, h - CROP))
    return x[:, y0:y0 + CROP, x0:x0 + CROP], y[None, y0:y0 + CROP, x0:x0 + CROP]


def _half_res_label(mask: np.ndarray) -> np.ndarray:
    # Area-averaged: a soft label that keeps the sub-pixel circle edge.
    return cv2.resize(mask.astype(np.float32), (UNET_HW[1], UNET_HW[0]), interpolation=cv2.INTER_AREA)


def sim_ball_press_crops(presses, optics, gel_sigma_mm: float, n: int, seed: int,
                         saturation: tuple[float, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``n`` simulated presses (fitted Lambertian optics, jittered per press, or the Taxim tables) as crops.

    No real press frame enters: the real no-contact frame is the background (every sensor gives one),
    and the optics were fitted on the calibration half (``fit_lambertian``).
    """
    from datagen.tactile_sim import TaximTableOptics
    from datagen.tactile_sim.ball_press import (
        BallPressRanges,
        jittered_lambertian,
        lambertian_renderer,
        simulate_ball_press,
    )
    from reassembly.tactile.taxim_data import fetch_taxim_mini

    rng = np.random.default_rng(seed)
    taxim = TaximTableOptics(calib_dir=fetch_taxim_mini())
    # Gel kernel around the fitted width; contact radii and ball sizes wider than the recordings.
    ranges = BallPressRanges(gel_sigma_mm=(0.5 * gel_sigma_mm, 1.5 * gel_sigma_mm), saturation=saturation)
    xs, ys = [], []
    for _ in range(n):
        renderers = [lambertian_renderer(jittered_lambertian(optics, rng)), taxim.ratio]
        frame, ref, contact, draws = simulate_ball_press(rng, presses.background, renderers, presses.mm_per_px,
                                                         ranges)
        x, y = _crop_around(_unet_input(frame, ref), _half_res_label(contact), draws["cx"] / 2, draws["cy"] / 2, rng)
        xs.append(x)
        ys.append(y)
    return np.stack(xs), np.stack(ys)


def real_press_crops(presses, idx, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` crops of the real presses ``idx`` (annotated circles as labels) at random offsets."""
    rng = np.random.default_rng(seed)
    full = {i: (_unet_input(presses.frames[i], presses.background), _half_res_label(presses.circle_mask(i)))
            for i in idx}
    xs, ys = [], []
    for k in range(n):
        i = idx[k % len(idx)]
        cx, cy, _r = presses.circle(i)
        x, y = _crop_around(*full[i], cx / 2, cy / 2, rng)
        xs.append(x)
        ys.append(y)
    return np.stack(xs), np.stack(ys)


def train_unet(x: np.ndarray, y: np.ndarray, steps: int, lr: float, seed: int, net=None, batch: int = 16):
    """BCE + soft Dice, Adam with a one-cycle schedule; one thread (a shared 2-core machine slows down
    tenfold with two oversubscribed threads)."""
    import torch

    from training.models.tactile_unet import TactileUNet

    torch.set_num_threads(1)
    torch.manual_seed(seed)
    if net is None:
        net = TactileUNet(6, UNET_CHANNELS)
    net.train()
    xt, yt = torch.from_numpy(x), torch.from_numpy(y)
    opt = torch.optim.Adam(net.parameters(), lr)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, lr, total_steps=steps)
    gen = torch.Generator().manual_seed(seed)
    losses = []
    for _ in range(steps):
        i = torch.randint(0, len(xt), (batch,), generator=gen)
        logits = net(xt[i])
        target = yt[i]
        prob = torch.sigmoid(logits)
        dice = 1 - (2 * (prob * target).sum((1, 2, 3)) + 1) / (prob.sum((1, 2, 3)) + target.sum((1, 2, 3)) + 1)
        loss = torch.nn.functional.binary_cross_entropy_with_logits(logits, target) + dice.mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        losses.append(loss.item())
    net.eval()
    return net, float(np.mean(losses[-20:]))


def unet_masks(net, presses, idx) -> dict[int, np.ndarray]:
    """Contact masks (320 x 240) of the presses ``idx``: probability >= 0.5, resized back like the segmenter."""
    import torch

    out = {}
    h, w = presses.background.shape[:2]
    with torch.no_grad():
        for i in idx:
            logits = net(torch.from_numpy(_unet_input(presses.frames[i], presses.background))[None])[0, 0].numpy()
            prob = cv2.resize(1.0 / (1.0 + np.exp(-logits)), (w, h), interpolation=cv2.INTER_LINEAR)
            out[i] = prob >= 0.5
    return out


def mask_scores(presses, masks: dict[int, np.ndarray]) -> dict[str, Any]:
    ious = {i: round(_iou(m, presses.circle_mask(i)), 4) for i, m in masks.items()}
    area = [float(m.sum() / presses.circle_mask(i).sum()) for i, m in masks.items()]
    return {"mean_contact_iou": round(float(np.mean(list(ious.values()))), 4),
            "min_contact_iou": round(float(min(ious.values())), 4),
            "mean_area_over_annotated": round(float(np.mean(area)), 3), "per_press_iou": ious}


def shading_centroid(presses, i: int, level_dn: float = 30.0) -> tuple[float, float]:
    """Centre of the press's shading (|frame - background| summed over channels, above ``level_dn``)."""
    d = np.abs(presses.frames[i].astype(np.float64) - presses.background).sum(-1)
    cx, cy, _r = presses.circle(i)
    h, w = d.shape
    yy, xx = np.mgrid[0:h, 0:w]
    wgt = d * ((d > level_dn) & (np.hypot(xx - cx, yy - cy) < 70))
    return float((wgt * xx).sum() / wgt.sum()), float((wgt * yy).sum() / wgt.sum())


def centred_ceiling(presses, idx) -> dict[str, Any]:
    """Best mean IoU against the annotations of a detector centred on each press's shading.

    Upper bound, optimistic on purpose: the radius is chosen per press to fit its annotation best, and one
    common offset of the centre (the LEDs make the shading slightly asymmetric) is fitted on ``idx``
    itself.  Within each recorded series the ball stays put (shading centroids within 2-3 px), while the
    annotated centres move by up to 12 px, so no frame-based mask can follow them.
    """
    cents = {i: shading_centroid(presses, i) for i in idx}
    x0, y0 = 100, 40  # a 150 px window holds every press: same IoUs, far fewer pixels
    yy, xx = np.mgrid[y0:y0 + 150, x0:x0 + 150]
    ann = {i: presses.circle_mask(i)[y0:y0 + 150, x0:x0 + 150] for i in idx}
    best = (0.0, None, None)
    for dx, dy in itertools.product(np.arange(-6, 6.1, 1.0), np.arange(-6, 6.1, 1.0)):
        per = []
        for i in idx:
            d = np.hypot(xx - cents[i][0] - dx, yy - cents[i][1] - dy)
            per.append(max(_iou(d <= r, ann[i]) for r in np.arange(14, 32, 0.5)))
        if np.mean(per) > best[0]:
            best = (float(np.mean(per)), [float(dx), float(dy)], per)
    shift = [float(np.hypot(*(np.array(cents[i]) - presses.centres[i]))) for i in idx]
    return {"best_mean_iou": round(best[0], 4), "common_offset_px": best[1],
            "per_press": {i: round(v, 4) for i, v in zip(idx, best[2], strict=True)},
            "annotated_centre_to_shading_centroid_px": {"mean": round(float(np.mean(shift)), 2),
                                                         "max": round(float(np.max(shift)), 2)},
            "shading_centroid_spread_px_per_series": [
                round(float(np.ptp([cents[i][k] for i in idx if (i <= 12) == first])), 2)
                for first in (True, False) for k in (0, 1)]}


# Saturating response range of the second simulated training set (BallPressRanges.saturation).
SATURATION = (0.06, 0.25)
def unet_sim_to_real(presses, fitted, gel_sigma_mm: float, n_sim: int, sim_steps: int, ft_steps: int,
                     seed: int) -> tuple[dict[str, Any], Any]:
    """Contact U-Net trained on simulated presses only, then fine-tuned on the calibration half; both scored
    on the test half.  Also a U-Net trained on the calibration half alone (same steps) as the control for
    what the simulation buys.  Returns (figures, fine-tuned net)."""
    import copy
    import time

    t0 = time.perf_counter()
    variants = {}
    for name, sat in (("linear_response", None), ("saturating_response", SATURATION)):
        xs, ys = sim_ball_press_crops(presses, fitted, gel_sigma_mm, n_sim, seed, sat)
        net, loss = train_unet(xs, ys, sim_steps, 5e-3, seed)
        variants[name] = {"net": net, "final_loss": round(loss, 4), "saturation": sat,
                          "test": mask_scores(presses, unet_masks(net, presses, TEST_SPLIT)),
                          "calibration_half": mask_scores(presses, unet_masks(net, presses, CALIB_SPLIT))}
    t_sim = time.perf_counter() - t0
    # The variant to fine-tune is chosen on the calibration half, never on the test half.
    chosen = max(variants, key=lambda k: variants[k]["calibration_half"]["mean_contact_iou"])
    sim_net = variants[chosen]["net"]
    xr, yr = real_press_crops(presses, CALIB_SPLIT, 20 * len(CALIB_SPLIT), seed + 1)
    ft_net, ft_loss = train_unet(xr, yr, ft_steps, 1e-3, seed + 1, net=copy.deepcopy(sim_net))
    real_net, real_loss = train_unet(xr, yr, ft_steps, 5e-3, seed + 1)
    t_all = time.perf_counter() - t0
    return {
        "input": f"{UNET_HW[1]}x{UNET_HW[0]} (area-resized 320x240 frame and frame - background), "
                 f"channels {list(UNET_CHANNELS)} + bottleneck, {CROP}x{CROP} training crops, "
                 "mask = probability >= 0.5 resized to 320x240",
        "sim_training": {"presses": n_sim, "steps": sim_steps, "batch": 16, "lr": 5e-3, "seed": seed,
                         "optics": "Lambertian fitted on the calibration half (jittered per press) or Taxim tables, "
                                   "half each; background = the real no-contact frame; no real press frame",
                         "gel_sigma_mm_range": [0.5 * gel_sigma_mm, 1.5 * gel_sigma_mm]},
        "sim_only": {k: {kk: vv for kk, vv in v.items() if kk != "net"} for k, v in variants.items()},
        "sim_variant_finetuned": chosen + " (higher calibration-half IoU)",
        "finetune": {"frames": list(CALIB_SPLIT), "crops": len(xr), "steps": ft_steps, "lr": 1e-3,
                     "final_loss": round(ft_loss, 4)},
        "test_finetuned": mask_scores(presses, unet_masks(ft_net, presses, TEST_SPLIT)),
        "test_real_only_control": {**mask_scores(presses, unet_masks(real_net, presses, TEST_SPLIT)),
                                   "final_loss": round(real_loss, 4)},
        "cpu_seconds_wall": {"simulate_and_train_sim": round(t_sim, 1), "total": round(t_all, 1)},
    }, ft_net


def panel(presses, cal: Calibration, idx, path: Path, unet: dict[int, np.ndarray] | None = None) -> None:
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
        cols = [(rgb, f"press {i}"), (con, "level-rule contact / annotated"),
                (hgt, f"max {prof.height_mm.max():.2f} mm, cap {presses.cap_depth_mm(i):.2f}")]
        if unet is not None:
            un = np.zeros_like(rgb)
            un[unet[i]] = (200, 200, 200)
            cv2.circle(un, (round(cx), round(cy)), round(r), (0, 0, 255), 1, cv2.LINE_AA)
            cols.append((un, "U-Net (sim + fine-tune)"))
        row = []
        for img, text in cols:
            img = cv2.resize(np.ascontiguousarray(img[y0:y0 + 120, x0:x0 + 120]), (240, 240),
                             interpolation=cv2.INTER_NEAREST)
            cv2.putText(img, text, (5, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
            row.append(img)
        rows.append(np.concatenate(row, axis=1))
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), np.concatenate(rows, axis=0)):
        raise OSError(f"{path}: could not write")


def main(argv: list[str] | None = None) -> int:
    ap = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ship", action="store_true", help=f"also write {SHIP.name} (the shipped real calibration)")
    ap.add_argument("--unet-sims", type=int, default=500, help="simulated presses per sim training set")
    ap.add_argument("--unet-steps", type=int, default=450, help="sim training steps (batch 16)")
    ap.add_argument("--finetune-steps", type=int, default=150, help="fine-tuning steps on the calibration half")
    ap.add_argument("--no-unet", action="store_true", help="skip the contact U-Net (minutes of CPU)")
    ap.add_argument("--seed", type=int, default=2026)
    args = ap.parse_args(argv)
    for name in ("unet_sims", "unet_steps", "finetune_steps"):
        if getattr(args, name) < 1:
            return report(f"--{name.replace('_', '-')}: must be >= 1, got {getattr(args, name)}")
    try:
        presses = load_mini_presses()
    except TaximDataUnavailable as exc:
        return report(exc)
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
        "annotation_ceiling_test_half_centred": centred_ceiling(presses, TEST_SPLIT),
    }
    fit = fit_optics(presses)
    figures["sim_optics"] = sim_optics(presses, fit)
    unet = None
    if not args.no_unet:
        figures["contact_unet"], ft_net = unet_sim_to_real(presses, fit[0], fit[1], args.unet_sims, args.unet_steps,
                                                           args.finetune_steps, args.seed)
        # The threshold masks on the same split, from this same run (the U-Net's baselines).
        figures["contact_unet"]["test_threshold_masks"] = {
            "noise_threshold (simulator default calibration)":
                figures["test_sim_default_calibration"]["mean_contact_iou"],
            "level_rule (gelsight_mini_real)": figures["test_poly"]["mean_contact_iou"]}
        unet = unet_masks(ft_net, presses, TEST_SPLIT)
    out = write_result("tactile_real", figures)
    panel(presses, poly, TEST_SPLIT[::2], RESULTS / "tactile_real.png", unet)
    if args.ship:
        poly.save(SHIP)
    t = figures["test_poly"]
    print(f"{out}\npoly: IoU {t['mean_contact_iou']}, depth ratio mean {t['mean_depth_ratio']}, "
          f"extremum inside {t['extremum_inside_contact']}; linear IoU {figures['test_linear']['mean_contact_iou']}, "
          f"depth {figures['test_linear']['mean_depth_ratio']}; ceiling {figures['annotation_ceiling']}")
    if unet is not None:
        u = figures["contact_unet"]
        print("U-Net sim only " + ", ".join(f"{k} {v['test']['mean_contact_iou']}" for k, v in u["sim_only"].items())
              + f"; fine-tuned {u['test_finetuned']['mean_contact_iou']}; real only "
              f"{u['test_real_only_control']['mean_contact_iou']}; centred ceiling "
              f"{figures['annotation_ceiling_test_half_centred']['best_mean_iou']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
