"""The dataset job: sample, render and write every image of one shard, resumably.

Each image depends only on (global seed, index), every file is written atomically, and the meta
file of an image is written last, so a killed job restarted with the same command renders exactly
the images that are missing and nothing else.
"""
from __future__ import annotations

import contextlib
import itertools
import logging
import multiprocessing
import os
import resource
import signal
import threading
import time
from collections import deque
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from tqdm import tqdm

from datagen.assets import AssetLibrary, load_assets
from datagen.config import validate_config
from datagen.ranges import image_seed
from datagen.resume import check_resumable
from datagen.resume import content_hash as _hash
from datagen.scene import SceneSpec, sample_scene
from datagen.writers.atomic import atomic_write_bytes, atomic_write_json, cleanup_partial
from datagen.writers.coco import write_coco
from datagen.writers.manifest import write_manifest
from datagen.writers.preview import write_preview
from datagen.writers.sample import is_sample_complete, write_sample

log = logging.getLogger("datagen")

FORMAT_VERSION = 1
MAX_ATTEMPTS = 5
# With fragments.require_complete, a scene is drawn again whenever a piece stays off the table: 4-6 cut
# panes came out whole in 13 of 30 demo scenes (seeds 0-9, 100-119), so 5 draws would fail 6 % of images.
MAX_COMPLETE_ATTEMPTS = 30
# Keys that may change between runs into the same directory without changing any image.
_RUN_ONLY_KEYS = ("num_images", "finalize", "shard", "render", "hydra", "prefetch", "output_dir")


def shard_root(cfg: Mapping[str, Any]) -> Path:
    root = Path(cfg["output_dir"])
    if int(cfg["shard"]["count"]) > 1:
        root = root / "shards" / f"shard_{int(cfg['shard']['index']):03d}"
    return root


def shard_indices(num_images: int, index: int, count: int) -> range:
    """Contiguous block of global image indices of one shard (the union over shards is 0..N-1)."""
    return range(index * num_images // count, (index + 1) * num_images // count)


def content_hash(cfg: Mapping[str, Any]) -> str:
    """Hash of every setting that changes image content (render settings change pixels, not labels)."""
    return _hash({k: v for k, v in cfg.items() if k not in _RUN_ONLY_KEYS})


def _check_existing(root: Path, cfg: Mapping[str, Any]) -> None:
    check_resumable(root, content_hash(cfg), "a dataset made with a different config")


def _image_meta(spec: SceneSpec, index: int, seed: int, global_seed: int, attempt: int,
                render_info: dict) -> dict:
    return {"image_id": index, "stem": spec.stem, "index": index, "seed": seed, "global_seed": global_seed,
            "attempt": attempt, "width": spec.width, "height": spec.height,
            "camera": spec.camera, "fragments": [f.meta() for f in spec.fragments],
            "render": render_info, "scene": spec.meta(), "format_version": FORMAT_VERSION}


def _sample_with_retries(cfg: Mapping[str, Any], index: int, lib: AssetLibrary) -> tuple[SceneSpec, int, int]:
    last: Exception | None = None
    attempts = MAX_COMPLETE_ATTEMPTS if cfg["fragments"].get("require_complete") else MAX_ATTEMPTS
    for attempt in range(attempts):
        seed = image_seed(int(cfg["seed"]), index, attempt)
        try:
            return sample_scene(cfg, index, lib, np.random.default_rng(seed)), seed, attempt
        except RuntimeError as exc:  # nothing placeable: a deterministic retry with the next sub-seed
            last = exc
    raise RuntimeError(f"image {index:06d}: no valid scene after {attempts} attempts ({last})")


def _write_meshes(root: Path, spec: SceneSpec) -> None:
    for frag in spec.fragments:
        # The fracture labels travel inside the PLY as a per-face uchar property "fractured"
        # (1 = created by fracture) rather than in a sidecar: one atomic file can never disagree with
        # its labels, and merge_shards / copies that only know meshes/<id>.ply keep them. A copy, so
        # the scene's mesh (shared with the renderer) is not mutated.
        mesh = frag.mesh.copy(include_cache=False)
        labels = np.asarray(frag.fractured_faces, dtype=bool)
        if labels.shape == (len(mesh.faces),):
            mesh.face_attributes["fractured"] = labels.astype(np.uint8)
        data = trimesh.exchange.ply.export_ply(mesh, encoding="binary")
        atomic_write_bytes(root / "meshes" / f"{frag.fragment_id}.ply", data)


def rss_mb() -> float:
    """Current resident set size of this process in MiB (Linux /proc; peak as a fallback)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * resource.getpagesize() / 2**20
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run(cfg: Mapping[str, Any], progress: bool = True) -> dict:
    """Render the missing images of this shard, then (optionally) finalise it. Returns a summary."""
    validate_config(cfg)
    lib = load_assets(cfg["assets_manifest"])
    if str(cfg["render"]["device"]).upper() == "GPU":  # no GPU: one-line error before anything is written
        from datagen.blender.render import check_device

        check_device(cfg["render"])
    root = shard_root(cfg)
    root.mkdir(parents=True, exist_ok=True)
    _check_existing(root, cfg)
    removed = cleanup_partial(root)
    if removed:
        log.info("removed %d partial files left by an interrupted run", len(removed))
    atomic_write_json(root / "dataset.json", {
        "name": "TransFrag27K-style synthetic dataset", "format_version": FORMAT_VERSION,
        "global_seed": int(cfg["seed"]), "content_hash": content_hash(cfg),
        "num_images": int(cfg["num_images"]), "shard": dict(cfg["shard"]),
        "config": {k: v for k, v in cfg.items() if k != "hydra"}})

    indices = shard_indices(int(cfg["num_images"]), int(cfg["shard"]["index"]), int(cfg["shard"]["count"]))
    todo = [i for i in indices if not is_sample_complete(root, f"{i:06d}")]
    summary: dict[str, Any] = {"root": str(root), "images": len(indices), "skipped": len(indices) - len(todo),
                               "rendered": 0, "render_seconds": 0.0, "wall_seconds": 0.0, "rss_mb": []}
    if todo:
        (root / "logs").mkdir(exist_ok=True)
        with _scene_source(cfg, lib, todo) as scenes:
            from datagen.blender import render as blender_render  # bpy only when there is work

            _render_all(cfg, root, todo, scenes, blender_render, summary, progress)
    if cfg["finalize"]:
        finalize(root, max_preview=24)
    return summary


def _die_with_parent(parent_pid: int) -> None:
    """Prefetch-worker initializer: exit when the job that started us is gone.

    A worker blocked on its task queue never sees EOF if the parent is SIGKILLed (it holds both
    ends of its own pipe), so without this a killed job would leave an orphan behind for ever.
    """
    try:  # Linux: have the kernel kill us with the parent
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass

    def watch() -> None:  # portable fallback, and covers a parent that died before prctl
        while os.getppid() == parent_pid:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="parent-watch").start()


# The start methods every fresh interpreter knows; a launcher may register others (joblib's 'loky').
_PORTABLE_START_METHODS = ("fork", "spawn", "forkserver")


@contextlib.contextmanager
def _portable_start_method():
    """While a child is being launched, make the process-wide start method one the child knows.

    multiprocessing tells a spawned child the parent's *global* start method, whatever context
    starts it, and the child sets it before importing anything. A joblib/loky worker (Hydra's joblib
    launcher) has 'loky' as its global method, which exists only once joblib is imported, so the
    child died with "cannot find context for 'loky'". The launcher's setting is restored afterwards.
    """
    current = multiprocessing.get_start_method(allow_none=True)
    if current is None or current in _PORTABLE_START_METHODS:
        yield
        return
    multiprocessing.set_start_method("spawn", force=True)
    try:
        yield
    finally:
        multiprocessing.set_start_method(current, force=True)


class _SpawnProcess(multiprocessing.context.SpawnProcess):
    @staticmethod
    def _Popen(process_obj):  # multiprocessing's hook that launches the child
        with _portable_start_method():
            return multiprocessing.context.SpawnProcess._Popen(process_obj)


class _SpawnContext(multiprocessing.context.SpawnContext):
    """The spawn start method, valid inside any launcher (joblib/loky, submitit, Slurm, plain)."""

    Process = _SpawnProcess


def prefetch_context() -> multiprocessing.context.BaseContext:
    """The explicit context the scene-prefetch worker is started with.

    spawn, not fork: the parent may already hold Blender's threads and GPU context, and a forked
    copy of a loky or submitit worker inherits their locks.
    """
    return _SpawnContext()


@contextlib.contextmanager
def _scene_source(cfg: Mapping[str, Any], lib: AssetLibrary, todo: list[int]):
    """Yield an iterator of (spec, seed, attempt) for ``todo``, prepared ahead in a worker process.

    Fracturing and placing a scene takes 1-2 s of one core; preparing the next scene while Cycles
    renders the current one hides most of it. Results are identical to inline sampling because each
    scene depends only on its own seed.
    """
    ahead = int(cfg.get("prefetch", 0))
    if ahead <= 0:
        yield (_sample_with_retries(cfg, i, lib) for i in todo)
        return
    pool = ProcessPoolExecutor(max_workers=1, mp_context=prefetch_context(),
                               initializer=_die_with_parent, initargs=(os.getpid(),))
    try:
        def generate():
            pending: deque = deque()
            queue = iter(todo)
            for i in itertools.islice(queue, ahead + 1):
                pending.append(pool.submit(_sample_with_retries, cfg, i, lib))
            while pending:
                result = pending.popleft().result()
                nxt = next(queue, None)
                if nxt is not None:
                    pending.append(pool.submit(_sample_with_retries, cfg, nxt, lib))
                yield result

        yield generate()
    finally:
        # The worker handles, taken before shutdown clears them (private, but the executor offers no
        # other): shutdown(wait=False) only asks the manager thread to send the workers their stop
        # sentinel. Inside a loky worker that is exiting, the sentinel was seen to never arrive; the
        # interpreter's exit then joined the idle prefetch worker for ever (a hung CI run).
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            proc.join(timeout=10.0)  # the running scene (1-2 s) is allowed to finish
            if proc.is_alive():
                proc.terminate()
                proc.join(timeout=5.0)


def _render_all(cfg: Mapping[str, Any], root: Path, todo: list[int], scenes, blender_render,
                summary: dict, progress: bool) -> None:
    blender_render.reset_blender()
    render_setup = blender_render.configure(cfg["render"], *cfg["resolution"])
    bar = tqdm(todo, desc=f"rendering {root.name}", unit="img", disable=not progress)
    start = time.perf_counter()
    for index, (spec, seed, attempt) in zip(bar, scenes, strict=True):
        if spec.stem != f"{index:06d}":
            raise RuntimeError(f"scene order mismatch: got {spec.stem} for index {index}")
        result = blender_render.render(spec, cfg["render"], log_path=root / "logs" / "blender.log")
        info = {**render_setup, **result.info, "render_seconds": result.render_seconds}
        _write_meshes(root, spec)
        meta = _image_meta(spec, index, seed, int(cfg["seed"]), attempt, info)
        write_sample(root, meta, result.rgb, result.instances, result.depth)
        now = time.perf_counter()
        summary["rendered"] += 1
        summary["render_seconds"] += result.render_seconds
        summary["wall_seconds"] += now - start
        start = now
        summary["rss_mb"].append(rss_mb())
        bar.set_postfix(render_s=f"{result.render_seconds:.1f}", rss_mb=f"{summary['rss_mb'][-1]:.0f}")


def finalize(root: Path, max_preview: int = 24) -> None:
    """Write the COCO JSON, the preview and the checksum manifest (last, so it covers the others)."""
    write_coco(root)
    write_preview(root, root / "preview.png", max_images=max_preview)
    write_manifest(root)
