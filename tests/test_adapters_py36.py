"""What a patched agent codebase imports runs where the codebases run: Python 3.6+, networkx 2 or 3.

EnvDrop and Recurrent-VLN-BERT document Python 3.6, HAMT and DUET 3.8, and their environments
hold networkx 2. A patched codebase imports :mod:`pp_r2r.adapters` (and, with the PROPER
patches, :mod:`pp_r2r.proper`): every module those import, directly or through others, at the
top of a module or inside a function, must pass ``vermin -t=3.6-`` (the minimum-version checker)
and import no third-party package beyond numpy, networkx, torch and the simulator. The closure
is computed here from each module's source (``ast``); imports under ``if TYPE_CHECKING:`` are
left out, as they never run. A last test runs the adapter tests again with networkx 2.8.8.
"""

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Dict, Iterator, List, Set, Tuple

import pytest

ROOT = Path(__file__).resolve().parent.parent
ROOTS = ("pp_r2r.adapters", "pp_r2r.proper")
"""The packages a patched codebase imports; every module of each is a root of the closure."""
ALLOWED = {"numpy", "networkx", "torch", "MatterSim"}
"""The third-party packages the closure may import (MatterSim: the simulator itself)."""
COMMAND_LINE = ("click", "orjson", "tqdm", "httpx", "jsonschema")


def module_file(name: str) -> Path:
    """The source of the pp_r2r module ``name`` (a package's ``__init__.py``), or ``None``
    for a namespace package (a folder without one: nothing runs)."""
    path = ROOT.joinpath(*name.split("."))
    if path.is_dir():
        init = path / "__init__.py"
        return init if init.exists() else None
    return path.with_suffix(".py") if path.with_suffix(".py").exists() else None


def _type_checking_only(node: ast.AST) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
        or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


def _imports(tree: ast.AST) -> Iterator[ast.AST]:
    """The import statements of ``tree`` that can run (not under ``if TYPE_CHECKING:``)."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif _type_checking_only(node):
            for child in node.orelse:  # the else branch runs
                yield from _imports(child)
        else:
            yield from _imports(node)


def imported_names(name: str, path: Path) -> Iterator[str]:
    """Every module name an import statement of ``name`` (its source ``path``) may load:
    ``from a import b`` gives ``a`` and ``a.b`` (``b`` may be a submodule)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in _imports(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
            continue
        base = node.module or ""
        if node.level:
            parts = package.split(".")[: len(package.split(".")) - node.level + 1]
            base = ".".join(parts + ([node.module] if node.module else []))
        yield base
        yield from (f"{base}.{a.name}" for a in node.names)


def closure(roots) -> Tuple[Dict[str, Path], Set[Tuple[str, str]]]:
    """``({module: source}, {(third-party top-level name, importing module)})`` of every pp_r2r
    module the ``roots`` load, their parent packages included (importing ``a.b`` runs ``a``)."""
    files: Dict[str, Path] = {}
    outside: Set[Tuple[str, str]] = set()
    todo: List[str] = list(roots)
    while todo:
        name = todo.pop()
        if name in files:
            continue
        path = module_file(name)
        if path is None:
            continue
        files[name] = path
        parts = name.split(".")
        todo.extend(".".join(parts[:i]) for i in range(1, len(parts)))
        for imported in imported_names(name, path):
            if imported.split(".")[0] == "pp_r2r":
                todo.append(imported)
            elif imported.split(".")[0] not in sys.stdlib_module_names:
                outside.add((imported.split(".")[0], name))
    return files, outside


def _root_modules() -> List[str]:
    """Every module of the :data:`ROOTS` packages that exist in the checkout."""
    out = []
    for root in ROOTS:
        folder = ROOT.joinpath(*root.split("."))
        out.extend(f"{root}.{p.stem}" if p.stem != "__init__" else root
                   for p in sorted(folder.glob("*.py")))
    return out


def test_the_closure_is_found_from_the_imports():
    """The closure holds what the adapters visibly import (a hand-checked part of it)."""
    files, _ = closure(["pp_r2r.adapters"])
    assert {"pp_r2r", "pp_r2r.adapters", "pp_r2r.adapters.edges", "pp_r2r.adapters.graphs",
            "pp_r2r.core.entry", "pp_r2r.core.navigation", "pp_r2r.io.connectivity"} <= set(files)
    assert not any(m.startswith(("pp_r2r.cli", "pp_r2r.builder")) for m in files)


def test_the_closure_passes_vermin_for_python_3_6():
    vermin = shutil.which("vermin", path=str(Path(sys.executable).parent)) or shutil.which(
        "vermin")
    assert vermin, "vermin is not installed (pip install -e '.[dev]')"
    files, _ = closure(_root_modules())
    run = subprocess.run([vermin, "-q", "--no-tips", "--violations", "-t=3.6-",
                          *sorted(str(p) for p in files.values())],
                         capture_output=True, text=True)
    assert run.returncode == 0 and not run.stdout.strip(), (
        f"modules a patched codebase imports need a newer Python than 3.6:\n{run.stdout}"
        f"{run.stderr}")


def test_the_closure_imports_only_numpy_networkx_torch():
    _, outside = closure(_root_modules())
    assert sorted(x for x in outside if x[0] not in ALLOWED) == []


def test_importing_the_adapters_loads_no_command_line_package():
    """What actually runs: a fresh interpreter imports the adapters and their simulator module,
    which load neither torch nor the simulator (a codebase may run without them), then PROPER
    (which needs torch); none of the command line's packages is loaded."""
    code = ("import sys, importlib\n"
            "import pp_r2r.adapters, pp_r2r.adapters.mattersim_v01\n"
            "print(sorted(m for m in ('torch', 'MatterSim') if m in sys.modules))\n"
            f"for m in {list(ROOTS)!r}:\n"
            "    importlib.import_module(m)\n"
            f"print(sorted(n for n in sys.modules if n.split('.')[0] in {COMMAND_LINE!r}))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split("\n") == ["[]", "[]", ""]


NETWORKX_2 = "networkx==2.8.8"


@pytest.fixture(scope="module")
def networkx2_python(tmp_path_factory):
    """A virtual environment over this one's packages with networkx 2.8.8 in front of them:
    its own site-packages (networkx 2) first, then this environment's (a ``.pth`` file that
    adds them, with their own ``.pth`` files: the editable pp-r2r, MatterSim)."""
    import site
    import sysconfig

    venv = tmp_path_factory.mktemp("nx2") / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    own = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()"
                          "['purelib'])"], capture_output=True, text=True, check=True)
    parent = [p for p in site.getsitepackages() if Path(p).is_dir()] or [
        sysconfig.get_paths()["purelib"]]
    (Path(own.stdout.strip()) / "zz_parent_environment.pth").write_text(
        "".join(f"import site; site.addsitedir({p!r})\n" for p in parent))
    pip = subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", NETWORKX_2],
                         capture_output=True, text=True)
    if pip.returncode:
        pytest.skip(f"{NETWORKX_2} could not be installed (it comes from the package index): "
                    f"{pip.stderr.strip().splitlines()[-1:]}")
    version = subprocess.run([str(python), "-c", "import networkx; print(networkx.__version__)"],
                             capture_output=True, text=True, check=True).stdout.strip()
    assert version == "2.8.8"
    return python


@pytest.mark.slow
def test_the_adapter_tests_pass_with_networkx_2(networkx2_python):
    run = subprocess.run([str(networkx2_python), "-m", "pytest", "-q", "-p", "no:cacheprovider",
                          "-m", "not realdata", "tests/test_adapters.py",
                          "tests/test_ndh_adapters.py", "--doctest-modules",
                          "pp_r2r/adapters"],
                         capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]


@pytest.mark.slow
def test_the_source_tree_on_pythonpath_is_enough_with_networkx_2(networkx2_python, tmp_path):
    """docs/agents/README.md's recipe for a codebase's own environment: no install, the
    checkout's folder on ``PYTHONPATH``, numpy and networkx (here 2.8.8) beside it. Run without
    the ``site`` module, so that nothing installed (an editable pp-r2r) is found instead."""
    import json

    paths = subprocess.run([str(networkx2_python), "-c", "import networkx, numpy, os; print("
                            "os.path.dirname(os.path.dirname(networkx.__file__)), "
                            "os.path.dirname(os.path.dirname(numpy.__file__)), sep='\\n')"],
                           capture_output=True, text=True, check=True).stdout.split()
    code = ("import json, networkx, pp_r2r\n"
            "from pp_r2r import adapters\n"
            "G = networkx.Graph()\n"
            "G.add_weighted_edges_from([('a', 'b', 1.0), ('b', 'c', 1.0), ('a', 'e', 1.0), "
            "('e', 'b', 1.0)])\n"
            "item = {'scan': 's', 'path': ['a', 'e', 'b', 'c'], 'perturbation': {"
            "'deleted_edge': ['a', 'b'], 'step': 0, 'rejoin_index': 1, 'rejoin_node': 'b', "
            "'detour': ['a', 'e', 'b'], 'detour_length': 2.0}}\n"
            "g = adapters.EpisodeGraphs({'s': G})\n"
            "print(json.dumps([networkx.__version__, pp_r2r.__file__, g.distances(item)['a']['c'],"
            " g.teacher(item, 'a', 0), adapters.refused_walk(item, ['a', 'b', 'c'])]))")
    env = {"PYTHONPATH": os.pathsep.join([str(ROOT), *paths]), "PATH": os.environ["PATH"]}
    run = subprocess.run([str(networkx2_python), "-S", "-c", code], capture_output=True,
                         text=True, cwd=tmp_path, env=env)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout) == ["2.8.8", str(ROOT / "pp_r2r" / "__init__.py"), 3.0, "e",
                                      ["a"]]
