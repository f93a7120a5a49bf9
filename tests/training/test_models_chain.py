"""``make models`` (training.models_chain) end to end at tiny size, and the demo's choice of models.

The chain runs on a toy dataset written without Blender (``--dataset``): six scenes of three wedge
fragments with labelled fracture faces, so the tactile job, the three trainings, the evaluations and
the exports all run for real, at 32-80 px and one epoch each.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from core.materials import MATERIALS

REPO = Path(__file__).resolve().parents[2]

# conf/models/quick.yaml made smaller still: a 80x60 sensor (the tactile tests' size), 32 px networks.
TINY_SWIN = "model.backbone_kwargs={embed_dim:16,depths:[1,1,1,1],num_heads:[1,1,1,1]}"
NO_BAR = "+trainer.enable_progress_bar=false"


def tiny_preset(**changes: object) -> dict:
    doc = yaml.safe_load((REPO / "conf" / "models" / "quick.yaml").read_text())
    doc["name"] = "tiny"
    doc["note"] = "test preset: not a usable model"
    doc["tactile"]["args"] = ["contacts_per_edge=1", "max_frames_per_fragment=2", "material_model=true",
                              "sensor.width_px=80", "sensor.height_px=60", "sensor.mm_per_px=0.25"]
    doc["segmenter"]["args"] = ["logger=csv", "img_size=32", TINY_SWIN, "model.fpn_dim=16", "model.decoder_dims=[8,8]",
                                "data.batch_size=2", "data.num_workers=0", "trainer.max_epochs=2", NO_BAR]
    doc["contact_unet"]["args"] = ["logger=csv", "trainer.max_epochs=1", "data.frame_size=[60,80]",
                                   "input_size=[32,48]", "model.width_mult=0.0625", "data.batch_size=4",
                                   "data.num_workers=0", NO_BAR]
    doc["material"]["args"] = ["logger=csv", "trainer.max_epochs=1", "visual_size=32", "tactile_size=32",
                               "data.num_workers=0", NO_BAR]
    for dotted, value in changes.items():
        section, key = dotted.split("__")
        doc[section][key] = value
    return doc


def write_preset(path: Path, doc: dict) -> Path:
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def toy_scenes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Six toy scenes (hardware.sim.scene_builder) in one dataset, materials cycling through the five."""
    from hardware.sim.scene_builder import write_toy_dataset

    root = tmp_path_factory.mktemp("toy_scenes")
    k = 0
    for i in range(6):
        stem = f"{i:06d}"
        write_toy_dataset(root, np.random.default_rng(i), n_fragments=3, size=(320, 240), focal=350.0, stem=stem)
        meta_path = root / "meta" / f"{stem}.json"
        meta = json.loads(meta_path.read_text())
        for frag in meta["fragments"]:
            frag["material"] = MATERIALS[k % len(MATERIALS)]
            k += 1
        meta_path.write_text(json.dumps(meta))
    return root


@pytest.fixture(scope="module")
def toy_test_scenes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two other toy scenes: a held-out set given with --test-set."""
    from hardware.sim.scene_builder import write_toy_dataset

    root = tmp_path_factory.mktemp("toy_test_scenes")
    for i in range(2):
        write_toy_dataset(root, np.random.default_rng(100 + i), n_fragments=3, size=(320, 240), focal=350.0,
                          stem=f"{i:06d}")
    return root


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.slow
@pytest.mark.train
def test_chain_end_to_end_tiny(toy_scenes: Path, toy_test_scenes: Path, tmp_path: Path,
                               capsys: pytest.CaptureFixture) -> None:
    from core.contracts import decode_metadata
    from training.models_chain import main

    preset = write_preset(tmp_path / "tiny.yaml", tiny_preset())
    out = tmp_path / "models"
    argv = ["--preset", str(preset), "--dataset", str(toy_scenes), "--test-set", f"heldout={toy_test_scenes}",
            "--out", str(out), "--seed", "5"]
    assert main(argv) == 0, capsys.readouterr().err
    first = capsys.readouterr().out
    assert "[13/13] cards + manifest" in first and "skipped" not in first

    # The manifest lists every file with its true sha256 and size, and the command that makes it.
    manifest_path = out / "manifest.yaml"
    manifest = yaml.safe_load(manifest_path.read_text())
    assert manifest["preset"] == "tiny" and manifest["seed"] == 5 and "--seed 5" in manifest["command"]
    assert set(manifest["models"]) == {"segmenter", "contact_unet", "material"}
    for name, entry in manifest["models"].items():
        paths = {f["path"] for f in entry["files"]}
        assert {f"{name}/model.onnx", f"{name}/model.safetensors", f"{name}/card.json", f"{name}/card.md"} <= paths
        for f in entry["files"]:
            assert f["sha256"] == _sha(out / f["path"]) and f["bytes"] == (out / f["path"]).stat().st_size
            assert f["command"].startswith("python -m training.models_chain --preset")

    # Each card carries the contract as the ONNX metadata holds it, the data, the recipe and the label.
    import onnx

    for name, kind in (("segmenter", "segmenter/1"), ("contact_unet", "contact/1"), ("material", "material/1")):
        card = json.loads((out / name / "card.json").read_text())
        props = decode_metadata({p.key: p.value for p in onnx.load(str(out / name / "model.onnx")).metadata_props})
        assert card["contract"]["io_contract"] == kind
        assert all(props[k] == v for k, v in card["contract"].items()), name
        assert card["label"] == card["held_out"]["label"] == "test preset: not a usable model"
        assert card["data"]["dataset"] == str(toy_scenes) and card["data"]["images"] == 6 and card["seed"] == 5
        assert card["training"]["wall_seconds"] > 0 and card["recipe"]["steps"]["global_step"] >= 1
        # checkpoint: last is the final epoch's weights (Lightning alone keeps last.ckpt at the best epoch)
        assert card["recipe"]["checkpoint"] == "last.ckpt"
        assert card["recipe"]["steps"]["epochs"] == card["recipe"]["hyper_parameters"]["trainer.max_epochs"]
        assert "not a usable model" in (out / name / "card.md").read_text()
    seg = json.loads((out / "segmenter" / "card.json").read_text())
    assert seg["contract"]["input_size_hw"] == [32, 32] and seg["recipe"]["hyper_parameters"]["img_size"] == 32
    assert seg["held_out"]["n_images"] == 1 and 0.0 <= seg["held_out"]["mean_iou"] <= 1.0  # round(0.1 * 6)
    # the given held-out set is scored whole (both images), beside the split, on the card and its markdown
    held = seg["held_out"]["test_sets"]["heldout"]
    assert held["n_images"] == 2 and 0.0 <= held["mean_iou"] <= 1.0 and held["path"] == str(toy_test_scenes)
    assert "test set `heldout` (2 images" in (out / "segmenter" / "card.md").read_text()
    assert f"--test-set heldout={toy_test_scenes}" in manifest["command"]
    contact = json.loads((out / "contact_unet" / "card.json").read_text())
    assert contact["contract"]["frame_size_hw"] == [60, 80] and contact["contract"]["input_size_hw"] == [32, 48]
    material = json.loads((out / "material" / "card.json").read_text())
    assert material["contract"]["crop_margin"] == 0.1 and material["contract"]["class_names"] == list(MATERIALS)
    assert material["held_out"]["accuracy"] is not None

    # A rerun skips every finished stage and rewrites the same manifest.
    records = {p.name: p.stat().st_mtime_ns for p in (out / ".work" / "tiny" / "stages").glob("*.json")}
    before = manifest_path.read_bytes()
    assert main(argv) == 0
    second = capsys.readouterr().out
    assert second.count("skipped (finished") == 12 and "rerun" not in second
    assert manifest_path.read_bytes() == before
    assert {p.name: p.stat().st_mtime_ns for p in (out / ".work" / "tiny" / "stages").glob("*.json")} == records

    # A training stage killed part-way resumes from its latest epoch: a leftover <run>.partial of the same
    # stage config (its stamp and resume/resume.ckpt) is picked up, not thrown away.
    work = out / ".work" / "tiny"
    steps = json.loads((work / "stages" / "train_segmenter.json").read_text())["result"]["steps"]
    (work / "runs" / "segmenter").rename(work / "runs" / "segmenter.partial")
    (work / "stages" / "train_segmenter.json").unlink()
    assert main(argv) == 0
    assert "resuming segmenter from" in capsys.readouterr().out
    rec = json.loads((work / "stages" / "train_segmenter.json").read_text())["result"]
    assert rec["resumed"] is True and rec["steps"] == steps  # max_epochs was reached: nothing more to train
    again = yaml.safe_load(manifest_path.read_text())["models"]["segmenter"]["files"]
    weights = {f["path"]: f["sha256"] for f in manifest["models"]["segmenter"]["files"] if "card" not in f["path"]}
    assert {f["path"]: f["sha256"] for f in again if "card" not in f["path"]} == weights  # the same weights

    # Changed touches and material recipe: the tactile frames are made again from nothing (the tactile job
    # refuses to resume into frames of another config) and every stage downstream of them reruns.
    frames_before = json.loads((out / "material" / "card.json").read_text())["data"]["tactile_frames"]
    args = tiny_preset()["tactile"]["args"]
    changed = tiny_preset(tactile__args=[a.replace("max_frames_per_fragment=2", "max_frames_per_fragment=1")
                                         for a in args],
                          material__args=[*tiny_preset()["material"]["args"], "label_smoothing=0.1"])
    write_preset(preset, changed)
    assert main(argv) == 0
    third = capsys.readouterr().out
    assert third.count("skipped (finished") == 5 and "tactile_dataset): rerun (args changed)" in third
    assert "(made with the old config)" in third and "train material (training.train_material): rerun (args" in third
    material = json.loads((out / "material" / "card.json").read_text())
    assert material["recipe"]["hyper_parameters"]["label_smoothing"] == 0.1
    assert 0 < material["data"]["tactile_frames"] < frames_before

    # A damaged stage record is refused with one line naming the file and the field.
    rec = out / ".work" / "tiny" / "stages" / "train_segmenter.json"
    doc = json.loads(rec.read_text())
    doc["config_hash"] = 17
    rec.write_text(json.dumps(doc))
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "train_segmenter.json: field 'config_hash'" in err[0]

    # Another preset's models in --out are not replaced without --force.
    other = write_preset(tmp_path / "other.yaml", {**changed, "name": "other"})
    assert main(["--preset", str(other), "--dataset", str(toy_scenes), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "manifest.yaml field 'preset' is 'tiny'" in err[0]


@pytest.mark.parametrize(("change", "field"), [
    ({"segmenter__epochs": 3}, "segmenter.epochs: unknown field"),
    ({"segmenter__args": "trainer.max_epochs=1"}, "segmenter.args: must be a list"),
    ({"material__args": ["data.root=/elsewhere"]}, "material.args[0]: data.root is set by the chain"),
    ({"contact_unet__experiment": "no_such"}, "contact_unet.experiment: 'no_such' is not in conf/experiment/"),
    ({"segmenter__checkpoint": "middle"}, "segmenter.checkpoint: must be best or last"),
    # checked before anything renders: composed as each command would, then each command's own checks
    ({"segmenter__args": ["trainer.max_epoch=1"]}, "segmenter.args: Could not override 'trainer.max_epoch'"),
    ({"material__args": ["optim.lr=-1"]}, "material.args: optim.lr=-1: must be a finite number > 0"),
    ({"dataset__generate": ["num_images=0"]}, "dataset.generate: num_images"),
    ({"dataset__test_sets": {"bg": ["seed=3"]}}, "dataset.test_sets.bg[0]: seed is set by the chain"),
    ({"dataset__test_sets": {"bg": ["num_images=-2"]}}, "dataset.test_sets.bg: num_images"),
])
def test_bad_preset_is_one_line_naming_the_field(tmp_path: Path, capsys: pytest.CaptureFixture, change: dict,
                                                 field: str) -> None:
    from training.models_chain import main

    good = write_preset(tmp_path / "good.yaml", tiny_preset())
    from training.models_chain import load_preset

    load_preset(str(good))  # negative control: the unchanged preset is accepted
    bad = write_preset(tmp_path / "bad.yaml", tiny_preset(**change))
    assert main(["--preset", str(bad), "--out", str(tmp_path / "models")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and field in err[0], err
    assert not (tmp_path / "models").exists()


def test_shipped_presets_load_and_compose(tmp_path: Path) -> None:
    from training.models_chain import Chain, load_preset

    quick, qpath = load_preset("quick")
    cpu, cpath = load_preset("cpu")
    assert quick["note"] and "not a usable model" in quick["note"] and cpu["note"] is None
    assert "num_images=1500" in cpu["dataset"]["generate"]
    for preset, path in ((quick, qpath), (cpu, cpath)):  # every stage's overrides compose and pass their checks
        Chain(preset, path, tmp_path / "models", tmp_path / "work", 0, None, "cmd").preflight()
    assert not (tmp_path / "models").exists() and not (tmp_path / "work").exists()


# ------------------------------------------------------------------------------------------ the demo


def fake_models(root: Path) -> Path:
    """A models/ folder with a manifest whose sha256 match (the demo only reads paths and hashes here)."""
    files = {}
    for name in ("segmenter", "material", "contact_unet"):
        path = root / name / "model.onnx"
        path.parent.mkdir(parents=True)
        path.write_bytes(name.encode())
        files[name] = {"files": [{"path": f"{name}/model.onnx", "sha256": _sha(path), "bytes": path.stat().st_size,
                                  "command": "python -m training.models_chain --preset quick"}]}
    (root / "manifest.yaml").write_text(yaml.safe_dump({"preset": "quick", "label": "quick preset: not a usable model",
                                                        "models": files}))
    return root


def test_demo_uses_learned_models_when_the_manifest_exists(tmp_path: Path) -> None:
    from hardware.demo import models_header, parse_args, select_models
    from hardware.errors import RigConfigError

    models = fake_models(tmp_path / "models")
    a = parse_args(["--models-dir", str(models)])
    chosen = select_models(a)
    assert chosen["source"] == "manifest" and chosen["preset"] == "quick"
    assert a.model == str((models / "segmenter" / "model.onnx").resolve())
    assert a.material_model.endswith("material/model.onnx") and a.contact_model.endswith("contact_unet/model.onnx")
    assert chosen["segmenter"]["sha256"] == _sha(models / "segmenter" / "model.onnx")
    report = {"source": "manifest", "manifest": chosen["manifest"], "preset": "quick", "label": chosen["label"],
              **{k: chosen[k] for k in ("segmenter", "classifier", "contact_unet")}}
    header = models_header(report)
    assert header[0].startswith("models: LEARNED") and chosen["segmenter"]["sha256"] in header[1]

    # --oracle keeps the oracle; so does a missing manifest (the demo's old default) and --mask-noise-mm.
    a = parse_args(["--models-dir", str(models), "--oracle"])
    assert select_models(a)["source"] == "oracle" and a.model is None and a.material_model is None
    a = parse_args(["--models-dir", str(tmp_path / "none")])
    assert select_models(a)["source"] == "oracle" and a.model is None
    a = parse_args(["--models-dir", str(models), "--mask-noise-mm", "0.5"])
    assert select_models(a)["source"] == "oracle"
    # A model flag wins over the manifest (the existing flags keep their meaning).
    a = parse_args(["--models-dir", str(models), "--model", "seg.onnx"])
    assert select_models(a)["source"] == "flags" and a.model == "seg.onnx" and a.material_model is None
    with pytest.raises(RigConfigError, match="--oracle: cannot be combined"):
        select_models(parse_args(["--models-dir", str(models), "--oracle", "--model", "seg.onnx"]))

    # A file that no longer matches its manifest entry is refused, naming it.
    (models / "material" / "model.onnx").write_bytes(b"changed")
    with pytest.raises(RigConfigError, match=r"material/model.onnx: sha256 .* differs"):
        select_models(parse_args(["--models-dir", str(models)]))
