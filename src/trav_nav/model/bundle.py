"""The model bundle: one file with the network's weights and everything a consumer needs to use
them (classes and colours, input size, normalisation, the PU constant c, the traversability
threshold, the likelihood tables of the voxel map, the architecture and provenance).

Container (format 2): a zip file with two members,

- ``meta.json``: the :class:`BundleMeta` fields plus ``weights_sha256``, the SHA-256 of
  ``weights.pt`` (fields in :data:`OPTIONAL_FIELDS` may be absent: bundles written before them
  still load);
- ``weights.pt``: ``torch.save`` of the :class:`~trav_nav.model.network.TravNet` state dict
  (tensors only), read with ``torch.load(weights_only=True)``.

Nothing executable is unpickled: metadata is JSON, and ``weights_only`` loading admits tensors
and plain containers only. The network is rebuilt from ``meta.architecture`` and run eagerly
(:func:`load_bundle`), with its batch norms folded and the CPU kernel choices of
:mod:`trav_nav.model.runtime`; ``runtime="aoti"`` runs an ahead-of-time compiled package of the
same network instead (:mod:`trav_nav.model.compiled`, built per machine). Format 1 bundles (a
TorchScript ``model.pt``, written up to 2026-12-18) still load: their weights are taken
from the TorchScript module; ``trav_nav bundle-upgrade`` rewrites one in format 2.
:func:`load_bundle` checks the file and raises :class:`BundleError` with the reason (missing,
truncated or corrupt container, missing member, format version, checksum, weights, inconsistent
metadata, outputs that disagree with the metadata).

Outputs of :meth:`ModelBundle.predict` are at the network input size ``input_size``
(W, H) = (480, 256) by default, whatever the camera size; a consumer that projects them
uses ``camera.scaled(*bundle.input_size)`` (:meth:`trav_nav.base.camera.PinholeCamera.scaled`).
"""

import copy
import hashlib
import io
import json
import logging
import math
import os
import subprocess
import warnings
import zipfile
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import cv2
import numpy as np
import torch

import trav_nav
from trav_nav.base.classes import CLASS_COLOURS, SSM_CLASSES
from trav_nav.base.constants import BUNDLE_RUNTIMES, PAPER_THRESHOLD, TRAV_BINS
from trav_nav.base.io_utils import write_bytes_atomic
from trav_nav.model.network import IMAGENET_MEAN, IMAGENET_STD, DeployModel, TravNet
from trav_nav.model.runtime import fold_batch_norms, limit_blas_threads, route_grouped_pointwise_to_onednn, trim_heap, tune_malloc

PathLike = Union[str, "os.PathLike[str]"]
LOG = logging.getLogger(__name__)

#: The container format :func:`save_bundle` writes.
FORMAT_VERSION = 2
#: The formats :func:`load_bundle` reads: 1 = TorchScript ``model.pt``, 2 = ``weights.pt``.
READABLE_VERSIONS = (1, 2)
META_MEMBER = "meta.json"
WEIGHTS_MEMBER = "weights.pt"
LEGACY_MODEL_MEMBER = "model.pt"
#: Per format version: the payload member and its checksum key in ``meta.json``.
_PAYLOAD = {1: (LEGACY_MODEL_MEMBER, "model_sha256"), 2: (WEIGHTS_MEMBER, "weights_sha256")}
RUNTIMES = BUNDLE_RUNTIMES
#: Forwards between two heap trims where :func:`load_bundle` tunes the heap (200 s at 5 Hz;
#: the compiled runtime grows the heap 2.4 MiB per 1000 frames otherwise: trav_nav.model.runtime).
HEAP_TRIM_EVERY = 1000
DEFAULT_INPUT_SIZE: Tuple[int, int] = (480, 256)
#: :class:`BundleMeta` fields that ``meta.json`` may lack; they then take their defaults.
OPTIONAL_FIELDS = ("training_warnings", "trav_level")
_ROW_SUM_TOL = 1e-4


class BundleError(RuntimeError):
    """A model bundle is missing, corrupt, truncated or inconsistent; the message says which."""



def uniform_class_likelihood(num_classes: int) -> np.ndarray:
    """(C, C) float64 P(observed z | true l), all 1 / C (an uninformative sensor)."""
    return np.full((num_classes, num_classes), 1.0 / num_classes)


def uniform_trav_likelihood() -> np.ndarray:
    """(2, TRAV_BINS) float64 P(bin | tau), all 1 / TRAV_BINS."""
    return np.full((2, TRAV_BINS), 1.0 / TRAV_BINS)


def code_version() -> str:
    """``trav_nav.__version__``, plus ``git describe --always --dirty`` of the source tree if available."""
    version = trav_nav.__version__
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty", "--tags"], cwd=str(Path(__file__).parent),
                             capture_output=True, text=True, timeout=5, check=False)
        if out.returncode == 0 and out.stdout.strip():
            version += "+git." + out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return version


@dataclass
class BundleMeta:
    """Metadata of a bundle (stored as JSON).

    Attributes:
        classes: SSM class names in output-channel order.
        colours: RGB uint8 colour per class, (C, 3).
        input_size: network input (W, H) [px]; outputs have this size.
        mean, std: normalisation of RGB in [0, 1] (applied inside the module).
        c: PU-learning constant in (0, 1]; traversability = clamp(sigmoid(logit) / c, 0, 1).
        threshold: normalised traversability above which a plant pixel counts as traversable.
        class_likelihood: (C, C) float64 P(observed z | true l), rows [true l] sum to 1.
        trav_likelihood: (2, TRAV_BINS) float64 P(bin | tau), row 0 = not traversable
            (mask == 0), row 1 = traversable (mask == 1); rows sum to 1; bins: :func:`traversability_bins`.
        architecture: ``TravNet.config()`` (num_classes, scale, tem_kernel, tem_hidden; a bundle written before
            tem_hidden existed has none: 0, the paper's TEM); filled by :func:`save_bundle`.
        provenance: free-form JSON: data, seeds, training settings; :func:`save_bundle` adds
            ``code_version`` when absent.
        trav_level: the plant level of the calibration drive's frames (the median over its
            frames of :func:`trav_nav.base.levels.plant_level`, the median logit of the
            normalised traversability over the pixels the SSM calls plant), which the map's date
            alignment brings every frame near (:mod:`trav_nav.mapping.alignment`); None: unknown
            (a bundle written before it), no alignment.
        training_warnings: one sentence per weak training step found by
            :func:`trav_nav.training.health.check_report` (``"<step>: <message>"``); empty when none
            were found or the bundle predates them.
        format_version: container format version: :data:`FORMAT_VERSION` when written, any
            of :data:`READABLE_VERSIONS` when read.
    """

    classes: List[str] = field(default_factory=lambda: list(SSM_CLASSES))
    colours: List[List[int]] = field(default_factory=lambda: [list(CLASS_COLOURS[n]) for n in SSM_CLASSES])
    input_size: Tuple[int, int] = DEFAULT_INPUT_SIZE
    mean: Tuple[float, float, float] = IMAGENET_MEAN
    std: Tuple[float, float, float] = IMAGENET_STD
    c: float = 1.0
    threshold: float = PAPER_THRESHOLD
    class_likelihood: Optional[np.ndarray] = None
    trav_likelihood: Optional[np.ndarray] = None
    architecture: Dict[str, Any] = field(default_factory=dict)
    provenance: Dict[str, Any] = field(default_factory=dict)
    training_warnings: List[str] = field(default_factory=list)
    trav_level: Optional[float] = None
    format_version: int = FORMAT_VERSION

    def __post_init__(self) -> None:
        if self.class_likelihood is None:
            self.class_likelihood = uniform_class_likelihood(len(self.classes))
        if self.trav_likelihood is None:
            self.trav_likelihood = uniform_trav_likelihood()
        self.class_likelihood = np.asarray(self.class_likelihood, dtype=np.float64)
        self.trav_likelihood = np.asarray(self.trav_likelihood, dtype=np.float64)
        self.input_size = tuple(int(v) if isinstance(v, np.integer) else v for v in self.input_size)
        if isinstance(self.c, np.floating):
            self.c = float(self.c)
        if isinstance(self.threshold, np.floating):
            self.threshold = float(self.threshold)
        if isinstance(self.trav_level, (np.floating, np.integer)):
            self.trav_level = float(self.trav_level)
        self.mean = tuple(float(v) for v in self.mean)
        self.std = tuple(float(v) for v in self.std)
        if isinstance(self.training_warnings, tuple):
            self.training_warnings = list(self.training_warnings)

    @property
    def num_classes(self) -> int:
        return len(self.classes)

    def validate(self) -> None:
        """Raise :class:`BundleError` naming the first inconsistency."""
        n = self.num_classes
        if self.format_version not in READABLE_VERSIONS:
            raise BundleError(f"unsupported bundle format version {self.format_version!r} "
                              f"(this code reads {_versions_text()})")
        if n < 1 or len(set(self.classes)) != n:
            raise BundleError(f"classes must be a non-empty list of distinct names, got {self.classes!r}")
        if len(self.colours) != n or any(len(col) != 3 or not all(0 <= int(v) <= 255 for v in col) for col in self.colours):
            raise BundleError(f"colours must be {n} RGB triples in 0..255, got {self.colours!r}")
        if len(self.input_size) != 2 or not all(isinstance(v, int) and v > 0 for v in self.input_size):
            raise BundleError(f"input_size must be two positive integers (W, H), got {self.input_size!r}")
        if len(self.mean) != 3 or len(self.std) != 3 or not all(s > 0 for s in self.std):
            raise BundleError(f"mean and std must have 3 entries with std > 0, got mean={self.mean} std={self.std}")
        if not (isinstance(self.c, (int, float)) and 0.0 < self.c <= 1.0):
            raise BundleError(f"c must be in (0, 1], got {self.c!r}")
        if not (isinstance(self.threshold, (int, float)) and 0.0 <= self.threshold <= 1.0):
            raise BundleError(f"threshold must be in [0, 1], got {self.threshold!r}")
        _check_likelihood("class_likelihood", self.class_likelihood, (n, n), f"for {n} classes")
        _check_likelihood("trav_likelihood", self.trav_likelihood, (2, TRAV_BINS), f"(tau, {TRAV_BINS} bins)")
        if self.trav_level is not None and not (isinstance(self.trav_level, (int, float)) and not isinstance(self.trav_level, bool)
                                                    and math.isfinite(self.trav_level)):
            raise BundleError(f"trav_level must be a finite number or null, got {self.trav_level!r}")
        if not (isinstance(self.training_warnings, list) and all(isinstance(w, str) for w in self.training_warnings)):
            raise BundleError(f"training_warnings must be a list of strings, got {self.training_warnings!r}")
        arch_classes = self.architecture.get("num_classes")
        if arch_classes is not None and arch_classes != n:
            raise BundleError(f"architecture has num_classes={arch_classes} but {n} classes are listed: {self.classes}")

    def to_json_dict(self) -> Dict[str, Any]:
        d = asdict(self)
        d["class_likelihood"] = np.asarray(self.class_likelihood).tolist()
        d["trav_likelihood"] = np.asarray(self.trav_likelihood).tolist()
        d["input_size"] = list(self.input_size)
        d["mean"] = list(self.mean)
        d["std"] = list(self.std)
        return d

    @classmethod
    def from_json_dict(cls, d: Dict[str, Any]) -> "BundleMeta":
        """Build from ``meta.json`` content; unknown keys (the checksums) are ignored, absent
        :data:`OPTIONAL_FIELDS` take their defaults."""
        names = {f for f in cls.__dataclass_fields__}
        missing = sorted(names - set(d) - set(OPTIONAL_FIELDS))
        if missing:
            raise BundleError(f"meta.json lacks the field(s) {missing}")
        try:
            return cls(**{k: d[k] for k in names if k in d})
        except (TypeError, ValueError) as e:
            raise BundleError(f"meta.json has a malformed field: {e}") from e


def _check_likelihood(name: str, table: np.ndarray, shape: Tuple[int, int], what: str) -> None:
    if table.shape != shape:
        raise BundleError(f"{name} has shape {table.shape}, expected {shape} {what}")
    if not np.all(np.isfinite(table)) or np.any(table < 0):
        raise BundleError(f"{name} has negative or non-finite entries")
    sums = table.sum(axis=1)
    if np.any(np.abs(sums - 1.0) > _ROW_SUM_TOL):
        raise BundleError(f"{name} rows must sum to 1, got row sums {np.round(sums, 6).tolist()}")


@dataclass
class Prediction:
    """Per-pixel outputs at the network input size (w, h) = ``ModelBundle.input_size``.

    labels (h, w) uint8: argmax class index; class_probs (C, h, w) float32 softmax of the fused
    logits; traversability (h, w) float32 normalised traversability in [0, 1].
    """

    labels: np.ndarray
    class_probs: np.ndarray
    traversability: np.ndarray


class ModelBundle:
    """A loaded, checked bundle ready for inference (see :func:`load_bundle`).

    Attributes:
        meta: the :class:`BundleMeta`.
        module: the inference module (eager :class:`~trav_nav.model.network.DeployModel`, or
            the compiled package's wrapper for runtime "aoti"): (B, 3, H, W) uint8 RGB (the
            eager module also takes float32 in [0, 255]) -> (class_probs (B, C, H, W),
            traversability (B, 1, H, W)).
        device: torch device of the module.
        path: the file it came from.
        runtime: "eager" or "aoti" (see :func:`load_bundle`).
        weights_sha256: the checksum of its weights as its ``meta.json`` records it (:func:`weights_sha256`).
        heap_trim_every: hand the heap's free memory back to the kernel every this many forwards
            (:func:`~trav_nav.model.runtime.trim_heap`; 0 = never). :func:`load_bundle` sets
            :data:`HEAP_TRIM_EVERY` where it tunes the heap (``tune_memory``), which otherwise
            never shrinks.

    ``predict`` reuses an internal buffer: call it from one thread at a time.
    """

    def __init__(self, module: Callable[[torch.Tensor], Tuple[torch.Tensor, torch.Tensor]], meta: BundleMeta,
                 device: torch.device, path: Path, runtime: str = "eager", weights_sha256: str = "",
                 heap_trim_every: int = 0) -> None:
        self.module = module
        self.heap_trim_every = int(heap_trim_every)
        self._forwards = 0
        self.runtime = runtime
        self.weights_sha256 = weights_sha256
        self.meta = meta
        self.device = device
        self.path = path
        w, h = meta.input_size
        self._resized = np.empty((h, w, 3), dtype=np.uint8)  # reused resize target

    @property
    def input_size(self) -> Tuple[int, int]:
        """(W, H) [px] of the network input and of every output."""
        return self.meta.input_size

    @property
    def classes(self) -> List[str]:
        return list(self.meta.classes)

    @property
    def trav_level(self) -> Optional[float]:
        """The calibration drive's plant level (:attr:`BundleMeta.trav_level`): the map's date alignment reads it."""
        return self.meta.trav_level

    def _resize(self, rgb: np.ndarray, out: np.ndarray) -> np.ndarray:
        if not (isinstance(rgb, np.ndarray) and rgb.ndim == 3 and rgb.shape[2] == 3 and rgb.dtype == np.uint8):
            shape = getattr(rgb, "shape", None)
            dtype = getattr(rgb, "dtype", type(rgb).__name__)
            raise ValueError(f"predict needs an (H, W, 3) uint8 RGB image, got shape {shape} dtype {dtype}")
        if rgb.shape[0] < 1 or rgb.shape[1] < 1:
            raise ValueError(f"predict got an empty image of shape {rgb.shape}")
        w, h = self.meta.input_size
        if rgb.shape[1] == w and rgb.shape[0] == h:
            if rgb.flags.c_contiguous:
                return rgb
            out[...] = rgb
        else:
            shrink = rgb.shape[1] >= w and rgb.shape[0] >= h
            cv2.resize(rgb, (w, h), dst=out, interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
        return out

    def forward(self, images_nhwc: np.ndarray) -> Tuple[torch.Tensor, torch.Tensor]:
        """Run the module on (B, H, W, 3) uint8 RGB at the input size; returns CPU tensors
        (class_probs (B, C, H, W), traversability (B, 1, H, W)), float32."""
        x = torch.from_numpy(images_nhwc).permute(0, 3, 1, 2)  # NCHW view, channels-last memory
        with torch.inference_mode():
            probs, trav = self.module(x.to(self.device))
        self._forwards += 1
        if self.heap_trim_every > 0 and self._forwards % self.heap_trim_every == 0:
            trim_heap()
        return probs.cpu(), trav.cpu()

    def predict(self, rgb: np.ndarray) -> Prediction:
        """Predict one image.

        Args:
            rgb: (H, W, 3) uint8 RGB image of any size; it is resized to ``input_size``
                (INTER_AREA when shrinking, INTER_LINEAR otherwise).
        Returns:
            :class:`Prediction` at ``input_size``.
        """
        resized = self._resize(rgb, self._resized)
        probs, trav = self.forward(resized[None])
        return _to_prediction(probs[0], trav[0, 0])

    def predict_batch(self, images: Sequence[np.ndarray]) -> List[Prediction]:
        """Predict several (H, W, 3) uint8 RGB images (sizes may differ) in one forward pass."""
        if len(images) == 0:
            return []
        w, h = self.meta.input_size
        batch = np.empty((len(images), h, w, 3), dtype=np.uint8)
        for i, img in enumerate(images):
            batch[i] = self._resize(img, batch[i])
        probs, trav = self.forward(batch)
        return [_to_prediction(probs[i], trav[i, 0]) for i in range(len(images))]


def argmax_labels(probs: torch.Tensor) -> torch.Tensor:
    """(C, H, W) scores -> (H, W) uint8 index of the largest (the first one on ties).

    One vectorised pass per class; ~8x faster than ``torch.argmax(dim=0)`` on this CPU.
    """
    best = probs[0]
    labels = torch.zeros(probs.shape[1:], dtype=torch.uint8)
    for c in range(1, probs.shape[0]):
        labels.masked_fill_(probs[c] > best, c)
        best = torch.maximum(best, probs[c])
    return labels


def _to_prediction(probs: torch.Tensor, trav: torch.Tensor) -> Prediction:
    return Prediction(argmax_labels(probs).numpy(), probs.numpy(), trav.numpy())


def _unwrap(net: torch.nn.Module) -> TravNet:
    inner = getattr(net, "module", net)  # DataParallel / DistributedDataParallel
    if not isinstance(inner, TravNet):
        raise TypeError(f"save_bundle needs a TravNet, got {type(net).__name__}")
    return inner


def _versions_text() -> str:
    return " and ".join(str(v) for v in READABLE_VERSIONS)


def save_bundle(path: PathLike, net: TravNet, meta: BundleMeta) -> BundleMeta:
    """Write the bundle of ``net`` (its state dict) and ``meta`` atomically, in format
    :data:`FORMAT_VERSION`.

    The caller's network is not modified (a CPU copy is saved). ``meta.architecture`` is set
    from ``net.config()``; ``provenance["code_version"]`` is added when absent. Returns the
    metadata as written. Raises :class:`BundleError` if the metadata is inconsistent (e.g.
    likelihood tables that do not match the classes).
    """
    net = _unwrap(net)
    provenance = dict(meta.provenance)
    provenance.setdefault("code_version", code_version())
    meta = replace(meta, architecture=net.config(), provenance=provenance, format_version=FORMAT_VERSION)
    meta.validate()
    state = {k: v.detach().cpu().clone() for k, v in net.state_dict().items()}
    weights_buf = io.BytesIO()
    torch.save(state, weights_buf)
    weights_bytes = weights_buf.getvalue()
    member, sha_key = _PAYLOAD[FORMAT_VERSION]
    doc = meta.to_json_dict()
    doc[sha_key] = hashlib.sha256(weights_bytes).hexdigest()
    zip_buf = io.BytesIO()
    with zipfile.ZipFile(zip_buf, "w") as zf:
        zf.writestr(META_MEMBER, json.dumps(doc, indent=2, sort_keys=True) + "\n", compress_type=zipfile.ZIP_DEFLATED)
        zf.writestr(member, weights_bytes, compress_type=zipfile.ZIP_STORED)
    write_bytes_atomic(path, zip_buf.getvalue())
    return meta


def _read_members(path: PathLike) -> Tuple[Dict[str, Any], bytes]:
    """``meta.json`` as a dict and the payload member of its format version, as bytes."""
    path = Path(path)
    if not path.exists():
        raise BundleError(f"model bundle {path} does not exist")
    if not path.is_file():
        raise BundleError(f"model bundle {path} is not a file")
    with open(path, "rb") as f:
        head = f.read(4)
    if head != b"PK\x03\x04":
        raise BundleError(f"{path} is not a model bundle: no zip signature (corrupt, or a different kind of file)")
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            if META_MEMBER not in names:
                raise BundleError(f"model bundle {path} lacks the member {META_MEMBER!r} (has {sorted(names)})")
            doc = _parse_json(path, zf.read(META_MEMBER))
            version = doc.get("format_version")
            if version not in _PAYLOAD:
                raise BundleError(f"model bundle {path} has format version {version!r}; this code reads versions "
                                  f"{_versions_text()} (a newer trav_nav wrote it?)")
            member = _PAYLOAD[version][0]
            if member not in names:
                raise BundleError(f"model bundle {path} lacks the member {member!r} (has {sorted(names)})")
            payload = zf.read(member)
    except (zipfile.BadZipFile, EOFError, zipfile.LargeZipFile, OSError) as e:
        raise BundleError(f"model bundle {path} is truncated or corrupt: {e}") from e
    return doc, payload


def _parse_json(path: PathLike, meta_bytes: bytes) -> Dict[str, Any]:
    try:
        doc = json.loads(meta_bytes.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise BundleError(f"model bundle {path}: {META_MEMBER} is not valid JSON: {e}") from e
    if not isinstance(doc, dict):
        raise BundleError(f"model bundle {path}: {META_MEMBER} is not a JSON object")
    return doc


def _parse_meta(path: PathLike, doc: Dict[str, Any]) -> BundleMeta:
    try:
        meta = BundleMeta.from_json_dict(doc)
        meta.validate()
    except BundleError as e:
        raise BundleError(f"model bundle {path}: {e}") from e
    return meta


def read_meta(path: PathLike) -> BundleMeta:
    """The checked metadata of a bundle, without loading the network."""
    doc, _ = _read_members(path)
    return _parse_meta(path, doc)


def _recorded_digest(doc: Dict[str, Any], meta: BundleMeta) -> Any:
    """The SHA-256 ``meta.json`` records for the payload member of its format version."""
    return doc.get(_PAYLOAD[meta.format_version][1])


def weights_sha256(path: PathLike) -> str:
    """The checksum of the bundle's weights member as ``meta.json`` records it (the key of its
    compiled packages, :func:`trav_nav.model.compiled.package_path`)."""
    doc, _ = _read_members(path)
    return str(_recorded_digest(doc, _parse_meta(path, doc)))


def _state_dict(path: PathLike, doc: Dict[str, Any], meta: BundleMeta, payload: bytes) -> Dict[str, torch.Tensor]:
    """The TravNet state dict of the payload (checksum checked): format 2 reads the weights
    file with ``weights_only``, format 1 takes them from the TorchScript module."""
    member = _PAYLOAD[meta.format_version][0]
    digest = hashlib.sha256(payload).hexdigest()
    if _recorded_digest(doc, meta) != digest:
        raise BundleError(f"model bundle {path}: checksum mismatch: {member} has sha256 {digest}, "
                          f"{META_MEMBER} says {_recorded_digest(doc, meta)!r}")
    if meta.format_version == 1:
        return _legacy_state_dict(path, meta, payload)
    try:
        state = torch.load(io.BytesIO(payload), map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises RuntimeError, UnpicklingError and others for a bad file
        raise BundleError(f"model bundle {path}: {member} is not a loadable weights file: {e}") from e
    if not (isinstance(state, dict) and all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items())):
        raise BundleError(f"model bundle {path}: {member} holds {type(state).__name__}, not a state dict of tensors")
    return state


def _legacy_state_dict(path: PathLike, meta: BundleMeta, payload: bytes) -> Dict[str, torch.Tensor]:
    """Format 1: the weights of the TorchScript ``DeployModel`` in ``model.pt``."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # format 1 only; TorchScript is deprecated upstream
            module = torch.jit.load(io.BytesIO(payload), map_location="cpu")
    except Exception as e:  # torch raises RuntimeError and others for a bad archive
        raise BundleError(f"model bundle {path}: {LEGACY_MODEL_MEMBER} is not a loadable TorchScript module "
                          f"(format 1; torch {torch.__version__} may be older than the torch that wrote it: rewrite it in "
                          f"format {FORMAT_VERSION} with `trav_nav bundle-upgrade` where it loads): {e}") from e
    module_c = getattr(module, "c", None)
    if module_c is None or not math.isclose(float(module_c), meta.c, rel_tol=1e-9, abs_tol=1e-12):
        raise BundleError(f"model bundle {path}: c in {META_MEMBER} ({meta.c}) differs from the module's ({module_c})")
    net = getattr(module, "net", None)
    if net is None:
        raise BundleError(f"model bundle {path}: the TorchScript module has no submodule 'net' (not a trav_nav bundle)")
    return {k: v.detach().clone() for k, v in net.state_dict().items()}


def _network(path: PathLike, meta: BundleMeta, state: Dict[str, torch.Tensor]) -> TravNet:
    try:
        net = TravNet(**meta.architecture)
        net.load_state_dict(state)
    except (TypeError, ValueError, RuntimeError, AttributeError) as e:
        raise BundleError(f"model bundle {path}: weights do not match architecture {meta.architecture}: {e}") from e
    return net.eval()


def deploy_module(net: TravNet, meta: BundleMeta, optimize: bool = True) -> DeployModel:
    """The inference module of a bundle's network: a copy in eval mode, gradients off, with
    (``optimize``) batch norms folded into their convolutions and the 1x1 kernel choice of
    :func:`~trav_nav.model.runtime.route_grouped_pointwise_to_onednn`. Outputs equal
    ``DeployModel(net, ..., fast=False)``'s within float rounding."""
    net = copy.deepcopy(_unwrap(net)).cpu().eval()
    if optimize:
        route_grouped_pointwise_to_onednn(net)
        fold_batch_norms(net)
    module = DeployModel(net, meta.c, meta.mean, meta.std, fast=True).eval()
    for p in module.parameters():
        p.requires_grad_(False)
    return module


def load_bundle(path: PathLike, device: Union[str, torch.device] = "cpu", threads: Optional[int] = None,
                optimize: bool = True, tune_memory: bool = True, warmup: int = 2, limit_blas: bool = True,
                runtime: str = "eager", compiled_cache: Optional[PathLike] = None, compile_missing: bool = True) -> ModelBundle:
    """Load and check a bundle.

    Args:
        path: the bundle file (format 2, or 1: see the module docstring).
        device: torch device for inference ("cpu", "cuda", ...).
        threads: if given, ``torch.set_num_threads(threads)`` (process-wide).
        optimize: fold batch norms and pick the faster 1x1 kernels (eager runtime); outputs
            equal the unoptimised network's within float tolerance.
        tune_memory: keep freed heap memory for reuse (glibc ``mallopt``; process-wide), which
            avoids the first-touch page faults that dominate CPU inference (DESIGN.md), and hand
            it back every :data:`HEAP_TRIM_EVERY` forwards, so that the memory stays flat.
        limit_blas: run numpy's BLAS on one thread (process-wide): its spinning workers otherwise
            take the cores from torch between two forwards and halve the network's speed
            (:func:`trav_nav.model.runtime.limit_blas_threads`).
        warmup: forward passes on a blank image at load time; the first one also checks the
            output shapes against the metadata. At least one is always run.
        runtime: "eager" (PyTorch, any machine), "aoti" (the network compiled ahead of time
            for this machine, CPU only; :mod:`trav_nav.model.compiled`), or "auto": the
            compiled package where the cache has a usable one for this bundle and machine (it
            never compiles), else eager. ``ModelBundle.runtime`` says which one runs.
        compiled_cache: folder of the compiled packages (runtimes "aoti", "auto"); None = the default
            (:func:`trav_nav.model.compiled.default_cache_dir`).
        compile_missing: runtime "aoti": compile the package when the cache lacks it (about a
            minute on 2 cores, once per bundle, machine and torch version); False raises instead.
    Raises:
        BundleError: the file is missing, truncated, corrupt or inconsistent, or the runtime
            cannot run it (message says which).
    """
    if runtime not in RUNTIMES:
        raise BundleError(f"unknown runtime {runtime!r}; choose one of {list(RUNTIMES)}")
    if tune_memory:
        tune_malloc()
    if limit_blas:
        limit_blas_threads(1)
    if threads is not None:
        torch.set_num_threads(int(threads))
    device = torch.device(device)
    doc, payload = _read_members(path)
    meta = _parse_meta(path, doc)
    digest = str(_recorded_digest(doc, meta))
    net = _network(path, meta, _state_dict(path, doc, meta, payload))
    module = deploy_module(net, meta, optimize=optimize).to(device)
    if runtime in ("aoti", "auto"):
        from trav_nav.model import compiled

        try:
            module = compiled.aoti_module(path, module, meta, digest, device,
                                          cache_dir=compiled_cache, compile_missing=compile_missing and runtime == "aoti")
            runtime = "aoti"
        except BundleError as e:
            if runtime == "aoti":
                raise
            LOG.info("runtime auto: eager (%s)", e)
            runtime = "eager"
    bundle = ModelBundle(module, meta, device, Path(path), runtime=runtime, weights_sha256=digest,
                         heap_trim_every=HEAP_TRIM_EVERY if tune_memory else 0)
    w, h = meta.input_size
    blank = np.zeros((1, h, w, 3), dtype=np.uint8)
    for _ in range(max(1, warmup)):
        try:
            probs, trav = bundle.forward(blank)
        except Exception as e:
            raise BundleError(f"model bundle {path}: the module fails on a {w}x{h} input: {e}") from e
        if tuple(probs.shape) != (1, meta.num_classes, h, w) or tuple(trav.shape) != (1, 1, h, w):
            raise BundleError(f"model bundle {path}: module outputs {tuple(probs.shape)} and {tuple(trav.shape)}, "
                              f"expected (1, {meta.num_classes}, {h}, {w}) and (1, 1, {h}, {w})")
    return bundle


def load_network(path: PathLike) -> Tuple[TravNet, BundleMeta]:
    """Rebuild the eager :class:`TravNet` (CPU, eval mode) and the metadata from a bundle,
    e.g. to fine-tune or to evaluate intermediate outputs."""
    doc, payload = _read_members(path)
    meta = _parse_meta(path, doc)
    return _network(path, meta, _state_dict(path, doc, meta, payload)), meta


def upgrade_bundle(src: PathLike, dst: PathLike) -> BundleMeta:
    """Rewrite the bundle ``src`` (any of :data:`READABLE_VERSIONS`) in format
    :data:`FORMAT_VERSION` at ``dst`` (atomically; ``dst`` may be ``src``): the same weights and
    metadata, ``provenance["upgraded_from_format"]`` added. Returns the metadata as written."""
    net, meta = load_network(src)
    provenance = dict(meta.provenance)
    if meta.format_version != FORMAT_VERSION:
        provenance.setdefault("upgraded_from_format", meta.format_version)
    return save_bundle(dst, net, replace(meta, provenance=provenance))


def set_trav_level(src: PathLike, dst: PathLike, level: Optional[float], how: Dict[str, Any]) -> BundleMeta:
    """Rewrite the bundle ``src`` at ``dst`` (atomically; ``dst`` may be ``src``) with
    ``trav_level`` = ``level`` (None: removed), the same weights and every other field;
    ``provenance["trav_level"]`` records ``how`` it was measured. Returns the metadata as written."""
    net, meta = load_network(src)
    provenance = dict(meta.provenance)
    provenance["trav_level"] = dict(how)
    return save_bundle(dst, net, replace(meta, trav_level=level, provenance=provenance))


def init_bundle(path: PathLike, scale: float = 2.0, seed: int = 0, tem_kernel: int = 3,
                input_size: Tuple[int, int] = DEFAULT_INPUT_SIZE) -> BundleMeta:
    """Write a bundle of a freshly initialised (untrained) network with uniform likelihoods
    and c = 1. For plumbing tests only: its predictions are meaningless."""
    torch.manual_seed(seed)
    net = TravNet(num_classes=len(SSM_CLASSES), scale=scale, tem_kernel=tem_kernel)
    meta = BundleMeta(input_size=tuple(input_size), c=1.0,
                      provenance={"data": "none: freshly initialised, untrained network", "seeds": {"init": seed}})
    return save_bundle(path, net, meta)
