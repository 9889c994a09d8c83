"""The node-parameter loader shared by every node (parameter server replaced by a dict)."""

from dataclasses import dataclass, field
from typing import List

import pytest

from trav_nav.ros import params as params_module
from trav_nav.ros.params import coerce, embedded, load_params, params_from_dict


@dataclass
class Example:
    rate: float = 20.0
    count: int = 3
    enabled: bool = False
    frame: str = "odom"
    items: List[dict] = field(default_factory=list)


def _server(monkeypatch, values):
    warnings = []

    def get_param(name, default=None):
        if name == "~":
            if not values:
                raise KeyError(name)
            return dict(values)
        return values.get(name[1:], default)

    monkeypatch.setattr(params_module.rospy, "get_param", get_param)
    monkeypatch.setattr(params_module.rospy, "logwarn", lambda fmt, *a: warnings.append(fmt % a))
    return warnings


def test_defaults_types_and_unknown_keys(monkeypatch):
    warnings = _server(monkeypatch, {"rate": "5", "enabled": "true", "items": [{"kind": "post"}], "ratee": 1})
    p = load_params(Example, "node")
    assert p == Example(rate=5.0, count=3, enabled=True, frame="odom", items=[{"kind": "post"}])
    assert warnings == ["node: ignoring unknown parameters ['ratee']"]


def test_empty_namespace_gives_defaults(monkeypatch):
    warnings = _server(monkeypatch, {})
    assert load_params(Example, "node") == Example()
    assert warnings == []


@pytest.mark.parametrize(
    "name,value,default,message",
    [("enabled", "yes", False, "must be a boolean"), ("count", "three", 1, "must be a int"), ("items", "[]", [], "must be a list")],
)
def test_bad_values_name_the_parameter(name, value, default, message):
    with pytest.raises(ValueError, match=rf"~{name} {message}"):
        coerce(name, value, default)


@dataclass
class Core:
    speed: float = 0.1
    count: int = 3
    bins: int = 20

    def validate(self):
        if self.count < 1:
            raise ValueError(f"count must be >= 1, got {self.count}")


@dataclass
class Node:
    rate: float = 20.0
    core: Core = embedded(Core, exclude={"bins": "the bundle sets it"})


def test_embedded_config_is_a_nested_mapping_with_full_key_names():
    p, unknown = params_from_dict(Node, {"rate": 5, "core": {"speed": "0.2", "cuont": 1}, "ratee": 1})
    assert p == Node(rate=5.0, core=Core(speed=0.2))
    assert unknown == ["core/cuont", "ratee"]
    assert params_from_dict(Node, {}) == (Node(), [])
    assert Node().core is not Node().core  # every instance its own config


@pytest.mark.parametrize(
    "values,message",
    [
        ({"core": {"speed": "fast"}}, r"parameter ~core/speed must be a float"),
        ({"core": 3}, r"parameter ~core must be a mapping of Core fields"),
        ({"core": {"count": 0}}, r"parameters ~core/: count must be >= 1, got 0"),  # the config's own validate()
        ({"core": {"bins": 10}}, r"~core/bins is not a parameter: the bundle sets it"),
        ({"speed": 0.2}, r"~speed is no parameter here: speed belongs to ~core/, i.e. ~core/speed"),
    ],
)
def test_bad_nested_values_raise_with_the_full_key(values, message):
    with pytest.raises(ValueError, match=message):
        params_from_dict(Node, values)


def test_post_init_checks_of_an_embedded_config_name_its_mapping():
    from trav_nav.mapping.voxel_map import VoxelMapConfig

    @dataclass
    class WithMap:
        voxel_map: VoxelMapConfig = embedded(VoxelMapConfig)

    with pytest.raises(ValueError, match=r"parameters ~voxel_map/: voxel_size must be positive"):
        params_from_dict(WithMap, {"voxel_map": {"voxel_size": -1}})


def test_load_params_reads_nested_keys_from_the_server(monkeypatch):
    warnings = _server(monkeypatch, {"rate": 2.0, "core": {"speed": 0.3, "typo": 1}})
    assert load_params(Node, "node") == Node(rate=2.0, core=Core(speed=0.3))
    assert warnings == ["node: ignoring unknown parameters ['core/typo']"]
