"""Paired visual/tactile material data: discovery, fragment-disjoint splits, datasets and the DataModule.

Two layouts:

* ``generated`` (``make dataset`` + ``make tactile-dataset``): visual crops are cut around each fragment's
  instance mask in ``images/<stem>.png`` / ``instances/<stem>.png`` (meta/<stem>.json gives instance_id,
  fragment_id, object_id, material); tactile frames are ``<tactile_root>/frames/<frame_id>.png`` whose
  meta names the fragment (``datagen.tactile_io``; default tactile root ``<root>/tactile``).
* ``folders`` (the real rig): ``<root>/<material>/<fragment>/visual/*.png`` (crops) and
  ``<root>/<material>/<fragment>/tactile/*.png`` (GelSight frames).

A fragment may have no tactile frame (the paper: ~300 visual vs ~100 tactile samples). Splits are made
over fragments (or whole objects), stratified by material and independent of the model variant, so the
three ablation variants see exactly the same train/val/test fragments.

Why one file of ~460 lines: it is the whole input side of one task (two layouts, the stratified split,
the tactile-imbalance knob, crops and augmentation, Dataset and DataModule), each part read with the
others; what it shares with the other data modules (root, layout, split file, seeded cut) is in
``training.datamodules.discovery``.
"""
from __future__ import annotations

import logging
from collections import Counter, defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset
from torchvision.transforms import v2

from core.materials import MATERIALS
from datagen.tactile_io import frame_paths, list_tactile_frames, resolve_tactile_root
from datagen.writers.layout import DatasetFileError
from datagen.writers.readers import read_gray_png, read_json, read_png
from datagen.writers.sample import list_complete_stems, sample_paths
from training.datamodules.discovery import (
    SPLITS,
    check_fractions,
    cut_permuted,
    discover_layout,
    image_files,
    read_split_file,
)
from training.datamodules.transforms import IMAGENET_MEAN, IMAGENET_STD
from training.errors import TransFragInputError
from training.infer.material_onnx import TACTILE_MEAN, TACTILE_STD, center_square, crop_fragment, resize_square

log = logging.getLogger(__name__)



@dataclass(frozen=True)
class VisualRef:
    image: Path
    instances: Path | None = None  # generated layout: crop around ``instance_id`` in this map
    instance_id: int = 0


@dataclass
class MaterialSample:
    """One fragment's labelled samples: its visual crops and tactile frames (either list may be empty).

    Not ``reassembly.database.FragmentRecord``, which is a fragment's entry in the reassembly database."""

    fragment_id: str
    object_id: str
    material: str
    visual: list[VisualRef] = field(default_factory=list)
    tactile: list[Path] = field(default_factory=list)

    @property
    def label(self) -> int:
        return MATERIALS.index(self.material)


# --------------------------------------------------------------------------- discovery


def _check_material(material: Any, where: str) -> str:
    if material not in MATERIALS:
        raise TransFragInputError(f"{where}: material {material!r} is not one of {list(MATERIALS)}")
    return str(material)


def discover_generated(root: Path, tactile_root: Path | None, min_pixels: int = 64) -> list[MaterialSample]:
    records: dict[str, MaterialSample] = {}
    for stem in list_complete_stems(root):
        meta = read_json(sample_paths(root, stem).meta)
        paths = sample_paths(root, stem)
        for frag in meta.get("fragments", []):
            fid = str(frag["fragment_id"])
            rec = records.setdefault(fid, MaterialSample(
                fid, str(frag.get("object_id", fid)), _check_material(frag.get("material"), f"meta/{stem}.json {fid}")))
            # Fragments hidden (or nearly) in the image give no visual sample but may still be touched.
            if int(frag.get("pixel_count", min_pixels)) >= min_pixels:
                rec.visual.append(VisualRef(paths.image, paths.instances, int(frag["instance_id"])))
    if not records:
        raise TransFragInputError(f"data.root={root}: no complete samples with fragments (meta/*.json)")
    troot = resolve_tactile_root(tactile_root if tactile_root is not None else root / "tactile")
    if not (troot / "meta").is_dir():
        log.warning("no tactile dataset at %s: every fragment is visual-only", troot)
        return list(records.values())
    unknown = 0
    for frame_id in list_tactile_frames(troot):
        fmeta = read_json(frame_paths(troot, frame_id).meta)
        rec = records.get(str(fmeta.get("fragment_id")))
        if rec is None:
            unknown += 1
            continue
        if fmeta.get("material") not in (None, rec.material):
            raise TransFragInputError(f"tactile frame {frame_id}: material {fmeta.get('material')!r} != "
                                      f"{rec.material!r} of fragment {rec.fragment_id} in the visual meta")
        rec.tactile.append(frame_paths(troot, frame_id).rgb)
    if unknown:
        log.warning("%d tactile frames name fragments absent from %s; ignored", unknown, root)
    return list(records.values())


def discover_folders(root: Path) -> list[MaterialSample]:
    records = []
    for mdir in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        material = _check_material(mdir.name, f"data.root={root}: folder {mdir.name}/")
        for fdir in sorted(p for p in mdir.iterdir() if p.is_dir() and not p.name.startswith(".")):
            fid = f"{material}/{fdir.name}"
            visual = [VisualRef(p) for p in image_files(fdir / "visual", skip_hidden=True)]
            rec = MaterialSample(fid, fid, material, visual, image_files(fdir / "tactile", skip_hidden=True))
            if rec.visual or rec.tactile:
                records.append(rec)
    if not records:
        raise TransFragInputError(f"data.root={root}: no <material>/<fragment>/visual|tactile/*.png found")
    return records


def detect_layout(root: Path) -> str:
    if (root / "meta").is_dir() and (root / "images").is_dir():
        return "generated"
    if any((root / m).is_dir() for m in MATERIALS):
        return "folders"
    raise TransFragInputError(f"data.root={root}: neither images/+meta/ (generated) nor <material>/ folders found")


def discover_pairs(root: str | Path, layout: str = "auto", tactile_root: str | Path | None = None,
                   min_pixels: int = 64) -> list[MaterialSample]:
    """All fragments with at least one visual or tactile sample, sorted by fragment id."""
    finders = {"generated": lambda path: discover_generated(
                   path, Path(tactile_root).expanduser() if tactile_root else None, min_pixels),
               "folders": discover_folders}
    try:
        recs = discover_layout(root, layout, detect_layout, finders)
    except DatasetFileError as e:
        raise TransFragInputError(str(e)) from None
    recs = [r for r in recs if r.visual or r.tactile]
    return sorted(recs, key=lambda r: r.fragment_id)


# --------------------------------------------------------------------------- splits and imbalance


def _split_counts(n: int, fractions: Sequence[float]) -> tuple[int, int, int]:
    n_val, n_test = (int(round(f * n)) for f in fractions[1:])
    # Every class should reach val and test when it has enough groups; train always keeps one.
    if n >= 3:
        n_val = max(n_val, 1) if fractions[1] > 0 else 0
        n_test = max(n_test, 1) if fractions[2] > 0 else 0
    elif n == 2 and fractions[1] > 0:
        n_val, n_test = 1, 0
    else:
        n_val, n_test = 0, 0
    while n_val + n_test > max(n - 1, 0):
        if n_test >= n_val:
            n_test -= 1
        else:
            n_val -= 1
    return n - n_val - n_test, n_val, n_test


def split_fragments(records: Sequence[MaterialSample], fractions: Sequence[float] = (0.7, 0.15, 0.15),
                    seed: int = 0, group_by: str = "fragment", split_file: str | Path | None = None,
                    ) -> dict[str, list[MaterialSample]]:
    """Fragment-disjoint train/val/test, stratified by material; ``group_by=object`` keeps all fragments of
    one intact object (same scene, same material parameters) in one split, which is stricter."""
    by_id = {r.fragment_id: r for r in records}
    if split_file:
        ids = read_split_file(split_file, by_id, "fragment")
        return {name: [by_id[i] for i in ids[name]] for name in SPLITS}
    check_fractions(fractions)
    if group_by not in ("fragment", "object"):
        raise TransFragInputError(f"data.group_by={group_by!r} must be fragment or object")
    groups: dict[str, list[MaterialSample]] = defaultdict(list)
    for r in records:
        groups[r.fragment_id if group_by == "fragment" else r.object_id].append(r)
    per_class: dict[str, list[str]] = defaultdict(list)
    for key in sorted(groups):
        mats = {r.material for r in groups[key]}
        if len(mats) > 1:
            raise TransFragInputError(f"object {key}: fragments of several materials {sorted(mats)}")
        per_class[mats.pop()].append(key)
    rng = np.random.default_rng(seed)
    out = {name: [] for name in SPLITS}
    for material in MATERIALS:  # fixed class order: the permutation only depends on (ids, seed)
        keys = per_class.get(material, [])
        n_train, n_val, _ = _split_counts(len(keys), fractions)
        for name, part in cut_permuted(keys, rng, {"train": n_train, "val": n_val}, rest="test").items():
            out[name].extend(r for k in part for r in groups[k])
    return {k: sorted(v, key=lambda r: r.fragment_id) for k, v in out.items()}


def limit_tactile(records: Sequence[MaterialSample], keep_fraction: float | None, max_frames: int | None,
                  seed: int) -> list[MaterialSample]:
    """Copies with tactile frames kept for a seeded ``keep_fraction`` of fragments (the paper's imbalance)
    and at most ``max_frames`` frames each; ``None`` keeps everything."""
    rng = np.random.default_rng([seed, 1])
    out = []
    for r in records:
        frames = list(r.tactile)
        if keep_fraction is not None and rng.random() >= float(keep_fraction):
            frames = []
        if max_frames is not None and len(frames) > max_frames:
            frames = [frames[i] for i in sorted(rng.choice(len(frames), int(max_frames), replace=False))]
        out.append(MaterialSample(r.fragment_id, r.object_id, r.material, list(r.visual), frames))
    return out


def summarize(splits: dict[str, list[MaterialSample]]) -> dict[str, Any]:
    """Counts for run metadata: fragments, visual and tactile samples, per material."""
    out: dict[str, Any] = {}
    for name, recs in splits.items():
        out[name] = {
            "fragments": len(recs),
            "fragments_with_tactile": sum(1 for r in recs if r.tactile),
            "visual_samples": sum(len(r.visual) for r in recs),
            "tactile_samples": sum(len(r.tactile) for r in recs),
            "per_material": dict(Counter(r.material for r in recs)),
        }
    return out


# --------------------------------------------------------------------------- loading and augmentation


def load_visual(ref: VisualRef, size: int, margin: float = 0.1, mask_background: bool = False) -> np.ndarray:
    """uint8 (size, size, 3) crop of the fragment."""
    image = read_png(ref.image, color=True)
    if ref.instances is None:
        return resize_square(image, size)
    inst = read_gray_png(ref.instances, np.uint16, "instance map")
    mask = inst == ref.instance_id
    if not mask.any():
        raise TransFragInputError(f"{ref.instances}: instance {ref.instance_id} has no pixels")
    return crop_fragment(image, mask, size, margin, mask_background)


def load_tactile(path: Path, size: int) -> np.ndarray:
    return center_square(read_png(path, color=True), size)


def visual_transform(train: bool, hflip: float = 0.5, rotation_deg: float = 15.0, brightness: float = 0.3,
                     contrast: float = 0.3, saturation: float = 0.2, hue: float = 0.1,
                     translate: Sequence[float] = (0.1, 0.1), scale: Sequence[float] = (0.9, 1.1),
                     shear_deg: float = 5.0, mean: Sequence[float] = IMAGENET_MEAN,
                     std: Sequence[float] = IMAGENET_STD) -> v2.Compose:
    """Paper IV.C visual augmentation: h-flip, +-15 deg rotation, colour jitter, random affine."""
    ops: list[v2.Transform] = []
    if train:
        ops = [v2.RandomHorizontalFlip(hflip), v2.RandomRotation(rotation_deg),
               v2.ColorJitter(brightness=brightness, contrast=contrast, saturation=saturation, hue=hue),
               v2.RandomAffine(degrees=0.0, translate=tuple(translate), scale=tuple(scale), shear=shear_deg)]
    return v2.Compose([*ops, v2.ToDtype(torch.float32, scale=True), v2.Normalize(list(mean), list(std))])


class ReflectRotation:
    """Rotation by a uniform angle in [-degrees, degrees] of a (3, H, W) uint8 tensor, borders reflected.

    ``v2.RandomRotation`` fills the corners with black: on a GelSight frame (a bright, nearly uniform gel) that
    is a large artefact which never occurs at test time, and with ``model.tactile_norm=frame`` it would also
    skew each frame's own mean and scale. Reflection keeps the corners gel-like."""

    def __init__(self, degrees: float) -> None:
        self.degrees = float(degrees)

    def __call__(self, img: torch.Tensor) -> torch.Tensor:
        if self.degrees <= 0:
            return img
        angle = float(torch.empty(()).uniform_(-self.degrees, self.degrees))
        hwc = np.ascontiguousarray(img.permute(1, 2, 0).numpy())
        h, w = hwc.shape[:2]
        m = cv2.getRotationMatrix2D(((w - 1) / 2.0, (h - 1) / 2.0), angle, 1.0)
        out = cv2.warpAffine(hwc, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
        return torch.from_numpy(out.reshape(hwc.shape)).permute(2, 0, 1)


def tactile_transform(train: bool, hflip: float = 0.5, rotation_deg: float = 10.0, brightness: float = 0.2,
                      contrast: float = 0.2, mean: Sequence[float] = TACTILE_MEAN,
                      std: Sequence[float] = TACTILE_STD) -> v2.Compose:
    """Paper IV.C tactile augmentation, deliberately milder: h-flip, +-10 deg (reflected borders, see
    :class:`ReflectRotation`), brightness/contrast only."""
    ops: list[v2.Transform] = []
    if train:
        ops = [v2.RandomHorizontalFlip(hflip), ReflectRotation(rotation_deg),
               v2.ColorJitter(brightness=brightness, contrast=contrast)]
    return v2.Compose([*ops, v2.ToDtype(torch.float32, scale=True), v2.Normalize(list(mean), list(std))])


def _chw(img: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(img)).permute(2, 0, 1)


class MaterialPairDataset(Dataset):
    """Items by variant: ``visual``/``fused`` one per visual crop (fused adds one of the fragment's frames,
    or a zero frame with has_tactile=0); ``tactile`` one per tactile frame."""

    def __init__(self, records: Sequence[MaterialSample], variant: str, train: bool, visual_size: int = 224,
                 tactile_size: int = 128, crop_margin: float = 0.1, mask_background: bool = False,
                 tactile_dropout: float = 0.0, augment: dict[str, Any] | None = None,
                 cache_visual: int = 4096) -> None:
        self.records, self.variant, self.train = list(records), variant, train
        self.visual_size, self.tactile_size = int(visual_size), int(tactile_size)
        self.crop_margin, self.mask_background = float(crop_margin), bool(mask_background)
        self.tactile_dropout = float(tactile_dropout) if train else 0.0
        aug = dict(augment or {})
        self.vtf = visual_transform(train, **dict(aug.get("visual") or {}))
        self.ttf = tactile_transform(train, **dict(aug.get("tactile") or {}))
        if variant == "tactile":
            self.items = [(ri, -1, ti) for ri, r in enumerate(self.records) for ti in range(len(r.tactile))]
        elif variant in ("visual", "fused"):
            self.items = [(ri, vi, -1) for ri, r in enumerate(self.records) for vi in range(len(r.visual))]
        else:
            raise TransFragInputError(f"data.variant={variant!r} must be fused, visual or tactile")
        # Cropping decodes a full image plus its 16-bit instance map, and a frame a 320x240 PNG; the resized
        # results are small (150 kB / 50 kB), so keep them (augmentation runs after the cache).
        self._cache: dict[tuple[int, int], np.ndarray] = {}
        self._tcache: dict[Path, np.ndarray] = {}
        self._cache_max = int(cache_visual)

    def __len__(self) -> int:
        return len(self.items)

    def _visual(self, ri: int, vi: int) -> np.ndarray:
        crop = self._cache.get((ri, vi))
        if crop is None:
            crop = load_visual(self.records[ri].visual[vi], self.visual_size, self.crop_margin, self.mask_background)
            if len(self._cache) < self._cache_max:
                self._cache[(ri, vi)] = crop
        return crop

    def _tactile(self, path: Path) -> np.ndarray:
        frame = self._tcache.get(path)
        if frame is None:
            frame = load_tactile(path, self.tactile_size)
            if len(self._tcache) < self._cache_max:
                self._tcache[path] = frame
        return frame

    def _pick_frame(self, rec: MaterialSample, vi: int) -> Path | None:
        if self.variant != "fused" or not rec.tactile:
            return None
        if self.train:
            if self.tactile_dropout > 0 and float(torch.rand(())) < self.tactile_dropout:
                return None  # train the missing-tactile path even where frames exist
            return rec.tactile[int(torch.randint(len(rec.tactile), ()))]
        return rec.tactile[vi % len(rec.tactile)]  # deterministic evaluation

    def __getitem__(self, i: int) -> dict[str, Any]:
        ri, vi, ti = self.items[i]
        rec = self.records[ri]
        size = self.visual_size
        visual = self.vtf(_chw(self._visual(ri, vi))) if vi >= 0 else torch.zeros(3, size, size)
        frame = rec.tactile[ti] if ti >= 0 else self._pick_frame(rec, vi)
        if frame is not None:
            tactile, has = self.ttf(_chw(self._tactile(frame))), 1.0
        else:
            tactile, has = torch.zeros(3, self.tactile_size, self.tactile_size), 0.0
        return {"visual": visual, "tactile": tactile, "has_tactile": torch.tensor(has), "label": rec.label,
                "record": ri, "index": i}


class MaterialDataModule(L.LightningDataModule):
    def __init__(
        self,
        root: str,
        layout: str = "auto",
        tactile_root: str | None = None,
        variant: str = "fused",
        visual_size: int = 224,
        tactile_size: int = 128,
        crop_margin: float = 0.1,
        mask_background: bool = False,
        min_pixels: int = 64,
        batch_size: int = 16,
        num_workers: int = 2,
        split: Sequence[float] = (0.7, 0.15, 0.15),
        split_seed: int = 0,
        split_file: str | None = None,
        group_by: str = "fragment",
        tactile_keep_fraction: float | None = None,
        max_tactile_frames: int | None = None,
        tactile_dropout: float = 0.0,
        augment: dict[str, Any] | None = None,
        cache_visual: int = 4096,
        pin_memory: bool = False,
    ) -> None:
        super().__init__()
        self.root, self.layout, self.tactile_root, self.variant = root, layout, tactile_root, variant
        self.visual_size, self.tactile_size = int(visual_size), int(tactile_size)
        self.crop_margin, self.mask_background, self.min_pixels = crop_margin, mask_background, int(min_pixels)
        self.batch_size, self.num_workers, self.pin_memory = int(batch_size), int(num_workers), pin_memory
        self.split, self.split_seed, self.split_file = tuple(split), int(split_seed), split_file
        self.group_by = group_by
        self.tactile_keep_fraction, self.max_tactile_frames = tactile_keep_fraction, max_tactile_frames
        self.tactile_dropout, self.augment = float(tactile_dropout), dict(augment or {})
        self.cache_visual = cache_visual
        self.visual_mean, self.visual_std = tuple(IMAGENET_MEAN), tuple(IMAGENET_STD)
        self.tactile_mean, self.tactile_std = tuple(TACTILE_MEAN), tuple(TACTILE_STD)
        for key in ("visual", "tactile"):  # a mean/std override in the augment block must reach the export
            node = self.augment.get(key) or {}
            if "mean" in node:
                setattr(self, f"{key}_mean", tuple(node["mean"]))
            if "std" in node:
                setattr(self, f"{key}_std", tuple(node["std"]))
        self.splits: dict[str, list[MaterialSample]] = {}
        self.datasets: dict[str, MaterialPairDataset] = {}

    def setup(self, stage: str | None = None) -> None:
        if self.splits:
            return
        records = discover_pairs(self.root, self.layout, self.tactile_root, self.min_pixels)
        # Split before thinning tactile so the fragments of each split do not depend on the imbalance knob.
        splits = split_fragments(records, self.split, self.split_seed, self.group_by, self.split_file)
        self.splits = {k: limit_tactile(v, self.tactile_keep_fraction, self.max_tactile_frames, self.split_seed)
                       for k, v in splits.items()}
        for name in SPLITS:
            self.datasets[name] = MaterialPairDataset(
                self.splits[name], self.variant, name == "train", self.visual_size, self.tactile_size,
                self.crop_margin, self.mask_background, self.tactile_dropout, self.augment, self.cache_visual)
        what = "tactile frames" if self.variant == "tactile" else "visual crops"
        for name in ("train", "val"):
            if len(self.datasets[name]) == 0:
                raise TransFragInputError(f"data.root={self.root}: the {name} split has no {what} for variant "
                                          f"{self.variant!r} ({len(records)} fragments found)")

    def summary(self) -> dict[str, Any]:
        return summarize(self.splits)

    def _loader(self, name: str) -> DataLoader:
        ds = self.datasets[name]
        train = name == "train"
        return DataLoader(ds, batch_size=self.batch_size, shuffle=train, drop_last=train and len(ds) > self.batch_size,
                          num_workers=self.num_workers, pin_memory=self.pin_memory,
                          persistent_workers=self.num_workers > 0)

    def train_dataloader(self) -> DataLoader:
        return self._loader("train")

    def val_dataloader(self) -> DataLoader:
        return self._loader("val")

    def test_dataloader(self) -> DataLoader:
        return self._loader("test")
