"""``make models``: render (or reuse) a dataset, simulate its touches, train, evaluate and export the three
networks into ``models/`` with a card each and one ``models/manifest.yaml``.

    python -m training.models_chain [--preset quick|cpu|FILE.yaml] [--dataset DIR] [--test-set NAME=DIR ...]
                                    [--out models] [--seed N] [--work DIR] [--force]

Presets live in ``conf/models/`` (quick: minutes, not usable models; cpu: the hours-long CPU recipe),
read and checked by ``training.model_presets``.
Stages, in order: ``dataset`` (``datagen.generate``, or ``--dataset DIR`` as it is), ``tactile``
(``datagen.tactile_dataset``), one ``test_set_<name>`` per held-out segmentation set of the preset's
``dataset.test_sets`` (rendered with seed + 1, + 2, ... in the preset's order, or ``--test-set NAME=DIR`` as it
is), then per network (segmenter, contact_unet, material) ``train``, ``evaluate``
on the held-out test split (the segmenter on every test set too) and ``export`` to ONNX; last the cards and
the manifest (``training.model_cards``).

Resuming: each finished stage leaves a record ``<work>/stages/<stage>.json`` (written atomically, last) holding
the hash of everything the stage depends on: its preset section, the seed, and the hashes of
the stages it reads. A rerun skips a stage whose record matches and whose outputs exist, and reruns it
(and so everything downstream) when anything it depends on changed. The generator and the tactile job
resume by themselves (finished images and frames are kept), and start from an empty folder when their own
settings changed (they refuse to mix two configs); a training run is built under
``<run>.partial`` and renamed when it is complete, and a killed one resumes from its latest epoch when rerun
with the same config (the cpu preset's hours outlive one sitting); the exporters publish their files atomically.

Datagen stages run as subprocesses (bpy lives there); training, evaluation and export run in this
process through the entry points' own ``run`` / ``export`` functions with the same Hydra overrides the
command lines take (each card gives the equivalent command).
"""
from __future__ import annotations

import argparse
import hashlib
import importlib
import json
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from core import cli
from training import fileio
from training.errors import TransFragInputError
from training.model_presets import CONF, REPO, check_out_dir, load_preset

CHAIN_VERSION = 2  # bump when a stage's recipe changes in code: it is part of every stage hash


class ChainError(RuntimeError):
    """A stage failed (a subprocess exit, a failed parity check): one line, exit 1."""


@dataclass(frozen=True)
class ModelSpec:
    """What differs between the three networks' train / evaluate / export stages."""

    name: str                  # preset section and folder under --out
    entry: str                 # the training entry point (its ``run(cfg)`` is called)
    config_name: str           # its conf/*.yaml
    data: Callable[[Chain], list[str]]  # the data overrides the chain sets
    fixed: tuple[str, ...]     # test on, the entry point's own export off (the chain exports into --out)
    hyper: tuple[str, ...]     # key hyper-parameters shown on the card
    contract: str              # core.contracts class name read back from the ONNX


_COMMON_HYPER = ("model.name", "data.batch_size", "optim.name", "optim.lr", "optim.scheduler", "optim.weight_decay",
                 "trainer.max_epochs", "trainer.max_steps", "trainer.max_time")
MODELS = (
    ModelSpec("segmenter", "training.train", "train", lambda c: [f"data.root={c.dataset}"], ("test_after_fit=true",),
              ("img_size", "model.backbone", "loss.name", *_COMMON_HYPER), "SegmenterContract"),
    ModelSpec("contact_unet", "training.train_tactile", "train_tactile", lambda c: [f"data.root={c.tactile}"],
              ("test_after_fit=true", "export_after_fit=false"),
              ("input_size", "use_difference", "model.width_mult", "loss.name", *_COMMON_HYPER), "ContactContract"),
    ModelSpec("material", "training.train_material", "train_material",
              lambda c: [f"data.root={c.dataset}", f"data.tactile_root={c.tactile}"],
              ("test_after_fit=true", "export.after_fit=false"),
              ("model.variant", "model.backbone", "model.tactile_norm", "visual_size", "tactile_size",
               "optim.lr_scale", "label_smoothing", *_COMMON_HYPER), "MaterialContract"),
)


# --------------------------------------------------------------------------------------------- records


def config_hash(config: Any) -> str:
    return hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()[:16]


def read_record(path: Path) -> dict[str, Any] | None:
    """A stage's record, or None when the stage never finished; a damaged record is one line naming it."""
    if not path.is_file():
        return None
    try:
        rec = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise TransFragInputError(f"{path}: stage record cannot be read ({cli.one_line(e)}); delete it to rerun "
                                  "the stage") from None
    if not isinstance(rec, dict):
        raise TransFragInputError(f"{path}: stage record must be a JSON object; delete it to rerun the stage")
    for key, kind in (("config_hash", str), ("config", dict), ("result", dict), ("seconds", int | float)):
        if not isinstance(rec.get(key), kind):
            raise TransFragInputError(f"{path}: field '{key}' is missing or malformed; delete the file to rerun "
                                      "the stage")
    return rec


def changed_fields(old: Any, new: Any, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two stage configs (what a rerun log names)."""
    if isinstance(old, dict) and isinstance(new, dict):
        out: list[str] = []
        for k in sorted(set(old) | set(new)):
            out += changed_fields(old.get(k), new.get(k), f"{prefix}{k}.")
        return out
    return [] if old == new else [prefix.rstrip(".") or "(all)"]


# --------------------------------------------------------------------------------------------- the chain


@dataclass
class Stage:
    name: str
    title: str
    config: Callable[[], dict[str, Any]]
    run: Callable[[], dict[str, Any]]
    outputs: Callable[[], list[Path]]
    # A datagen job's folder: the job resumes into it, but refuses one made with another config, so it is
    # removed when the stage's own config changed (not for a chain_version bump alone, which the job
    # resumes through: hours of rendering are not redone for a code change downstream).
    folder: Callable[[], Path | None] = lambda: None


class Chain:
    """One ``make models`` run: the preset, the paths, the stage records and their hashes."""

    def __init__(self, preset: dict[str, Any], preset_path: Path, out: Path, work: Path, seed: int,
                 dataset: Path | None, command: str, test_sets: dict[str, Path] | None = None) -> None:
        self.preset, self.preset_path, self.seed, self.command = preset, preset_path, seed, command
        self.out, self.work, self.given = out, work, dataset
        self.dataset = dataset if dataset is not None else work / "dataset"
        # Held-out segmentation sets: the preset's (rendered here) and the given ones (--test-set, used as is).
        self.given_tests = dict(test_sets or {})
        self.test_names = list(dict.fromkeys([*(preset["dataset"].get("test_sets") or {}), *self.given_tests]))
        self.tactile = work / "tactile"
        self.hashes: dict[str, str] = {}
        self.results: dict[str, dict[str, Any]] = {}
        self.seconds: dict[str, float] = {}

    # ---- records
    def record_path(self, stage: str) -> Path:
        return self.work / "stages" / f"{stage}.json"

    def run_stage(self, stage: Stage, index: int, total: int) -> None:
        config = {"stage": stage.name, "chain_version": CHAIN_VERSION, **stage.config()}
        digest = config_hash(config)
        self.hashes[stage.name] = digest
        rec = read_record(self.record_path(stage.name))
        head = f"[{index}/{total}] {stage.title}"
        if rec is not None and rec["config_hash"] == digest and all(p.exists() for p in stage.outputs()):
            self.results[stage.name], self.seconds[stage.name] = rec["result"], float(rec["seconds"])
            print(f"{head}: skipped (finished in {rec['seconds']:.1f} s, config unchanged)", flush=True)
            return
        if rec is not None:
            why = changed_fields(rec["config"], config) if rec["config_hash"] != digest else ["outputs missing"]
            print(f"{head}: rerun ({', '.join(why[:4])} changed)", flush=True)
            folder = stage.folder()
            if folder is not None and folder.exists() and set(why) - {"chain_version", "outputs missing"}:
                print(f"{head}: removing {folder} (made with the old config)", flush=True)
                shutil.rmtree(folder)
        else:
            print(f"{head} ...", flush=True)
        t = time.perf_counter()
        result = stage.run()
        seconds = time.perf_counter() - t
        self.results[stage.name], self.seconds[stage.name] = result, seconds
        path = self.record_path(stage.name)
        path.parent.mkdir(parents=True, exist_ok=True)
        fileio.write_json(path, {"config_hash": digest, "config": config, "result": result,
                                 "seconds": round(seconds, 2)}, indent=1, default=str)
        print(f"{head}: done in {seconds:.1f} s", flush=True)

    # ---- datagen stages (subprocesses)
    def _subprocess(self, args: list[str], what: str) -> list[str]:
        cmd = [sys.executable, "-m", *args]
        log = self.work / "logs" / f"{what}.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        with open(log, "w") as f:
            f.write("$ " + " ".join(cmd) + "\n")
            f.flush()
            r = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, check=False, cwd=REPO)
        if r.returncode != 0:
            tail = " | ".join(log.read_text().strip().splitlines()[-2:])
            raise ChainError(f"{what}: {args[0]} exited {r.returncode} (log: {log}): {tail}")
        return cmd

    def dataset_config(self) -> dict[str, Any]:
        if self.given is not None:
            return {"reuse": str(self.given), "fingerprint": dataset_fingerprint(self.given)}
        return {"generate": self.preset["dataset"]["generate"], "seed": self.seed}

    def dataset_run(self) -> dict[str, Any]:
        cmd = None
        if self.given is None:
            cmd = self._subprocess(["datagen.generate", *self.preset["dataset"]["generate"], f"seed={self.seed}",
                                    f"output_dir={self.dataset}"], "dataset")
        return {"path": str(self.dataset), "reused": self.given is not None, "images": count(self.dataset / "meta"),
                "command": _shell(cmd) if cmd else None}

    def test_set_dir(self, name: str) -> Path:
        return self.given_tests.get(name) or self.work / f"test_{name}"

    def test_set_seed(self, name: str) -> int:
        """The chain's seed + 1, + 2, ... in the preset's order: never a training image's scene."""
        return self.seed + 1 + self.test_names.index(name)

    def test_set_overrides(self, name: str) -> list[str]:
        return [*self.preset["dataset"]["generate"], *self.preset["dataset"]["test_sets"][name],
                f"seed={self.test_set_seed(name)}", f"output_dir={self.test_set_dir(name)}"]

    def test_set_config(self, name: str) -> dict[str, Any]:
        if name in self.given_tests:
            return {"reuse": str(self.given_tests[name]), "fingerprint": dataset_fingerprint(self.given_tests[name])}
        return {"generate": self.test_set_overrides(name)[:-1]}  # not the output path: --work may move

    def test_set_run(self, name: str) -> dict[str, Any]:
        cmd = None
        if name not in self.given_tests:
            cmd = self._subprocess(["datagen.generate", *self.test_set_overrides(name)], f"test_{name}")
        path = self.test_set_dir(name)
        return {"path": str(path), "reused": name in self.given_tests, "images": count(path / "meta"),
                "command": _shell(cmd) if cmd else None}

    def tactile_config(self) -> dict[str, Any]:
        # The dataset's content, not its stage hash: a chain_version bump alone must not redo the frames.
        return {"args": self.preset["tactile"]["args"], "seed": self.seed,
                "dataset": dataset_fingerprint(self.dataset)}

    def tactile_run(self) -> dict[str, Any]:
        cmd = self._subprocess(["datagen.tactile_dataset", f"dataset_dir={self.dataset}",
                                f"output_dir={self.tactile}", f"seed={self.seed}", "progress=false",
                                f"hydra.run.dir={self.work / 'logs' / 'hydra_tactile'}",
                                *self.preset["tactile"]["args"]], "tactile")
        return {"path": str(self.tactile), "frames": count(self.tactile / "meta"), "command": _shell(cmd)}

    # ---- per-network stages (in this process)
    def overrides(self, spec: ModelSpec) -> list[str]:
        sec = self.preset[spec.name]
        # Lightning 2.6 refreshes last.ckpt only when it also saves a top-k checkpoint (the monitored metric
        # improved). Without a monitor it saves every epoch, so last.ckpt and the "best" checkpoint the
        # trainer's own test uses are both the final weights: what is tested is what is exported.
        last = ["callbacks.model_checkpoint.monitor=null"] if sec["checkpoint"] == "last" else []
        return [f"experiment={sec['experiment']}", *sec["args"], *spec.data(self), f"seed={self.seed}", *spec.fixed,
                *last]

    def train_config(self, spec: ModelSpec) -> dict[str, Any]:
        sec = self.preset[spec.name]
        up = ["dataset", "tactile"] if spec.name != "segmenter" else ["dataset"]
        return {"experiment": sec["experiment"], "args": sec["args"], "checkpoint": sec["checkpoint"],
                "seed": self.seed, "inputs": {u: self.hashes[u] for u in up},
                "overrides": self.overrides(spec)}  # the chain's own overrides too (paths, switches)

    def run_dir(self, spec: ModelSpec) -> Path:
        return self.work / "runs" / spec.name

    def train_run(self, spec: ModelSpec) -> dict[str, Any]:
        from omegaconf import OmegaConf

        run_dir = self.run_dir(spec)
        partial = run_dir.with_name(run_dir.name + ".partial")
        overrides = self.overrides(spec)
        # A killed run of the same stage config resumes from its latest epoch (training.resume_checkpoint: the
        # weights, optimiser, schedule and the max_time clock); anything else starts over.
        stamp, resume = partial / "chain_stage.json", partial / "resume" / "resume.ckpt"
        digest = self.hashes[f"train_{spec.name}"]
        resumed = resume.is_file() and (_read_json_or_none(stamp) or {}).get("config_hash") == digest
        if resumed:
            print(f"  resuming {spec.name} from {resume} (epoch {checkpoint_steps(resume)['epochs']})", flush=True)
        else:
            shutil.rmtree(partial, ignore_errors=True)
            partial.mkdir(parents=True)
            fileio.write_json(stamp, {"config_hash": digest})
        cfg = compose(spec.config_name, [*overrides, f"paths.output_dir={partial}",
                                         *([f"ckpt_path={resume}"] if resumed else [])], spec.name)
        resolved = OmegaConf.to_container(cfg, resolve=True)
        if spec.name == "segmenter" and (list(cfg.data.split) != [0.8, 0.1, 0.1] or cfg.data.split_file):
            # training.evaluate's held-out split is split_samples' default cut of the same seeded permutation
            raise TransFragInputError(f"{self.preset_path}: segmenter.args: data.split / data.split_file must stay "
                                      "the default (the evaluate stage re-cuts the same test split)")
        t = time.perf_counter()
        metrics = importlib.import_module(spec.entry).run(cfg)
        seconds = time.perf_counter() - t
        shutil.rmtree(run_dir, ignore_errors=True)
        partial.rename(run_dir)
        ckpt = pick_checkpoint(run_dir / "checkpoints", self.preset[spec.name]["checkpoint"])
        meta = json.loads((run_dir / "run_meta.json").read_text())
        return {"run_dir": str(run_dir), "checkpoint": str(ckpt), "train_seconds": round(seconds, 2),
                "resumed": bool(resumed),
                "steps": checkpoint_steps(ckpt), "fit_metrics": metrics, "data": _counts(meta.get("data") or {}),
                "hyper_parameters": {k: _select(resolved, k) for k in spec.hyper if _select(resolved, k) is not None},
                "command": _shell(["python", "-m", spec.entry, *overrides, f"hydra.run.dir={run_dir}"])}

    def evaluate_run(self, spec: ModelSpec) -> dict[str, Any]:
        train = self.results[f"train_{spec.name}"]
        run_dir = Path(train["run_dir"])
        if spec.name == "segmenter":
            from training.evaluate import evaluate_set, finite_json
            from training.infer.predictor import Predictor

            meta = json.loads((run_dir / "run_meta.json").read_text())["data"]
            predictor = Predictor.from_checkpoint(train["checkpoint"])
            res = evaluate_set(predictor, str(self.dataset), "test", str(meta["layout"]), int(meta["split_seed"]))
            res.pop("per_image")
            out = {"split": "test (held-out images, training.evaluate)", **finite_json(res)}
            for name in self.test_names:  # whole held-out sets: scenes (and catalogue ranges) never trained on
                one = evaluate_set(predictor, str(self.test_set_dir(name)), None, "ours", int(meta["split_seed"]))
                one.pop("per_image")
                out.setdefault("test_sets", {})[name] = {"path": str(self.test_set_dir(name)), **finite_json(one)}
            return out
        if spec.name == "contact_unet":
            rep = _read_json_or_none(run_dir / "iou_per_material.json")
            return {"split": "test (held-out fragments)", "mean_iou": (rep or {}).get("mean_iou"),
                    "per_material": (rep or {}).get("per_material"), "n_frames_test": train["data"].get("n_test")}
        rep = _read_json_or_none(run_dir / "test_report.json") or {}
        return {"split": "test (held-out fragments, stratified by material)", "accuracy": rep.get("accuracy"),
                **{k: rep[k] for k in ("n", "confusion", "per_class", "class_names") if k in rep}}

    def export_run(self, spec: ModelSpec) -> dict[str, Any]:
        from training.export import quiet_exporters

        quiet_exporters()
        ckpt = self.results[f"train_{spec.name}"]["checkpoint"]
        exp = self.preset[spec.name]["export"]
        out = self.out / spec.name
        out.mkdir(parents=True, exist_ok=True)
        if spec.name == "material":
            from training.export_material import export_material

            meta = export_material(ckpt, out, int(exp["opset"]), exporter=str(exp["exporter"]))
        else:
            from training.export import export

            meta = export(ckpt, out, opset=int(exp["opset"]), exporter=str(exp["exporter"]))
        if not meta["parity"]["passed"]:
            raise ChainError(f"export {spec.name}: ONNX Runtime differs from PyTorch beyond tolerance: "
                             f"{meta['parity']}")
        return {"dir": str(out), "files": meta["files"], "parity": meta["parity"], "exporter": exp["exporter"],
                "opset": exp["opset"]}

    # ---- before anything runs
    def preflight(self) -> None:
        """Compose and check every stage's overrides now: a typo in the last section must not surface after
        hours of rendering. The dataset's through datagen's own preflight; each network's config through
        training.runner.validate_config (its data root, which may not exist yet, checked as the repo)."""
        from omegaconf import OmegaConf, open_dict

        from datagen.config import preflight
        from datagen.config import validate_config as validate_dataset
        from training.runner import validate_config

        if self.given is None:
            msg = preflight("dataset", [*self.preset["dataset"]["generate"], f"seed={self.seed}",
                                        f"output_dir={self.dataset}"], validate_dataset)
            if msg:
                raise TransFragInputError(f"{self.preset_path}: dataset.generate: {msg}")
        for name in self.test_names:
            if name not in self.given_tests:
                msg = preflight("dataset", self.test_set_overrides(name), validate_dataset)
                if msg:
                    raise TransFragInputError(f"{self.preset_path}: dataset.test_sets.{name}: {msg}")
        for spec in MODELS:
            cfg = compose(spec.config_name, [*self.overrides(spec), f"paths.output_dir={self.run_dir(spec)}"],
                          spec.name)
            with open_dict(cfg):
                OmegaConf.update(cfg, "data.root", str(REPO))
            try:
                validate_config(cfg)
            except TransFragInputError as e:
                raise TransFragInputError(f"{self.preset_path}: {spec.name}.args: {e}") from None

    # ---- the stage list
    def stages(self) -> list[Stage]:
        stages = [Stage("dataset", "dataset (reuse --dataset)" if self.given else "dataset (datagen.generate)",
                        self.dataset_config, self.dataset_run,
                        lambda: [self.dataset / "meta"] if self.given else [self.dataset / "dataset.json"],
                        lambda: None if self.given else self.dataset),  # a given dataset is never removed
                  Stage("tactile", "tactile frames (datagen.tactile_dataset)", self.tactile_config, self.tactile_run,
                        lambda: [self.tactile / "dataset.json"], lambda: self.tactile)]
        for name in self.test_names:
            given = name in self.given_tests
            stages.append(Stage(
                f"test_set_{name}", f"test set {name} ({'reuse --test-set' if given else 'datagen.generate'})",
                lambda n=name: self.test_set_config(n), lambda n=name: self.test_set_run(n),
                lambda n=name, g=given: [self.test_set_dir(n) / ("meta" if g else "dataset.json")],
                lambda n=name, g=given: None if g else self.test_set_dir(n)))
        for spec in MODELS:
            n = spec.name
            sets = " and test sets" if self.test_names and n == "segmenter" else ""
            stages += [
                Stage(f"train_{n}", f"train {n} ({spec.entry})", lambda s=spec: self.train_config(s),
                      lambda s=spec: self.train_run(s), lambda s=spec: [self.run_dir(s) / "run_meta.json"]),
                Stage(f"evaluate_{n}", f"evaluate {n} (held-out split{sets})",
                      lambda n=n: {"train": self.hashes[f"train_{n}"],
                                   **({"test_sets": {t: self.hashes[f"test_set_{t}"] for t in self.test_names}}
                                      if n == "segmenter" and self.test_names else {})},
                      lambda s=spec: self.evaluate_run(s), lambda: []),
                Stage(f"export_{n}", f"export {n} (ONNX)",
                      lambda n=n: {"train": self.hashes[f"train_{n}"], "export": self.preset[n]["export"],
                                   "out": str(self.out)},
                      lambda s=spec: self.export_run(s),
                      lambda n=n: [self.out / n / f for f in ("model.onnx", "model.safetensors", "model.json")]),
            ]
        return stages


def compose(config_name: str, overrides: list[str], section: str) -> Any:
    """The entry point's config as its command line would compose it; a bad override is one line."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    try:
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3", job_name="models_chain"):
            return hydra_compose(config_name=config_name, overrides=overrides)
    except (HydraException, OmegaConfBaseException) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise TransFragInputError(f"{section}.args: {' '.join(first.split())}") from None


def dataset_fingerprint(root: Path) -> str:
    """The generator's content hash when it wrote one, else a hash of the meta files' names and sizes."""
    info = _read_json_or_none(root / "dataset.json") or {}
    if isinstance(info.get("content_hash"), str):
        return info["content_hash"]
    return config_hash(sorted((p.name, p.stat().st_size) for p in (root / "meta").glob("*.json")))


def pick_checkpoint(folder: Path, which: str) -> Path:
    """last: the final weights (last.ckpt); best: the top-1 checkpoint by the monitored metric."""
    best = sorted(p for p in folder.glob("*.ckpt") if p.name != "last.ckpt")
    last = folder / "last.ckpt"
    order = [last, *best] if which == "last" else [*best, last]
    for p in order:
        if p.is_file():
            return p
    raise ChainError(f"training wrote no checkpoint under {folder}")


def checkpoint_steps(ckpt: Path) -> dict[str, int | None]:
    import torch

    ck = torch.load(ckpt, map_location="cpu", weights_only=True)
    return {"global_step": ck.get("global_step"), "epochs": ck.get("epoch", -1) + 1}


def count(folder: Path) -> int:
    return len(list(folder.glob("*.json")))


def _counts(data_meta: dict[str, Any]) -> dict[str, Any]:
    """The split sizes of a run's data meta (not the fragment id lists)."""
    return {k: v for k, v in data_meta.items() if k.startswith("n_") or k in ("splits", "split_seed", "layout")}


def _select(tree: dict[str, Any], dotted: str) -> Any:
    node: Any = tree
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def _read_json_or_none(path: Path) -> Any:
    return json.loads(path.read_text()) if path.is_file() else None


def _shell(cmd: Sequence[str]) -> str:
    import shlex

    return shlex.join(str(c) for c in cmd)


def rendered_dataset(folder: str, flag: str) -> Path:
    """``folder`` resolved, or one line naming ``flag`` when it holds no rendered dataset."""
    path = Path(folder).expanduser().resolve()
    if not (path / "meta").is_dir() or not (path / "images").is_dir():
        raise TransFragInputError(f"{flag}: not a dataset (no images/ and meta/; make dataset)")
    return path


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = cli.ArgumentParser(prog="python -m training.models_chain", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="quick", help="conf/models/<name>.yaml (quick, cpu) or a preset file")
    p.add_argument("--dataset", help="reuse this rendered dataset (make dataset) instead of rendering one")
    p.add_argument("--test-set", action="append", default=[], metavar="NAME=DIR",
                   help="reuse this rendered held-out set for the segmenter instead of rendering preset test set NAME")
    p.add_argument("--out", default="models", help="where the models, cards and manifest.yaml go")
    p.add_argument("--work", help="datasets, runs and stage records (default <out>/.work/<preset>)")
    p.add_argument("--seed", type=int, default=None, help="generator, tactile and training seed (default: preset's)")
    p.add_argument("--force", action="store_true", help="replace models of another preset in --out")
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    given = list(sys.argv[1:] if argv is None else argv)
    a = parse_args(given)
    try:
        preset, preset_path = load_preset(a.preset)
        seed = preset.get("seed", 0) if a.seed is None else a.seed
        if not 0 <= seed < 2**31:
            raise TransFragInputError(f"--seed={seed}: must be an integer in [0, 2**31)")
        dataset = rendered_dataset(a.dataset, f"--dataset {a.dataset}") if a.dataset else None
        test_sets: dict[str, Path] = {}
        for spec in a.test_set:
            name, sep, folder = spec.partition("=")
            if not sep or not name.isidentifier():
                raise TransFragInputError(f"--test-set {spec!r}: expected NAME=DIR")
            test_sets[name] = rendered_dataset(folder, f"--test-set {spec}")
        out = Path(a.out).expanduser().resolve()
        check_out_dir(out, preset["name"], a.force)
        work = Path(a.work).expanduser().resolve() if a.work else out / ".work" / preset["name"]
        command = _shell(["python", "-m", "training.models_chain", "--preset", a.preset, "--seed", str(seed),
                          *(["--dataset", str(dataset)] if dataset else []),
                          *(x for n, p in test_sets.items() for x in ("--test-set", f"{n}={p}")), "--out", str(a.out)])
        chain = Chain(preset, preset_path, out, work, seed, dataset, command, test_sets)
        t0 = time.perf_counter()
        chain.preflight()
        stages = chain.stages()
        print(f"make models: preset {preset['name']} ({preset_path}), seed {seed}, out {out}, work {work}", flush=True)
        for i, stage in enumerate(stages, 1):
            chain.run_stage(stage, i, len(stages) + 1)
        from training.model_cards import write_cards_and_manifest

        print(f"[{len(stages) + 1}/{len(stages) + 1}] cards + manifest ...", flush=True)
        manifest = write_cards_and_manifest(chain)
        print(f"make models: {manifest} in {time.perf_counter() - t0:.1f} s"
              + (f" ({preset['note']})" if preset["note"] else ""), flush=True)
    except TransFragInputError as e:
        return cli.report(e)
    except ChainError as e:
        print(cli.error_line(e), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
