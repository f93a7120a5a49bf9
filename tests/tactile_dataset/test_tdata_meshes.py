"""Fracture labels travel in the fragment PLYs written by the pipeline; old PLYs fall back to geometry."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from datagen.pipeline import _write_meshes
from datagen.tactile_io import detect_fracture_faces, load_fragment_mesh
from tests.tactile_dataset.conftest import slab, write_ply


def test_pipeline_writes_labels_that_read_back(tmp_path: Path) -> None:
    mesh = trimesh.creation.icosphere(subdivisions=2)
    labels = np.random.default_rng(0).random(len(mesh.faces)) < 0.4
    frag = SimpleNamespace(fragment_id="000003_o0_f01", mesh=mesh, fractured_faces=labels)
    _write_meshes(tmp_path, SimpleNamespace(fragments=[frag]))
    assert "fractured" not in mesh.face_attributes  # the scene's mesh is not mutated
    back, got = load_fragment_mesh(tmp_path / "meshes" / "000003_o0_f01.ply")
    assert got is not None and np.array_equal(got, labels)
    assert np.array_equal(back.faces, mesh.faces)
    assert np.allclose(back.vertices, mesh.vertices, atol=1e-6)


def test_unlabelled_ply_and_geometric_fallback(tmp_path: Path) -> None:
    mesh, labels = slab((0.03, 0.02, 0.003))
    write_ply(tmp_path / "old.ply", mesh, None)
    back, got = load_fragment_mesh(tmp_path / "old.ply")
    assert got is None
    assert np.array_equal(detect_fracture_faces(back), labels)


def test_unreadable_mesh(tmp_path: Path) -> None:
    (tmp_path / "bad.ply").write_bytes(b"ply\nformat nonsense\n")
    with pytest.raises(ValueError, match="cannot read mesh .*bad.ply"):
        load_fragment_mesh(tmp_path / "bad.ply")
