"""CLI: fit a calibration from ball presses.

``python -m reassembly.tactile.calibrate --frames DIR --background FILE --radius-mm R --mm-per-px P
--out calib.json``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from reassembly.tactile.calibration import calibrate_from_ball_presses
from reassembly.tactile.errors import TactileInputError
from reassembly.tactile.imageio import read_rgb

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m reassembly.tactile.calibrate", description=__doc__)
    ap.add_argument("--frames", type=Path, required=True, help="folder of ball-press frames")
    ap.add_argument("--background", type=Path, required=True)
    ap.add_argument("--radius-mm", type=float, required=True)
    ap.add_argument("--mm-per-px", type=float, required=True)
    ap.add_argument("--fit-gain", action="store_true", help="also fit a quadratic per-channel gain")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    try:
        if not args.frames.is_dir():
            raise TactileInputError(f"{args.frames}: not a folder of frames")
        paths = sorted(p for p in args.frames.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not paths:
            raise TactileInputError(f"{args.frames}: no images found")
        background = read_rgb(args.background)
        frames = []
        for p in paths:
            img = read_rgb(p)
            if img.shape != background.shape:
                raise TactileInputError(f"{p}: size {img.shape} does not match background {background.shape}")
            frames.append(img)
        cal = calibrate_from_ball_presses(
            frames, background, args.radius_mm, args.mm_per_px, fit_gain=args.fit_gain
        )
    except TactileInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    cal.meta["frame_files"] = [p.name for p in paths]
    cal.save(args.out)
    print(
        f"{args.out}: {len(frames)} frames, {cal.meta['pixels']} pixels, "
        f"fit residual RMS {cal.residual:.4f} (I/B - 1)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
