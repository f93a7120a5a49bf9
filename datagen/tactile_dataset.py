"""``make tactile-dataset``: simulated GelSight Mini frames for the fragments of a visual dataset.

``python -m datagen.tactile_dataset dataset_dir=DIR [overrides]`` (Hydra, conf/tactile_dataset.yaml).

Every fragment's contact plan depends only on (seed, fragment id) and every frame's sensor draw and
noise only on (seed, fragment id, contact index), both through ``np.random.SeedSequence``; every file is
written atomically and the per-frame meta last. So a killed run restarted with the same command
renders exactly the missing frames, and shards or resumes give the same frames as one clean run.
Layout and reader: ``datagen.tactile_io``; format: docs/dataset_format.md.
"""

from __future__ import annotations

import sys
from pathlib import Path

from core.cli import fail
from datagen.ranges import ConfigError
from datagen.tactile_job.frames import FragmentResult, process_fragment, simulate_frame, write_frame
from datagen.tactile_job.job import content_hash, run
from datagen.tactile_job.plan import (
    ContactPlan,
    FragmentJob,
    discover_fragments,
    frame_seed,
    plan_contacts,
    plan_seed,
)
from datagen.tactile_job.preview import write_tactile_preview
from datagen.tactile_job.settings import FORMAT_VERSION, OPTICS, TactileSettings, validate_tactile_config
from datagen.writers.layout import DatasetFileError

# The job's public names, importable from here as before the split into datagen.tactile_job.
__all__ = ["FORMAT_VERSION", "OPTICS", "ContactPlan", "FragmentJob", "FragmentResult", "TactileSettings",
           "content_hash", "discover_fragments", "frame_seed", "main", "plan_contacts", "plan_seed",
           "process_fragment", "run", "simulate_frame", "validate_tactile_config", "write_frame",
           "write_tactile_preview"]


def main(argv: list[str] | None = None) -> None:
    import hydra
    from omegaconf import DictConfig, OmegaConf

    @hydra.main(version_base="1.3", config_path="../conf", config_name="tactile_dataset")
    def _app(cfg: DictConfig) -> None:
        try:
            plain = OmegaConf.to_container(cfg, resolve=True)
            summary = run(plain)
        except (ConfigError, DatasetFileError) as exc:
            fail(exc)
        n = summary["rendered"]
        rate = (f"{summary['wall_seconds'] / n * 1e3:.0f} ms/frame wall, "
                f"{summary['sim_seconds'] / n * 1e3:.0f} ms/frame simulation" if n else
                f"{summary['wall_seconds']:.1f} s checking")
        print(f"{summary['root']}: {n} frames rendered, {summary['skipped']} already done, "
              f"{summary['frames']} in total from {summary['fragments']} fragments; {rate}")
        for line in summary["failed_frames"]:
            print(f"warning: frame not simulated: {line}", file=sys.stderr)

    from datagen.config import preflight_then_run

    # Before @hydra.main: it would print a multi-line error for an unknown key and make its run dir first.
    discovered: set[Path] = set()

    def validate(cfg: dict) -> None:
        settings = validate_tactile_config(cfg)
        if settings.dataset_dir not in discovered:  # every source meta, once per dataset of a sweep
            discover_fragments(settings.dataset_dir)
            discovered.add(settings.dataset_dir)

    preflight_then_run("tactile_dataset", argv, validate, _app)


if __name__ == "__main__":
    main()
