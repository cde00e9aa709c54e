"""The package keeps its shape: imports run one way through the layers, no import cycle, no
module over 500 lines and no function over 60 lines of code (see ``tests/code_shape.py``)."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import networkx as nx
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import code_shape  # noqa: E402


def test_imports_run_one_way_through_the_layers():
    assert code_shape.layer_problems() == []


def test_no_module_or_function_over_size():
    assert code_shape.size_problems() == []


def _module_level_imports(module: code_shape.Module, known: set[str]) -> set[str]:
    """The package's modules that ``module`` imports when it is imported: module-level imports
    (inside ``if``/``try`` too), not those of functions, nor those under ``TYPE_CHECKING``."""
    tree = ast.parse(module.path.read_text())
    package = module.name if module.path.name == "__init__.py" else module.name.rpartition(".")[0]
    out: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        for sub in ast.walk(node) if isinstance(node, (ast.If, ast.Try)) else [node]:
            if isinstance(sub, ast.Import):
                names = [a.name for a in sub.names]
            elif isinstance(sub, ast.ImportFrom):
                parts = package.split(".")
                base = parts[: len(parts) - sub.level + 1] if sub.level else []
                name = ".".join(base + ([sub.module] if sub.module else []))
                names = [name, *(f"{name}.{a.name}" for a in sub.names)]
            else:
                continue
            out.update(n for n in names if n in known and n != module.name)
    return out


def import_cycles() -> list[list[str]]:
    mods = code_shape.modules()
    known = {m.name for m in mods}
    graph = nx.DiGraph()
    graph.add_nodes_from(known)
    for m in mods:
        graph.add_edges_from((m.name, n) for n in _module_level_imports(m, known))
    return sorted(sorted(c) for c in nx.simple_cycles(graph))


def test_no_import_cycle():
    assert import_cycles() == []


@pytest.fixture
def planted(tmp_path, monkeypatch):
    """A copy of the package's layout with one module of each kind, to plant faults in."""
    pkg = tmp_path / "pp_r2r"
    for rel in ("__init__.py", "errors.py", "core/__init__.py", "core/graph.py",
                "io/__init__.py", "io/jsonio.py", "stats/__init__.py", "render/__init__.py",
                "cli/__init__.py"):
        (pkg / rel).parent.mkdir(parents=True, exist_ok=True)
        (pkg / rel).write_text("")
    monkeypatch.setattr(code_shape, "ROOT", tmp_path)
    monkeypatch.setattr(code_shape, "PACKAGE", pkg)
    return pkg


def test_the_checks_find_what_they_look_for(planted):
    (planted / "render" / "__init__.py").write_text("from pp_r2r.stats import x\n")
    (planted / "core" / "graph.py").write_text("import click\nfrom pp_r2r.io import jsonio\n")
    (planted / "io" / "jsonio.py").write_text(
        "from pp_r2r import cli\n\n\ndef f():\n" + "    x = 1\n" * 61)
    assert code_shape.layer_problems() == [
        "pp_r2r.core.graph:1: core imports click (core does no file I/O)",
        "pp_r2r.core.graph:2: core imports pp_r2r.io",
        "pp_r2r.core.graph:2: core imports pp_r2r.io.jsonio",
        "pp_r2r.io.jsonio:1: imports pp_r2r.cli (nothing imports the command line)",
        "pp_r2r.render:1: command render imports command stats",
    ]
    assert code_shape.size_problems() == [
        "pp_r2r.io.jsonio:4: function f has 62 lines of code (at most 60)"]
    (planted / "errors.py").write_text("from pp_r2r import core\n")
    (planted / "core" / "__init__.py").write_text("from pp_r2r.errors import E\n")
    assert import_cycles() == [["pp_r2r.core", "pp_r2r.errors"]]
