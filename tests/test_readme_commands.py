"""Every command the README documents runs as written (issue 18).

The commands are read from README.md itself: the code block under "Two commands on a fresh
machine", every code span in the first column of the "Other targets" table, and the code block
under "Overriding parameters". Each one runs through ``make`` exactly as a user types it, with
only three kinds of change, all appended or filled in, never edited:

* placeholders filled: ``VAR=...`` and the words ``DIR``, ``CKPT``, ``REPORT_DIR`` get a dataset,
  a checkpoint or a report directory that an earlier README command made (``make dataset`` makes
  the dataset, ``make train`` the checkpoint, ``make tactile-dataset`` the frames);
* size overrides appended to ``ARGS`` (tiny images, one sample, one epoch or ``fast_dev_run``);
* outputs sent to a temporary directory (``output_dir=``, ``OUT=``, ``hydra.run.dir=``, ``--out``,
  ``TRANSFRAG_BENCH_RESULTS``), so the test never writes into the checkout's data/, outputs/ or
  benchmarks/results/.

``make test`` and ``make test-fast`` run with ``PYTEST_ARGS="--collect-only -q <this file>"``:
the target and its marker expression are checked without the suite running itself recursively.
A README command whose target has no entry in ``PLANS`` fails: add its size overrides here when
you document a new one.
"""
from __future__ import annotations

import os
import re
import shlex
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
LEAK_REPORT = "Not freed memory blocks"  # Blender's exit-time leak checker: must not appear on success
TIMEOUT_S = 900

# --------------------------------------------------------------------------- the README's commands


def _section(text: str, heading: str) -> str:
    match = re.search(rf"^## {re.escape(heading)}\s*$(.*?)(?=^## |\Z)", text, flags=re.M | re.S)
    if match is None:
        raise AssertionError(f"README.md has no '## {heading}' section")
    return match.group(1)


def _code_block_lines(section: str) -> list[str]:
    match = re.search(r"^```(?:bash|sh)?\n(.*?)^```", section, flags=re.M | re.S)
    if match is None:
        raise AssertionError("README section has no code block")
    lines = []
    for line in match.group(1).splitlines():
        words = shlex.split(line, comments=True)
        if words:
            lines.append(shlex.join(words))
    return lines


def _table_commands(section: str) -> list[str]:
    rows = [r for r in section.splitlines() if r.startswith("|")]
    commands = []
    for row in rows[2:]:  # header and --- separator
        first = row.split(" | ")[0].lstrip("| ")
        commands += [shlex.join(shlex.split(span)) for span in re.findall(r"`([^`]+)`", first)]
    return commands


def readme_commands(text: str | None = None) -> list[str]:
    """The README's commands in reading order, normalised by shlex (duplicates once)."""
    text = README.read_text() if text is None else text
    found = (_code_block_lines(_section(text, "Two commands on a fresh machine"))
             + _table_commands(_section(text, "Other targets"))
             + _code_block_lines(_section(text, "Overriding parameters")))
    return list(dict.fromkeys(found))


# --------------------------------------------------------------------------- how each target runs tiny

TINY_RENDER = "resolution=[96,72] render.samples=1 render.denoiser=NONE render.adaptive_threshold=0"
# the target and its marker expression, collecting this file (CI's own `make test` collects the rest)
COLLECT_ONLY = {"PYTEST_ARGS": "--collect-only -q tests/test_readme_commands.py"}


@dataclass(frozen=True)
class Plan:
    args: str = ""                        # appended to ARGS (size overrides, output paths); {out} = this run's dir
    make_vars: tuple[tuple[str, str], ...] = ()  # appended make variables (a later assignment wins)
    marks: tuple[str, ...] = ("slow",)


PLANS: dict[str, Plan] = {
    "setup": Plan(marks=()),
    "lint": Plan(marks=()),
    "test": Plan(make_vars=tuple(COLLECT_ONLY.items())),
    "test-fast": Plan(make_vars=tuple(COLLECT_ONLY.items())),
    "dataset": Plan(f"num_images=1 {TINY_RENDER} output_dir={{out}}/dataset", marks=("slow", "blender")),
    "dataset-shards": Plan(f"num_images=4 {TINY_RENDER}", (("OUT", "{out}/shards"),), ("slow", "blender")),
    "verify": Plan(),
    "preview": Plan(),
    "tactile-dataset": Plan("contacts_per_edge=1 max_frames_per_fragment=2 hydra.run.dir={out}/hydra"),
    "train": Plan("experiment=smoke img_size=32 trainer.max_epochs=1 logger=csv hydra.run.dir={out}/run",
                  marks=("slow", "train")),
    "sweep": Plan("experiment=smoke img_size=32 trainer.fast_dev_run=true logger=csv hydra.sweeper.n_trials=1 "
                  "hydra.sweep.dir={out}/sweep", marks=("slow", "train")),
    "evaluate": Plan("--max-images 2", marks=("slow", "train")),
    "export": Plan("out_dir={out}/export hydra.run.dir={out}/hydra", marks=("slow", "train")),
    "train-tactile": Plan("experiment=tactile_smoke trainer.max_epochs=1 logger=csv hydra.run.dir={out}/run",
                          marks=("slow", "train")),
    "train-material": Plan("experiment=material_smoke visual_size=32 tactile_size=32 trainer.max_epochs=1 "
                           "logger=csv hydra.run.dir={out}/run", marks=("slow", "train")),
    "models": Plan("--out {out}/models", marks=("slow", "blender", "train")),  # the quick preset as it is: ~1 min
    "demo": Plan("--out {out}/demo --resolution 96 72 --samples 1 --fragments 2 3 -q", marks=("slow", "blender")),
    "rig-sim": Plan("run.out_dir={out}/rig", marks=("slow", "train")),
    "rig-selftest": Plan(marks=()),
    "bench": Plan("--default-images 0 --fast-images 1 --rss-frames 0 --fracture-repeats 1",
                  marks=("slow", "blender")),
    "bench-seg": Plan("--size 32 --batch 2 --steps 1 --reps 1 --out {out}/segmentation.json", marks=("slow", "train")),
    "bench-material": Plan("--epochs 1 --visual-size 32 --tactile-size 32 --batch 4", marks=("slow", "train")),
    "bench-retrieval": Plan("--queries 1 --out {out}/retrieval_scaling.json"),
}
# The README's placeholder words (filled with what an earlier README command made).
PLACEHOLDERS = ("DIR", "CKPT", "MODEL", "REPORT_DIR")
# Targets that read the tactile frames of DIR as well as DIR.
NEEDS_TACTILE = {"train-tactile", "train-material", "bench-material"}
# The dataset every DIR stands for: enough fragments for every split of the trainings.
NUM_IMAGES_FOR_TRAINING = 8


def target_of(command: str) -> str:
    words = shlex.split(command)
    assert words[0] == "make" and len(words) > 1, f"README command {command!r} is not `make TARGET ...`"
    return words[1]


def prepare(command: str, out: Path, fills: dict[str, str], extra_args: str = "") -> list[str]:
    """The argv of ``command`` with placeholders filled and the plan's overrides appended."""
    plan = PLANS[target_of(command)]
    words = shlex.split(command)
    argv, has_args = words[:2], False
    word = re.compile(r"\b(" + "|".join(PLACEHOLDERS) + r")\b")
    for token in words[2:]:
        name, eq, value = token.partition("=")
        if eq and re.fullmatch(r"[A-Z_]+", name):
            value = fills[name] if value == "..." else word.sub(lambda m: fills[m.group(1)], value)
            if name == "ARGS":
                has_args = True
                value = " ".join(v for v in (value, plan.args.format(out=out), extra_args) if v)
            token = f"{name}={value}"
        assert "..." not in token, f"placeholder left in {token!r} of {command!r}"
        argv.append(token)
    if not has_args and (plan.args or extra_args):
        argv.append("ARGS=" + " ".join(v for v in (plan.args.format(out=out), extra_args) if v))
    argv += [f"{k}={v.format(out=out)}" for k, v in plan.make_vars]
    return argv


def _env(out: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    env["TRANSFRAG_BENCH_RESULTS"] = str(out / "bench_results")
    return env


def run_readme_command(command: str, out: Path, fills: dict[str, str], extra_args: str = "",
                       expect_ok: bool = True) -> subprocess.CompletedProcess:
    out.mkdir(parents=True, exist_ok=True)
    argv = prepare(command, out, fills, extra_args)
    result = subprocess.run(argv, cwd=ROOT, env=_env(out), capture_output=True, text=True, timeout=TIMEOUT_S)
    log = (result.stdout + result.stderr)[-4000:]
    if expect_ok:
        assert result.returncode == 0, f"README command failed: {command}\nran: {shlex.join(argv)}\n{log}"
    assert LEAK_REPORT not in result.stdout + result.stderr, f"{command}: Blender leak report\n{log}"
    return result


COMMANDS = readme_commands()


def first_command(target: str) -> str:
    """The README's first command for ``target``: the one whose output later commands use."""
    matches = [c for c in COMMANDS if target_of(c) == target]
    assert matches, f"README.md documents no `make {target}`, which later README commands need"
    return matches[0]


def out_dir(workdir: Path, command: str) -> Path:
    return workdir / re.sub(r"[^A-Za-z0-9_-]+", "_", command)[:80]


# --------------------------------------------------------------------------- shared artefacts


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("readme")


@pytest.fixture(scope="module")
def source_runs() -> dict[str, subprocess.CompletedProcess]:
    return {}


@pytest.fixture(scope="module")
def dataset(workdir: Path, source_runs: dict) -> Path:
    """The README's plain `make dataset`, tiny: the dataset every DIR below stands for."""
    pytest.importorskip("bpy", reason="the README's dataset needs bpy (pip install -e '.[datagen]')")
    command = "make dataset"
    assert command in COMMANDS, "README.md no longer documents a plain `make dataset`"
    out = out_dir(workdir, command)
    source_runs[command] = run_readme_command(command, out, {}, extra_args=f"num_images={NUM_IMAGES_FOR_TRAINING}")
    return out / "dataset"


@pytest.fixture(scope="module")
def tactile(dataset: Path, workdir: Path, source_runs: dict) -> Path:
    command = first_command("tactile-dataset")
    source_runs[command] = run_readme_command(command, out_dir(workdir, command), {"DIR": str(dataset)})
    return dataset / "tactile"


@pytest.fixture(scope="module")
def checkpoint(dataset: Path, workdir: Path, source_runs: dict) -> Path:
    pytest.importorskip("lightning", reason="make train needs the train extra")
    command = first_command("train")
    out = out_dir(workdir, command)
    source_runs[command] = run_readme_command(command, out, {"DIR": str(dataset)})
    best = sorted((out / "run" / "checkpoints").glob("epoch*.ckpt"))
    assert best, f"make train wrote no checkpoint under {out / 'run'}"
    return best[-1]


@pytest.fixture(scope="module")
def model(checkpoint: Path, workdir: Path, source_runs: dict) -> Path:
    command = first_command("export")
    out = out_dir(workdir, command)
    source_runs[command] = run_readme_command(command, out, {"CKPT": str(checkpoint)})
    return out / "export" / "model.onnx"


# fixture that runs each command whose output later commands use
SOURCE_FIXTURES = {"dataset": "dataset", "tactile-dataset": "tactile", "train": "checkpoint", "export": "model"}


# --------------------------------------------------------------------------- the tests


def test_readme_lists_the_commands_this_test_runs() -> None:
    targets = [target_of(c) for c in COMMANDS]
    unknown = sorted(set(targets) - set(PLANS))
    assert not unknown, f"README documents make targets this test has no size overrides for: {unknown}"
    for needed in ("dataset", "test", "dataset-shards", "verify", "train", "export"):
        assert needed in targets, f"README no longer documents `make {needed}`"


def test_readme_parser_follows_the_table() -> None:
    text = ("## Two commands on a fresh machine\n\n```bash\nmake a   # note\nmake b\n```\n\n"
            "## Other targets\n\n| command | what |\n| --- | --- |\n| `make c X=1` / `make d ARGS=\"k=v w\"` | x |\n"
            "| `make e` | y |\n\n## Overriding parameters\n\n```bash\nmake f ARGS=\"p=[1,2]\"  # why\n```\n")
    assert readme_commands(text) == ["make a", "make b", "make c X=1", "make d 'ARGS=k=v w'", "make e",
                                     "make f 'ARGS=p=[1,2]'"]
    argv = prepare("make dataset-shards SHARDS=4 OUT=data/big 'ARGS=num_images=2000'", Path("/t"), {})
    assert argv[:4] == ["make", "dataset-shards", "SHARDS=4", "OUT=data/big"]
    assert argv[4].startswith("ARGS=num_images=2000 num_images=4 ") and argv[-1] == "OUT=/t/shards"
    assert prepare("make verify DIR=...", Path("/t"), {"DIR": "/d"}) == ["make", "verify", "DIR=/d"]
    assert prepare("make train-tactile ARGS=data.root=DIR/tactile", Path("/t"), {"DIR": "/d"})[2].startswith(
        "ARGS=data.root=/d/tactile experiment=tactile_smoke")


def _params() -> list:
    params = []
    for command in COMMANDS:
        plan = PLANS.get(target_of(command), Plan())
        params.append(pytest.param(command, id=command, marks=[getattr(pytest.mark, m) for m in plan.marks]))
    return params


@pytest.mark.parametrize("command", _params())
def test_readme_command_runs_as_written(command: str, request: pytest.FixtureRequest, workdir: Path,
                                        source_runs: dict) -> None:
    target = target_of(command)
    out = out_dir(workdir, command)
    fills = {"REPORT_DIR": str(out / "report")}
    used = {w for w in PLACEHOLDERS if re.search(rf"\b{w}\b", command)}
    if "DIR" in used:
        fills["DIR"] = str(request.getfixturevalue("dataset"))
    if "CKPT" in used:
        fills["CKPT"] = str(request.getfixturevalue("checkpoint"))
    if "MODEL" in used:
        fills["MODEL"] = str(request.getfixturevalue("model"))
    if target in NEEDS_TACTILE:
        request.getfixturevalue("tactile")

    fixture = SOURCE_FIXTURES.get(target)
    if fixture and command == ("make dataset" if target == "dataset" else first_command(target)):
        request.getfixturevalue(fixture)  # this command made a shared artefact: it already ran, as written
        assert source_runs[command].returncode == 0
        _check_outputs(target, out, fills)
        return

    needs_gpu = "render.device=GPU" in command
    result = run_readme_command(command, out, fills, expect_ok=not needs_gpu)
    if needs_gpu and result.returncode != 0:  # documented: without a GPU it stops with a one-line error
        lines = [ln for ln in result.stderr.splitlines() if not ln.startswith("make: ***")]
        assert lines and lines[-1].startswith("error: render.device: GPU was asked for"), result.stderr[-2000:]
        assert "Traceback" not in result.stderr
        return
    _check_outputs(target, out, fills)


def _check_outputs(target: str, out: Path, fills: dict[str, str]) -> None:
    """A few facts per target beyond exit status 0: the files the README says the command makes."""
    if target in ("dataset", "dataset-shards"):
        from datagen.writers.verify import verify_dataset

        root = out / ("dataset" if target == "dataset" else "shards")
        assert verify_dataset(root) == [], root
    elif target == "preview":
        assert (Path(fills["DIR"]) / "preview.png").stat().st_size > 0
    elif target == "export":
        assert (out / "export" / "model.onnx").stat().st_size > 0
    elif target == "evaluate":
        assert (out / "report" / "report.json").is_file()
    elif target in ("bench", "bench-material"):
        assert list((out / "bench_results").glob("*.json")), f"{target} wrote no results JSON"
    elif target in ("bench-seg", "bench-retrieval"):
        assert list(out.glob("*.json")), f"{target} wrote no results JSON"
    elif target == "rig-sim":
        assert list((out / "rig" / "steps").glob("*.json")), "rig-sim wrote no step log"
    elif target == "demo":
        assert (out / "demo" / "report.json").is_file()
    elif target == "models":
        assert (out / "models" / "manifest.yaml").is_file()
