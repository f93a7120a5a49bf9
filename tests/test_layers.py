"""Import directions between the project's packages, read from the source with ``ast`` (nothing is imported).

Every import statement counts, at module level and inside functions alike: a deferred import still makes
the package depend on the other one, it only loads later. The allowed package graph (an import of a
package not in its row fails, naming the module, the line and the import):

================  ===========================================================  =========================
package           may import (of the project)                                  must not import (others)
================  ===========================================================  =========================
core              nothing                                                      anything but the standard
                                                                               library, numpy and OpenCV
datagen           core                                                         -
reassembly        core                                                         -
training          core, datagen, reassembly                                    -
simworld          core, datagen, reassembly                                    -
hardware          core, datagen, reassembly, simworld                          torch, torchvision, timm,
                                                                               lightning, bpy
benchmarks        core, datagen, reassembly, training, simworld, hardware      -
tests             everything but benchmarks                                    -
================  ===========================================================  =========================

Why these rows: training reads the generator's datasets (datagen) and shares the contact network's input
preparation with the rig (reassembly.tactile.learned_mask); simworld is the simulated world of broken objects
built from datagen's geometry and tactile simulator and reassembly's reconstruction; hardware's sim rig uses
datagen's tactile simulator and simworld's scenes; nothing imports benchmarks (scripts, not a library).
The table has no cycle, and the package graph the code actually has is checked for one as well.

Within a package, module-level imports must not form a cycle (one that works only because of import order
is a trap for the next edit). Deferred imports (inside a function, or under ``if TYPE_CHECKING:``) do not
run at import time and are left out of that check. So is a submodule's import of its own enclosing package
(``training.models.unet`` importing ``register_model`` from ``training.models``): Python initialises the
package before any of its submodules, so that is the registry pattern, not a cycle.
"""
from __future__ import annotations

import ast
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

ALLOWED: dict[str, frozenset[str]] = {
    "core": frozenset(),
    "datagen": frozenset({"core"}),
    "reassembly": frozenset({"core"}),
    "training": frozenset({"core", "datagen", "reassembly"}),
    "simworld": frozenset({"core", "datagen", "reassembly"}),
    "hardware": frozenset({"core", "datagen", "reassembly", "simworld"}),
    "benchmarks": frozenset({"core", "datagen", "reassembly", "training", "simworld", "hardware"}),
    "tests": frozenset({"core", "datagen", "reassembly", "training", "simworld", "hardware"}),
}
"""Package -> the project packages it may import (the table above)."""

FORBIDDEN_THIRD_PARTY: dict[str, frozenset[str]] = {
    "hardware": frozenset({"torch", "torchvision", "timm", "lightning", "pytorch_lightning", "bpy"}),
}
"""Package -> third-party top-level modules it must not import."""

ONLY_THIRD_PARTY: dict[str, frozenset[str]] = {"core": frozenset({"numpy", "cv2"})}
"""Package -> the only third-party modules it may import (the standard library is always allowed)."""

SCRIPT_PACKAGES = frozenset({"benchmarks"})
"""Folders of scripts that put themselves on sys.path: there, ``import common`` means ``benchmarks.common``."""

CYCLE_CHECKED = frozenset({"core", "datagen", "reassembly", "training", "simworld", "hardware"})
"""Packages whose module-level import graph must have no cycle (tests and scripts are not imported)."""


@dataclass(frozen=True)
class Imp:
    """One import statement's target, resolved to an absolute dotted name."""

    path: str  # the importing file, relative to the tree root
    module: str  # the importing module, dotted
    line: int
    target: str  # the imported module (for ``from m import n``: ``m.n`` when that is a module, else ``m``)
    deferred: bool  # inside a function or under ``if TYPE_CHECKING:`` (does not run at import time)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


class _Collector(ast.NodeVisitor):
    """Collects (line, raw target names, deferred) of every import in one file."""

    def __init__(self, module: str, is_package: bool) -> None:
        self.base = module if is_package else module.rpartition(".")[0]
        self.depth = 0
        self.found: list[tuple[int, list[str], bool]] = []

    def _deferred_visit(self, nodes: Iterable[ast.AST]) -> None:
        self.depth += 1
        for n in nodes:
            self.visit(n)
        self.depth -= 1

    def visit_FunctionDef(self, node: ast.FunctionDef | ast.AsyncFunctionDef) -> None:
        # Decorators and defaults run at definition time; the body only when called.
        for n in [*node.decorator_list, *node.args.defaults, *node.args.kw_defaults]:
            if n is not None:
                self.visit(n)
        self._deferred_visit(node.body)

    visit_AsyncFunctionDef = visit_FunctionDef  # type: ignore[assignment]

    def visit_If(self, node: ast.If) -> None:
        if _is_type_checking(node.test):
            self._deferred_visit(node.body)
            for n in node.orelse:
                self.visit(n)
        else:
            self.generic_visit(node)

    def visit_Import(self, node: ast.Import) -> None:
        self.found.append((node.lineno, [a.name for a in node.names], self.depth > 0))

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        if node.level:
            parts = self.base.split(".") if self.base else []
            parts = parts[: len(parts) - (node.level - 1)]
            base = ".".join([*parts, *([node.module] if node.module else [])])
        else:
            base = node.module or ""
        # ``from m import n``: n may be a submodule; resolved against the known modules later.
        self.found.append((node.lineno, [f"{base}\0{a.name}" for a in node.names], self.depth > 0))


def _module_name(rel: Path) -> tuple[str, bool]:
    parts = list(rel.with_suffix("").parts)
    if parts[-1] == "__init__":
        return ".".join(parts[:-1]), True
    return ".".join(parts), False


def _files(root: Path, packages: Iterable[str]) -> list[Path]:
    out: list[Path] = []
    for pkg in packages:
        folder = root / pkg
        if folder.is_dir():
            out += sorted(p for p in folder.rglob("*.py") if "results" not in p.relative_to(folder).parts)
    return out


def collect_imports(root: Path, packages: Iterable[str]) -> tuple[list[Imp], set[str]]:
    """Every import of every module under ``root/<package>``, and the set of module names found."""
    files = _files(root, packages)
    names = {f: _module_name(f.relative_to(root)) for f in files}
    known = {name for name, _ in names.values()}
    imps: list[Imp] = []
    for f in files:
        module, is_pkg = names[f]
        rel = f.relative_to(root).as_posix()
        collector = _Collector(module, is_pkg)
        collector.visit(ast.parse(f.read_text(encoding="utf-8"), filename=rel))
        top = module.split(".")[0]
        for line, raws, deferred in collector.found:
            for raw in raws:
                base, _, name = raw.partition("\0")
                if top in SCRIPT_PACKAGES and base.split(".")[0] and f"{top}.{base.split('.')[0]}" in known:
                    base = f"{top}.{base}"
                target = f"{base}.{name}" if name and f"{base}.{name}" in known else base
                imps.append(Imp(rel, module, line, target, deferred))
    return imps, known


def _third_party_ok(pkg: str, top: str) -> bool:
    if top in FORBIDDEN_THIRD_PARTY.get(pkg, ()):
        return False
    only = ONLY_THIRD_PARTY.get(pkg)
    return only is None or top in only or top in sys.stdlib_module_names or top == "__future__"


def direction_violations(imps: Iterable[Imp], allowed: Mapping[str, frozenset[str]] = ALLOWED) -> list[str]:
    """One line per import that goes against ``allowed`` or the third-party rules."""
    out = []
    for imp in imps:
        src, dst = imp.module.split(".")[0], imp.target.split(".")[0]
        if src == dst or not dst:
            continue
        if dst in allowed:
            if dst not in allowed.get(src, frozenset()):
                may = ", ".join(sorted(allowed.get(src, ()))) or "nothing of the project"
                out.append(f"{imp.path}:{imp.line}: {imp.module} imports {imp.target}: {src} may import {may}")
        elif not _third_party_ok(src, dst):
            out.append(f"{imp.path}:{imp.line}: {imp.module} imports {imp.target}: {src} must not import {dst}")
    return list(dict.fromkeys(out))  # ``from m import a, b`` is one line, not two


def _cycles(graph: Mapping[str, Iterable[str]]) -> list[list[str]]:
    """One cycle (as a closed node list) per strongly connected component with a cycle (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    comps: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph.get(v, ()):
                comps.append(comp)

    for v in sorted(graph):
        if v not in index:
            strong(v)
    out = []
    for comp in comps:
        members, start = set(comp), min(comp)
        # Shortest way back to the start inside the component (breadth-first), for a readable message.
        prev: dict[str, str] = {}
        frontier = [start]
        while frontier and start not in prev:
            nxt = []
            for v in frontier:
                for w in sorted(graph.get(v, ())):
                    if w in members and w not in prev:
                        prev[w] = v
                        nxt.append(w)
            frontier = nxt
        path, v = [start], prev[start]
        while v != start:
            path.append(v)
            v = prev[v]
        out.append([start, *reversed(path[1:]), start])
    return out


def package_cycle_violations(imps: Iterable[Imp], packages: Iterable[str]) -> list[str]:
    """A cycle in the graph of which package imports which (any import, deferred ones included)."""
    packages = set(packages)
    graph: dict[str, set[str]] = {}
    where: dict[tuple[str, str], str] = {}
    for imp in imps:
        src, dst = imp.module.split(".")[0], imp.target.split(".")[0]
        if src != dst and src in packages and dst in packages:
            graph.setdefault(src, set()).add(dst)
            where.setdefault((src, dst), f"{imp.path}:{imp.line} imports {imp.target}")
    return [f"package import cycle {' -> '.join(c)} ("
            + "; ".join(where[(a, b)] for a, b in zip(c, c[1:], strict=False)) + ")" for c in _cycles(graph)]


def module_cycle_violations(imps: Iterable[Imp], known: set[str],
                            packages: Iterable[str] = CYCLE_CHECKED) -> list[str]:
    """A cycle of module-level imports among the modules of one package (see the module docstring)."""
    packages = set(packages)
    graph: dict[str, set[str]] = {}
    where: dict[tuple[str, str], str] = {}
    for imp in imps:
        pkg = imp.module.split(".")[0]
        if imp.deferred or pkg not in packages or imp.target.split(".")[0] != pkg:
            continue
        parts = imp.target.split(".")
        # Importing a.b.c also runs a.b's __init__; the importer's own enclosing packages are already running.
        for k in range(1, len(parts) + 1):
            dst = ".".join(parts[:k])
            if dst in known and dst != imp.module and not imp.module.startswith(dst + "."):
                graph.setdefault(imp.module, set()).add(dst)
                where.setdefault((imp.module, dst), f"{imp.path}:{imp.line}")
    return [f"module-level import cycle {' -> '.join(c)} ("
            + ", ".join(where[(a, b)] for a, b in zip(c, c[1:], strict=False)) + ")" for c in _cycles(graph)]


def check_tree(root: Path, allowed: Mapping[str, frozenset[str]] = ALLOWED) -> list[str]:
    """Every layering problem of the tree at ``root`` (the packages named in ``allowed``), one line each."""
    imps, known = collect_imports(root, allowed)
    return (direction_violations(imps, allowed) + package_cycle_violations(imps, set(allowed) - {"tests"})
            + module_cycle_violations(imps, known, CYCLE_CHECKED & set(allowed)))


# ---- the checks on this repository ---------------------------------------------------------------------


def test_allowed_table_has_no_cycle() -> None:
    assert _cycles({k: set(v) for k, v in ALLOWED.items()}) == []


@pytest.fixture(scope="module")
def repo() -> tuple[list[Imp], set[str]]:
    return collect_imports(ROOT, ALLOWED)


def test_walks_every_package(repo: tuple[list[Imp], set[str]]) -> None:
    imps, known = repo
    for pkg in ("core", "datagen", "reassembly", "training", "simworld", "hardware", "benchmarks", "tests"):
        assert any(m.split(".")[0] == pkg for m in known), f"no module found under {pkg}/"
    assert any(i.deferred for i in imps) and any(not i.deferred for i in imps)


def test_import_directions(repo: tuple[list[Imp], set[str]]) -> None:
    imps, _ = repo
    bad = direction_violations(imps)
    assert not bad, "imports against the layering (table in tests/test_layers.py):\n" + "\n".join(bad)


def test_no_package_cycle(repo: tuple[list[Imp], set[str]]) -> None:
    imps, _ = repo
    bad = package_cycle_violations(imps, set(ALLOWED) - {"tests"})
    assert not bad, "\n".join(bad)


def test_no_module_level_cycle_within_a_package(repo: tuple[list[Imp], set[str]]) -> None:
    imps, known = repo
    bad = module_cycle_violations(imps, known)
    assert not bad, "\n".join(bad)


# ---- the checker itself, on planted trees --------------------------------------------------------------


def _tree(tmp_path: Path, files: Mapping[str, str]) -> Path:
    for pkg in ("core", "datagen", "reassembly", "hardware", "benchmarks"):
        (tmp_path / pkg).mkdir(parents=True, exist_ok=True)
        (tmp_path / pkg / "__init__.py").touch()
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    return tmp_path


@pytest.mark.parametrize(("rel", "text", "expected"), [
    ("datagen/sim.py", "def f():\n    from reassembly.types import MATERIALS\n",
     "datagen/sim.py:2: datagen.sim imports reassembly.types: datagen may import core"),
    ("reassembly/scene.py", "from datagen.geometry import objects\n",
     "reassembly/scene.py:1: reassembly.scene imports datagen.geometry: reassembly may import core"),
    ("core/x.py", "from ..datagen.config import load\n",
     "core/x.py:1: core.x imports datagen.config: core may import nothing of the project"),
    ("core/y.py", "import torch\n", "core/y.py:1: core.y imports torch: core must not import torch"),
    ("hardware/rig.py", "class Rig:\n    def go(self):\n        import lightning.pytorch as pl\n",
     "hardware/rig.py:3: hardware.rig imports lightning.pytorch: hardware must not import lightning"),
    ("hardware/cli.py", "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import bpy\n",
     "hardware/cli.py:3: hardware.cli imports bpy: hardware must not import bpy"),
    ("datagen/cli.py", "import benchmarks.common\n",
     "datagen/cli.py:1: datagen.cli imports benchmarks.common: datagen may import core"),
])
def test_checker_catches_a_planted_bad_import(tmp_path: Path, rel: str, text: str, expected: str) -> None:
    bad = check_tree(_tree(tmp_path, {rel: text}))
    assert bad == [expected]


def test_checker_passes_a_clean_tree(tmp_path: Path) -> None:
    root = _tree(tmp_path, {
        "core/m.py": "import json\nimport numpy as np\nfrom core import m\n",
        "datagen/a.py": "from core.m import np\n",
        "hardware/b.py": "import onnxruntime\nfrom reassembly import x\n",
        "reassembly/x.py": "from . import y\n", "reassembly/y.py": "def f():\n    from reassembly import x\n",
        "benchmarks/bench.py": "from common import write\nimport hardware.b\n", "benchmarks/common.py": "",
    })
    assert check_tree(root) == []


def test_checker_catches_a_module_level_cycle_but_not_a_deferred_one(tmp_path: Path) -> None:
    cyc = {"reassembly/a.py": "from reassembly.b import g\n", "reassembly/b.py": "from reassembly import a\n"}
    assert check_tree(_tree(tmp_path / "one", cyc)) == [
        "module-level import cycle reassembly.a -> reassembly.b -> reassembly.a (reassembly/a.py:1, reassembly/b.py:1)"]
    deferred = {**cyc, "reassembly/b.py": "def f():\n    from reassembly import a\n"}
    assert check_tree(_tree(tmp_path / "two", deferred)) == []
    # Through a package's __init__ that imports its submodules (the shape of a model registry).
    via_init = {"reassembly/io.py": "from reassembly.models import build\n",
                "reassembly/models/__init__.py": "def build(): ...\nfrom reassembly.models import fused\n",
                "reassembly/models/fused.py": "from reassembly.models import build\nfrom reassembly.io import load\n"}
    assert check_tree(_tree(tmp_path / "three", via_init)) == [
        "module-level import cycle reassembly.io -> reassembly.models -> reassembly.models.fused -> reassembly.io "
        "(reassembly/io.py:1, reassembly/models/__init__.py:2, reassembly/models/fused.py:2)"]


def test_checker_catches_a_package_cycle(tmp_path: Path) -> None:
    allowed = {"core": frozenset({"datagen"}), "datagen": frozenset({"core"})}
    root = _tree(tmp_path, {"core/a.py": "import datagen.b\n", "datagen/b.py": "def f():\n    import core.a\n"})
    assert check_tree(root, allowed) == [
        "package import cycle core -> datagen -> core (core/a.py:1 imports datagen.b; datagen/b.py:2 imports core.a)"]


def test_checker_names_one_statement_once(tmp_path: Path) -> None:
    root = _tree(tmp_path, {"datagen/w.py": "from reassembly.types import MATERIALS, TactileProfile\n"})
    assert check_tree(root) == ["datagen/w.py:1: datagen.w imports reassembly.types: datagen may import core"]
