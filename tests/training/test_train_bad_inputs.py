"""Bad inputs to the training CLIs, tried as a new user would (issue 15): predict, evaluate, export,
export_material and the three train entry points.

Each case asserts exit code 2 (or the documented TransFragInputError for the library functions), one
``error: ...`` line on stderr naming the flag, field or file, and that nothing was left on disk: no output
folder, no half-written result, no temporary file. Models are tiny and random-init; nothing is trained
(``Trainer.fit`` is replaced by a tripwire, so a check that only fires during training fails the test).
"""
from __future__ import annotations

import io
import json
from collections.abc import Callable
from contextlib import redirect_stderr
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import torch

from training.errors import TransFragInputError

CONF_DIR = str(Path(__file__).resolve().parents[2] / "conf")

RNG_SEED = 15


# --- shared fixtures -------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def assets(tmp_path_factory: pytest.TempPathFactory, save_tiny_checkpoint) -> dict[str, Path]:
    """A tiny checkpoint, variants of it broken in one way each, images and a small toy dataset."""
    from safetensors.torch import save_file

    from training.datamodules.toy import make_toy_dataset

    d = tmp_path_factory.mktemp("bad_inputs")
    rng = np.random.default_rng(RNG_SEED)
    ckpt = save_tiny_checkpoint(d / "tiny.ckpt", 5)
    (d / "random.safetensors").write_bytes(rng.bytes(4096))
    (d / "random.ckpt").write_bytes(rng.bytes(4096))
    (d / "truncated.ckpt").write_bytes(ckpt.read_bytes()[: ckpt.stat().st_size // 2])
    save_file({"w": torch.zeros(2)}, str(d / "badmeta.safetensors"), metadata={"hyper_parameters": "{not json"})
    save_file({"w": torch.zeros(2)}, str(d / "nomodel.safetensors"), metadata={"hyper_parameters": "{}"})
    bad = torch.load(ckpt, weights_only=True)
    bad["hyper_parameters"]["postprocess"] = {"threshold": 5.0}
    torch.save(bad, d / "threshold5.ckpt")
    img_dir = d / "images"
    img_dir.mkdir()
    cv2.imwrite(str(img_dir / "a.png"), rng.integers(0, 255, (40, 40, 3), dtype=np.uint8))
    (d / "empty_dir").mkdir()
    (d / "corrupt.png").write_bytes(b"\x89PNG\r\n\x1a\n" + rng.bytes(200))
    (d / "a_file").write_text("not a folder")
    mixed = d / "mixed"  # one good image, then one that is not an image at all
    mixed.mkdir()
    cv2.imwrite(str(mixed / "a.png"), rng.integers(0, 255, (40, 40, 3), dtype=np.uint8))
    (mixed / "b.png").write_bytes(rng.bytes(300))
    # 247 characters: <stem>_mask.png is 256 bytes, one more than a file name may have (fault 8)
    long_dir = d / "long"
    long_dir.mkdir()
    cv2.imwrite(str(long_dir / ("x" * 247 + ".png")), rng.integers(0, 255, (40, 40, 3), dtype=np.uint8))
    (d / "bad.json").write_text("{not json")
    (d / "list.json").write_text("[1, 2]")
    suite = d / "suite"
    suite.mkdir()
    (suite / "testsets.json").write_text("{broken")
    toy = make_toy_dataset(d / "toy", "ours", n=4, size=(32, 32), seed=3)
    return {"dir": d, "ckpt": ckpt, "img": img_dir / "a.png", "img_dir": img_dir, "long": long_dir, "toy": toy,
            "suite": suite}


def _error_line(err: str, *needles: str) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("error: "), err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], f"{n!r} not in {lines[0]!r}"


def _nothing_left(path: Path) -> None:
    """The output folder was not created, or holds nothing (no temp file either)."""
    assert not path.exists() or list(path.rglob("*")) == [], sorted(path.rglob("*"))


# --- training.predict ------------------------------------------------------------------------------------------

# (id, argv builder, needles): the builder gets the assets and the output folder.
Argv = Callable[[dict[str, Path], Path], list[str]]


def _predict(ckpt: str = "ckpt", inp: str = "img", *extra: str) -> Argv:
    def build(a: dict[str, Path], out: Path) -> list[str]:
        c = str(a[ckpt]) if ckpt in a else str(a["dir"] / ckpt)
        i = str(a[inp]) if inp in a else str(a["dir"] / inp)
        return ["--checkpoint", c, "--input", i, "--out", str(out), *extra]

    return build


PREDICT_CASES: list[tuple[str, Argv, list[str]]] = [
    # fault 7: a threshold outside (0, 1) ran and reported 0 fragments
    ("threshold_nan", _predict("ckpt", "img", "--threshold", "nan"), ["--threshold"]),
    ("threshold_5", _predict("ckpt", "img", "--threshold", "5"), ["--threshold"]),
    ("threshold_0", _predict("ckpt", "img", "--threshold", "0"), ["--threshold"]),
    ("threshold_1", _predict("ckpt", "img", "--threshold", "1"), ["--threshold"]),
    ("threshold_negative", _predict("ckpt", "img", "--threshold", "-0.5"), ["--threshold"]),
    ("threshold_inf", _predict("ckpt", "img", "--threshold", "inf"), ["--threshold"]),
    ("stored_threshold_5", _predict("threshold5.ckpt"), ["threshold5.ckpt", "threshold"]),
    # tracebacks: random bytes where a checkpoint should be
    ("random_safetensors", _predict("random.safetensors"), ["random.safetensors"]),
    ("random_ckpt", _predict("random.ckpt"), ["random.ckpt"]),
    ("truncated_ckpt", _predict("truncated.ckpt"), ["truncated.ckpt"]),
    ("safetensors_bad_metadata", _predict("badmeta.safetensors"), ["badmeta.safetensors", "hyper_parameters"]),
    ("safetensors_no_model", _predict("nomodel.safetensors"), ["nomodel.safetensors", "model"]),
    ("missing_checkpoint", _predict("nope.ckpt"), ["nope.ckpt"]),
    ("missing_input", _predict("ckpt", "nope.png"), ["--input", "nope.png"]),
    ("empty_input_dir", _predict("ckpt", "empty_dir"), ["--input", "empty_dir"]),
    ("corrupt_image", _predict("ckpt", "corrupt.png"), ["corrupt.png"]),
    ("folder_with_one_bad_image", _predict("ckpt", "mixed"), ["b.png"]),
    ("device_bogus", _predict("ckpt", "img", "--device", "gpu0"), ["--device"]),
    ("device_missing_cuda", _predict("ckpt", "img", "--device", "cuda:99"), ["--device"]),
    # fault 8: the mask could not be written and predict still exited 0
    ("mask_unwritable", _predict("ckpt", "long"), ["_mask.png"]),
]


@pytest.mark.parametrize(("argv", "needles"), [c[1:] for c in PREDICT_CASES], ids=[c[0] for c in PREDICT_CASES])
def test_predict_bad_input(assets: dict[str, Path], tmp_path: Path, argv: Argv, needles: list[str]) -> None:
    from training import predict

    out = tmp_path / "pred"
    err = io.StringIO()
    with redirect_stderr(err):
        rc = predict.main(argv(assets, out))
    assert rc == 2, err.getvalue()
    _error_line(err.getvalue(), *needles)
    _nothing_left(out)


def test_predict_out_is_a_file(assets: dict[str, Path]) -> None:
    from training import predict

    target = assets["dir"] / "a_file"
    err = io.StringIO()
    with redirect_stderr(err):
        rc = predict.main(["--checkpoint", str(assets["ckpt"]), "--input", str(assets["img"]), "--out", str(target)])
    assert rc == 2
    _error_line(err.getvalue(), "--out", "a_file")
    assert target.read_text() == "not a folder"


# --- training.evaluate -----------------------------------------------------------------------------------------

def _evaluate(*extra: str, model: bool = True, test_set: bool = True) -> Argv:
    def build(a: dict[str, Path], out: Path) -> list[str]:
        args = [s.replace("{dir}", str(a["dir"])) for s in extra]
        if model:
            args += ["--model", f"tiny={a['ckpt']}"]
        if test_set:
            args += ["--test-set", f"toy={a['toy']}"]
        return [*args, "--out", str(out)]

    return build


EVALUATE_CASES: list[tuple[str, Argv, list[str]]] = [
    ("max_images_zero", _evaluate("--max-images", "0"), ["--max-images"]),
    ("max_images_negative", _evaluate("--max-images", "-1"), ["--max-images"]),
    ("test_set_missing_dir", _evaluate("--test-set", "gone={dir}/gone"), ["--test-set", "gone"]),
    ("test_set_without_samples", _evaluate("--test-set", "e={dir}/empty_dir"), ["--test-set e", "empty_dir"]),
    ("split_seed_negative", _evaluate("--split", "test", "--split-seed", "-1"), ["--split-seed"]),
    ("model_missing_file", _evaluate("--model", "other={dir}/nope.ckpt"), ["--model", "nope.ckpt"]),
    ("model_without_name", _evaluate("--model", "{dir}/tiny.ckpt"), ["--model"]),
    ("random_checkpoint", _evaluate("--model", "r={dir}/random.safetensors", model=False), ["random.safetensors"]),
    ("no_model", _evaluate(model=False), ["--model"]),
    ("suite_broken_json", _evaluate("--suite", "{dir}/suite"), ["--suite", "testsets.json"]),
    ("models_from_broken_json", _evaluate("--models-from", "{dir}/bad.json"), ["--models-from", "bad.json"]),
    ("models_from_not_object", _evaluate("--models-from", "{dir}/list.json"), ["--models-from", "list.json"]),
    ("group_unknown_set", _evaluate("--group", "g=toy,nope"), ["--group", "nope"]),
]


@pytest.mark.parametrize(("argv", "needles"), [c[1:] for c in EVALUATE_CASES], ids=[c[0] for c in EVALUATE_CASES])
def test_evaluate_bad_input(assets: dict[str, Path], tmp_path: Path, argv: Argv, needles: list[str]) -> None:
    from training import evaluate

    out = tmp_path / "rep"
    err = io.StringIO()
    with redirect_stderr(err):
        rc = evaluate.main(argv(assets, out))
    assert rc == 2, err.getvalue()
    _error_line(err.getvalue(), *needles)
    _nothing_left(out)


def test_evaluate_out_is_a_file(assets: dict[str, Path]) -> None:
    from training import evaluate

    target = assets["dir"] / "a_file"
    err = io.StringIO()
    with redirect_stderr(err):
        rc = evaluate.main(["--model", f"t={assets['ckpt']}", "--test-set", f"toy={assets['toy']}",
                            "--out", str(target)])
    assert rc == 2
    _error_line(err.getvalue(), "--out", "a_file")
    assert target.read_text() == "not a folder"


# --- training.export / training.export_material (library functions: TransFragInputError) -----------------------

EXPORT_CASES: list[tuple[str, dict[str, Any], list[str]]] = [
    ("threshold_5", {"threshold": 5.0}, ["threshold"]),
    ("threshold_nan", {"threshold": float("nan")}, ["threshold"]),
    ("deform_impl_bogus", {"deform_impl": "cuda"}, ["deform_impl"]),
    ("opset_too_old", {"opset": 5}, ["opset"]),
    ("opset_string", {"opset": "19"}, ["opset"]),
    ("opset_without_deformconv", {"opset": 18}, ["opset", "DeformConv"]),
    ("parity_unknown_key", {"parity": {"tolerance": 1.0}}, ["parity.tolerance"]),
    ("parity_negative_atol", {"parity": {"atol": -1.0}}, ["parity.atol"]),
    ("postprocess_unknown_key", {"postprocess": {"min_area": 3}}, ["postprocess", "min_area"]),
    ("postprocess_negative_area", {"postprocess": {"min_fragment_area": -1}}, ["postprocess.min_fragment_area"]),
    ("random_safetensors", {"checkpoint": "random.safetensors"}, ["random.safetensors"]),
    ("missing_checkpoint", {"checkpoint": "nope.ckpt"}, ["nope.ckpt"]),
    ("out_dir_under_a_file", {"out_dir": "a_file/sub"}, ["a_file"]),
]


@pytest.mark.parametrize(("kwargs", "needles"), [c[1:] for c in EXPORT_CASES], ids=[c[0] for c in EXPORT_CASES])
def test_export_bad_input(assets: dict[str, Path], tmp_path: Path, kwargs: dict[str, Any], needles: list[str]
                          ) -> None:
    from training.export import export

    kw = dict(kwargs)
    ckpt = assets["dir"] / kw.pop("checkpoint") if "checkpoint" in kw else assets["ckpt"]
    out = assets["dir"] / kw.pop("out_dir") if "out_dir" in kw else tmp_path / "exp"
    with pytest.raises(TransFragInputError) as ei:
        export(ckpt, out, **kw)
    msg = str(ei.value)
    assert "\n" not in msg and all(n in msg for n in needles), msg
    _nothing_left(out)


MATERIAL_EXPORT_CASES: list[tuple[str, list[str], list[str]]] = [
    ("segmentation_checkpoint", [], ["not a material_fusion model"]),
    ("opset_too_old", ["--opset", "3"], ["opset"]),
    ("atol_negative", ["--atol", "-1"], ["parity.atol"]),
    ("atol_nan", ["--atol", "nan"], ["parity.atol"]),
    ("atol_override", ["parity.atol=-1"], ["parity.atol"]),
    ("exporter_bogus", ["exporter=onnxruntime"], ["exporter"]),
    ("parity_unknown_key", ["+parity.max_mask_disagreement=0.1"], ["parity.max_mask_disagreement"]),
]


@pytest.mark.parametrize(("extra", "needles"), [c[1:] for c in MATERIAL_EXPORT_CASES],
                         ids=[c[0] for c in MATERIAL_EXPORT_CASES])
def test_export_material_bad_input(assets: dict[str, Path], tmp_path: Path, extra: list[str], needles: list[str]
                                   ) -> None:
    from training import export_material

    out, run_dir = tmp_path / "mexp", tmp_path / "hydra_run"
    err = io.StringIO()
    with redirect_stderr(err), pytest.raises(SystemExit) as ei:
        export_material.main(["--checkpoint", str(assets["ckpt"]), "--out", str(out), *extra,
                              f"hydra.run.dir={run_dir}"])
    assert ei.value.code == 2
    _error_line(err.getvalue(), *needles)
    _nothing_left(out)
    assert not run_dir.exists(), sorted(run_dir.rglob("*"))  # Hydra's run dir is removed after a refusal


def test_export_material_random_bytes(assets: dict[str, Path], tmp_path: Path) -> None:
    from training import export_material

    err = io.StringIO()
    with redirect_stderr(err), pytest.raises(SystemExit) as ei:
        export_material.main([f"checkpoint={assets['dir'] / 'random.ckpt'}", f"out_dir={tmp_path / 'm'}",
                              f"hydra.run.dir={tmp_path / 'hydra_run'}"])
    assert ei.value.code == 2
    _error_line(err.getvalue(), "random.ckpt")
    _nothing_left(tmp_path / "m")


# --- train entry points: errors before anything is built or trained ---------------------------------------------

TRAIN_CASES: list[tuple[str, str, list[str], list[str]]] = [
    # (id, config name, overrides, needles)
    ("lr_negative", "train", ["optim.lr=-1"], ["optim.lr"]),
    ("lr_nan", "train", ["optim.lr=nan"], ["optim.lr"]),
    ("lr_zero", "train", ["optim.lr=0"], ["optim.lr"]),
    ("weight_decay_negative", "train", ["optim.weight_decay=-0.1"], ["optim.weight_decay"]),
    ("optim_unknown", "train", ["optim.name=sgd"], ["optim.name"]),
    ("scheduler_unknown", "train", ["optim.scheduler=step"], ["optim.scheduler"]),
    ("loss_unknown", "train", ["loss.name=focal"], ["loss.name"]),
    ("model_unknown", "train", ["model.name=unet"], ["model.name"]),
    ("crop_scale_min_gt_max", "train", ["data.augment.crop_scale=[1.0,0.5]"], ["data.augment.crop_scale"]),
    ("blur_sigma_min_gt_max", "train", ["data.augment.blur_sigma=[2.0,0.1]"], ["data.augment.blur_sigma"]),
    ("hflip_not_probability", "train", ["data.augment.hflip=2"], ["data.augment.hflip"]),
    ("min_epochs_gt_max", "train", ["trainer.max_epochs=2", "+trainer.min_epochs=5"], ["trainer.min_epochs"]),
    ("max_epochs_zero", "train", ["trainer.max_epochs=0"], ["trainer.max_epochs"]),
    ("max_epochs_unlimited", "train", ["trainer.max_epochs=-1"], ["trainer.max_epochs"]),
    ("batch_size_zero", "train", ["data.batch_size=0"], ["data.batch_size"]),
    ("num_workers_negative", "train", ["data.num_workers=-1"], ["data.num_workers"]),
    ("threshold_out_of_range", "train", ["threshold=1.5"], ["threshold"]),
    ("seed_negative", "train", ["seed=-1"], ["seed"]),
    ("img_size_zero", "train", ["img_size=0"], ["img_size"]),
    ("postprocess_negative_area", "train", ["postprocess.min_fragment_area=-5"], ["postprocess.min_fragment_area"]),
    ("data_root_null", "train", ["data.root=null"], ["data.root"]),
    ("data_root_missing", "train", ["data.root=/nonexistent/transfrag"], ["data.root", "does not exist"]),
    ("resume_missing_checkpoint", "train", ["ckpt_path=/nonexistent/last.ckpt"], ["ckpt_path"]),
    ("fpn_dim_negative", "train", ["model.fpn_dim=-4"], ["model.fpn_dim"]),
    ("deform_at_bogus", "train", ["model.deform_at=middle"], ["model.deform_at"]),
    ("deform_impl_bogus", "train", ["model.deform_impl=cuda"], ["model.deform_impl"]),
    ("backbone_unknown", "train", ["model.backbone=swin_nope"], ["model.backbone"]),
    ("tversky_alpha_negative", "train", ["loss.tversky.alpha=-1"], ["loss.tversky.alpha"]),
    ("trainer_precision_bogus", "train", ["trainer.precision=13"], ["Trainer", "Precision 13"]),
    ("tactile_input_size_tiny", "train_tactile", ["input_size=[10,10]"], ["data.input_size"]),
    ("tactile_width_mult_zero", "train_tactile", ["model.width_mult=0"], ["model.width_mult"]),
    ("material_variant_unknown", "train_material", ["model.variant=both"], ["model.variant"]),
    ("tactile_lr_negative", "train_tactile", ["optim.lr=-1"], ["optim.lr"]),
    ("tactile_data_root_missing", "train_tactile", ["data.root=/nonexistent/tactile"], ["data.root"]),
    ("material_optim_adamw", "train_material", ["optim.name=adamw"], ["optim.name"]),
    ("material_lr_scale_zero", "train_material", ["optim.lr_scale.head=0"], ["optim.lr_scale.head"]),
    ("material_label_smoothing_1", "train_material", ["label_smoothing=1.0"], ["label_smoothing"]),
    ("material_tactile_dropout", "train_material", ["data.tactile_dropout=1.5"], ["data.tactile_dropout"]),
    ("material_plateau_factor", "train_material", ["optim.plateau.factor=2"], ["optim.plateau.factor"]),
]

SMOKE = {"train": "smoke", "train_tactile": "tactile_smoke", "train_material": "material_smoke"}
ENTRY = {"train": "training.train", "train_tactile": "training.train_tactile",
         "train_material": "training.train_material"}


@pytest.mark.parametrize(("config", "overrides", "needles"), [c[1:] for c in TRAIN_CASES],
                         ids=[c[0] for c in TRAIN_CASES])
def test_train_bad_config_fails_before_training(assets: dict[str, Path], tmp_path: Path, monkeypatch, config: str,
                                                 overrides: list[str], needles: list[str]) -> None:
    import importlib

    import lightning as L
    from hydra import compose, initialize_config_dir

    from training.runner import cli

    def tripwire(*_a: Any, **_k: Any) -> None:
        raise AssertionError("training started: the bad value was not caught up front")

    monkeypatch.setattr(L.Trainer, "fit", tripwire)
    out = tmp_path / "run"
    base = [f"experiment={SMOKE[config]}", f"data.root={assets['toy']}", "logger=csv"]
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name=config, overrides=[*base, *overrides, f"paths.output_dir={out}"])
    err = io.StringIO()
    with redirect_stderr(err), pytest.raises(SystemExit) as ei:
        cli(importlib.import_module(ENTRY[config]).run, cfg)
    assert ei.value.code == 2
    _error_line(err.getvalue(), *needles)
    _nothing_left(out)


def test_good_config_passes_validation(assets: dict[str, Path], tmp_path: Path) -> None:
    """The shipped smoke configs are valid: the checks refuse bad values only."""
    from hydra import compose, initialize_config_dir

    from training.runner import validate_config

    for config, exp in SMOKE.items():
        with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
            cfg = compose(config_name=config, overrides=[f"experiment={exp}", f"data.root={assets['toy']}",
                                                         f"paths.output_dir={tmp_path}"])
        validate_config(cfg)


def test_predict_writes_all_three_files(assets: dict[str, Path], tmp_path: Path) -> None:
    """The checked writers still write: mask, overlay and JSON, and no temporary file next to them."""
    from training import predict

    out = tmp_path / "ok"
    assert predict.main(["--checkpoint", str(assets["ckpt"]), "--input", str(assets["img_dir"]),
                         "--out", str(out), "--threshold", "0.5"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["a.json", "a_mask.png", "a_overlay.png"]
    assert json.loads((out / "a.json").read_text())["postprocess"]["threshold"] == 0.5
    assert cv2.imread(str(out / "a_mask.png"), cv2.IMREAD_UNCHANGED).shape == (40, 40)


# --- ONNX runtimes (library classes: TransFragInputError) ------------------------------------------------------

def test_onnx_runtimes_refuse_random_bytes_with_the_file(assets: dict[str, Path]) -> None:
    from training.infer.material_onnx import MaterialClassifier
    from training.infer.onnx_runner import OnnxSegmenter

    bad = assets["dir"] / "random.onnx"
    bad.write_bytes(np.random.default_rng(RNG_SEED + 1).bytes(2048))
    for make in (OnnxSegmenter, MaterialClassifier):
        with pytest.raises(TransFragInputError) as ei:
            make(bad)
        assert "\n" not in str(ei.value) and "random.onnx" in str(ei.value), str(ei.value)
        with pytest.raises(TransFragInputError, match="no such file"):
            make(assets["dir"] / "nope.onnx")


# --- the real command lines (Hydra): one line on stderr, exit 2, no run folder left ---------------------------

@pytest.mark.slow
@pytest.mark.parametrize(("argv", "needle"), [
    (["training.train", "experiment=smoke", "optim.lr=-1"], "optim.lr"),
    (["training.export"], "checkpoint"),  # checkpoint=??? (mandatory, not given)
    (["training.export", "checkpoint={ckpt}", "threshold=nan"], "threshold"),
])
def test_hydra_cli_bad_value(assets: dict[str, Path], tmp_path: Path, argv: list[str], needle: str) -> None:
    import subprocess
    import sys

    run_dir = tmp_path / "hydra_run"
    args = [a.replace("{ckpt}", str(assets["ckpt"])) for a in argv]
    if args[0] == "training.train":
        args.append(f"data.root={assets['toy']}")
    proc = subprocess.run([sys.executable, "-m", *args, f"hydra.run.dir={run_dir}"], capture_output=True, text=True,
                          cwd=tmp_path, timeout=300)
    assert proc.returncode == 2, proc.stderr[-2000:]
    _error_line(proc.stderr, needle)
    assert not run_dir.exists(), sorted(run_dir.rglob("*"))
