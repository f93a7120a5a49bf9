"""Tactile frames for the contact U-Net: discovery, split by fragment, physics-preserving augmentation.

Two layouts under ``data.root``:

(a) ``sim``: a simulated dataset from ``make tactile-dataset`` (``datagen.tactile_io``: frames/,
    background/, contact/, meta/ ...; a visual dataset root holding tactile/ works too). Each frame's
    meta names its fragment and material; per-frame sensor draws (LEDs, noise, exposure, gel) come from
    the simulator, so the background and noise already vary.
(b) ``folder``: real sensor frames, ``frames/<stem>.png`` + ``masks/<stem>.png`` (0/255) and one
    ``background.png`` (or ``backgrounds/<stem>.png`` per frame). Frames named ``<fragment>_c<NNN>``
    are grouped by ``<fragment>``; any other name is its own group.

The split is by fragment, never by frame: presses of one fragment edge look alike, so a frame split
would leak near-duplicates into validation.
"""
from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from core.materials import MATERIALS
from reassembly.tactile.learned_mask import INPUT_SCALE, default_mean_std, resize_pair, stack_channels
from training.datamodules.discovery import (
    SPLITS,
    check_fractions,
    cut_permuted,
    discover_layout,
    image_files,
    read_split_file,
    val_test_counts,
)
from training.errors import TransFragInputError

_CONTACT_SUFFIX = re.compile(r"_c[0-9]{3,}$")


@dataclass(frozen=True)
class TactileItem:
    root: Path
    frame_id: str
    fragment: str
    material: str
    layout: str  # "sim" | "folder"


# --------------------------------------------------------------------------- discovery


def detect_tactile_layout(root: Path) -> str:
    from datagen.tactile_io import resolve_tactile_root

    if (resolve_tactile_root(root) / "meta").is_dir() and (resolve_tactile_root(root) / "frames").is_dir():
        return "sim"
    if (root / "frames").is_dir() and (root / "masks").is_dir():
        return "folder"
    raise TransFragInputError(
        f"data.root={root}: neither a simulated tactile dataset (frames/ + meta/) nor a real-frame folder "
        "(frames/ + masks/ + background.png)"
    )


def _fragment_of(stem: str) -> str:
    return _CONTACT_SUFFIX.sub("", stem)


def discover_tactile(root: str | Path, layout: str = "auto") -> list[TactileItem]:
    """All complete frames under ``root``, sorted by frame id."""
    return discover_layout(root, layout, detect_tactile_layout, {"sim": _discover_sim, "folder": _discover_folder},
                           "tactile frames")


def _discover_sim(root: Path) -> list[TactileItem]:
    from datagen.tactile_io import list_tactile_frames, resolve_tactile_root
    from datagen.writers.layout import DatasetFileError

    troot = resolve_tactile_root(root)
    try:
        ids = list_tactile_frames(troot)
    except DatasetFileError as e:
        raise TransFragInputError(f"data.root={root}: {e}") from None
    items = []
    for fid in ids:
        path = troot / "meta" / f"{fid}.json"
        try:
            meta = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise TransFragInputError(f"{path}: unreadable frame meta ({e})") from None
        frag = str(meta.get("fragment_id") or _fragment_of(fid))
        items.append(TactileItem(troot, fid, frag, str(meta.get("material") or "unknown"), "sim"))
    return items


def _discover_folder(root: Path) -> list[TactileItem]:
    if not (root / "background.png").is_file() and not (root / "backgrounds").is_dir():
        raise TransFragInputError(f"data.root={root}: background.png (or backgrounds/<stem>.png) is missing")
    items = []
    for img in image_files(root / "frames"):
        if not (root / "masks" / f"{img.stem}.png").is_file():
            raise TransFragInputError(f"{root / 'masks' / (img.stem + '.png')}: mask of frame {img.name} is missing")
        items.append(TactileItem(root, img.name, _fragment_of(img.stem), "real", "folder"))
    return items


def _read_rgb(path: Path) -> np.ndarray:
    """RGB uint8, or uint16 for a 16-bit real-sensor frame (``IMREAD_COLOR`` used to cut it to 8 bits and
    turn a grey-level image into three equal channels, which the U-Net then trained on silently)."""
    from reassembly.tactile.errors import TactileInputError
    from reassembly.tactile.imageio import read_rgb

    if not path.is_file():
        raise TransFragInputError(f"{path}: missing or not a readable image")
    try:
        return read_rgb(path)
    except TactileInputError as e:
        raise TransFragInputError(str(e)) from None


def _as_8bit_scale(img: np.ndarray) -> np.ndarray:
    """A uint16 frame as float32 on the 0..255 scale the network input uses (``resize_pair`` divides by 255),
    keeping its 16-bit precision; uint8 frames unchanged."""
    return img.astype(np.float32) / 257.0 if img.dtype == np.uint16 else img


def load_tactile(item: TactileItem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(frame HxWx3, background HxWx3, contact bool HxW); frames are uint8, or uint16 from a 16-bit folder."""
    if item.layout == "sim":
        from datagen.tactile_io import read_tactile_frame
        from datagen.writers.layout import DatasetFileError

        try:
            rgb, bg, mask, _h, _g, _m = read_tactile_frame(item.root, item.frame_id)
        except DatasetFileError as e:
            raise TransFragInputError(str(e)) from None
        return rgb, bg, mask
    stem = Path(item.frame_id).stem
    rgb = _read_rgb(item.root / "frames" / item.frame_id)
    per_frame = item.root / "backgrounds" / f"{stem}.png"
    bg = _read_rgb(per_frame if per_frame.is_file() else item.root / "background.png")
    m = cv2.imread(str(item.root / "masks" / f"{stem}.png"), cv2.IMREAD_GRAYSCALE)
    if m is None:
        raise TransFragInputError(f"{item.root / 'masks' / (stem + '.png')}: not a readable mask image")
    for name, arr in (("background", bg[..., 0]), ("mask", m)):
        if arr.shape != rgb.shape[:2]:
            raise TransFragInputError(f"{item.root / 'frames' / item.frame_id}: {name} is "
                                      f"{arr.shape[1]}x{arr.shape[0]}, frame is {rgb.shape[1]}x{rgb.shape[0]}")
    return rgb, bg, m > 127


def split_by_fragment(
    items: list[TactileItem],
    fractions: Sequence[float] = (0.8, 0.1, 0.1),
    seed: int = 0,
    split_file: str | Path | None = None,
) -> dict[str, list[TactileItem]]:
    """Train/val/test lists; every fragment's frames land in exactly one of them.

    Either a JSON ``{"train": [fragment ids], "val": [...], "test": [...]}`` or a seeded permutation of
    the sorted fragment ids (the same seed gives the same split on every machine).
    """
    by_frag: dict[str, list[TactileItem]] = {}
    for it in items:
        by_frag.setdefault(it.fragment, []).append(it)
    if split_file:
        ids = read_split_file(split_file, by_frag, "fragment")
        return {name: [it for f in ids[name] for it in by_frag[f]] for name in SPLITS}
    check_fractions(fractions)
    n_val, n_test = val_test_counts(len(by_frag), fractions, test_at_least_one=True)
    parts = cut_permuted(sorted(by_frag), np.random.default_rng(seed), {"val": n_val, "test": n_test}, rest="train")
    return {name: sorted((it for f in parts[name] for it in by_frag[f]), key=lambda it: it.frame_id)
            for name in SPLITS}


# --------------------------------------------------------------------------- augmentation


@dataclass(frozen=True)
class TactileAugment:
    """Only what a real press can also produce.

    Rotations (small: the sensor sits in the gripper at a fixed angle, within a few degrees) and flips
    move frame, background and mask together. Brightness and contrast scale frame AND background by the
    same factors, as an LED/exposure change would. No hue (the LED colours encode the surface normal),
    no blur (it would soften the contact edge the mask is drawn from), no scale (mm/px is fixed).
    """

    rotation_deg: float = 5.0
    hflip: float = 0.5
    vflip: float = 0.5
    brightness: float = 0.15
    contrast: float = 0.15

    def __call__(
        self, frame: np.ndarray, bg: np.ndarray, mask: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if rng.random() < self.hflip:
            frame, bg, mask = frame[:, ::-1], bg[:, ::-1], mask[:, ::-1]
        if rng.random() < self.vflip:
            frame, bg, mask = frame[::-1], bg[::-1], mask[::-1]
        if self.rotation_deg > 0:
            h, w = mask.shape
            rot = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), rng.uniform(-1, 1) * self.rotation_deg, 1.0)
            # Reflected borders instead of black corners: a black wedge is not something a gel shows.
            warp = {"dsize": (w, h), "borderMode": cv2.BORDER_REFLECT_101}
            frame = cv2.warpAffine(np.ascontiguousarray(frame), rot, flags=cv2.INTER_LINEAR, **warp)
            bg = cv2.warpAffine(np.ascontiguousarray(bg), rot, flags=cv2.INTER_LINEAR, **warp)
            mask = cv2.warpAffine(np.ascontiguousarray(mask), rot, flags=cv2.INTER_NEAREST, **warp)
        b = 1.0 + rng.uniform(-1, 1) * self.brightness
        c = 1.0 + rng.uniform(-1, 1) * self.contrast
        pivot = float(bg.mean())  # contrast about the untouched gel's level, shared by both frames
        frame = np.clip(((frame - pivot) * c + pivot) * b, 0.0, 1.0)
        bg = np.clip(((bg - pivot) * c + pivot) * b, 0.0, 1.0)
        return frame, bg, np.ascontiguousarray(mask)


# --------------------------------------------------------------------------- dataset / datamodule


class TactileDataset(Dataset):
    def __init__(
        self,
        items: list[TactileItem],
        input_size: Sequence[int],
        use_difference: bool,
        mean: Sequence[float],
        std: Sequence[float],
        frame_size: Sequence[int] | None = None,
        augment: TactileAugment | None = None,
        seed: int = 0,
    ) -> None:
        self.items, self.input_size, self.use_difference = items, tuple(input_size), use_difference
        self.mean, self.std, self.frame_size, self.augment, self.seed = mean, std, frame_size, augment, seed

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> dict[str, Any]:
        it = self.items[i]
        rgb, bg, mask = load_tactile(it)
        if self.frame_size is not None and tuple(rgb.shape[:2]) != tuple(self.frame_size):
            h, w = self.frame_size
            raise TransFragInputError(f"frame {it.frame_id}: size {rgb.shape[1]}x{rgb.shape[0]} != data.frame_size "
                                      f"{w}x{h} (W x H); set data.frame_size to the sensor's frame size or null")
        f01, b01 = resize_pair(_as_8bit_scale(rgb), _as_8bit_scale(bg), self.input_size)
        h, w = self.input_size
        # Area-average the mask then threshold: the downsampled mask follows the true boundary.
        m = cv2.resize(mask.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA) >= 0.5
        if self.augment is not None:
            # One torch draw: it advances every epoch in the main process and is seeded per worker (and
            # per epoch) by the DataLoader, so augmentations never repeat yet stay reproducible.
            rng = np.random.default_rng([self.seed, i, int(torch.randint(2**31, ()).item())])
            f01, b01, m = self.augment(f01, b01, m.astype(np.uint8), rng)
        x = stack_channels(f01.astype(np.float32), b01.astype(np.float32), self.use_difference, self.mean, self.std)
        return {"image": torch.from_numpy(x), "mask": torch.from_numpy(np.asarray(m, np.float32))[None],
                "index": i, "material": it.material, "fragment": it.fragment}


class TactileDataModule(L.LightningDataModule):
    """Splits frames by fragment (seeded or from a split file) and serves augmented batches."""

    def __init__(
        self,
        root: str,
        layout: str = "auto",
        input_size: Sequence[int] = (240, 320),
        frame_size: Sequence[int] | None = (240, 320),
        use_difference: bool = True,
        batch_size: int = 8,
        num_workers: int = 2,
        split: Sequence[float] = (0.8, 0.1, 0.1),
        split_seed: int = 0,
        split_file: str | None = None,
        augment: dict[str, Any] | None = None,
        mean: Sequence[float] | None = None,
        std: Sequence[float] | None = None,
        pin_memory: bool = False,
    ) -> None:
        super().__init__()
        self.root, self.layout = root, layout
        self.input_size = tuple(int(v) for v in input_size)
        self.frame_size = tuple(int(v) for v in frame_size) if frame_size else None
        if len(self.input_size) != 2 or min(self.input_size) < 16:
            raise TransFragInputError(f"data.input_size={list(input_size)} must be [H, W], each >= 16")
        self.use_difference = bool(use_difference)
        self.batch_size, self.num_workers, self.pin_memory = int(batch_size), int(num_workers), pin_memory
        self.split, self.split_seed, self.split_file = tuple(split), int(split_seed), split_file
        self.augment = TactileAugment(**(augment or {}))
        dm, ds = default_mean_std(self.use_difference)
        self.mean, self.std = tuple(mean or dm), tuple(std or ds)
        self.in_channels = 6 if self.use_difference else 3
        self.splits: dict[str, list[TactileItem]] = {}

    def setup(self, stage: str | None = None) -> None:
        if self.splits:
            return
        items = discover_tactile(self.root, self.layout)
        if self.frame_size is not None:  # fail early, with one line, on a wrong sensor size
            rgb, _bg, _m = load_tactile(items[0])
            if tuple(rgb.shape[:2]) != self.frame_size:
                h, w = self.frame_size
                raise TransFragInputError(
                    f"data.root={self.root}: frames are {rgb.shape[1]}x{rgb.shape[0]}, data.frame_size says "
                    f"{w}x{h} (W x H); set data.frame_size=[{rgb.shape[0]},{rgb.shape[1]}] or null"
                )
        self.splits = split_by_fragment(items, self.split, self.split_seed, self.split_file)
        if not self.splits["train"]:
            raise TransFragInputError(f"data.root={self.root}: the split leaves no training fragment")

    def _dataset(self, name: str, train: bool) -> TactileDataset:
        return TactileDataset(self.splits[name], self.input_size, self.use_difference, self.mean, self.std,
                              self.frame_size, self.augment if train else None, self.split_seed)

    def _loader(self, name: str, train: bool) -> DataLoader:
        ds = self._dataset(name, train)
        return DataLoader(ds, batch_size=self.batch_size, shuffle=train,
                          drop_last=train and len(ds) > self.batch_size, num_workers=self.num_workers,
                          pin_memory=self.pin_memory, persistent_workers=False)

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", False)

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", False)

    def data_meta(self) -> dict[str, Any]:
        """What export and the rig need to feed the network exactly as in training."""
        return {
            "format": "transfrag-tactile-contact/1",
            "input_size_hw": list(self.input_size),
            "frame_size_hw": list(self.frame_size) if self.frame_size else None,
            "in_channels": self.in_channels,
            "use_difference": self.use_difference,
            "mean": list(self.mean),
            "std": list(self.std),
            "channel_order": "RGB",
            "root": str(self.root),
            "split_seed": self.split_seed,
            "split_by": "fragment",
            "n_train": len(self.splits.get("train", [])),
            "n_val": len(self.splits.get("val", [])),
            "n_test": len(self.splits.get("test", [])),
            "fragments": {k: sorted({it.fragment for it in v}) for k, v in self.splits.items()},
            # Copied into the ONNX metadata by training.export; read back by OnnxContactSegmenter.
            "export_meta": {
                "frame_size_hw": list(self.frame_size) if self.frame_size else None,
                "use_difference": self.use_difference,
                "in_channels": self.in_channels,
                "input_scale": INPUT_SCALE,
                "inputs": "frame (RGB uint8) and the no-contact background frame of the same sensor",
            },
        }


# --------------------------------------------------------------------------- toy data for tests/benchmarks

# the project's five material classes, so toy data goes through the same per-material reports
TOY_MATERIALS = MATERIALS


def toy_penetration(rng: np.random.Generator, sensor: Any) -> tuple[np.ndarray, str]:
    """A random shard-like indenter (mm): a fracture edge, a rounded edge, a corner or a chip, with a
    little fracture-surface ripple so contact boundaries are not perfectly straight."""
    from datagen.tactile_sim import shapes

    depth = rng.uniform(0.3, 1.2)
    ang = rng.uniform(0, np.pi)
    off = rng.uniform(-0.25, 0.25) * sensor.height_px * sensor.mm_per_px
    kind = str(rng.choice(["wedge", "cylinder", "corner", "sphere"]))
    if kind == "wedge":
        pen = shapes.wedge(rng.uniform(70, 160), depth, ang, off, sensor)
    elif kind == "cylinder":
        pen = shapes.cylinder_edge(rng.uniform(1.0, 6.0), depth, ang, off, sensor)
    elif kind == "corner":  # two fracture edges meeting: the gel sees the thinner of the two wedges
        a = shapes.wedge(rng.uniform(80, 150), depth, ang, off, sensor)
        b = shapes.wedge(rng.uniform(80, 150), depth, ang + rng.uniform(0.6, 2.0), rng.uniform(-2, 2), sensor)
        pen = np.minimum(a, b)
    else:
        centre = rng.uniform(-0.3, 0.3, 2) * np.array([sensor.width_px, sensor.height_px]) * sensor.mm_per_px
        pen = shapes.sphere_cap(rng.uniform(2.0, 8.0), depth, tuple(centre), sensor)
    ripple = cv2.GaussianBlur(rng.normal(0, 1, sensor.shape), (0, 0), max(0.4 / sensor.mm_per_px, 0.5))
    ripple *= 0.03 / (ripple.std() + 1e-9)
    return np.clip(pen + ripple * (pen > 0), 0.0, None), kind


def make_toy_tactile_dataset(
    root: str | Path,
    n_fragments: int = 6,
    frames_per_fragment: int = 3,
    size_hw: tuple[int, int] = (60, 80),
    seed: int = 0,
    markers_p: float = 0.3,
) -> Path:
    """Write simulated frames of analytic shard edges in the ``make tactile-dataset`` layout.

    Physical scale is kept (the 20 x 15 mm Mini field of view at any ``size_hw``). Each frame draws its
    own sensor (LEDs, crosstalk, vignetting, exposure, noise, gel softness, markers) so the model cannot
    key on one background. Materials are labels only: the simulator's optics do not depend on them.
    """
    from datagen.tactile_dataset import write_frame
    from datagen.tactile_io import format_frame_id
    from datagen.tactile_sim import MarkerSpec, SensorSpec, SimConfig, simulate_from_penetration

    root = Path(root)
    h, w = size_hw
    sensor = SensorSpec(width_px=w, height_px=h, mm_per_px=0.0634 * 320 / w)
    for f in range(n_fragments):
        frag = f"toy{seed:03d}_f{f:03d}"
        material = TOY_MATERIALS[f % len(TOY_MATERIALS)]
        for k in range(frames_per_fragment):
            rng = np.random.default_rng([seed, f, k])
            pen, kind = toy_penetration(rng, sensor)
            markers = bool(rng.random() < markers_p)
            cfg = SimConfig(sensor=sensor, gel_sigma_mm=(0.10, 0.16), noise_dn=(0.8, 2.0),
                            background_frames=int(rng.integers(1, 9)), optics_variation=1.0, markers=markers,
                            marker=MarkerSpec(spacing_mm=rng.uniform(1.6, 2.0), radius_mm=rng.uniform(0.18, 0.25)))
            sample = simulate_from_penetration(pen, rng, cfg)
            gain = rng.uniform(0.85, 1.15)  # exposure: same factor on frame and reference, as on a sensor
            sample.rgb = np.clip(sample.rgb * gain, 0, 255).astype(np.uint8)
            sample.background = np.clip(sample.background * gain, 0, 255).astype(np.uint8)
            fid = format_frame_id(frag, k)
            meta = {"frame_id": fid, "fragment_id": frag, "contact_index": k, "material": material,
                    "shape": kind, "seed": [seed, f, k], "toy": True, "markers": markers,
                    "contact_pixels": int(sample.contact_mask.sum()), "max_height_mm": float(sample.height_mm.max()),
                    "sensor": {"width_px": w, "height_px": h, "mm_per_px": sensor.mm_per_px}}
            write_frame(root, fid, sample, meta)
    (root / "dataset.json").write_text(json.dumps({"name": "toy tactile frames", "seed": seed, "toy": True}))
    return root
