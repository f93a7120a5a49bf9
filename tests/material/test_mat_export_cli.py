"""training.export_material is a Hydra command like training.export; its older argparse flags still work."""
from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from training.export_material import overrides_from_argv

CONF_DIR = str(Path(__file__).resolve().parents[2] / "conf")


def test_legacy_flags_become_the_same_overrides() -> None:
    argv = ["--checkpoint", "/runs/a b/best.ckpt", "--out=/tmp/o", "--opset", "17", "--atol", "1e-3",
            "--exporter", "legacy", "hydra.run.dir=/tmp/h"]
    overrides = overrides_from_argv(argv)
    assert overrides == ["checkpoint='/runs/a b/best.ckpt'", "out_dir='/tmp/o'", "opset=17", "parity.atol=1e-3",
                         "exporter=legacy", "hydra.run.dir=/tmp/h"]
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name="export_material", overrides=overrides[:-1])
    assert (cfg.checkpoint, cfg.out_dir, cfg.opset, cfg.exporter) == ("/runs/a b/best.ckpt", "/tmp/o", 17, "legacy")
    assert dict(cfg.parity) == {"batch": 3, "seed": 0, "atol": 1e-3}


def test_defaults_are_the_old_flag_defaults() -> None:
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name="export_material", overrides=["checkpoint=x.ckpt"])
    # argparse defaults were --opset 18 --atol 1e-4 --exporter dynamo, no --out; batch 3 / seed 0 are the
    # parity check's own defaults.
    assert (cfg.opset, cfg.exporter, cfg.out_dir, cfg.parity.atol) == (18, "dynamo", None, 1e-4)


def test_flag_without_value_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        overrides_from_argv(["--checkpoint"])
    assert e.value.code == 2
    assert capsys.readouterr().err.strip() == "error: --checkpoint: expected a value"
