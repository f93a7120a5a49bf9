"""The last stage of ``make models`` (training.models_chain): a model card per network (``card.json`` +
``card.md``) and ``models/manifest.yaml`` (every file's sha256, size and the command that makes it).

The contract parameters on a card are read back from the exported ONNX file's metadata through the
model's ``core.contracts`` class, i.e. exactly what the rig will read, not what training meant to write.
Cards hold no clock time, so a rerun that changed nothing rewrites the same bytes.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from training import fileio

if TYPE_CHECKING:
    from training.models_chain import Chain, ModelSpec

MANIFEST_HEADER = """\
# Models made by `make models` (python -m training.models_chain; presets in conf/models/).
#
# Model files stay out of git (models/ is ignored): every file below is listed with its sha256
# (`sha256sum FILE`) and size, and `command` remakes it. Paths are relative to this manifest.
# hardware.demo uses these models by default and checks each sha256 before loading.
"""
MANIFEST_FILES = ("model.onnx", "model.safetensors", "model.json", "card.json", "card.md")


def read_contract(onnx_path: Path, contract: str) -> dict[str, Any]:
    """The I/O contract the rig will read from ``onnx_path`` (parsed by its core.contracts class)."""
    import onnx

    import core.contracts as contracts
    from core.contracts import decode_metadata

    model = onnx.load(str(onnx_path), load_external_data=False)
    meta = decode_metadata({p.key: p.value for p in model.metadata_props})
    return getattr(contracts, contract).from_metadata(meta, str(onnx_path)).to_metadata()


def build_card(chain: Chain, spec: ModelSpec) -> dict[str, Any]:
    r = chain.results
    train, evaluation, export = r[f"train_{spec.name}"], r[f"evaluate_{spec.name}"], r[f"export_{spec.name}"]
    note = chain.preset["note"]
    data: dict[str, Any] = {"dataset": r["dataset"]["path"], "dataset_reused": r["dataset"]["reused"],
                            "images": r["dataset"]["images"], "seed": chain.seed, "split": train["data"]}
    if spec.name != "segmenter":
        data.update(tactile=r["tactile"]["path"], tactile_frames=r["tactile"]["frames"])
    return {
        "model": spec.name, "preset": chain.preset["name"], "label": note, "seed": chain.seed,
        "data": data,
        "recipe": {"entry_point": spec.entry, "experiment": chain.preset[spec.name]["experiment"],
                   "overrides": chain.preset[spec.name]["args"], "hyper_parameters": train["hyper_parameters"],
                   "checkpoint": Path(train["checkpoint"]).name, "steps": train["steps"],
                   "command": train["command"],
                   "dataset_command": r["dataset"]["command"], "tactile_command": r["tactile"]["command"]},
        "training": {"wall_seconds": train["train_seconds"], "stage_seconds": round(
            chain.seconds[f"train_{spec.name}"], 2)},
        "held_out": {**({"label": note} if note else {}), **evaluation},
        "contract": read_contract(Path(export["dir"]) / "model.onnx", spec.contract),
        "export": {"exporter": export["exporter"], "opset": export["opset"], "parity": export["parity"],
                   "files": export["files"]},
        "made_by": chain.command,
    }


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def card_markdown(card: dict[str, Any]) -> str:
    """The card as a short markdown page (the JSON is the source)."""
    lines = [f"# {card['model']} ({card['preset']} preset)", ""]
    if card["label"]:
        lines += [f"**{card['label']}**", ""]
    d, rc, ho = card["data"], card["recipe"], card["held_out"]
    lines += ["## Data", f"- dataset: `{d['dataset']}` ({d['images']} images, "
              f"{'reused' if d['dataset_reused'] else 'rendered by the chain'}), seed {d['seed']}",
              *([f"- tactile frames: `{d['tactile']}` ({d['tactile_frames']} frames)"] if "tactile" in d else []),
              f"- split: {', '.join(f'{k} {_fmt(v)}' for k, v in d['split'].items())}", "",
              "## Recipe", f"- `{rc['entry_point']}` experiment `{rc['experiment']}`, checkpoint `{rc['checkpoint']}` "
              f"({rc['steps']['global_step']} steps, {rc['steps']['epochs']} epochs)",
              *[f"- {k}: {_fmt(v)}" for k, v in rc["hyper_parameters"].items()],
              f"- command: `{rc['command']}`", "",
              "## Training", f"- wall time: {card['training']['wall_seconds']:.1f} s", "",
              "## Held-out metrics" + (f" ({ho['label']})" if ho.get("label") else ""),
              *[f"- {k}: {_fmt(v)}" for k, v in ho.items() if k != "label" and not isinstance(v, dict | list)],
              *[f"- test set `{name}` ({t['n_images']} images, `{t['path']}`): mean IoU {_fmt(t['mean_iou'])}, "
                f"corner error {_fmt(t['corner_px_mean'])} px" for name, t in (ho.get("test_sets") or {}).items()], "",
              "## I/O contract (read from the ONNX metadata)",
              *[f"- {k}: `{v}`" for k, v in card["contract"].items()], "",
              f"Export: {card['export']['exporter']} exporter, opset {card['export']['opset']}, parity max |dp| "
              f"{card['export']['parity']['max_abs_prob_diff']:.2e}. Made by `{card['made_by']}`.", ""]
    return "\n".join(lines)


def write_cards_and_manifest(chain: Chain) -> Path:
    """Write every card, then the manifest last (what certifies the folder); returns the manifest path."""
    from training.checkpoint_io import sha256_file
    from training.models_chain import MODELS

    models: dict[str, Any] = {}
    for spec in MODELS:
        folder = chain.out / spec.name
        card = build_card(chain, spec)
        fileio.write_json(folder / "card.json", card, indent=1, default=str)
        fileio.write_text(folder / "card.md", card_markdown(card))
        models[spec.name] = {
            "card": f"{spec.name}/card.json", "label": chain.preset["note"],
            "files": [{"path": f"{spec.name}/{name}", "sha256": sha256_file(folder / name),
                       "bytes": (folder / name).stat().st_size, "command": chain.command}
                      for name in MANIFEST_FILES]}
    doc = {"preset": chain.preset["name"], "label": chain.preset["note"], "seed": chain.seed,
           "command": chain.command, "models": models}
    path = chain.out / "manifest.yaml"
    fileio.write_text(path, MANIFEST_HEADER + "\n" + yaml.safe_dump(doc, sort_keys=False, width=120))
    return path
