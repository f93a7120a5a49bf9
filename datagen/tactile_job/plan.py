"""Which fragments get frames and where the sensor presses each: seeds, source discovery, contact plans.

A fragment's plan depends only on (seed, fragment id) and a frame's sensor draw only on
(seed, fragment id, contact index), both through ``np.random.SeedSequence``.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from datagen.tactile_io import detect_fracture_faces
from datagen.tactile_job.settings import TactileSettings
from datagen.tactile_sim import Contact, fracture_patches, sample_edge_contacts
from datagen.writers.layout import DatasetFileError
from datagen.writers.meta import MetaError, check_fragment_id
from datagen.writers.readers import read_json
from datagen.writers.sample import list_complete_stems

_PLAN_STREAM, _FRAME_STREAM = 0, 1  # SeedSequence sub-streams: contact plan vs per-frame sensor draw


def _fragment_key(fragment_id: str) -> int:
    # Python's hash() is salted per process; a digest keeps seeds stable across runs and machines.
    return int.from_bytes(hashlib.sha256(fragment_id.encode("utf-8")).digest()[:8], "little")


def _seed_int(seq: np.random.SeedSequence) -> int:
    return int(seq.generate_state(1, dtype=np.uint64)[0] & np.uint64(2**63 - 1))


def plan_seed(global_seed: int, fragment_id: str) -> int:
    """Seed of a fragment's contact plan."""
    return _seed_int(np.random.SeedSequence([int(global_seed), _fragment_key(fragment_id), _PLAN_STREAM]))


def frame_seed(global_seed: int, fragment_id: str, contact_index: int) -> int:
    """Seed of one frame's sensor draw, gel and noise: global seed + fragment id + contact index only."""
    return _seed_int(np.random.SeedSequence(
        [int(global_seed), _fragment_key(fragment_id), _FRAME_STREAM, int(contact_index)]))


@dataclass
class FragmentJob:
    """One fragment of the visual dataset and the labels it carries over to its frames."""

    fragment_id: str
    mesh_path: Path
    labels: dict  # material, object_id, object_kind, shape_class, image_stem, mesh_file, ...
    to_parent: list | None = None


@dataclass
class ContactPlan:
    contacts: list[Contact]
    patch_of_contact: list[int]
    face_of_contact: list[int]
    fractured: np.ndarray  # per-face labels used
    label_source: str  # "ply" or "geometric"
    num_patches: int


def discover_fragments(dataset_dir: Path) -> list[FragmentJob]:
    """Every fragment of every complete image, sorted by fragment id (the processing order)."""
    jobs: dict[str, FragmentJob] = {}
    base = dataset_dir.resolve()
    for stem in list_complete_stems(dataset_dir):
        meta_path = dataset_dir / "meta" / f"{stem}.json"
        meta = read_json(meta_path)
        frags = meta.get("fragments", []) if isinstance(meta, dict) else None
        if not isinstance(frags, list) or not all(isinstance(f, dict) for f in frags):
            raise DatasetFileError(f"{meta_path}: expected an object whose 'fragments' is a list of objects")
        for i, frag in enumerate(frags):
            try:  # fragment ids become frame file names: an id like "../x" must never reach a writer
                fid = check_fragment_id(frag.get("fragment_id"), f"{meta_path}: fragments[{i}].fragment_id")
            except MetaError as exc:
                raise DatasetFileError(str(exc)) from None
            mesh_file = str(frag.get("mesh_file", f"meshes/{fid}.ply"))
            path = dataset_dir / mesh_file
            if base not in path.resolve().parents:
                raise DatasetFileError(f"{meta_path}: mesh_file {mesh_file!r} of fragment {fid} lies outside "
                                       f"{dataset_dir}")
            if not path.is_file():
                raise DatasetFileError(f"mesh file missing: {path} (fragment {fid} of meta/{stem}.json)")
            labels = {k: frag.get(k) for k in ("material", "object_id", "object_kind", "shape_class",
                                               "fracture_mode", "is_body", "fractured_face_fraction")}
            labels.update(image_stem=stem, mesh_file=mesh_file)
            jobs.setdefault(fid, FragmentJob(fid, path, labels, frag.get("to_parent")))
    return [jobs[k] for k in sorted(jobs)]


def _faces_of_points(mesh: trimesh.Trimesh, points: np.ndarray) -> list[int]:
    """Index of the triangle each point lies on (smallest plane distance among containing triangles)."""
    tri = mesh.triangles
    out = []
    for p in np.atleast_2d(points):
        bary = trimesh.triangles.points_to_barycentric(tri, np.broadcast_to(p, (len(tri), 3)))
        inside = (bary >= -1e-6).all(axis=1)
        dist = np.abs(np.einsum("ij,ij->i", p - tri[:, 0], mesh.face_normals))
        dist[~inside] = np.inf
        out.append(int(np.argmin(dist)))
    return out


def plan_contacts(mesh: trimesh.Trimesh, labels: np.ndarray | None, settings: TactileSettings,
                  fragment_id: str) -> ContactPlan:
    """The seeded contacts of one fragment (deterministic in (seed, fragment id, mesh, settings))."""
    source = "ply"
    if labels is None:
        if not settings.fallback_detection:
            raise DatasetFileError(f"fragment {fragment_id}: mesh has no per-face 'fractured' labels "
                                   "(fallback_detection=false)")
        labels, source = detect_fracture_faces(mesh), "geometric"
    rng = np.random.default_rng(plan_seed(settings.seed, fragment_id))
    if not labels.any():
        return ContactPlan([], [], [], labels, source, 0)
    patches = fracture_patches(mesh, labels)
    contacts = sample_edge_contacts(mesh, rng, labels, per_edge=settings.contacts_per_edge,
                                    depth_range_mm=settings.depth_range_mm, tilt_deg=settings.tilt_deg,
                                    rotation_jitter_deg=settings.rotation_jitter_deg)
    cap = settings.max_frames_per_fragment
    if cap is not None and len(contacts) > cap:
        # A seeded subset, kept in sampling order, so every edge is equally likely to be represented.
        keep = np.sort(rng.choice(len(contacts), size=cap, replace=False))
        contacts = [contacts[i] for i in keep]
    patch_id = np.full(len(mesh.faces), -1)
    for k, patch in enumerate(patches):
        patch_id[patch] = k
    faces = _faces_of_points(mesh, np.array([c.point for c in contacts])) if contacts else []
    return ContactPlan(contacts, [int(patch_id[f]) for f in faces], faces, labels, source, len(patches))
