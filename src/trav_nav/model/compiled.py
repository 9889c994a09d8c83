"""The bundle's network compiled ahead of time for this machine (runtime "aoti" of
:func:`trav_nav.model.bundle.load_bundle`).

``torch.export`` captures the eager inference module (batch norms folded, the (1, H, W, 3) uint8
image permuted inside, and the grouped convolutions of one output per group rewritten as
depth-wise ones plus a sum, :func:`~trav_nav.model.runtime.grouped_convs_as_depthwise_sums`) and
AOTInductor compiles it into a package of C++ kernels for this CPU
(``torch._inductor.aoti_compile_and_package``, with ``freezing``: the weights are constants that
it folds and pre-packs; it needs a C++ compiler). On the 2-core machine of
``bench/bench_formats.py`` that takes 70-80 s; the network runs in 0.57-0.65x the eager time
(0.8x that of the plain export without the rewrite and freezing, :data:`RECIPE`), outputs within
1e-5 (README, Benchmarks).

A compiled package is tied to the torch version, the CPU's instruction set and the weights, so
it is not part of the bundle: it is built on the machine that runs it and kept in a cache
folder (:func:`default_cache_dir`), named by the weights' SHA-256, the input size, the torch
version, the machine and a hash of the CPU flags (:func:`package_path`). ``trav_nav
bundle-compile`` builds it ahead of a run; :func:`aoti_module` builds it on first use
otherwise. Every load checks the compiled outputs against the eager module's on a test image
(:data:`TOLERANCE`): a stale or corrupt cached package is rebuilt once, then the load fails.

Requires torch >= 2.6 (``aoti_compile_and_package``); on older torch, e.g. the newest for
Python 3.8 (2.4.1), :func:`unsupported_reason` says so and the eager runtime is the one to use.
"""

import copy
import hashlib
import logging
import os
import platform
import shutil
import tempfile
import time
import warnings
from pathlib import Path
from typing import Callable, Optional, Tuple, Union

import numpy as np
import torch

from trav_nav.model.runtime import grouped_convs_as_depthwise_sums

LOG = logging.getLogger(__name__)
PathLike = Union[str, "os.PathLike[str]"]

#: Max abs difference of class probabilities and traversability, compiled vs eager, at load.
TOLERANCE = 1e-4
SUFFIX = ".pt2"
#: How the module is compiled (part of a package's file name, so that a cache built another way
#: is rebuilt rather than read): "gsum" the grouped-conv rewrite, "frz" inductor's freezing.
RECIPE = "gsum-frz"
#: AOTInductor settings of :data:`RECIPE`.
INDUCTOR_CONFIGS = {"freezing": True}


class CompileError(RuntimeError):
    """The network cannot be compiled or the compiled package cannot run; the message says why."""


def default_cache_dir() -> Path:
    """``$TRAV_NAV_CACHE/aoti`` if set, else ``$XDG_CACHE_HOME/trav_nav/aoti`` (default
    ``~/.cache/trav_nav/aoti``)."""
    if os.environ.get("TRAV_NAV_CACHE"):
        return Path(os.environ["TRAV_NAV_CACHE"]) / "aoti"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "trav_nav" / "aoti"


def unsupported_reason() -> Optional[str]:
    """Why AOTInductor cannot run here (one sentence), or None where it can."""
    try:
        import torch._inductor as inductor
    except Exception as e:  # noqa: BLE001 - a broken or partial torch install: say what failed
        return f"torch._inductor does not import ({type(e).__name__}: {e})"
    if not (hasattr(inductor, "aoti_compile_and_package") and hasattr(inductor, "aoti_load_package")):
        return f"torch {torch.__version__} lacks torch._inductor.aoti_compile_and_package (needs torch >= 2.6)"
    cxx = os.environ.get("CXX") or "c++"
    if shutil.which(cxx) is None and shutil.which("g++") is None:
        return f"no C++ compiler ({cxx!r} or g++) on PATH; AOTInductor compiles C++ (apt install g++)"
    return None


def _cpuinfo(keys: Tuple[str, ...]) -> Optional[str]:
    """The value of the first line of /proc/cpuinfo that starts with one of ``keys``, or None."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith(keys):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def _cpu_flags() -> str:
    flags = _cpuinfo(("flags", "Features"))
    return " ".join(sorted(flags.split())) if flags is not None else platform.processor()


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo), else what :mod:`platform` says."""
    return _cpuinfo(("model name",)) or platform.processor() or platform.machine()


def machine_key() -> str:
    """What a compiled package depends on besides the weights: torch version, machine, CPU flags."""
    flags = hashlib.sha256(_cpu_flags().encode()).hexdigest()[:10]
    return f"torch{torch.__version__.replace('+', '_')}-{platform.machine()}-cpu{flags}"


def package_path(cache_dir: PathLike, weights_sha256: str, input_size: Tuple[int, int]) -> Path:
    """The cache file of a bundle's compiled package on this machine."""
    w, h = input_size
    return Path(cache_dir) / f"{weights_sha256[:16]}-{w}x{h}-{RECIPE}-{machine_key()}{SUFFIX}"


class NhwcModule(torch.nn.Module):
    """The module exported: (1, H, W, 3) uint8 -> the inference module's outputs."""

    def __init__(self, inner: torch.nn.Module) -> None:
        super().__init__()
        self.inner = inner

    def forward(self, image: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        return self.inner(image.permute(0, 3, 1, 2))


def compile_package(module: torch.nn.Module, input_size: Tuple[int, int], out: PathLike, optimize: bool = True) -> Path:
    """Export the eager inference module for one (1, H, W, 3) uint8 image and compile it with
    AOTInductor into ``out`` (written atomically); ``optimize``: with :data:`RECIPE` (on a copy
    of ``module``), else the module as it is with inductor's defaults (the benchmark's
    comparison). Raises :class:`CompileError`."""
    reason = unsupported_reason()
    if reason:
        raise CompileError(f"cannot compile ahead of time: {reason}")
    import torch._inductor as inductor

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    w, h = input_size
    example = torch.zeros((1, h, w, 3), dtype=torch.uint8)
    fd, tmp = tempfile.mkstemp(prefix=out.name + ".", suffix=".tmp" + SUFFIX, dir=str(out.parent))
    os.close(fd)
    try:
        with warnings.catch_warnings(), torch.inference_mode():
            # torch's own, raised inside export and inductor (torch 2.13): an import of
            # torch.utils.mkldnn (torch.jit.script_method) and pytree's LeafSpec check
            warnings.filterwarnings("ignore", message=r"`torch\.jit\.script_method` is deprecated", category=DeprecationWarning)
            warnings.filterwarnings("ignore", message=r"`isinstance\(treespec, LeafSpec\)` is deprecated", category=FutureWarning)
            if optimize:
                module = copy.deepcopy(module).eval()
                grouped_convs_as_depthwise_sums(module)
            program = torch.export.export(NhwcModule(module).eval(), (example,))
            built = inductor.aoti_compile_and_package(program, package_path=tmp,
                                                      inductor_configs=dict(INDUCTOR_CONFIGS) if optimize else None)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(built, 0o666 & ~umask)  # mkstemp made it private; a cache is readable like any file
        os.replace(built, out)
    except Exception as e:  # export and inductor raise many kinds
        raise CompileError(f"AOTInductor failed to compile the network: {type(e).__name__}: {e}") from e
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out


class AotiModule:
    """A compiled package with the inference module's interface: (B, 3, H, W) uint8 (a view of
    a (B, H, W, 3) array, as :meth:`ModelBundle.forward` passes) -> (class_probs, traversability).
    The package takes one image; a batch runs image by image."""

    def __init__(self, runner: Callable, path: Path) -> None:
        self._runner = runner
        self.path = path

    def __call__(self, x: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        nhwc = x.permute(0, 2, 3, 1)
        outs = [self._runner(nhwc[i:i + 1].contiguous()) for i in range(nhwc.shape[0])]
        if len(outs) == 1:
            return outs[0][0], outs[0][1]
        return torch.cat([o[0] for o in outs]), torch.cat([o[1] for o in outs])


def _max_difference(a: AotiModule, module: torch.nn.Module, input_size: Tuple[int, int]) -> float:
    w, h = input_size
    image = torch.from_numpy(np.random.default_rng(0).integers(0, 256, (1, h, w, 3), dtype=np.uint8))
    x = image.permute(0, 3, 1, 2)
    with torch.inference_mode():
        ref = module(x)
        got = a(x)
    return max(float((r - g).abs().max()) for r, g in zip(ref, got))


def _load_checked(path: Path, module: torch.nn.Module, input_size: Tuple[int, int]) -> Tuple[Optional[AotiModule], str]:
    """(the loaded package, "") if it loads and matches ``module``, else (None, what is wrong)."""
    import torch._inductor as inductor

    try:
        compiled = AotiModule(inductor.aoti_load_package(str(path)), path)
        diff = _max_difference(compiled, module, input_size)
    except Exception as e:  # noqa: BLE001 - a truncated or foreign package fails in many ways
        return None, f"it does not load or run: {type(e).__name__}: {e}"
    if diff > TOLERANCE:
        return None, f"its outputs differ from the eager network's by {diff:.2e} (> {TOLERANCE:g})"
    return compiled, ""


def _build(bundle_path: PathLike, module: torch.nn.Module, input_size: Tuple[int, int], path: Path) -> None:
    from trav_nav.model.bundle import BundleError

    LOG.warning("compiling %s for this machine with AOTInductor (about a minute on 2 cores, once) -> %s", bundle_path, path)
    t0 = time.monotonic()
    try:
        compile_package(module, input_size, path)
    except CompileError as e:
        raise BundleError(f"model bundle {bundle_path}: {e}") from e
    LOG.info("compiled in %.0f s", time.monotonic() - t0)


def aoti_module(bundle_path: PathLike, module: torch.nn.Module, meta, weights_sha256: str, device: torch.device,
                cache_dir: Optional[PathLike] = None, compile_missing: bool = True) -> AotiModule:
    """The compiled package of a bundle's inference module ``module``, from the cache or built
    (``compile_missing``), checked against ``module``; a cached package that fails the check is
    rebuilt once (``compile_missing``). Raises :class:`~trav_nav.model.bundle.BundleError` with
    the reason."""
    from trav_nav.model.bundle import BundleError

    if torch.device(device).type != "cpu":
        raise BundleError(f"runtime 'aoti' runs on the CPU only (device {device}); use runtime 'eager'")
    reason = unsupported_reason()
    if reason:
        raise BundleError(f"runtime 'aoti' is unavailable: {reason}; use runtime 'eager'")
    path = package_path(cache_dir or default_cache_dir(), weights_sha256, meta.input_size)
    cached = path.exists()
    if not cached:
        if not compile_missing:
            raise BundleError(f"no compiled package for {bundle_path} on this machine ({path}); "
                              f"build it with `trav_nav bundle-compile --bundle {bundle_path}`")
        _build(bundle_path, module, meta.input_size, path)
    compiled, problem = _load_checked(path, module, meta.input_size)
    if compiled is None and cached and compile_missing:
        LOG.warning("cached package %s is unusable (%s); rebuilding it", path, problem)
        path.unlink()
        _build(bundle_path, module, meta.input_size, path)
        compiled, problem = _load_checked(path, module, meta.input_size)
    if compiled is None:
        raise BundleError(f"model bundle {bundle_path}: compiled package {path}: {problem}")
    return compiled
