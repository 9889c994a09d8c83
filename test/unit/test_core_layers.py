"""The package's layers: each imports only the layers below it.

Every ``import`` and ``from ... import`` counts, relative ones and those inside functions alike
(a lazy import is still a dependency). The layers, lowest first:

- ``base``: camera, geometry, classes, parts, io_utils, constants, priority, standing
- ``model``, ``mapping``, ``control``, ``sim``, ``data``: each on ``base`` only
- ``training``: recordings and images -> bundle (no simulator, no command line)
- ``datagen``: the simulator's data on disk (training sets, traversals, contact sheet); it may
  run as the first step of the training pipeline
- ``experiments``: closed loop, map threshold, TEM table, baselines, metrics, test set
- ``ros``: the ROS adapters, on any library layer
- ``cli``: the ``trav_nav`` command, one module per subcommand; the only layer above ``ros``

Nothing imports ``cli``; only ``cli`` imports ``ros``.
"""

import ast
import os
import pathlib
import shutil
import subprocess
import sys
from typing import Dict, Iterator, List, Set, Tuple

import pytest

SRC = pathlib.Path(__file__).resolve().parents[2] / "src"
PACKAGE = SRC / "trav_nav"

LIBRARY = ("base", "model", "mapping", "control", "sim", "data", "training", "datagen", "experiments")
ALLOWED: Dict[str, Set[str]] = {
    "base": set(),
    "model": {"base"},
    "mapping": {"base"},
    "control": {"base"},
    "sim": {"base"},
    "data": {"base"},
    "training": {"base", "model", "data"},
    "datagen": {"base", "sim", "data", "training"},
    "experiments": {"base", "model", "mapping", "control", "sim", "data", "training", "datagen"},
    "ros": set(LIBRARY),
    "cli": set(LIBRARY) | {"ros"},
}


def module_name(path: pathlib.Path, src: pathlib.Path = SRC) -> Tuple[str, bool]:
    """(dotted module name, is a package) of a source file under ``src``."""
    parts = list(path.relative_to(src).with_suffix("").parts)
    if parts[-1] == "__init__":
        return ".".join(parts[:-1]), True
    return ".".join(parts), False


def _is_module(src: pathlib.Path, dotted: str) -> bool:
    base = src.joinpath(*dotted.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def imported_modules(path: pathlib.Path, src: pathlib.Path = SRC) -> Iterator[Tuple[str, int]]:
    """Every module that ``path`` imports, wherever the statement sits: (dotted name, line)."""
    name, is_package = module_name(path, src)
    package = name if is_package else name.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                if node.level - 1 >= len(base):
                    raise ValueError(f"{path}:{node.lineno}: relative import beyond the top package")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            # "from .. import pipeline" imports the module <package>.pipeline
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                yield (sub if _is_module(src, sub) else target), node.lineno


def layer(module: str) -> str:
    """The layer of a trav_nav module: its folder; the top-level package itself is ``base``."""
    parts = module.split(".")
    return "base" if len(parts) == 1 else parts[1]


def violations(files, src: pathlib.Path = SRC) -> List[str]:
    """``path:line: <layer> imports <layer> (module)`` for each import against :data:`ALLOWED`."""
    found = []
    for path in files:
        own = layer(module_name(path, src)[0])
        for target, lineno in sorted(set(imported_modules(path, src))):
            if target.split(".")[0] != "trav_nav":
                continue
            other = layer(target)
            if other != own and other not in ALLOWED[own]:
                found.append(f"{path.relative_to(src)}:{lineno}: {own} imports {other} ({target})")
    return found


def test_every_package_is_a_layer():
    packages = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    modules = {p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__"}
    assert packages == set(ALLOWED), f"packages without a layer or layers without a package: {packages ^ set(ALLOWED)}"
    assert not modules, f"modules outside a layer's folder: {sorted(modules)}"


def test_each_layer_imports_only_the_layers_below_it():
    found = violations(sorted(PACKAGE.rglob("*.py")))
    assert not found, "imports against the layering:\n" + "\n".join(found)


def test_subcommands_live_in_cli():
    from trav_nav.cli import SUBCOMMANDS

    outside = {name: mod for name, (mod, _) in SUBCOMMANDS.items() if not mod.startswith("trav_nav.cli.")}
    assert not outside, f"subcommands outside trav_nav.cli: {outside}"
    missing = {name: mod for name, (mod, _) in SUBCOMMANDS.items() if not _is_module(SRC, mod)}
    assert not missing, f"subcommands without a module: {missing}"


def test_every_subcommand_parses_its_help():
    from trav_nav.cli import SUBCOMMANDS, build_parser

    for name in SUBCOMMANDS:
        with pytest.raises(SystemExit) as exc:
            build_parser(name).parse_args([name, "--help"])
        assert exc.value.code == 0, name


def test_python_dash_m_runs_the_command_line():
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]))
    result = subprocess.run([sys.executable, "-m", "trav_nav.cli", "--help"], env=env, capture_output=True, text=True)
    assert result.returncode == 0 and "build-model" in result.stdout, result.stderr


@pytest.mark.parametrize(
    "where, statement, expected",
    [
        ("training/pipeline.py", "from ..cli import main", "training imports cli (trav_nav.cli)"),
        ("training/masks.py", "def _lazy():\n    from ..sim.simulator import Simulator", "training imports sim (trav_nav.sim.simulator)"),
        ("mapping/voxel_map.py", "import trav_nav.ros.conversions", "mapping imports ros (trav_nav.ros.conversions)"),
        ("data/sources.py", "from ..experiments import closed_loop", "data imports experiments (trav_nav.experiments.closed_loop)"),
        ("model/network.py", "from trav_nav.training.tem import TemConfig", "model imports training (trav_nav.training.tem)"),
    ],
)
def test_a_backward_import_is_caught(tmp_path, where, statement, expected):
    """The same check on a copy of the tree with one backward import added reports that import, and only it."""
    shutil.copytree(PACKAGE, tmp_path / "trav_nav", ignore=shutil.ignore_patterns("__pycache__"))
    path = tmp_path / "trav_nav" / where
    path.write_text(path.read_text() + "\n\n" + statement + "\n")
    found = violations(sorted((tmp_path / "trav_nav").rglob("*.py")), src=tmp_path)
    assert len(found) == 1 and found[0].startswith(f"trav_nav/{where}:") and found[0].endswith(expected), found
