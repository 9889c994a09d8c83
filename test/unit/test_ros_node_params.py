"""Every parameter key that config/, the launch files, the rostests and the README name exists.

The nodes' parameter dataclasses are the reference: each YAML file must load into them without an
unknown key and give exactly the defaults, every ``<param>`` a launch or .test file sets on one of
these nodes must be a key, and the README's parameter tables must list every key, no more.
"""

import re
import xml.etree.ElementTree as ET
from dataclasses import fields, is_dataclass
from pathlib import Path

import pytest

pytest.importorskip("rospy")
yaml = pytest.importorskip("yaml")

from trav_nav.ros.greenhouse_sim import GreenhouseSimParams  # noqa: E402
from trav_nav.ros.params import _EXCLUDE, params_from_dict  # noqa: E402
from trav_nav.ros.perception_node import PerceptionParams  # noqa: E402
from trav_nav.ros.safety_controller import SafetyControllerParams  # noqa: E402
from trav_nav.ros.scan_filter import ScanFilterParams  # noqa: E402
from trav_nav.ros.subgoal_trial import SubgoalTrialParams  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]

#: node type (launch files) -> its parameter dataclass
NODES = {
    "perception_node": PerceptionParams,
    "safety_controller": SafetyControllerParams,
    "scan_filter": ScanFilterParams,
    "greenhouse_sim": GreenhouseSimParams,
    "subgoal_trial": SubgoalTrialParams,
}
YAML_FILES = {"perception.yaml": PerceptionParams, "safety_controller.yaml": SafetyControllerParams, "scan_filter.yaml": ScanFilterParams}


def keys(cls, prefix=""):
    """Every parameter key of ``cls``, embedded configs as ``name/field``."""
    out = set()
    defaults = cls()
    for f in fields(cls):
        value = getattr(defaults, f.name)
        if is_dataclass(value):
            skip = f.metadata.get(_EXCLUDE, {})
            out |= {k for k in keys(type(value), prefix + f.name + "/") if k.split("/")[-1] not in skip}
        else:
            out.add(prefix + f.name)
    return out


@pytest.mark.parametrize("name", sorted(YAML_FILES))
def test_node_yaml_has_every_key_with_its_default_and_a_comment(name):
    cls = YAML_FILES[name]
    text = (ROOT / "config" / name).read_text()
    assert params_from_dict(cls, yaml.safe_load(text)) == (cls(), [])

    def flat(d, prefix=""):
        return {k2 for k, v in d.items() for k2 in (flat(v, prefix + k + "/") if isinstance(v, dict) else {prefix + k})}

    assert flat(yaml.safe_load(text)) == keys(cls), "the file lists every key"
    for line in text.splitlines():
        if re.match(r"\s*\w+:", line):
            assert "#" in line, f"{name}: undocumented parameter line: {line}"


def _launch_params():
    """(file, node type, param name) of every <param> inside a <node> of ours."""
    for path in sorted((ROOT / "launch").glob("*.launch")) + sorted((ROOT / "test" / "rostest").glob("*.test")):
        for node in ET.parse(path).getroot().iter("node"):
            if node.get("pkg") == "trav_nav" and node.get("type") in NODES:
                for p in node.findall("param"):
                    yield path.name, node.get("type"), p.get("name")
                for p in node.findall("rosparam"):
                    if p.get("param"):
                        yield path.name, node.get("type"), p.get("param")


def test_launch_and_rostest_files_set_existing_keys():
    found = list(_launch_params())
    assert ("perception.launch", "perception_node", "voxel_map/geometry_only") in found
    assert ("safety_controller.test", "safety_controller", "safety/holdoff") in found
    for file, node, name in found:
        assert name in keys(NODES[node]), f"{file}: <param name={name!r}> is no parameter of {node}"


def _readme_tables():
    """node -> the ``~keys`` in the first column of its README parameter table."""
    text = (ROOT / "README.md").read_text()
    section = text[text.index("\n## Nodes\n"):]
    section = section[:section.index("\n## ", 1)]
    out = {}
    for block in section.split("\n### ")[1:]:
        node = re.match(r"`(\w+)`", block).group(1)
        out[node] = {k for line in block.splitlines() if line.startswith("| `~") for k in re.findall(r"`~([\w/]+)`", line.split(" | ")[0])}
    return out


def test_readme_parameter_tables_list_exactly_the_keys():
    tables = _readme_tables()
    assert set(tables) == {"perception_node", "safety_controller", "scan_filter", "greenhouse_sim"}
    for node, documented in tables.items():
        assert documented == keys(NODES[node]), f"README table of {node}"


def test_perception_runtime_must_be_a_known_one():
    assert params_from_dict(PerceptionParams, {"runtime": "eager"})[0].runtime == "eager"
    with pytest.raises(ValueError, match=r"~runtime must be one of \['auto', 'eager', 'aoti'\], got 'onnx'"):
        params_from_dict(PerceptionParams, {"runtime": "onnx"})
