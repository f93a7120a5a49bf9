"""``python -m training.predict --checkpoint X --input IMG_OR_DIR --out DIR [--tta]``

Writes per image: <stem>_mask.png (0/255), <stem>.json (fragments: contour, longest-chord points,
area, bbox) and <stem>_overlay.png.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

from training.datamodules.datasets import IMAGE_EXTS, read_image
from training.errors import TransFragInputError


def list_images(path: Path) -> list[Path]:
    if path.is_file():
        return [path]
    if path.is_dir():
        imgs = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_EXTS)
        if imgs:
            return imgs
        raise TransFragInputError(f"--input {path}: no .png/.jpg images in this directory")
    raise TransFragInputError(f"--input {path}: no such file or directory")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True, help=".ckpt (Lightning) or .safetensors from export")
    ap.add_argument("--input", required=True, help="an image or a folder of images")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--tta", action="store_true", help="flip/scale/rotation test-time augmentation")
    ap.add_argument("--threshold", type=float, default=None, help="override the checkpoint's threshold")
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args(argv)
    try:
        from dataclasses import replace

        from training.infer.predictor import Predictor
        from training.postprocess import overlay

        images = list_images(Path(args.input))
        pred = Predictor.from_checkpoint(args.checkpoint, tta=args.tta, device=args.device)
        if args.threshold is not None:
            pred.params = replace(pred.params, threshold=args.threshold)
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        for img_path in images:
            rgb = read_image(img_path)
            res = pred(rgb)
            stem = img_path.stem
            cv2.imwrite(str(out / f"{stem}_mask.png"), res.mask.astype(np.uint8) * 255)
            vis = overlay(rgb, res.mask, res.fragments)
            cv2.imwrite(str(out / f"{stem}_overlay.png"), cv2.cvtColor(vis, cv2.COLOR_RGB2BGR))
            doc = {
                "image": str(img_path),
                "size_hw": list(rgb.shape[:2]),
                "tta": args.tta,
                "postprocess": pred.params.to_dict(),
                "source": pred.source,
                "fragments": [f.to_json() for f in res.fragments],
            }
            (out / f"{stem}.json").write_text(json.dumps(doc))
            print(f"{img_path.name}: {len(res.fragments)} fragment(s)")
    except TransFragInputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
