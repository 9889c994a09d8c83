"""Configuration of the training pipeline: one typed tree, :class:`TrainingConfig`.

Each YAML section is a frozen dataclass whose field names are the YAML keys; the sections that
a training function takes as a whole are that function's own config type (``sources.fit`` and
``ssm.fit`` are :class:`~trav_nav.training.common.FitConfig`, ``tem`` is
:class:`~trav_nav.training.tem.TemConfig`, ``masks`` adds its two inputs to
:class:`~trav_nav.training.masks.MaskConfig`).

Defaults: the dataclass defaults are the values of ``config/training.yaml``, which documents
every setting; a test checks that loading the YAML gives exactly ``TrainingConfig()``.
:func:`load_config` reads the YAML, then a user file, then ``--set section.key=value``
overrides (values parsed as YAML). Every key is checked: an unknown key is an error naming its
full path (a typo must not silently train with a default); only ``sources.roots`` and
``sources.label_formats`` have free keys (one per source domain). Values are converted to the
field's type (int, float, str, bool, list of str, mapping of str) or rejected. Fields marked
:data:`~trav_nav.training.common.DERIVED` (the seeds of :class:`FitConfig` and
:class:`TemConfig`) are no settings: the pipeline sets them from the top-level ``seed``.

:func:`validate_config` checks what types cannot (ranges, choices, that the named folders,
files and device exist), so that ``build-model`` fails in seconds on a value that would
otherwise stop it at a late step. :func:`save_resolved` writes the resolved configuration beside
each step's outputs (``<work_dir>/config.<step>.yaml``).
"""

import re
import typing
from dataclasses import MISSING, dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence

import yaml

from ..base.constants import GREENHOUSE_DATES, PAPER_THRESHOLD
from ..base.io_utils import PathLike, write_text_atomic
from .common import DERIVED, FitConfig
from .masks import MaskConfig
from .tem import NEGATIVES_CHOICES, UNLABELED_CHOICES, TemConfig, loss_problem

#: The shipped defaults (repository root / config / training.yaml).
DEFAULT_CONFIG_PATH = Path(__file__).resolve().parents[3] / "config" / "training.yaml"

#: Label formats of the source datasets that have several (:func:`trav_nav.data.sources.open_source_dataset`);
#: the first is the default.


class ConfigError(ValueError):
    """A configuration file or override is malformed, names an unknown key or holds a bad value."""


# ----------------------------------------------------------------------------- the tree
#: Dates of the simulated house that ``simulate.extra_traversals`` may add: all but B, whose
#: traversal (``data/greenhouse_B``) is always recorded.
EXTRA_TRAVERSAL_DATES = tuple(v for v in GREENHOUSE_DATES if v != "B")


@dataclass(frozen=True)
class SimulateConfig:
    """Stand-in data from the simulator (``trav_nav simulate-data``)."""

    greenhouse_seed: int = 0  #: seed of the greenhouse layout, the same for Greenhouse A and B
    target_frames: int = 400  #: unlabeled random views of Greenhouse A (SSM training + calibration)
    #: looks of Greenhouse A the target views are spread over: the default look, then looks 1, 2, ...
    #: (:func:`trav_nav.datagen.simdata.target_look_seeds`); 1 = the default look only
    target_looks: int = 1
    source_frames: int = 200  #: labelled images per source domain
    #: scenes per source domain: its own, then scenes with another layout, light and ground
    #: (:func:`trav_nav.datagen.simdata.source_scene_seeds`); 1 = the domain's own scene only
    source_scenes: int = 1
    source_seed: int = 1  #: seed of the first source domain's scene (+1 per domain)
    camera_width: int = 640  #: recorded camera image [px]
    camera_height: int = 480
    traversal_rate: float = 2.0  #: camera rate of the recorded traversal of Greenhouse B [Hz]
    traversal_max_time: float = 0.0  #: stop the traversal after this much simulated time [s]; 0 = the whole traversal
    #: dates of further traversals of the same house, each recorded like Greenhouse B's into
    #: ``data/traversal_<date>``; with ``masks.recording`` unset they join the TEM's drives
    #: (:func:`trav_nav.training.pipeline.traversal_dirs`); [] = Greenhouse B's drive only
    extra_traversals: List[str] = field(default_factory=list)


@dataclass(frozen=True)
class DriveConfig:
    """A robot's own drive as the training data (``trav_nav build-model --bag``): one rosbag whose
    frames are both the unlabelled target images and the traversal of the masks."""

    bag: str = ""  #: rosbag of the drive; "" = the simulator's data (``simulate``)
    rgb_topic: str = "/camera/rgb/image_raw"
    depth_topic: str = "/camera/depth_registered/image_raw"  #: registered to the RGB camera (16UC1 mm or 32FC1 m)
    camera_info_topic: str = "/camera/rgb/camera_info"
    map_frame: str = "odom"  #: fixed frame of the trajectory (odom, or map)
    base_frame: str = "base_link"
    max_dt: float = 0.03  #: most RGB / depth stamp difference of a pair [s]
    every: int = 1  #: keep every n-th RGB-D pair


@dataclass(frozen=True)
class SourcesConfig:
    """The labelled source datasets and their models (``trav_nav train-sources``)."""

    domains: List[str] = field(default_factory=lambda: ["camvid", "cityscapes", "freiburg_forest"])
    roots: Dict[str, str] = field(default_factory=dict)  #: domain -> dataset folder; default <work_dir>/data/sources/<domain>
    label_formats: Dict[str, str] = field(default_factory=dict)  #: domain -> label format (:data:`trav_nav.data.sources.LABEL_FORMATS`)
    split: str = "train"  #: dataset split to train on
    limit: int = 0  #: most images per dataset; 0 = all
    val_fraction: float = 0.1  #: images held out for early stopping
    fit: FitConfig = field(default_factory=lambda: FitConfig(
        epochs=15, batch_size=8, lr=1e-3, weight_decay=1e-5, crop_width=240, crop_height=128, hflip=True, patience=4,
        max_steps_per_epoch=0, class_weight_max=0.0))


@dataclass(frozen=True)
class PseudoLabelsConfig:
    """The vote of the source models on the target images (``trav_nav pseudo-label``)."""

    target: str = ""  #: recording or image folder of the target images; default <work_dir>/data/greenhouse_A (drive.bag: data/drive)
    #: the masks' drives (every folder of trav_nav.training.pipeline.traversal_dirs) join the target images, so that the
    #: SSM learns the date and house the TEM is trained on; their names get the prefix d<k>_ (README, Training)
    with_drives: bool = False
    mode: str = "majority"  #: majority | unanimous (:data:`trav_nav.training.pseudo_labels.VOTE_MODES`)
    heldout_fraction: float = 0.15  #: images kept out of SSM training for P(z_o | l)
    batch_size: int = 4  #: inference batch


@dataclass(frozen=True)
class SsmConfig:
    """The SSM on the pseudo-labelled target images (``trav_nav train-ssm``)."""

    init_from: str = "camvid"  #: source domain whose model's weights start the SSM; "" = random init
    fit: FitConfig = field(default_factory=lambda: FitConfig(
        epochs=16, batch_size=8, lr=5e-4, weight_decay=1e-5, crop_width=240, crop_height=128, hflip=True, patience=3,
        max_steps_per_epoch=0, class_weight_max=2.0))


@dataclass(frozen=True)
class MasksConfig(MaskConfig):
    """The traversability masks (``trav_nav make-masks``): their inputs and :class:`MaskConfig`."""

    recording: str = ""  #: recording folder of the traversal; default <work_dir>/data/greenhouse_B (drive.bag: data/drive)
    trajectory: str = ""  #: TUM file of base_link replacing the recording's base_poses.txt; "" = none
    #: recording folders of further drives (other paths, dates, houses): each gets its own masks
    #: (``masks_<k>/``), and the TEM trains and calibrates on all of them together; their
    #: trajectories are their own base_poses.txt
    more_recordings: List[str] = field(default_factory=list)

    def mask_config(self) -> MaskConfig:
        """The :class:`MaskConfig` part (what :func:`~trav_nav.training.masks.make_masks` takes)."""
        return MaskConfig(**{f.name: getattr(self, f.name) for f in fields(MaskConfig)})


#: ``calibration.frames``: the frames whose pixels make P(z_tau | tau)
CALIBRATION_FRAMES = ("all", "heldout")


@dataclass(frozen=True)
class CalibrationConfig:
    """The likelihood tables of the voxel map (``trav_nav calibrate``)."""

    prior: float = 1.0  #: Laplace prior (counts per cell) of both likelihood tables
    #: share of the known negatives' histogram in P(z_tau | tau = 0); the rest is the histogram of
    #: every counted unmasked pixel (0: that alone, as the paper)
    negative_share: float = 0.5
    #: frames whose pixels make P(z_tau | tau): ``all`` the traversal's frames (the TEM trained on
    #: 80 % of them) or ``heldout`` the TEM's held-out blocks only (tem.heldout_fraction, heldout_block)
    frames: str = "all"


@dataclass(frozen=True)
class BundleConfig:
    """The model bundle (``trav_nav bundle``)."""

    path: str = ""  #: the bundle file; "" = :data:`trav_nav.base.constants.DEFAULT_BUNDLE_NAME`
    threshold: float = PAPER_THRESHOLD  #: normalised traversability above which a plant pixel is traversable
    report: str = ""  #: the training report (.json, and .md beside it); "" = <bundle path without .bundle>.report.json


@dataclass(frozen=True)
class TrainingConfig:
    """The whole training configuration (config/training.yaml)."""

    work_dir: str = "build/model_run"  #: folder of all intermediate outputs
    device: str = "cpu"  #: cpu | cuda | cuda:N
    threads: int = 2  #: torch CPU threads; 0 = torch's default
    seed: int = 0  #: seeds every random choice of the training (each step adds its own offset)
    input_width: int = 480  #: network input of the bundle [px]
    input_height: int = 256
    scale: float = 2.0  #: ESPNetv2 width scale s
    tem_kernel: int = 3  #: TEM conv kernel: 3 (paper) | 1
    simulate: SimulateConfig = field(default_factory=SimulateConfig)
    drive: DriveConfig = field(default_factory=DriveConfig)
    sources: SourcesConfig = field(default_factory=SourcesConfig)
    pseudo_labels: PseudoLabelsConfig = field(default_factory=PseudoLabelsConfig)
    ssm: SsmConfig = field(default_factory=SsmConfig)
    masks: MasksConfig = field(default_factory=MasksConfig)
    tem: TemConfig = field(default_factory=TemConfig)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)
    bundle: BundleConfig = field(default_factory=BundleConfig)


# ----------------------------------------------------------------------------- reading
def setting_names(cls) -> List[str]:
    """The keys of config dataclass ``cls`` (its fields but the :data:`DERIVED` ones)."""
    return [f.name for f in fields(cls) if DERIVED not in f.metadata]


_TYPE_NAMES = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}


def _leaf(value: Any, tp: type, key: str) -> Any:
    """``value`` as ``tp`` (bool, int, float or str), or ConfigError naming ``key``."""
    ok: Any = MISSING
    if tp is bool:
        if isinstance(value, bool):
            ok = value
    elif tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            ok = value
        elif isinstance(value, float) and value.is_integer():
            ok = int(value)
        elif isinstance(value, str) and re.fullmatch(r"\s*[-+]?\d+\s*", value):
            ok = int(value)
    elif tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            ok = float(value)
        elif isinstance(value, str):  # YAML reads 5e-5 (no dot) as a string
            try:
                ok = float(value)
            except ValueError:
                pass
    elif tp is str:
        if value is None:  # an empty YAML value, e.g. --set pseudo_labels.target=
            ok = ""
        elif isinstance(value, str):
            ok = value
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            ok = str(value)
    else:
        raise TypeError(f"{key}: unsupported config type {tp!r}")
    if ok is MISSING:
        raise ConfigError(f"{key} must be {_TYPE_NAMES[tp]}, got {value!r}")
    return ok


def _value(current: Any, value: Any, tp: Any, key: str) -> Any:
    """``value`` for the field ``key`` of type ``tp`` whose value is ``current``."""
    if is_dataclass(tp):
        if value is None:  # an empty section
            return current
        return _merge(current, value, key + ".")
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is list:
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key} must be a list, got {value!r}")
        return [_leaf(v, args[0], f"{key}[{i}]") for i, v in enumerate(value)]
    if origin is dict:
        if value is None:
            return dict(current)
        if not isinstance(value, Mapping):
            raise ConfigError(f"{key} must be a mapping, got {value!r}")
        out = dict(current)  # free keys: merged into the current mapping
        for k, v in value.items():
            out[_leaf(k, args[0], f"{key} key")] = _leaf(v, args[1], f"{key}.{k}")
        return out
    return _leaf(value, tp, key)


def _merge(obj: Any, data: Any, where: str) -> Any:
    """Config dataclass ``obj`` with the values of mapping ``data`` (keys under ``where``)."""
    name = where.rstrip(".") or "the configuration"
    if not isinstance(data, Mapping):
        raise ConfigError(f"{name} must be a mapping of {', '.join(setting_names(type(obj)))}; got {data!r}")
    hints = typing.get_type_hints(type(obj))
    by_name = {f.name: f for f in fields(obj)}
    changes: Dict[str, Any] = {}
    for key, value in data.items():
        f = by_name.get(key) if isinstance(key, str) else None
        if f is None:
            raise ConfigError(f"unknown config key {where}{key}; {name} has {', '.join(setting_names(type(obj)))}")
        if DERIVED in f.metadata:
            raise ConfigError(f"{where}{key} is not a setting: {f.metadata[DERIVED]}")
        changes[key] = _value(getattr(obj, key), value, hints[key], where + key)
    try:
        return replace(obj, **changes)
    except (TypeError, ValueError) as exc:  # the dataclass's own checks (__post_init__)
        raise ConfigError(str(exc) if str(exc).startswith(where or "-") else f"{name}: {exc}") from None


def update_config(cfg: TrainingConfig, values: Mapping[str, Any]) -> TrainingConfig:
    """``cfg`` with the nested mapping ``values`` applied (sections merged key by key, every key and
    value checked as in a config file)."""
    return _merge(cfg, values, "")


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


def apply_overrides(cfg: TrainingConfig, overrides: Sequence[str]) -> TrainingConfig:
    """``cfg`` with the ``section.key=value`` overrides applied in order."""
    for text in overrides:
        cfg = update_config(cfg, parse_override(text))
    return cfg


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


def _from_file(cfg: TrainingConfig, path: PathLike) -> TrainingConfig:
    data = _load_yaml(path)
    try:
        return update_config(cfg, data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def load_config(path: Optional[PathLike] = None, overrides: Sequence[str] = (),
                defaults: PathLike = DEFAULT_CONFIG_PATH) -> TrainingConfig:
    """Defaults (``defaults``) <- user file ``path`` (optional) <- ``overrides`` (``section.key=value``)."""
    cfg = _from_file(TrainingConfig(), defaults)
    if path is not None and Path(path).resolve() != Path(defaults).resolve():
        cfg = _from_file(cfg, path)
    return apply_overrides(cfg, overrides)


# ----------------------------------------------------------------------------- writing
def config_dict(cfg: Any) -> Dict[str, Any]:
    """Config dataclass ``cfg`` (the tree or a section) as a nested dict of its settings (YAML keys)."""
    out: Dict[str, Any] = {}
    for name in setting_names(type(cfg)):
        v = getattr(cfg, name)
        out[name] = config_dict(v) if is_dataclass(v) else list(v) if isinstance(v, list) else dict(v) if isinstance(v, dict) else v
    return out


def save_resolved(cfg: TrainingConfig, path: PathLike) -> None:
    """Write the resolved configuration as YAML (atomically)."""
    write_text_atomic(path, "# resolved trav_nav training configuration\n" + yaml.safe_dump(config_dict(cfg), sort_keys=True))


# ----------------------------------------------------------------------------- checking
def _fit_problems(fit: FitConfig, key: str) -> List[str]:
    p = []
    for name in ("epochs", "batch_size", "crop_width", "crop_height"):
        if getattr(fit, name) < 1:
            p.append(f"{key}.{name} must be at least 1, got {getattr(fit, name)}")
    if not fit.lr > 0:
        p.append(f"{key}.lr must be positive, got {fit.lr}")
    for name in ("weight_decay", "patience", "max_steps_per_epoch", "class_weight_max"):
        if getattr(fit, name) < 0:
            p.append(f"{key}.{name} must be >= 0, got {getattr(fit, name)}")
    if not 0.0 <= fit.photometric <= 1.0:
        p.append(f"{key}.photometric must be in [0, 1], got {fit.photometric}")
    return p


def _device_problems(device: str) -> List[str]:
    m = re.fullmatch(r"(cpu|cuda)(?::(\d+))?", device)
    if m is None or (m.group(1) == "cpu" and m.group(2) is not None):
        return [f"device must be cpu, cuda or cuda:N, got {device!r}"]
    if m.group(1) == "cuda":
        import torch

        if not torch.cuda.is_available():
            return [f"device {device}: CUDA is not available (torch {torch.__version__})"]
        if m.group(2) is not None and int(m.group(2)) >= torch.cuda.device_count():
            return [f"device {device}: only {torch.cuda.device_count()} CUDA device(s)"]
    return []


def config_problems(cfg: TrainingConfig, require_data: bool = False) -> List[str]:
    """Everything wrong with ``cfg`` that its types do not rule out, one message per problem (empty: fine).

    Checks ranges and choices, that the device exists, that the source domains, their label
    formats and ``ssm.init_from`` are known, and that the folders and files the config names
    exist (``sources.roots``, ``pseudo_labels.target``, ``masks.recording``, ``masks.trajectory``).
    ``require_data``: also the default data folders under ``<work_dir>/data`` (a run that does not
    simulate them first; with ``drive.bag`` only the source datasets, the bag's recording is made
    by the run).
    """
    from ..data.sources import LABEL_FORMATS, SOURCE_DOMAINS
    from ..model.espnetv2 import SCALES
    from .pseudo_labels import VOTE_MODES

    p: List[str] = []

    def at_least(key: str, value: float, low: float) -> None:
        if value < low:
            p.append(f"{key} must be at least {low}, got {value}")

    def positive(key: str, value: float) -> None:
        if not value > 0:
            p.append(f"{key} must be positive, got {value}")

    def fraction(key: str, value: float, low_open: bool = False) -> None:
        if not (0 < value < 1 if low_open else 0 <= value < 1):
            p.append(f"{key} must be in {'(0' if low_open else '[0'}, 1), got {value}")

    def folder(key: str, path: str) -> None:
        if not Path(path).is_dir():
            p.append(f"{key}: no such folder {path}")

    if not cfg.work_dir:
        p.append("work_dir must not be empty")
    p += _device_problems(cfg.device)
    at_least("threads", cfg.threads, 0)
    at_least("input_width", cfg.input_width, 1)
    at_least("input_height", cfg.input_height, 1)
    if float(cfg.scale) not in SCALES:
        p.append(f"scale must be one of {sorted(SCALES)}, got {cfg.scale}")
    if cfg.tem_kernel not in (1, 3):
        p.append(f"tem_kernel must be 1 or 3, got {cfg.tem_kernel}")

    s = cfg.simulate
    for name in ("target_frames", "source_frames", "camera_width", "camera_height", "target_looks", "source_scenes"):
        at_least(f"simulate.{name}", getattr(s, name), 1)
    if s.target_looks > s.target_frames:
        p.append(f"simulate.target_looks ({s.target_looks}) must not exceed simulate.target_frames ({s.target_frames})")
    if s.source_scenes > s.source_frames:
        p.append(f"simulate.source_scenes ({s.source_scenes}) must not exceed simulate.source_frames ({s.source_frames})")
    positive("simulate.traversal_rate", s.traversal_rate)
    at_least("simulate.traversal_max_time", s.traversal_max_time, 0)
    for v in s.extra_traversals:
        if v not in EXTRA_TRAVERSAL_DATES:
            p.append(f"simulate.extra_traversals: {v!r} is not a further date of the house; choose from "
                     f"{', '.join(EXTRA_TRAVERSAL_DATES)} (B is the main traversal, data/greenhouse_B)")
    if len(set(s.extra_traversals)) != len(s.extra_traversals):
        p.append(f"simulate.extra_traversals names a date twice: {s.extra_traversals}")

    dr = cfg.drive
    if dr.bag and not Path(dr.bag).is_file():
        p.append(f"drive.bag: no such file {dr.bag}")
    for name in ("rgb_topic", "depth_topic", "camera_info_topic", "map_frame", "base_frame"):
        if not getattr(dr, name):
            p.append(f"drive.{name} must not be empty")
    positive("drive.max_dt", dr.max_dt)
    at_least("drive.every", dr.every, 1)

    src = cfg.sources
    if not src.domains:
        p.append("sources.domains must name at least one source domain")
    for d in src.domains:
        if d not in SOURCE_DOMAINS:
            p.append(f"sources.domains: unknown source domain {d!r}; known: {', '.join(SOURCE_DOMAINS)}")
    if len(set(src.domains)) != len(src.domains):
        p.append(f"sources.domains names a domain twice: {src.domains}")
    for d, root in src.roots.items():
        if d not in src.domains:
            p.append(f"sources.roots.{d}: {d!r} is not in sources.domains {src.domains}")
        elif root:
            folder(f"sources.roots.{d}", root)
    for d, fmt in src.label_formats.items():
        if d not in src.domains:
            p.append(f"sources.label_formats.{d}: {d!r} is not in sources.domains {src.domains}")
        elif fmt and fmt not in LABEL_FORMATS.get(d, ()):
            choices = LABEL_FORMATS.get(d)
            p.append(f"sources.label_formats.{d} must be one of {', '.join(choices)}, got {fmt!r}" if choices
                     else f"sources.label_formats.{d}: {d} has a single label format; remove the key")
    if not src.split:
        p.append("sources.split must not be empty")
    at_least("sources.limit", src.limit, 0)
    fraction("sources.val_fraction", src.val_fraction)
    p += _fit_problems(src.fit, "sources.fit")

    pl = cfg.pseudo_labels
    if pl.target:
        folder("pseudo_labels.target", pl.target)
    if pl.mode not in VOTE_MODES:
        p.append(f"pseudo_labels.mode must be one of {', '.join(VOTE_MODES)}, got {pl.mode!r}")
    fraction("pseudo_labels.heldout_fraction", pl.heldout_fraction, low_open=True)  # calibration needs held-out images
    at_least("pseudo_labels.batch_size", pl.batch_size, 1)

    if cfg.ssm.init_from and cfg.ssm.init_from not in src.domains:
        p.append(f"ssm.init_from must be one of sources.domains {src.domains} or empty, got {cfg.ssm.init_from!r}")
    p += _fit_problems(cfg.ssm.fit, "ssm.fit")

    m = cfg.masks
    if m.recording:
        folder("masks.recording", m.recording)
    if m.trajectory and not Path(m.trajectory).is_file():
        p.append(f"masks.trajectory: no such file {m.trajectory}")
    for k, r in enumerate(m.more_recordings):
        folder(f"masks.more_recordings[{k}]", r)
    if len(set(m.more_recordings)) != len(m.more_recordings):
        p.append(f"masks.more_recordings names a folder twice: {m.more_recordings}")
    for name in ("voxel_size", "body_length", "body_width", "sweep_step", "max_range"):
        positive(f"masks.{name}", getattr(m, name))
    if not m.body_z_max > m.body_z_min:
        p.append(f"masks.body_z_max ({m.body_z_max}) must be above masks.body_z_min ({m.body_z_min})")
    at_least("masks.map_pixel_stride", m.map_pixel_stride, 1)

    t = cfg.tem
    at_least("tem.epochs", t.epochs, 1)
    at_least("tem.batch_size", t.batch_size, 1)
    for name in ("lr", "lr_factor", "lr_up_epochs", "lr_down_epochs"):
        positive(f"tem.{name}", getattr(t, name))
    at_least("tem.patience", t.patience, 0)
    fraction("tem.heldout_fraction", t.heldout_fraction)
    at_least("tem.heldout_block", t.heldout_block, 1)
    at_least("tem.crop_width", t.crop_width, 0)
    at_least("tem.crop_height", t.crop_height, 0)
    if t.unlabeled not in UNLABELED_CHOICES:
        p.append(f"tem.unlabeled must be one of {', '.join(UNLABELED_CHOICES)}, got {t.unlabeled!r}")
    if t.negatives not in NEGATIVES_CHOICES:
        p.append(f"tem.negatives must be one of {', '.join(NEGATIVES_CHOICES)}, got {t.negatives!r}")
    positive("tem.negative_weight", t.negative_weight)
    problem = loss_problem(t.loss, t.prior, t.negatives, t.nnpu_beta, t.nnpu_gamma)
    if problem:
        p.append(problem)

    positive("calibration.prior", cfg.calibration.prior)
    if not 0.0 <= cfg.calibration.negative_share <= 1.0:
        p.append(f"calibration.negative_share must be in [0, 1], got {cfg.calibration.negative_share}")
    if cfg.calibration.frames not in CALIBRATION_FRAMES:
        p.append(f"calibration.frames must be one of {', '.join(CALIBRATION_FRAMES)}, got {cfg.calibration.frames!r}")
    if not 0 <= cfg.bundle.threshold <= 1:
        p.append(f"bundle.threshold must be in [0, 1], got {cfg.bundle.threshold}")

    if require_data:
        data = Path(cfg.work_dir) / "data"
        for d in src.domains:
            if not src.roots.get(d):
                folder(f"sources.roots.{d} (default)", str(data / "sources" / d))
        if not dr.bag:  # a drive's bag becomes the recording these default to (data/drive)
            if not pl.target:
                folder("pseudo_labels.target (default)", str(data / "greenhouse_A"))
            if not m.recording:
                folder("masks.recording (default)", str(data / "greenhouse_B"))
                for v in s.extra_traversals:
                    folder(f"simulate.extra_traversals: {v} (default)", str(data / f"traversal_{v}"))
    return p


def validate_config(cfg: TrainingConfig, require_data: bool = False) -> None:
    """Raise ConfigError listing every problem of :func:`config_problems`."""
    problems = config_problems(cfg, require_data)
    if problems:
        raise ConfigError("invalid training configuration:\n  " + "\n  ".join(problems))


__all__ = ["DEFAULT_CONFIG_PATH", "BundleConfig", "CalibrationConfig", "ConfigError", "DriveConfig", "MasksConfig", "PseudoLabelsConfig",
           "SimulateConfig", "SourcesConfig", "SsmConfig", "TrainingConfig", "apply_overrides", "config_dict", "config_problems",
           "load_config", "parse_override", "save_resolved", "setting_names", "update_config", "validate_config"]
