"""The house rules a reader relies on, checked on the code itself: layers that point one way,
short functions, and driver modules that import in any order."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT

PACKAGES = ("service", "drivers", "schemas", "bench")
MAX_FUNCTION_LINES = 50


def modules() -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))


def imported(path: Path) -> set[str]:
    """Every module PATH imports, at the top or inside a function (type-only imports excepted)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    type_only = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
                 for n in ast.walk(node)}
    out: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in type_only:
            continue
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out |= {f"{node.module}.{a.name}" for a in node.names}
    return out


def inside(name: str, *prefixes: str) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def test_no_function_outside_the_tests_is_longer_than_fifty_lines() -> None:
    long = []
    for path in modules():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = (node.end_lineno or node.lineno) - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({lines} lines)")
    assert long == []


# What the configuration may import: the messages, the key table, the step's declarations, the
# graph made of them, the registry's discovery of drivers. No algorithm: a configuration is
# checked on any machine without loading one.
CONFIG_MAY_IMPORT = ("schemas", "service.config", "service.keys", "service.errors", "service.runtime.step",
                     "service.graph", "drivers")


@pytest.mark.parametrize("path", sorted((ROOT / "service" / "config").glob("*.py")), ids=lambda p: p.name)
def test_the_configuration_imports_no_algorithm(path: Path) -> None:
    # "service" itself: the package (``from service import keys``, the registry's discovery of workers)
    ours = {m for m in imported(path) if inside(m, "service", "drivers", "schemas", "bench") and m != "service"}
    assert {m for m in ours if not inside(m, *CONFIG_MAY_IMPORT)} == set()


def test_library_code_does_not_import_the_command_line() -> None:
    """drivers, workers, evaluation and benchmarks stand on their own: the CLI is built on them."""
    offenders = {str(p.relative_to(ROOT)): sorted(m for m in imported(p) if inside(m, "service.tools", "service.cli"))
                 for p in modules() if not inside(".".join(p.relative_to(ROOT).with_suffix("").parts),
                                                   "service.tools", "service.cli")}
    assert {k: v for k, v in offenders.items() if v} == {}


@pytest.mark.parametrize("module, below", [
    ("schemas", ("service", "drivers", "bench")),  # the messages are the bottom layer
    ("service/bus.py", ("service.runtime",)),  # the runner is built on the bus, not the other way
    ("service/graph.py", ("service.runtime.runner", "service.bus", "drivers")),  # a graph is cheap
    ("service/runtime", ("service.tools", "service.evaluate", "bench")),
])
def test_layers_point_one_way(module: str, below: tuple[str, ...]) -> None:
    root = ROOT / module
    paths = sorted(root.rglob("*.py")) if root.is_dir() else [root]
    assert {str(p.relative_to(ROOT)): sorted(m for m in imported(p) if inside(m, *below)) for p in paths
            if any(inside(m, *below) for m in imported(p))} == {}


def test_every_driver_module_imports_alone_in_a_fresh_interpreter() -> None:
    """No import order to remember: each driver module can be the first thing a program imports."""
    names = [".".join(p.relative_to(ROOT).with_suffix("").parts) for p in sorted((ROOT / "drivers").rglob("*.py"))
             if p.name != "__init__.py"]
    script = "import importlib, sys\nimportlib.import_module(sys.argv[1])\n"
    procs = {name: subprocess.Popen([sys.executable, "-c", script, name], cwd=ROOT, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.PIPE, text=True) for name in names}  # all at once: they only wait
    errors = {name: p.communicate(timeout=300)[1][-2000:] for name, p in procs.items()}
    assert {name: err for name, err in errors.items() if procs[name].returncode != 0} == {}
