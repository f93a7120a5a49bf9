"""On-disk layout of a simulated tactile dataset, its reader, and fragment meshes with fracture labels.

Layout (under the tactile root, by default ``<visual dataset>/tactile``; see docs/dataset_format.md)::

    frames/<frame_id>.png      RGB frame during the press, uint8 (240, 320, 3)
    background/<frame_id>.png  RGB no-contact reference frame of the same sensor draw
    height/<frame_id>.npy      float32 (240, 320) gel height, mm, positive into the gel
    gradient/<frame_id>.npy    float32 (240, 320, 2) (dH/dx, dH/dy), mm/mm
    contact/<frame_id>.png     uint8 (240, 320) contact mask, 0 / 255
    meta/<frame_id>.json       per-frame meta, written LAST: its presence marks the frame complete

``frame_id`` is ``<fragment_id>_c<NNN>`` (contact index within the fragment). Nothing here needs Blender.
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from datagen.writers.layout import DatasetFileError, is_temp_name
from datagen.writers.readers import read_gray_png, read_json, read_npy, read_png

FRAMES_DIR = "frames"
BACKGROUND_DIR = "background"
HEIGHT_DIR = "height"
GRADIENT_DIR = "gradient"
CONTACT_DIR = "contact"
META_DIR = "meta"
DATASET_JSON = "dataset.json"
PREVIEW_PNG = "preview.png"
DEFAULT_SUBDIR = "tactile"
FRACTURED_PROPERTY = "fractured"  # per-face uchar property of the fragment PLYs (1 = fracture face)

_FRAME_ID_RE = re.compile(r"^[A-Za-z0-9_.-]+_c[0-9]{3,}$")


@dataclass(frozen=True)
class FramePaths:
    rgb: Path
    background: Path
    height: Path
    gradient: Path
    contact: Path
    meta: Path

    def data_files(self) -> tuple[Path, ...]:
        """Everything that must be on disk before the meta may be written."""
        return (self.rgb, self.background, self.height, self.gradient, self.contact)


def format_frame_id(fragment_id: str, contact_index: int) -> str:
    return f"{fragment_id}_c{int(contact_index):03d}"


def check_frame_id(frame_id: str) -> str:
    # Frame ids become file names; refusing path separators keeps a bad id from escaping the root.
    if not isinstance(frame_id, str) or not _FRAME_ID_RE.match(frame_id):
        raise ValueError(f"frame_id must look like '<fragment_id>_c007', got {frame_id!r}")
    return frame_id


def frame_paths(root: str | Path, frame_id: str) -> FramePaths:
    root = Path(root)
    check_frame_id(frame_id)
    return FramePaths(
        rgb=root / FRAMES_DIR / f"{frame_id}.png",
        background=root / BACKGROUND_DIR / f"{frame_id}.png",
        height=root / HEIGHT_DIR / f"{frame_id}.npy",
        gradient=root / GRADIENT_DIR / f"{frame_id}.npy",
        contact=root / CONTACT_DIR / f"{frame_id}.png",
        meta=root / META_DIR / f"{frame_id}.json",
    )


def resolve_tactile_root(root: str | Path) -> Path:
    """Accept the tactile root itself or a visual dataset root holding ``tactile/``."""
    root = Path(root)
    # A visual root has meta/ too, so tell them apart by frames/, which only a tactile root has.
    if not (root / FRAMES_DIR).is_dir() and (root / DEFAULT_SUBDIR / DATASET_JSON).is_file():
        return root / DEFAULT_SUBDIR
    return root


def is_frame_complete(root: str | Path, frame_id: str) -> bool:
    return frame_paths(root, frame_id).meta.is_file()


def list_tactile_frames(root: str | Path) -> list[str]:
    """Sorted ids of the complete frames (those whose meta JSON exists)."""
    meta_dir = resolve_tactile_root(root) / META_DIR
    if not meta_dir.is_dir():
        raise DatasetFileError(f"not a tactile dataset (no {META_DIR}/ directory): {root}")
    ids = [p.stem for p in meta_dir.glob("*.json") if not is_temp_name(p.name)]
    return sorted(i for i in ids if _FRAME_ID_RE.match(i))


def read_tactile_frame(
    root: str | Path, frame_id: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
    """(rgb uint8 HxWx3, background uint8 HxWx3, contact bool HxW, height float32 HxW mm,
    gradient float32 HxWx2, meta). Raises DatasetFileError naming the file on any problem."""
    root = resolve_tactile_root(root)
    paths = frame_paths(root, frame_id)
    if not paths.meta.is_file():
        raise DatasetFileError(f"tactile frame {frame_id} is incomplete or missing (no {paths.meta})")
    meta = read_json(paths.meta)
    rgb = read_png(paths.rgb, color=True)
    background = read_png(paths.background, color=True)
    contact = read_gray_png(paths.contact, np.uint8, "contact mask") > 0
    height = read_npy(paths.height)
    gradient = read_npy(paths.gradient)
    hw = rgb.shape[:2]
    for name, arr, shape in (
        ("background", background, (*hw, 3)),
        ("contact", contact, hw),
        ("height", height, hw),
        ("gradient", gradient, (*hw, 2)),
    ):
        if arr.shape != shape:
            raise DatasetFileError(f"tactile frame {frame_id}: {name} has shape {arr.shape}, expected {shape}")
    return rgb, background, contact, height, gradient, meta


# --------------------------------------------------------------------------- fragment meshes


def load_fragment_mesh(path: str | Path) -> tuple[trimesh.Trimesh, np.ndarray | None]:
    """The fragment mesh (metres, its local frame) and its per-face fracture labels, None if absent.

    ``process=False`` keeps the face order of the file, which the labels are aligned with.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetFileError(f"mesh file missing: {path}")
    try:
        mesh = trimesh.load(io.BytesIO(path.read_bytes()), file_type="ply", process=False, force="mesh")
    except Exception as exc:  # trimesh raises assorted types for corrupt files
        raise DatasetFileError(f"cannot read mesh {path}: {exc}") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise DatasetFileError(f"mesh {path}: no triangles")
    labels = None
    # trimesh keeps unknown PLY properties in the raw element table, not in face_attributes.
    face = (mesh.metadata.get("_ply_raw") or {}).get("face")
    data = face.get("data") if isinstance(face, dict) else None
    names = getattr(getattr(data, "dtype", None), "names", None) or ()
    if FRACTURED_PROPERTY in names:
        raw = np.asarray(data[FRACTURED_PROPERTY]).reshape(-1)
        if raw.shape == (len(mesh.faces),):
            labels = raw.astype(bool)
    return mesh, labels


def detect_fracture_faces(
    mesh: trimesh.Trimesh, ratio: float = 2.0, skin_quantile: float = 0.3
) -> np.ndarray:
    """Guess fracture faces of a thin-walled fragment without labels (older datasets).

    Why this works: glassware is a thin shell. A ray cast inwards from the original skin crosses only
    the wall (thickness t), but a fracture face cuts *across* the wall, so its inward ray runs along
    the wall, much farther than t. The skin thickness is the area-weighted ``skin_quantile`` of the
    per-face inward distances; faces whose distance exceeds ``ratio`` times it count as fractured.
    Approximate: on thick parts (wine-glass stems, dish feet) it mislabels faces (area accuracy
    ~0.75-0.97 on generated fragments); the metadata says when it was used.
    """
    normals = mesh.face_normals
    start = mesh.triangles_center - normals * 1e-5
    locs, ray_idx, _ = mesh.ray.intersects_location(start, -normals, multiple_hits=True)
    dist = np.einsum("ij,ij->i", locs - start[ray_idx], -normals[ray_idx])
    ok = dist > 2e-5  # ignore grazing hits on the neighbours of the start face
    inward = np.full(len(mesh.faces), np.inf)
    np.minimum.at(inward, ray_idx[ok], dist[ok])
    areas = mesh.area_faces
    order = np.argsort(inward)
    cum = np.cumsum(areas[order]) / max(areas.sum(), 1e-30)
    skin = inward[order][min(int(np.searchsorted(cum, skin_quantile)), len(order) - 1)]
    if not np.isfinite(skin):
        return np.zeros(len(mesh.faces), dtype=bool)
    return inward > ratio * skin
