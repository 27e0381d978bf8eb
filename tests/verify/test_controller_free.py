"""The verifier knows no controller: no module of ``dcl_sym/verify/`` imports a
controller's module (the room of a registered controller in ``controllers/``); it takes
boxes, positivity and defaults from the descriptor a claim carries.  The checker is
tested on a small synthetic package too, so that it is known to fail."""

from __future__ import annotations

from pathlib import Path

from dcl_sym.controllers import CONTROLLERS
from tests.conftest import ROOT
from tests.test_architecture import _imports, _module_name

#: The rooms of ``controllers/`` that hold a registered controller (a module or a
#: package), found from where each descriptor's laws are written.
CONTROLLER_ROOMS = frozenset(c.laws.__module__.split(".")[2] for c in CONTROLLERS.values())


def controller_imports(root: Path, rooms: frozenset[str] = CONTROLLER_ROOMS,
                       package: str = "dcl_sym") -> list[str]:
    """Every import, by a module of ``<package>.verify``, of a module of a controller's
    room (``<package>.controllers.<room>`` or below), as ``file:line -> module``."""
    files = {_module_name(p, root, package): p for p in sorted(root.rglob("*.py"))}
    found = []
    for module, path in files.items():
        if not module.startswith(f"{package}.verify"):
            continue
        for target, _, line in _imports(path, module, path.name == "__init__.py",
                                        set(files), package):
            parts = target.split(".")
            if parts[1:2] == ["controllers"] and len(parts) > 2 and parts[2] in rooms:
                found.append(f"{path.relative_to(root)}:{line} -> {target}")
    return found


def test_no_verify_module_imports_a_controller():
    assert {"paper", "kanayama", "deluca"} <= CONTROLLER_ROOMS
    assert controller_imports(ROOT / "dcl_sym") == []


def test_the_checker_finds_a_controller_import(tmp_path):
    root = tmp_path / "pkg"
    for name in ("__init__", "controllers/__init__", "controllers/base",
                 "controllers/kanayama", "controllers/paper/__init__",
                 "controllers/paper/gains", "verify/__init__", "verify/engine",
                 "verify/report"):
        (root / f"{name}.py").parent.mkdir(parents=True, exist_ok=True)
        (root / f"{name}.py").write_text("")
    (root / "verify/engine.py").write_text(
        "from ..controllers.base import Controller\n"
        "from ..controllers.paper.gains import PARAM_NAMES\n")
    (root / "verify/report.py").write_text(
        "def f():\n    from ..controllers import kanayama\n")
    found = controller_imports(root, frozenset({"paper", "kanayama"}), "pkg")
    assert found == ["verify/engine.py:2 -> pkg.controllers.paper.gains",
                     "verify/report.py:2 -> pkg.controllers.kanayama"]
