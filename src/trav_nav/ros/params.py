"""Node parameters: a dataclass filled from the parameter server, keys equal to field names."""

from dataclasses import MISSING, fields
from typing import Any, Dict, Type, TypeVar

import rospy

P = TypeVar("P")


def coerce(name: str, value: Any, default: Any) -> Any:
    """``value`` converted to the type of ``default``; ValueError naming the parameter if it can't be.

    Booleans accept true/false/1/0 (also as strings, as roslaunch args arrive); lists and dicts
    are taken as they are.
    """
    if isinstance(default, bool):
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0"):
            return value.lower() in ("true", "1")
        if isinstance(value, (bool, int)):
            return bool(value)
        raise ValueError(f"parameter ~{name} must be a boolean, got {value!r}")
    if isinstance(default, (list, dict)):
        if not isinstance(value, type(default)):
            raise ValueError(f"parameter ~{name} must be a {type(default).__name__}, got {value!r}")
        return value
    try:
        return type(default)(value)
    except (TypeError, ValueError):
        raise ValueError(f"parameter ~{name} must be a {type(default).__name__}, got {value!r}") from None


def load_params(cls: Type[P], node: str, namespace: str = "~") -> P:
    """An instance of the dataclass ``cls`` from the parameters under ``namespace``.

    Missing keys take the field defaults; keys under ``namespace`` that are no field are reported
    once (a typo in a launch file should not pass silently); bad values raise ValueError.
    """
    values: Dict[str, Any] = {}
    for f in fields(cls):
        if f.default is not MISSING:
            default = f.default
        elif f.default_factory is not MISSING:  # type: ignore[misc]
            default = f.default_factory()  # type: ignore[misc]
        else:
            raise TypeError(f"{cls.__name__}.{f.name} needs a default to be a node parameter")
        values[f.name] = coerce(f.name, rospy.get_param(namespace + f.name, default), default)
    try:
        present = rospy.get_param(namespace)
    except KeyError:
        present = {}
    known = {f.name for f in fields(cls)}
    unknown = sorted(k for k in present if k not in known) if isinstance(present, dict) else []
    if unknown:
        rospy.logwarn("%s: ignoring unknown parameters %s", node, unknown)
    return cls(**values)


C = TypeVar("C")


def core_config(config_cls: Type[C], params: Any, **overrides: Any) -> C:
    """The core's config dataclass ``config_cls`` from the node parameters of the same names;
    ``overrides`` set fields (also ones the node does not declare) in their place."""
    names = {f.name for f in fields(config_cls)}
    values = {f.name: getattr(params, f.name) for f in fields(params) if f.name in names}
    return config_cls(**{**values, **overrides})
