"""The tactile job: render the missing frames of every fragment, then write dataset.json and the manifest.

Shards or resumes give the same frames as one clean run (see :mod:`datagen.tactile_job.plan`); a rerun
into an output_dir made with another config or source dataset is refused (:mod:`datagen.resume`).
"""
from __future__ import annotations

import multiprocessing
import time
from collections.abc import Callable, Mapping
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from tqdm import tqdm

from datagen import resume
from datagen.tactile_io import DATASET_JSON, list_tactile_frames
from datagen.tactile_job.frames import FragmentResult, process_fragment
from datagen.tactile_job.plan import FragmentJob, discover_fragments
from datagen.tactile_job.preview import write_tactile_preview
from datagen.tactile_job.settings import FORMAT_VERSION, TactileSettings, validate_tactile_config
from datagen.writers.atomic import atomic_write_json, cleanup_partial
from datagen.writers.layout import DatasetFileError
from datagen.writers.manifest import write_manifest
from datagen.writers.readers import read_json


def content_hash(settings: TactileSettings, source_hash: str | None) -> str:
    return resume.content_hash({"config": settings.content, "source": source_hash}, default=str)


def _source_hash(dataset_dir: Path) -> str | None:
    path = dataset_dir / "dataset.json"
    return read_json(path).get("content_hash") if path.is_file() else None


def _check_existing(root: Path, digest: str) -> None:
    resume.check_resumable(root, digest, "tactile frames made with a different config or source dataset",
                           read=read_json)


def _process_in_worker(job: FragmentJob, settings: TactileSettings) -> FragmentResult:
    return process_fragment(job, settings)


def _dataset_info(settings: TactileSettings, digest: str, source_hash: str | None, extra: dict) -> dict:
    return {"name": "TransFrag simulated GelSight Mini frames", "format_version": FORMAT_VERSION,
            "global_seed": settings.seed, "content_hash": digest, "source_dataset": str(settings.dataset_dir),
            "source_content_hash": source_hash, "config": settings.content, **extra}


def run(cfg: Mapping[str, Any], after_frame: Callable[[str], None] | None = None) -> dict:
    """Render the missing frames, then (optionally) write preview, dataset.json and manifest.

    ``after_frame(frame_id)`` is called after each completed frame (inline mode only; tests use it to
    simulate a kill).
    """
    settings = validate_tactile_config(cfg)
    root = settings.output_dir
    source_hash = _source_hash(settings.dataset_dir)
    digest = content_hash(settings, source_hash)
    _check_existing(root, digest)
    # Every source meta is read before the output exists: a broken one must not leave a half-made root.
    jobs = discover_fragments(settings.dataset_dir)
    if settings.limit_fragments is not None:
        jobs = jobs[:settings.limit_fragments]
    if not jobs:
        raise DatasetFileError(f"dataset_dir: no complete images with fragments under {settings.dataset_dir}")
    root.mkdir(parents=True, exist_ok=True)
    cleanup_partial(root)
    atomic_write_json(root / DATASET_JSON, _dataset_info(settings, digest, source_hash, {"status": "running"}))
    results: list[FragmentResult] = []
    start = time.perf_counter()
    bar = tqdm(total=len(jobs), desc=f"tactile {root.name}", unit="frag", disable=not settings.progress)
    try:
        if settings.workers <= 1:
            for job in jobs:
                results.append(process_fragment(job, settings, after_frame))
                _advance(bar, results)
        else:
            # spawn: no inherited state; each fragment is independent, so order of completion is irrelevant.
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=settings.workers, mp_context=ctx) as pool:
                for res in pool.map(_process_in_worker, jobs, [settings] * len(jobs)):
                    results.append(res)
                    _advance(bar, results)
    finally:
        bar.close()
    summary = _summary(root, results, time.perf_counter() - start)
    if settings.finalize:
        extra = {k: summary[k] for k in ("fragments", "frames", "label_sources", "skipped_fragments",
                                         "failed_frames")}
        if summary["frames"]:
            write_tactile_preview(root, settings.preview_max_frames, settings.preview_cols)
        atomic_write_json(root / DATASET_JSON, _dataset_info(settings, digest, source_hash,
                                                             {"status": "complete", **extra}))
        write_manifest(root)  # last: it certifies everything above
    return summary


def _advance(bar: tqdm, results: list[FragmentResult]) -> None:
    bar.update(1)
    bar.set_postfix(frames=sum(r.rendered for r in results), done=sum(r.skipped for r in results))


def _summary(root: Path, results: list[FragmentResult], wall: float) -> dict:
    rendered = sum(r.rendered for r in results)
    sources: dict[str, int] = {}
    for r in results:
        sources[r.label_source] = sources.get(r.label_source, 0) + 1
    return {
        "root": str(root), "fragments": len(results), "planned": sum(r.planned for r in results),
        "rendered": rendered, "skipped": sum(r.skipped for r in results),
        "frames": len(list_tactile_frames(root)), "label_sources": sources,
        "skipped_fragments": {r.fragment_id: r.note for r in results if r.note},
        "failed_frames": [f for r in results for f in r.failed],
        "wall_seconds": wall, "sim_seconds": sum(r.sim_seconds for r in results),
    }
