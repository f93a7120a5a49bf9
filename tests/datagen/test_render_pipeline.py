"""End-to-end dataset job with real Cycles renders at tiny size: masks, poses, determinism, resume, shards."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from datagen.ranges import image_seed
from datagen.writers.coco import build_coco, decode_rle
from datagen.writers.sample import list_complete_stems, read_sample
from datagen.writers.verify import verify_dataset

pytestmark = pytest.mark.blender
ROOT = Path(__file__).resolve().parents[2]
TINY_ARGS = ["resolution=[64,48]", "render.samples=2", "render.denoiser=NONE", "render.adaptive_threshold=0",
             "objects.per_scene=[1,1]", "fragments.per_image=[1,3]", "fracture.seed_count=[4,6]"]


def _generate(out: Path, *overrides: str, check: bool = True, **kw) -> subprocess.CompletedProcess:
    flags = [o for o in overrides if o.startswith("--")]  # Hydra wants flags before overrides
    rest = [o for o in overrides if not o.startswith("--")]
    cmd = [sys.executable, "-m", "datagen.generate", *flags, *TINY_ARGS, f"output_dir={out}", *rest]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=check, timeout=600, **kw)


LEAK_REPORT = "Not freed memory blocks"  # Blender's exit-time leak checker


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    out = tmp_path_factory.mktemp("reference") / "ds"
    return out, _generate(out, "num_images=4", "prefetch=0")


@pytest.fixture(scope="module")
def reference(reference_run) -> Path:
    return reference_run[0]


def test_a_successful_job_exits_without_blender_leak_report(reference_run):
    """A clean run must not end with Blender's "Error: Not freed memory blocks" (reads as a failure)."""
    _, result = reference_run
    assert LEAK_REPORT not in result.stdout + result.stderr


def _stack(root: Path) -> dict[str, np.ndarray]:
    return {s: read_sample(root, s).instances for s in list_complete_stems(root)}


def test_dataset_is_valid_and_masks_match_the_id_pass(reference: Path):
    assert verify_dataset(reference) == []
    assert list_complete_stems(reference) == ["000000", "000001", "000002", "000003"]
    coco = build_coco(reference)
    assert {c["name"] for c in coco["categories"]} == {"glass", "acrylic", "colored_crystal",
                                                      "colorless_crystal", "plastic"}
    for ann in coco["annotations"]:
        sample = read_sample(reference, f"{ann['image_id']:06d}")
        iid = ann["attributes"]["instance_id"]
        assert np.array_equal(decode_rle(ann["segmentation"]).astype(bool), sample.instances == iid)
    assert (reference / "preview.png").stat().st_size > 0


def test_instances_sit_where_the_poses_and_camera_say(reference: Path):
    """Project each fragment's mesh with the stored pose and camera: its instance pixels fall inside."""
    checked = 0
    for stem in list_complete_stems(reference):
        sample = read_sample(reference, stem)
        cam = sample.meta["camera"]
        k, w2c = np.asarray(cam["K"]), np.asarray(cam["world_to_cam"])
        for frag in sample.meta["fragments"]:
            ys, xs = np.nonzero(sample.instances == frag["instance_id"])
            if len(xs) < 5:
                continue
            mesh = trimesh.load(reference / frag["mesh_file"], force="mesh")
            pts = trimesh.transform_points(mesh.vertices, np.asarray(w2c) @ np.asarray(frag["pose_world"]))
            uv = (k @ (pts / pts[:, 2:3]).T).T[:, :2]
            assert xs.min() >= uv[:, 0].min() - 1.5 and xs.max() + 1 <= uv[:, 0].max() + 1.5
            assert ys.min() >= uv[:, 1].min() - 1.5 and ys.max() + 1 <= uv[:, 1].max() + 1.5
            # depth of the first surface hit lies within the fragment's camera-space depth range
            d = sample.depth[ys, xs]
            assert np.all(d >= pts[:, 2].min() - 1e-3) and np.all(d <= pts[:, 2].max() + 1e-3)
            checked += 1
    assert checked >= 3


@pytest.mark.slow
def test_same_seed_same_masks_with_prefetch_and_in_shards(reference: Path, tmp_path: Path):
    again = tmp_path / "again"
    _generate(again, "num_images=4", "prefetch=1")
    ref, new = _stack(reference), _stack(again)
    assert ref.keys() == new.keys()
    assert all(np.array_equal(ref[s], new[s]) for s in ref)
    def strip(root: Path) -> list:
        return [(a["image_id"], a["segmentation"]["counts"], a["attributes"]) for a in build_coco(root)["annotations"]]

    assert strip(reference) == strip(again)

    sharded = tmp_path / "sharded"
    # the default prefetch, as users run it: the prefetch worker starts inside each loky worker
    run = _generate(sharded, "--multirun", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "num_images=4",
                    "shard.count=2", "shard.index=0,1", "render.threads=1")
    assert LEAK_REPORT not in run.stdout + run.stderr
    subprocess.run([sys.executable, "-m", "datagen.cli", "merge", str(sharded)], cwd=ROOT, check=True,
                   capture_output=True, timeout=300)
    assert verify_dataset(sharded) == []
    merged = _stack(sharded)
    assert merged.keys() == ref.keys()
    assert all(np.array_equal(ref[s], merged[s]) for s in ref)


@pytest.mark.slow
def test_submitit_local_launcher_shards_like_slurm(reference: Path, tmp_path: Path):
    """The Slurm path short of a cluster: submitit's local executor runs each shard as its own job."""
    out = tmp_path / "submitit"
    run = _generate(out, "--multirun", "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10",
                    "num_images=4", "shard.count=2", "shard.index=0,1", "render.threads=1")
    logs = sorted((out / "shards" / "_hydra" / ".submitit").glob("*/*_log.err"))
    assert len(logs) == 2, logs  # two submitit jobs, one per shard
    assert LEAK_REPORT not in run.stdout + run.stderr + "".join(p.read_text() for p in logs)
    subprocess.run([sys.executable, "-m", "datagen.cli", "merge", str(out)], cwd=ROOT, check=True,
                   capture_output=True, timeout=300)
    assert verify_dataset(out) == []
    ref, merged = _stack(reference), _stack(out)
    assert merged.keys() == ref.keys()
    assert all(np.array_equal(ref[s], merged[s]) for s in ref)


@pytest.mark.slow
def test_kill_and_rerun_completes_without_rerendering(reference: Path, tmp_path: Path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "datagen.generate", *TINY_ARGS, f"output_dir={out}", "num_images=4", "prefetch=0"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.time() + 300
    while not (out / "meta" / "000001.json").exists():
        assert proc.poll() is None and time.time() < deadline, "job ended before it could be killed"
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done_before = {s: (out / "images" / f"{s}.png").stat().st_mtime_ns for s in list_complete_stems(out)}
    assert 2 <= len(done_before) < 4
    _generate(out, "num_images=4", "prefetch=0")
    assert verify_dataset(out) == []
    assert all((out / "images" / f"{s}.png").stat().st_mtime_ns == t for s, t in done_before.items())
    ref, new = _stack(reference), _stack(out)
    assert ref.keys() == new.keys() and all(np.array_equal(ref[s], new[s]) for s in ref)


def test_prefetch_worker_starts_inside_a_loky_worker(tiny_cfg: dict):
    """The joblib launcher runs each shard in a loky worker, whose global start method is 'loky'.

    A child spawned from there was told that method and died in its bootstrap ("cannot find context
    for 'loky'"); the prefetch worker must start there and give the scene an inline run gives.
    """
    from joblib.externals.loky import get_reusable_executor

    def first_scene(cfg: dict) -> tuple[str, int, str]:  # runs in the loky worker (pickled by value)
        import multiprocessing

        from datagen.assets import load_assets
        from datagen.pipeline import _scene_source

        lib = load_assets(cfg["assets_manifest"])
        with _scene_source(cfg, lib, [0]) as scenes:
            spec, seed, _ = next(iter(scenes))
        return spec.stem, seed, multiprocessing.get_start_method()

    cfg = {**tiny_cfg, "prefetch": 1}
    executor = get_reusable_executor(max_workers=1)
    try:
        stem, seed, method = executor.submit(first_scene, cfg).result(timeout=300)
    finally:
        executor.shutdown(wait=True)
    assert method == "loky"  # the launcher's own setting is left as it was
    assert (stem, seed) == ("000000", image_seed(int(cfg["seed"]), 0, 0))


def test_config_error_stops_before_rendering(tmp_path: Path):
    out = tmp_path / "bad"
    result = _generate(out, "lights.count=[3,1]", check=False)
    assert result.returncode == 2
    assert "lights.count: min 3 > max 1" in result.stderr
    assert not (out / "images").exists()


def test_gpu_without_a_gpu_is_a_one_line_error_before_anything_is_written(tmp_path: Path):
    import bpy

    prefs = bpy.context.preferences.addons["cycles"].preferences
    backends = [b for b in ("OPTIX", "CUDA", "HIP", "METAL", "ONEAPI") if _has_devices(prefs, b)]
    if backends:
        pytest.skip(f"this machine has a Cycles GPU ({backends[0]}); the error path needs none")
    out = tmp_path / "gpu"
    result = _generate(out, "render.device=GPU", "num_images=1", check=False)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines()[-1].startswith("error: render.device: GPU was asked for")
    assert "Traceback" not in result.stderr
    # only Hydra's own log dir (made before the job starts), no dataset
    assert not (out / "dataset.json").exists() and not (out / "images").exists()


def _has_devices(prefs, backend: str) -> bool:
    try:
        prefs.compute_device_type = backend
    except TypeError:
        return False
    prefs.get_devices()
    return any(d.type == backend for d in prefs.devices)


def test_changed_config_into_same_dir_is_refused(reference: Path):
    result = _generate(reference, "num_images=4", "seed=99", check=False)
    assert result.returncode == 2
    assert "holds a dataset made with a different config" in result.stderr


@pytest.mark.slow
def test_killing_the_job_leaves_no_prefetch_worker(tmp_path: Path):
    out = tmp_path / "orphan"
    cmd = [sys.executable, "-m", "datagen.generate", *TINY_ARGS, f"output_dir={out}", "num_images=50", "prefetch=1"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    children: list[int] = []
    while not children:
        assert proc.poll() is None and time.time() < deadline, "job ended before its worker started"
        children = [int(p) for p in Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()]
        time.sleep(0.1)
    while not (out / "meta" / "000000.json").exists():  # the worker is busy preparing scenes by now
        assert proc.poll() is None and time.time() < deadline
        time.sleep(0.1)
    proc.kill()  # only the parent: the worker must notice by itself
    proc.wait()
    deadline = time.time() + 20
    while any(Path(f"/proc/{c}").exists() and "zombie" not in _state(c) for c in children):
        assert time.time() < deadline, f"prefetch worker(s) {children} outlived the killed job"
        time.sleep(0.2)


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/status").read_text().split("State:")[1].split("\n")[0].lower()
    except (OSError, IndexError):
        return "zombie"
