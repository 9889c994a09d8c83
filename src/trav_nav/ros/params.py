"""Node parameters: a dataclass filled from the parameter server, keys equal to field names.

A node's parameters are one dataclass: the node's own fields, plus the core's config dataclass
embedded as one field (:func:`embedded`), e.g. ``safety: SafetyConfig``. On the parameter
server (and in the YAML file) the embedded config is a nested mapping whose keys are its field
names, e.g. ``~safety/speed``. Fields of the embedded config that the node sets itself (the
perception node's class count comes from the model bundle) are no parameters: ``exclude`` names
them, with the reason that an error message gives.
"""

from dataclasses import MISSING, field, fields, is_dataclass
from typing import Any, Dict, List, Mapping, Optional, Tuple, Type, TypeVar

import rospy

P = TypeVar("P")
C = TypeVar("C")

_EXCLUDE = "trav_nav.params.exclude"


def embedded(config_cls: Type[C], exclude: Optional[Mapping[str, str]] = None) -> Any:
    """A dataclass field holding ``config_cls()`` (its defaults), loaded from a nested mapping.

    ``exclude`` maps field names of ``config_cls`` that are no parameters to the reason, e.g.
    ``{"num_classes": "the bundle sets it"}``; setting one is an error that says the reason.
    """
    return field(default_factory=config_cls, metadata={_EXCLUDE: dict(exclude or {})})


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


def _default(cls: type, f) -> Any:
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    raise TypeError(f"{cls.__name__}.{f.name} needs a default to be a node parameter")


def params_from_dict(cls: Type[P], values: Mapping[str, Any], prefix: str = "", exclude: Optional[Mapping[str, str]] = None
                     ) -> Tuple[P, List[str]]:
    """An instance of the dataclass ``cls`` from the mapping ``values`` (a namespace of the
    parameter server), and the full names of the keys in it that are no field.

    Missing keys take the field defaults. A dataclass-valued field (:func:`embedded`) is read from
    the nested mapping of its name, recursively; the embedded config's own checks run
    (``__post_init__``, and ``validate()`` where it has one). Raises ValueError naming the key in
    full (``~safety/speed``) for a value of the wrong type, for a failed check of an embedded
    config, for a key of ``exclude``, and for a field of an embedded config given outside its
    mapping (``~speed`` for ``~safety/speed``).
    """
    exclude = dict(exclude or {})
    out: Dict[str, Any] = {}
    unknown: List[str] = []
    misplaced: Dict[str, str] = {}  # field of an embedded config -> the name of its mapping
    for f in fields(cls):
        default = _default(cls, f)
        name = prefix + f.name
        if f.name in exclude:
            if f.name in values:
                raise ValueError(f"~{name} is not a parameter: {exclude[f.name]}")
        elif is_dataclass(default):
            sub = values.get(f.name, {})
            if not isinstance(sub, Mapping):
                raise ValueError(f"parameter ~{name} must be a mapping of {type(default).__name__} fields, got {sub!r}")
            sub_exclude = f.metadata.get(_EXCLUDE, {})
            out[f.name], sub_unknown = params_from_dict(type(default), sub, name + "/", sub_exclude)
            unknown += sub_unknown
            misplaced.update({g.name: name for g in fields(default) if g.name not in sub_exclude})
        elif f.name in values:
            out[f.name] = coerce(name, values[f.name], default)
    known = {f.name for f in fields(cls)}
    for key in sorted(k for k in values if k not in known):
        if key in misplaced:
            raise ValueError(f"~{prefix}{key} is no parameter here: {key} belongs to ~{misplaced[key]}/, i.e. ~{misplaced[key]}/{key}")
        unknown.append(prefix + key)
    if not prefix:
        return cls(**out), unknown
    try:  # an embedded config: its checks name the field, the message adds where it is
        config = cls(**out)
        validate = getattr(config, "validate", None)
        if callable(validate):
            validate()
    except ValueError as exc:
        raise ValueError(f"parameters ~{prefix}: {exc}") from exc
    return config, unknown


def load_params(cls: Type[P], node: str, namespace: str = "~") -> P:
    """An instance of the dataclass ``cls`` from the parameters under ``namespace``
    (:func:`params_from_dict`).

    Missing keys take the field defaults; keys under ``namespace`` that are no field are reported
    once (a typo in a launch file should not pass silently); bad values raise ValueError.
    """
    try:
        present = rospy.get_param(namespace)
    except KeyError:
        present = {}
    if not isinstance(present, dict):
        present = {}
    params, unknown = params_from_dict(cls, present)
    if unknown:
        rospy.logwarn("%s: ignoring unknown parameters %s", node, unknown)
    return params
