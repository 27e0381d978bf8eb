"""The layout's one rule, checked on the source: every import of a dcl_sym module, at
the top of a module or inside a function, goes to the same room or to a lower layer,
and the imports form no cycle.  Nested imports of dcl_sym modules are allowed only in
the entry points (``cli``), which load a sub-command's room when it runs.

The checker is tested on small synthetic packages too, so that it is known to fail on
an upward import, a sibling import, a cycle and a nested import where none belongs.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
from fnmatch import fnmatch
from pathlib import Path

import pytest

from tests.conftest import ROOT

#: The layers, lowest first; rooms of one layer may not import each other.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("version", "errors"),
    ("fileio", "machine"),
    ("core",),
    ("controllers",),
    ("verify", "codegen"),
    ("runtime",),
    ("sim",),
    ("studies",),
    ("cli",),
    ("__main__", "__init__"),
)
RANK = {room: rank for rank, rooms in enumerate(LAYERS) for room in rooms}
#: Rooms that may import lazily (inside a function): the entry points.
LAZY_ROOMS = frozenset(("cli", *LAYERS[-1]))


def _module_name(path: Path, root: Path, package: str) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join([package, *parts])


def _room(module: str, package: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _imports(path: Path, module: str, is_package: bool, modules: set[str], package: str):
    """(target module, nested?, line) for every import of a module of ``package``."""
    tree = ast.parse(path.read_text(), str(path))
    top_level = set(map(id, tree.body))
    here = module.split(".") if is_package else module.split(".")[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                stem = here[:len(here) - node.level + 1]
                base = ".".join([*stem, base] if base else stem)
            # `from pkg import name` imports the module pkg.name when there is one
            names = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base
                     for alias in node.names]
        else:
            continue
        for name in names:
            if name == package or name.startswith(package + "."):
                yield name, id(node) not in top_level, node.lineno


def import_violations(root: Path, package: str = "dcl_sym") -> list[str]:
    """Every breach of the layer rule in the package at ``root``: upward or sibling
    imports, nested imports outside the entry points, and import cycles."""
    files = {_module_name(p, root, package): p for p in sorted(root.rglob("*.py"))}
    modules = set(files)
    problems: list[str] = []
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, path in files.items():
        room = _room(module, package)
        for target, nested, line in _imports(path, module, path.name == "__init__.py",
                                             modules, package):
            where = f"{path.relative_to(root)}:{line}"
            target_room = _room(target, package)
            if target_room not in RANK or room not in RANK:
                problems.append(f"{where}: room {target_room if room in RANK else room!r} "
                                "has no layer")
                continue
            if nested and room not in LAZY_ROOMS:
                problems.append(f"{where}: nested import of {target} (only entry points "
                                "import lazily)")
            if target_room != room and RANK[target_room] >= RANK[room]:
                problems.append(f"{where}: {room} imports {target} "
                                f"({'sibling' if RANK[target_room] == RANK[room] else 'upward'})")
            if target in graph and target != module:
                graph[module].add(target)
    problems += [f"import cycle: {' -> '.join(cycle)}" for cycle in _cycles(graph)]
    return problems


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle through each strongly connected component of more than one module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for succ in sorted(graph[node]):
            if succ not in index:
                visit(succ)
                low[node] = min(low[node], low[succ])
            elif succ in on_stack:
                low[node] = min(low[node], index[succ])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component) + [sorted(component)[0]])

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_the_package_keeps_the_layer_rule():
    assert import_violations(ROOT / "dcl_sym") == []


def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "dcl_sym"
    for name, text in {"__init__.py": "", "core/__init__.py": "", "sim/__init__.py": "",
                       "verify/__init__.py": "", "codegen/__init__.py": "",
                       **files}.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    return root


@pytest.mark.parametrize(("files", "expected"), [
    ({"core/model.py": "from ..sim import simulator\n", "sim/simulator.py": ""},
     "core imports dcl_sym.sim.simulator (upward)"),
    ({"core/model.py": "def f():\n    from dcl_sym.sim.simulator import run\n",
      "sim/simulator.py": "def run(): pass\n"},
     "nested import of dcl_sym.sim.simulator"),
    ({"verify/engine.py": "from ..codegen.library import generate\n",
      "codegen/library.py": ""}, "verify imports dcl_sym.codegen.library (sibling)"),
    ({"core/a.py": "from . import b\n", "core/b.py": "from .a import x\n"},
     "import cycle: dcl_sym.core.a -> dcl_sym.core.b -> dcl_sym.core.a"),
    ({"core/a.py": "from .b import y\n",
      "core/b.py": "def g():\n    from .a import x\n"},
     "import cycle: dcl_sym.core.a -> dcl_sym.core.b -> dcl_sym.core.a"),
    ({"gadgets/thing.py": "", "core/model.py": "from ..gadgets import thing\n"},
     "room 'gadgets' has no layer"),
])
def test_the_checker_catches_each_breach(tmp_path, files, expected):
    problems = import_violations(_package(tmp_path, files))
    assert any(expected in p for p in problems), problems


def test_the_checker_accepts_downward_and_lazy_entry_point_imports(tmp_path):
    files = {"sim/simulator.py": "from ..core import model\nfrom ..core.model import f\n",
             "core/model.py": "import math\n\ndef f():\n    import numpy\n",
             "cli.py": "def main():\n    from .sim.simulator import run\n"}
    assert import_violations(_package(tmp_path, files)) == []


@pytest.mark.parametrize("module", ["dcl_sym", "dcl_sym.sim.simulator"])
def test_importing_loads_no_heavy_optional_dependency(module):
    # the criterion as a user checks it: python -X importtime -c "import dcl_sym"
    proc = subprocess.run([sys.executable, "-X", "importtime", "-c", f"import {module}"],
                          capture_output=True, text=True, check=True)
    loaded = {line.rsplit("|", 1)[-1].strip().split(".")[0]
              for line in proc.stderr.splitlines() if "|" in line}
    assert not loaded & {"sympy", "matplotlib", "dask", "distributed", "flint"}, sorted(loaded)


def test_every_room_and_data_file_is_installed():
    # a folder of modules without __init__.py is left out of a wheel (setuptools'
    # find_packages), and so is a data file no package-data pattern names
    package = ROOT / "dcl_sym"
    folders = {p.parent for p in package.rglob("*.py")}
    assert [f for f in folders if not (f / "__init__.py").exists()] == []
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    patterns = config["tool"]["setuptools"]["package-data"]
    undeclared = []
    for path in package.rglob("*"):
        if path.is_dir() or path.suffix in (".py", ".pyc") or "__pycache__" in path.parts:
            continue
        owners = [name for name in patterns
                  if path.is_relative_to(ROOT / name.replace(".", "/"))]
        relative = [path.relative_to(ROOT / o.replace(".", "/")).as_posix() for o in owners]
        if not any(fnmatch(r, pat) for o, r in zip(owners, relative, strict=True)
                   for pat in patterns[o]):
            undeclared.append(path.relative_to(ROOT).as_posix())
    assert undeclared == []
