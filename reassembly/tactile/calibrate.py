"""CLI: fit a calibration from ball presses.

``python -m reassembly.tactile.calibrate --frames DIR --background FILE --radius-mm R --mm-per-px P
[--model poly|linear] [--circles circles.json] [--fit-contact] --out calib.json``

``--circles`` gives each press's contact circle as ``{"<frame file name>": [cx, cy, r], ...}`` in pixels
(e.g. annotated by hand); without it the circle is detected.  Everything is checked before fitting, and
the output is written atomically, so a bad option never costs a fit and never leaves a partial file.
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

from core import validate
from core.cli import ArgumentParser, report
from reassembly.tactile.calibration import MODELS, calibrate_from_ball_presses
from reassembly.tactile.errors import TactileInputError
from reassembly.tactile.imageio import read_rgb

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"}


def _check_out(path: Path) -> None:
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise TactileInputError(f"--out {path}: is a folder, expected a file name")
    if not parent.is_dir():
        raise TactileInputError(f"--out {path}: parent folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise TactileInputError(f"--out {path}: parent folder {parent} is not writable")


def _read_circles(path: Path, names: list[str]) -> list[tuple[float, float, float]]:
    try:
        d = json.loads(path.read_text())
    except FileNotFoundError:
        raise TactileInputError(f"--circles {path}: no such file") from None
    except (json.JSONDecodeError, UnicodeDecodeError, IsADirectoryError) as exc:
        raise TactileInputError(f"--circles {path}: not valid JSON ({exc})") from None
    if not isinstance(d, dict):
        raise TactileInputError(f"--circles {path}: expected an object {{frame file name: [cx, cy, r]}}")
    out = []
    for name in names:
        c = d.get(name)
        ok = isinstance(c, list) and len(c) == 3 and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in c)
        if not ok or c[2] <= 0:
            raise TactileInputError(f"--circles {path}: {name}: expected [cx, cy, r > 0] (finite), got {c!r}")
        out.append((float(c[0]), float(c[1]), float(c[2])))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = ArgumentParser(prog="python -m reassembly.tactile.calibrate", description=__doc__)
    ap.add_argument("--frames", type=Path, required=True, help="folder of ball-press frames")
    ap.add_argument("--background", type=Path, required=True)
    ap.add_argument("--radius-mm", type=float, required=True, help="ball radius")
    ap.add_argument("--mm-per-px", type=float, required=True)
    ap.add_argument("--model", choices=MODELS, default="poly",
                    help="poly: colour+position -> normal polynomial (real sensors; default); linear: 3x3 light matrix")
    ap.add_argument("--degree", type=int, default=3, help="poly: degree in the colour difference")
    ap.add_argument("--position-degree", type=int, default=1, help="poly: degree in the pixel position")
    ap.add_argument("--inner-fraction", type=float, default=0.6,
                    help="use ball normals inside this fraction of the contact radius (0.9 for a real Mini)")
    ap.add_argument("--circles", type=Path, default=None, help="JSON {frame file: [cx, cy, r]} contact circles")
    ap.add_argument("--fit-contact", action="store_true",
                    help="fit the contact level that separates the contact from the halo (real sensors)")
    ap.add_argument("--fit-gain", action="store_true", help="linear: also fit a quadratic per-channel gain")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    try:
        validate.finite_positive("--radius-mm", args.radius_mm, error=TactileInputError)
        validate.finite_positive("--mm-per-px", args.mm_per_px, error=TactileInputError)
        validate.number("--inner-fraction", args.inner_fraction, low=0, high=1, low_open=True,
                        reason="must be in (0, 1]", error=TactileInputError)
        validate.number("--degree", args.degree, low=1, high=5, integer=True, reason="must be in [1, 5]",
                        error=TactileInputError)
        validate.number("--position-degree", args.position_degree, low=0, high=3, integer=True,
                        reason="must be in [0, 3]", error=TactileInputError)
        if args.fit_gain and args.model == "poly":
            raise TactileInputError("--fit-gain: only with --model linear")
        _check_out(args.out)
        if not args.frames.is_dir():
            raise TactileInputError(f"{args.frames}: not a folder of frames")
        paths = sorted(p for p in args.frames.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not paths:
            raise TactileInputError(f"{args.frames}: no images found")
        circles = _read_circles(args.circles, [p.name for p in paths]) if args.circles else None
        background = read_rgb(args.background)
        frames = []
        for p in paths:
            img = read_rgb(p)
            if img.shape != background.shape:
                raise TactileInputError(f"{p}: size {img.shape} does not match background {background.shape}")
            frames.append(img)
        cal = calibrate_from_ball_presses(
            frames, background, args.radius_mm, args.mm_per_px, fit_gain=args.fit_gain, circles=circles,
            model=args.model, degree=args.degree, position_degree=args.position_degree,
            inner_fraction=args.inner_fraction, fit_contact=args.fit_contact,
        )
        cal.meta["frame_files"] = [p.name for p in paths]
        cal.save(args.out)
    except TactileInputError as exc:
        return report(exc)
    except OSError as exc:
        return report(f"--out {args.out}: could not write ({exc.strerror or exc})")
    level = f", contact level {cal.contact_level:g}" if cal.contact_level is not None else ""
    print(
        f"{args.out}: {cal.model} model, {len(frames)} frames, {cal.meta['pixels']} pixels, "
        f"fit residual RMS {cal.residual:.4f}{level}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
