"""Hydra entry point of the dataset job: ``python -m datagen.generate [overrides]`` (``make dataset``)."""
from __future__ import annotations

import logging
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from core.cli import fail
from datagen.assets import AssetError
from datagen.ranges import ConfigError

_CHECKED_ASSETS: set[str] = set()


def _validate(cfg: dict[str, Any]) -> None:
    """Everything ``run`` checks before its first write, so a bad config never reaches Hydra's run dir."""
    from pathlib import Path

    from datagen.assets import load_assets
    from datagen.config import validate_config

    validate_config(cfg)
    manifest = cfg.get("assets_manifest")
    if not isinstance(manifest, str) or not manifest:
        raise ConfigError(f"assets_manifest: expected a file path, got {manifest!r}")
    if manifest not in _CHECKED_ASSETS:  # hashed once, not once per combination of a sweep
        load_assets(Path(manifest))
        _CHECKED_ASSETS.add(manifest)
    from datagen.pipeline import _check_existing, shard_root

    root = shard_root(cfg)
    if root.is_dir() and not (root / "dataset.json").is_file():
        # Not an earlier run of this job (that always has dataset.json): do not mix a dataset into it.
        foreign = sorted(p.name for p in root.iterdir() if p.name not in ("logs", "shards"))
        if foreign:
            raise ConfigError(f"output_dir: {root} already holds {foreign[:3]} but no dataset.json; use a new "
                              "or empty folder")
    try:  # an output_dir that holds another config's dataset: refused before Hydra writes its logs there
        _check_existing(root, cfg)
    except ConfigError:
        raise
    except (ValueError, OSError) as exc:  # unreadable / not JSON
        raise ConfigError(f"output_dir: {root / 'dataset.json'} cannot be read ({' '.join(str(exc).split())})"
                          ) from None


@hydra.main(version_base="1.3", config_path="../conf", config_name="dataset")
def _app(cfg: DictConfig) -> None:
    from datagen.pipeline import run

    plain = OmegaConf.to_container(cfg, resolve=True)
    try:
        summary = run(plain)
    except (ConfigError, AssetError) as exc:
        logging.getLogger("datagen").error("%s", exc)
        fail(exc)
    except OSError as exc:  # disk full, permissions changed mid-run: name the file, no traceback
        logging.getLogger("datagen").error("%s", exc)
        fail(f"{exc.filename}: {exc.strerror}" if exc.filename and exc.strerror else str(exc))
    n = max(summary["rendered"], 1)
    print(f"{summary['root']}: {summary['rendered']} rendered, {summary['skipped']} already done; "
          f"{summary['wall_seconds'] / n:.1f} s/img wall, {summary['render_seconds'] / n:.1f} s/img Cycles")


def main(argv: list[str] | None = None) -> None:
    """Check the composed config (every sweep combination) first, then hand over to Hydra."""
    from datagen.config import preflight_then_run

    preflight_then_run("dataset", argv, _validate, _app)


if __name__ == "__main__":
    main()
