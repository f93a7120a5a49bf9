"""``python -m training.predict --checkpoint X --input IMG_OR_DIR --out DIR [--tta]``

Writes per image: <stem>_mask.png (0/255), <stem>.json (fragments: contour, longest-chord points,
area, bbox) and <stem>_overlay.png.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from core import cli
from training import fileio
from training.datamodules.datasets import read_image
from training.datamodules.discovery import image_files
from training.errors import TransFragInputError, check_device, check_threshold


def list_images(path: Path) -> list[Path]:
    if path.is_file():
        return [path]
    if path.is_dir():
        imgs = image_files(path)
        if imgs:
            return imgs
        raise TransFragInputError(f"--input {path}: no .png/.jpg images in this directory")
    raise TransFragInputError(f"--input {path}: no such file or directory")


def main(argv: list[str] | None = None) -> int:
    ap = cli.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True, help=".ckpt (Lightning) or .safetensors from export")
    ap.add_argument("--input", required=True, help="an image or a folder of images")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--tta", action="store_true", help="flip/scale/rotation test-time augmentation")
    ap.add_argument("--threshold", type=float, default=None, help="override the checkpoint's threshold")
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args(argv)
    out: Path | None = None
    created = False
    try:
        from dataclasses import replace

        # Cheap checks first: a bad threshold or device must not cost a model load.
        if args.threshold is not None:
            check_threshold(args.threshold, "--threshold")
        check_device(args.device, "--device")
        images = list_images(Path(args.input))
        for img_path in images:  # a header check of every image before any work: no half-done folder
            if not cv2.haveImageReader(str(img_path)):
                raise TransFragInputError(f"{img_path}: not a readable image")

        from training.infer.predictor import Predictor
        from training.postprocess import overlay

        pred = Predictor.from_checkpoint(args.checkpoint, tta=args.tta, device=args.device)
        if args.threshold is not None:
            pred.params = replace(pred.params, threshold=args.threshold)
        out, created = fileio.ensure_dir(args.out, "--out")
        for img_path in images:
            rgb = read_image(img_path)
            res = pred(rgb)
            stem = img_path.stem
            vis = overlay(rgb, res.mask, res.fragments)
            doc = {
                "image": str(img_path),
                "size_hw": list(rgb.shape[:2]),
                "tta": args.tta,
                "postprocess": pred.params.to_dict(),
                "source": pred.source,
                "fragments": [f.to_json() for f in res.fragments],
            }
            files = {
                out / f"{stem}_mask.png": fileio.encode_image(out / f"{stem}_mask.png",
                                                              res.mask.astype(np.uint8) * 255),
                out / f"{stem}_overlay.png": fileio.encode_image(out / f"{stem}_overlay.png",
                                                                 cv2.cvtColor(vis, cv2.COLOR_RGB2BGR)),
                out / f"{stem}.json": fileio.json_text(doc, str(out / f"{stem}.json")).encode(),
            }
            _write_all(files)
            print(f"{img_path.name}: {len(res.fragments)} fragment(s)")
    except TransFragInputError as e:
        if out is not None and created:
            fileio.remove_if_empty(out)
        return cli.report(e)
    return 0


def _write_all(files: dict[Path, bytes]) -> None:
    """Write one image's mask, overlay and JSON: all three or none (a mask without its JSON is a half result)."""
    staged: dict[Path, Path] = {}
    done: list[Path] = []
    try:
        for final, data in files.items():
            staged[final] = fileio.stage_bytes(final, data)
        for final, tmp in staged.items():
            fileio.commit(tmp, final)
            done.append(final)
    except TransFragInputError:
        fileio.discard(*staged.values(), *done)
        raise

if __name__ == "__main__":
    sys.exit(main())
