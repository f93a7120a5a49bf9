"""CLI: reconstruct one frame into a figure PNG and an .npz.

``python -m reassembly.tactile.reconstruct_cli FRAME.png --background BG.png [--calib c.json] --out DIR``
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from core.cli import ArgumentParser, report
from reassembly.tactile.calibration import SHIPPED, resolve_calibration
from reassembly.tactile.errors import TactileInputError
from reassembly.tactile.figure import save_profile_npz, write_profile_figure
from reassembly.tactile.imageio import read_mask, read_rgb
from reassembly.tactile.pipeline import reconstruct


def _write(profile, out: Path, stem: str) -> tuple[Path, Path]:
    """Both outputs or neither: a failed second write removes the first (and a folder made for them)."""
    made = not out.exists()
    png = out / f"{stem}_profile.png"
    npz = out / f"{stem}_profile.npz"
    try:
        write_profile_figure(profile, png)
        save_profile_npz(profile, npz)
    except OSError:
        for p in (png, npz):
            p.unlink(missing_ok=True)
        if made and out.is_dir() and not any(out.iterdir()):
            out.rmdir()
        raise
    return png, npz


def main(argv: list[str] | None = None) -> int:
    ap = ArgumentParser(prog="python -m reassembly.tactile.reconstruct_cli", description=__doc__)
    ap.add_argument("frame", type=Path)
    ap.add_argument("--background", type=Path, required=True)
    ap.add_argument("--calib", default=None,
                    help=f"calibration JSON, or a shipped one by name {sorted(SHIPPED)} (default: 'default', "
                    "the simulator's nominal sensor; use gelsight_mini_real for a real GelSight Mini)")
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
        cal = resolve_calibration(args.calib)
        mask = read_mask(args.mask) if args.mask else None
        profile = reconstruct(frame, background, cal, contact_mask=mask, suppress_markers=args.markers)
        if args.out.exists() and not args.out.is_dir():
            raise TactileInputError(f"--out {args.out}: exists and is not a folder")
        if not np.isfinite(profile.height_mm).all():
            raise TactileInputError(f"{args.calib or 'calibration'}: gives non-finite heights")
        png, npz = _write(profile, args.out, args.frame.stem)
    except TactileInputError as exc:
        return report(exc)
    except OSError as exc:
        return report(f"--out {args.out}: could not write ({exc.strerror or exc})")
    print(
        f"{png}\n{npz}\ncontact {int(profile.contact_mask.sum())} px, "
        f"max height {profile.height_mm.max():.3f} mm"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
