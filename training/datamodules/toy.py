"""Tiny synthetic datasets (random polygons on textured noise) in either layout, for tests and
benchmarks. Not a substitute for ``make dataset``; it only exercises the code paths."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np


def _sample(rng: np.random.Generator, h: int, w: int, n_frag: int) -> tuple[np.ndarray, np.ndarray]:
    noise = rng.normal(0, 1, (h // 4 + 1, w // 4 + 1, 3)).astype(np.float32)
    bg = cv2.resize(noise, (w, h), interpolation=cv2.INTER_CUBIC) * 40 + rng.uniform(60, 190, 3)
    img = bg + rng.normal(0, 6, (h, w, 3))
    mask = np.zeros((h, w), np.uint8)
    for _ in range(n_frag):
        c = rng.uniform([0.25 * w, 0.25 * h], [0.75 * w, 0.75 * h])
        k = int(rng.integers(4, 8))
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        rad = rng.uniform(0.12, 0.3, k) * min(h, w)
        poly = np.stack((c[0] + rad * np.cos(ang), c[1] + rad * np.sin(ang)), 1).astype(np.int32)
        cv2.fillPoly(mask, [poly], 1)
    # "Transparent": a faint tint plus a bright rim, so the task is learnable but low contrast.
    m = mask.astype(bool)
    img[m] = img[m] * 0.8 + 40
    rim = cv2.morphologyEx(mask, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)).astype(bool)
    img[rim] += 50
    return np.clip(img, 0, 255).astype(np.uint8), mask


def make_toy_dataset(
    root: str | Path, layout: str = "ours", n: int = 8, size: tuple[int, int] = (64, 64), seed: int = 0
) -> Path:
    """Write ``n`` samples of ``size`` (h, w) under ``root`` in layout ``ours`` or ``transfrag27k``."""
    root = Path(root)
    rng = np.random.default_rng(seed)
    h, w = size
    for i in range(n):
        img, mask = _sample(rng, h, w, n_frag=1 + i % 2)
        stem = f"{i:05d}"
        bgr = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
        if layout == "ours":
            for d in ("images", "masks", "meta"):
                (root / d).mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(root / "images" / f"{stem}.png"), bgr)
            cv2.imwrite(str(root / "masks" / f"{stem}.png"), mask * 255)
            meta = {"seed": seed, "index": i, "fragments": [{"material": "glass"}], "scene": {"toy": True}}
            (root / "meta" / f"{stem}.json").write_text(json.dumps(meta))
        elif layout == "transfrag27k":
            (root / "rgb").mkdir(parents=True, exist_ok=True)
            (root / "anno_mask").mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(root / "rgb" / f"{stem}.png"), bgr)
            np.save(root / "anno_mask" / f"{stem}.npy", mask.astype(bool))
        else:
            raise ValueError(f"layout={layout!r} must be ours or transfrag27k")
    return root
