"""The node-parameter loader shared by every node (parameter server replaced by a dict)."""

from dataclasses import dataclass, field
from typing import List

import pytest

from trav_nav.ros import params as params_module
from trav_nav.ros.params import coerce, load_params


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


def test_core_config_takes_the_fields_of_the_same_names():
    from trav_nav.ros.params import core_config

    @dataclass
    class Core:
        rate: float = 1.0
        count: int = 0

    assert core_config(Core, Example(rate=5.0, count=7, frame="map")) == Core(rate=5.0, count=7)
