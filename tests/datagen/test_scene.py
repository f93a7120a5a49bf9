"""Scene sampling without Blender: determinism, stable non-overlapping placement, camera framing, assets."""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from datagen.assets import AssetError, load_assets
from datagen.scene import sample_scene


def _spec(cfg: dict, index: int, seed: int):
    lib = load_assets(cfg["assets_manifest"])
    return sample_scene(cfg, index, lib, np.random.default_rng(seed))


def _fingerprint(spec) -> str:
    meshes = [hashlib.sha256(f.mesh.vertices.tobytes()).hexdigest() for f in spec.fragments]
    frags = [f.meta() for f in spec.fragments]
    return json.dumps([meshes, frags, spec.meta(), spec.camera], sort_keys=True, default=str)


def test_same_seed_same_scene(make_cfg):
    cfg = make_cfg("fragments.per_image=[2,4]")
    assert _fingerprint(_spec(cfg, 3, 11)) == _fingerprint(_spec(cfg, 3, 11))
    assert _fingerprint(_spec(cfg, 3, 11)) != _fingerprint(_spec(cfg, 3, 12))


@pytest.mark.parametrize("seed", range(4))
def test_fragments_rest_on_the_plane_without_overlap_and_are_in_view(make_cfg, seed):
    cfg = make_cfg("fragments.per_image=[3,5]", "objects.per_scene=[2,2]")
    spec = _spec(cfg, seed, seed)
    assert 1 <= len(spec.fragments) <= 5
    assert [f.instance_id for f in spec.fragments] == list(range(1, len(spec.fragments) + 1))
    k = np.asarray(spec.camera["K"])
    w2c = np.asarray(spec.camera["world_to_cam"])
    footprints = []
    for frag in spec.fragments:
        world = trimesh.transform_points(frag.mesh.vertices, frag.pose_world)
        # resting on z = 0, a hair above it, never below
        assert world[:, 2].min() == pytest.approx(1e-4, abs=1e-6)
        # rigid pose
        r = frag.pose_world[:3, :3]
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-9) and np.linalg.det(r) == pytest.approx(1.0)
        cam = trimesh.transform_points(world, w2c)
        assert cam[:, 2].min() > 0, "fragment behind the camera"
        uv = (k @ (cam / cam[:, 2:3]).T).T[:, :2]
        assert uv[:, 0].min() >= 0 and uv[:, 0].max() <= spec.width
        assert uv[:, 1].min() >= 0 and uv[:, 1].max() <= spec.height
        footprints.append(world[:, :2])
    # convex footprints of different fragments do not intersect (separating-axis test on hulls)
    from scipy.spatial import ConvexHull

    hulls = [fp[ConvexHull(fp).vertices] for fp in footprints]
    for i in range(len(hulls)):
        for j in range(i + 1, len(hulls)):
            assert _separated(hulls[i], hulls[j]), f"fragments {i + 1} and {j + 1} overlap"


def _separated(a: np.ndarray, b: np.ndarray) -> bool:
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for nx, ny in np.stack([-edges[:, 1], edges[:, 0]], axis=1):
            pa, pb = a @ (nx, ny), b @ (nx, ny)
            if pa.max() < pb.min() or pb.max() < pa.min():
                return True
    return False


def test_scene_meta_is_json_ready(make_cfg):
    spec = _spec(make_cfg(), 0, 0)
    json.dumps(spec.meta())
    json.dumps([f.meta() for f in spec.fragments])
    materials = {f.material["class"] for f in spec.fragments}
    assert materials <= {"glass", "acrylic", "colored_crystal", "colorless_crystal", "plastic"}


def test_assets_manifest_errors_name_the_file(tmp_path: Path):
    tex = tmp_path / "oak.png"
    tex.write_bytes(b"not really a png")
    good = hashlib.sha256(tex.read_bytes()).hexdigest()
    manifest = tmp_path / "assets.yaml"
    manifest.write_text(f"user:\n  textures:\n    - {{path: oak.png, sha256: {good}}}\n")
    assert load_assets(manifest).textures[0].path == tex.resolve()
    manifest.write_text(f"user:\n  textures:\n    - {{path: oak.png, sha256: {'0' * 64}}}\n")
    with pytest.raises(AssetError, match="oak.png has sha256"):
        load_assets(manifest)
    manifest.write_text(f"user:\n  environments:\n    - {{path: sky.exr, sha256: {good}}}\n")
    with pytest.raises(AssetError, match="sky.exr not found"):
        load_assets(manifest)
    with pytest.raises(AssetError, match="asset manifest not found"):
        load_assets(tmp_path / "nope.yaml")


def test_background_and_environment_id_ranges_hold_out_catalogue_entries(make_cfg):
    cfg = make_cfg("background.ids=[140,159]", "environment.ids=[100,119]", "fragments.per_image=[1,1]")
    for seed in range(6):
        spec = _spec(cfg, seed, seed)
        assert 140 <= spec.background["id"] <= 159
        assert 100 <= spec.environment["id"] <= 119


def test_id_range_outside_catalogue_is_an_error(make_cfg):
    from datagen.config import validate_config
    from datagen.ranges import ConfigError

    with pytest.raises(ConfigError, match="background.ids: max 200 is above the allowed 159"):
        validate_config(make_cfg("background.ids=[0,200]"))


def test_require_complete_draws_again_until_every_piece_is_on_the_table(make_cfg) -> None:
    """The demo's complete reassembly: a piece under min_dimension, without a free spot or beyond the
    per-image cap leaves its mates unplaceable, so the scene is drawn again with the next sub-seed."""
    from datagen.pipeline import _sample_with_retries
    from datagen.scene import IncompleteScene

    base = ("objects.per_scene=[1,1]", "objects.kinds={dish:0.0,pane:1.0}", "fracture.seed_count=[4,6]",
            "fracture.mode_weights={complete:1.0,partial:0.0}", "fragments.per_image=[1,6]",
            "placement.area=[0.26,0.2]")
    loose, strict = make_cfg(*base), make_cfg(*base, "fragments.require_complete=true")
    lib = load_assets(loose["assets_manifest"])
    # Negative control: without the flag some of these scenes keep only part of their object.
    incomplete = [s for s in range(6)
                  if sample_scene(loose, 0, lib, np.random.default_rng(s)).meta()["dropped"]]
    assert incomplete
    with pytest.raises(IncompleteScene, match="pieces"):
        sample_scene(strict, 0, lib, np.random.default_rng(incomplete[0]))
    spec, _, attempt = _sample_with_retries({**strict, "seed": incomplete[0]}, 0, lib)
    obj = spec.meta()["objects"][0]
    assert spec.meta()["dropped"] == [] and len(spec.fragments) == obj["pieces"] and attempt >= 0
