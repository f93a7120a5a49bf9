"""Hydra entry point of the dataset job: ``python -m datagen.generate [overrides]`` (``make dataset``)."""
from __future__ import annotations

import logging
import sys

import hydra
from omegaconf import DictConfig, OmegaConf

from datagen.assets import AssetError
from datagen.ranges import ConfigError


@hydra.main(version_base="1.3", config_path="../conf", config_name="dataset")
def main(cfg: DictConfig) -> None:
    from datagen.pipeline import run

    plain = OmegaConf.to_container(cfg, resolve=True)
    try:
        summary = run(plain)
    except (ConfigError, AssetError) as exc:
        logging.getLogger("datagen").error("%s", exc)
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    n = max(summary["rendered"], 1)
    print(f"{summary['root']}: {summary['rendered']} rendered, {summary['skipped']} already done; "
          f"{summary['wall_seconds'] / n:.1f} s/img wall, {summary['render_seconds'] / n:.1f} s/img Cycles")


if __name__ == "__main__":
    main()
