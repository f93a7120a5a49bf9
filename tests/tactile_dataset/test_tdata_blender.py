"""End to end on a real (tiny) `make dataset` output: the pipeline's PLYs carry the fracture labels."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from datagen.tactile_dataset import run
from datagen.tactile_io import list_tactile_frames, load_fragment_mesh, read_tactile_frame
from datagen.writers.manifest import check_manifest
from tests.tactile_dataset.conftest import REPO, make_cfg


@pytest.mark.blender
@pytest.mark.slow
def test_tactile_frames_of_a_rendered_dataset(tmp_path: Path) -> None:
    visual = tmp_path / "vis"
    subprocess.run(
        [sys.executable, "-m", "datagen.generate", "num_images=1", "resolution=[64,48]", "render.samples=2",
         "render.denoiser=NONE", "render.adaptive_threshold=0", "objects.per_scene=[1,1]",
         "fragments.per_image=[1,2]", f"output_dir={visual}", "prefetch=0"],
        cwd=REPO, check=True, capture_output=True, timeout=300,
    )
    summary = run(make_cfg(visual, max_frames_per_fragment=3))
    assert summary["label_sources"] == {"ply": summary["fragments"]}
    ids = list_tactile_frames(visual / "tactile")
    assert ids and check_manifest(visual / "tactile") == []
    for fid in ids:
        meta = read_tactile_frame(visual / "tactile", fid)[-1]
        _, labels = load_fragment_mesh(visual / meta["mesh_file"])
        assert labels is not None and labels[meta["contact"]["face"]]
