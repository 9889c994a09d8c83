"""The library under src/trav_nav imports no ROS outside trav_nav.ros (DESIGN.md)."""

import ast
import os
import pathlib
import subprocess
import sys

SRC = pathlib.Path(__file__).resolve().parents[2] / "src" / "trav_nav"
ROS_MODULES = ("rospy", "rosbag", "tf2_ros", "message_filters", "rostest", "roslaunch", "genpy")


def _core_files():
    return [p for p in SRC.rglob("*.py") if "ros" not in p.relative_to(SRC).parts[:1]]


def _imported_roots(path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name.split(".")[0], node.lineno
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module.split(".")[0], node.lineno


def test_core_files_import_no_ros_at_top_level():
    offenders = []
    for path in _core_files():
        for root, lineno in _imported_roots(path):
            if root in ROS_MODULES or root.endswith("_msgs"):
                offenders.append(f"{path.relative_to(SRC)}:{lineno} imports {root}")
    assert not offenders, "ROS imports outside trav_nav.ros:\n" + "\n".join(offenders)


def test_importing_every_core_module_loads_no_rospy():
    modules = []
    for path in _core_files():
        if path.name == "__main__.py":  # importing it runs the command line
            continue
        parts = path.relative_to(SRC).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules.append(".".join(("trav_nav",) + parts))
    modules.sort()
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}:\n"
        "    importlib.import_module(m)\n"
        f"bad = [m for m in {ROS_MODULES!r} if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(SRC.parent), os.environ.get("PYTHONPATH", "")]))
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
