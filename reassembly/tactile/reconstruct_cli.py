"""CLI: reconstruct one frame into a figure PNG and an .npz.

``python -m reassembly.tactile.reconstruct_cli FRAME.png --background BG.png [--calib c.json] --out DIR``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from reassembly.tactile.calibration import Calibration, default_calibration
from reassembly.tactile.errors import TactileInputError
from reassembly.tactile.figure import save_profile_npz, write_profile_figure
from reassembly.tactile.imageio import read_mask, read_rgb
from reassembly.tactile.pipeline import reconstruct


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m reassembly.tactile.reconstruct_cli", description=__doc__)
    ap.add_argument("frame", type=Path)
    ap.add_argument("--background", type=Path, required=True)
    ap.add_argument("--calib", type=Path, default=None, help="calibration JSON (default: the shipped one)")
    ap.add_argument("--mask", type=Path, default=None, help="contact mask PNG (e.g. from the U-Net)")
    ap.add_argument("--markers", action="store_true", help="the gel has printed markers: mask them out")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    try:
        frame = read_rgb(args.frame)
        background = read_rgb(args.background)
        if frame.shape != background.shape:
            raise TactileInputError(
                f"{args.background}: size {background.shape} does not match {args.frame} {frame.shape}"
            )
        cal = Calibration.load(args.calib) if args.calib else default_calibration()
        mask = read_mask(args.mask) if args.mask else None
        profile = reconstruct(frame, background, cal, contact_mask=mask, suppress_markers=args.markers)
    except TactileInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    stem = args.frame.stem
    png = write_profile_figure(profile, args.out / f"{stem}_profile.png")
    npz = save_profile_npz(profile, args.out / f"{stem}_profile.npz")
    print(
        f"{png}\n{npz}\ncontact {int(profile.contact_mask.sum())} px, "
        f"max height {profile.height_mm.max():.3f} mm"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
