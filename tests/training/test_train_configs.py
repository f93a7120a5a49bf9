"""The three training configs compose the same ``paths`` and ``hydra`` nodes (and the same top-level keys)
as before ``conf/paths/`` and ``conf/hydra/`` became shared groups (issue 16).

``data/composed_train_configs.json`` was written from the configs as they were (each with its own
``paths:`` and ``hydra:`` blocks), unresolved, the Hydra node without its per-process ``runtime`` part.
When the groups were introduced the whole composed configs were compared and were identical; only what
the shared groups own is pinned here, so a later change to a model or data group does not trip it.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

CONF_DIR = str(Path(__file__).resolve().parents[2] / "conf")
EXPECTED: dict[str, Any] = json.loads((Path(__file__).parent / "data" / "composed_train_configs.json").read_text())


def composed(config: str, overrides: list[str]) -> dict[str, Any]:
    """The composed config as plain JSON values, interpolations left unresolved."""
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name=config, overrides=overrides, return_hydra_config=True)
    out = OmegaConf.to_container(cfg, resolve=False)
    out["hydra"].pop("runtime", None)  # versions, cwd, config sources: not part of the config
    return json.loads(json.dumps(out, default=str))


@pytest.mark.parametrize("case", sorted(EXPECTED))
def test_composed_config_unchanged(case: str) -> None:
    config, _, overrides = case.partition(":")
    got = composed(config, [o for o in overrides.split(",") if o])
    want = EXPECTED[case]
    assert sorted(got) == want["keys"]
    assert got["paths"] == want["paths"]
    assert got["hydra"] == want["hydra"]
