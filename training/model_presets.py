"""The presets of ``make models`` (``conf/models/*.yaml``), checked before the chain runs, and the check that
``--out`` does not hold another preset's models. Every bad field is one line naming the file and the field.

A preset is plain YAML: ``name``, ``note`` (the label on every card; null for a real recipe), ``seed`` and one
section per stage: ``dataset.generate`` and ``tactile.args`` (overrides of ``datagen.generate`` and
``datagen.tactile_dataset``), and per network ``experiment``, ``args`` (overrides of its training command),
``checkpoint`` (best | last) and ``export`` (exporter, opset). ``dataset.test_sets`` (optional) maps a name to
the generator overrides of one held-out segmentation set, applied after ``dataset.generate`` (so a set names only
what differs: catalogue sub-ranges, say); the chain gives each its own seed.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from training.errors import TransFragInputError

REPO = Path(__file__).resolve().parents[1]
CONF = REPO / "conf"
PRESETS = CONF / "models"
NETWORKS = ("segmenter", "contact_unet", "material")  # the preset sections of the three networks
SECTIONS = ("dataset", "tactile", *NETWORKS)
# Keys the chain sets itself; a preset that sets them would silently fight the chain.
_RESERVED = {"dataset": ("output_dir", "seed"), "tactile": ("dataset_dir", "output_dir", "seed", "hydra.run.dir"),
             "train": ("data.root", "data.tactile_root", "seed", "paths.output_dir", "hydra.run.dir",
                       "test_after_fit", "export_after_fit", "export.after_fit", "experiment")}


def _strings(value: Any, where: str) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(v, str) and v.strip() for v in value):
        raise TransFragInputError(f"{where}: must be a list of non-empty strings (Hydra overrides), got {value!r}")
    return list(value)


def _check_reserved(args: list[str], reserved: Sequence[str], where: str) -> None:
    for i, arg in enumerate(args):
        key = arg.split("=", 1)[0].lstrip("+~")
        if key in reserved:
            raise TransFragInputError(f"{where}[{i}]: {key} is set by the chain (see training/models_chain.py)")


def _check_keys(node: Any, allowed: dict[str, bool], where: str) -> dict[str, Any]:
    """A mapping with only ``allowed`` keys (value: required)."""
    if not isinstance(node, dict):
        raise TransFragInputError(f"{where}: must be a mapping, got {node!r}")
    for key in node:
        if key not in allowed:
            raise TransFragInputError(f"{where}.{key}: unknown field (known: {sorted(allowed)})")
    for key, required in allowed.items():
        if required and key not in node:
            raise TransFragInputError(f"{where}.{key}: missing")
    return node


def load_preset(name_or_path: str) -> tuple[dict[str, Any], Path]:
    """The preset (conf/models/<name>.yaml or a YAML file), checked: bad fields are one line naming them."""
    import yaml

    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = PRESETS / f"{name_or_path}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in PRESETS.glob("*.yaml"))
        raise TransFragInputError(f"--preset {name_or_path}: no such preset (known: {known}, or a .yaml file)")
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise TransFragInputError(f"{path}: invalid YAML ({' '.join(str(e).split())})") from None
    where = str(path)
    top = {"name": True, "note": True, "seed": False, **{s: True for s in SECTIONS}}
    _check_keys(doc, top, where)
    if not isinstance(doc["name"], str) or not doc["name"].isidentifier():
        raise TransFragInputError(f"{where}: name: must be a word (letters, digits, _), got {doc['name']!r}")
    if doc["note"] is not None and not isinstance(doc["note"], str):
        raise TransFragInputError(f"{where}: note: must be a string or null, got {doc['note']!r}")
    seed = doc.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**31:
        raise TransFragInputError(f"{where}: seed: must be an integer in [0, 2**31), got {seed!r}")
    _check_keys(doc["dataset"], {"generate": True, "test_sets": False}, f"{where}: dataset")
    _check_reserved(_strings(doc["dataset"]["generate"], f"{where}: dataset.generate"), _RESERVED["dataset"],
                    f"{where}: dataset.generate")
    test_sets = doc["dataset"].get("test_sets") or {}
    if not isinstance(test_sets, dict):
        raise TransFragInputError(f"{where}: dataset.test_sets: must be a mapping of name -> overrides, got "
                                  f"{test_sets!r}")
    for name, overrides in test_sets.items():
        if not isinstance(name, str) or not name.isidentifier():
            raise TransFragInputError(f"{where}: dataset.test_sets: name must be a word, got {name!r}")
        # num_images is allowed here (a test set is smaller), the seed is the chain's
        _check_reserved(_strings(overrides, f"{where}: dataset.test_sets.{name}"), _RESERVED["dataset"],
                        f"{where}: dataset.test_sets.{name}")
    _check_keys(doc["tactile"], {"args": True}, f"{where}: tactile")
    _check_reserved(_strings(doc["tactile"]["args"], f"{where}: tactile.args"), _RESERVED["tactile"],
                    f"{where}: tactile.args")
    experiments = {p.stem for p in (CONF / "experiment").glob("*.yaml")}
    for name in NETWORKS:
        sec = _check_keys(doc[name], {"experiment": True, "args": True, "checkpoint": True, "export": True},
                          f"{where}: {name}")
        if sec["experiment"] not in experiments:
            raise TransFragInputError(f"{where}: {name}.experiment: {sec['experiment']!r} is not in "
                                      f"conf/experiment/")
        _check_reserved(_strings(sec["args"], f"{where}: {name}.args"), _RESERVED["train"],
                        f"{where}: {name}.args")
        if sec["checkpoint"] not in ("best", "last"):
            raise TransFragInputError(f"{where}: {name}.checkpoint: must be best or last, got "
                                      f"{sec['checkpoint']!r}")
        exp = _check_keys(sec["export"], {"exporter": True, "opset": True}, f"{where}: {name}.export")
        if exp["exporter"] not in ("dynamo", "legacy"):
            raise TransFragInputError(f"{where}: {name}.export.exporter: must be dynamo or legacy, got "
                                      f"{exp['exporter']!r}")
        if isinstance(exp["opset"], bool) or not isinstance(exp["opset"], int):
            raise TransFragInputError(f"{where}: {name}.export.opset: must be an integer, got {exp['opset']!r}")
    return doc, path


def check_out_dir(out: Path, preset: str, force: bool) -> None:
    """Models of another preset in ``--out`` are not replaced without --force (hours of cpu training)."""
    import yaml

    path = out / "manifest.yaml"
    if not path.is_file() or force:
        return
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError:
        raise TransFragInputError(f"--out {out}: manifest.yaml is not valid YAML; pass --force to replace it") from None
    old = doc.get("preset") if isinstance(doc, dict) else None
    if old != preset:
        raise TransFragInputError(f"--out {out}: manifest.yaml field 'preset' is {old!r}, this run's is {preset!r}; "
                                  "pass --force to replace those models, or give another --out")
