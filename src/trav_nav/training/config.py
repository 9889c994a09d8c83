"""Configuration of the training pipeline: YAML defaults (``config/training.yaml``) overridden
from the command line (``--set section.key=value``, values parsed as YAML), resolved and saved
beside each step's outputs (``<work_dir>/config.<step>.yaml``).

The configuration is a nested dict checked against ``config/training.yaml``'s own keys: an
unknown key in a user file or an override is an error (a typo must not silently train with a
default).
"""

import copy
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import yaml

from ..base.io_utils import PathLike, write_text_atomic

#: The shipped defaults (repository root / config / training.yaml).
DEFAULT_CONFIG_PATH = Path(__file__).resolve().parents[3] / "config" / "training.yaml"


#: Mappings whose keys are free (e.g. one root folder per source domain).
OPEN_MAPPINGS = ("roots", "label_formats", "provenance")


class ConfigError(ValueError):
    """A configuration file or override is malformed or names an unknown key."""


def _load_yaml(path: PathLike) -> Dict[str, Any]:
    try:
        with open(path) as f:
            data = yaml.safe_load(f) or {}
    except OSError as exc:
        raise ConfigError(f"cannot read config {path}: {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: invalid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping")
    return data


def _merge(base: Dict[str, Any], update: Dict[str, Any], where: str, strict: bool = True) -> Dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in update.items():
        if strict and key not in base:
            raise ConfigError(f"unknown config key {where}{key!r}; known: {sorted(base)}")
        if isinstance(base.get(key), dict) and isinstance(value, dict):
            out[key] = _merge(base[key], value, f"{where}{key}.", strict and key not in OPEN_MAPPINGS)
        else:
            out[key] = copy.deepcopy(value)
    return out


def parse_override(text: str) -> Dict[str, Any]:
    """``"a.b.c=value"`` -> ``{"a": {"b": {"c": parsed value}}}`` (value parsed as YAML)."""
    if "=" not in text:
        raise ConfigError(f"override {text!r} must look like section.key=value")
    key, raw = text.split("=", 1)
    parts = [p for p in key.strip().split(".") if p]
    if not parts:
        raise ConfigError(f"override {text!r} has an empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise ConfigError(f"override {text!r}: value is not valid YAML: {exc}") from None
    out: Dict[str, Any] = {parts[-1]: value}
    for p in reversed(parts[:-1]):
        out = {p: out}
    return out


def load_config(path: Optional[PathLike] = None, overrides: Sequence[str] = (), defaults: PathLike = DEFAULT_CONFIG_PATH) -> Dict[str, Any]:
    """Defaults <- user file ``path`` (optional) <- ``overrides`` (``section.key=value``)."""
    cfg = _load_yaml(defaults)
    if path is not None and Path(path).resolve() != Path(defaults).resolve():
        cfg = _merge(cfg, _load_yaml(path), "")
    for text in overrides:
        cfg = _merge(cfg, parse_override(text), "")
    return cfg


def save_resolved(cfg: Dict[str, Any], path: PathLike) -> None:
    """Write the resolved configuration as YAML (atomically)."""
    write_text_atomic(path, "# resolved trav_nav training configuration\n" + yaml.safe_dump(cfg, sort_keys=True))


def add_config_arguments(parser) -> None:
    """The options every training subcommand shares."""
    parser.add_argument("--config", default=None, help=f"YAML file overriding the defaults ({DEFAULT_CONFIG_PATH.name})")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override one setting, e.g. --set ssm.fit.epochs=2 (repeatable)")
    parser.add_argument("--work-dir", default=None, help="folder for all intermediate outputs (config: work_dir)")
    parser.add_argument("--device", default=None, help="cpu (default), cuda, cuda:N; multi-GPU: launch with torchrun")
    parser.add_argument("--resume", action="store_true", help="continue interrupted training from <step>/checkpoints/last.pt")


def config_from_args(args) -> Dict[str, Any]:
    overrides: List[str] = list(args.overrides)
    if getattr(args, "work_dir", None):
        overrides.append(f"work_dir={args.work_dir}")
    if getattr(args, "device", None):
        overrides.append(f"device={args.device}")
    return load_config(args.config, overrides)
