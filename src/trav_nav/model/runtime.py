"""CPU inference settings for the deployed network: heap tuning, BLAS threads, the eager
optimisations of the module (batch norms folded into their convolutions, 1x1 kernel choice), and
the rewrite of grouped convolutions that the compiled runtime runs faster
(:func:`grouped_convs_as_depthwise_sums`).

On the target machines a fresh PyTorch CPU forward spends most of its time in first-touch page
faults of newly mapped buffers (DESIGN.md). glibc returns large freed blocks to the kernel
(``mmap``/``trim`` thresholds); raising the thresholds keeps them in the heap for the next
frame. :func:`tune_malloc` does at run time what the environment variables
``MALLOC_MMAP_THRESHOLD_``/``MALLOC_TRIM_THRESHOLD_``/``MALLOC_TOP_PAD_`` do at start-up.

With those thresholds the heap never shrinks, and the compiled runtime's allocations fragment
it: its resident memory grew by 2.4 MiB per 1000 frames, linearly over 5000 frames (2026-12-24;
with glibc's defaults it stays flat, 5-8 % slower). :func:`trim_heap` (glibc ``malloc_trim``)
hands the free pages back; :class:`~trav_nav.model.bundle.ModelBundle` calls it every
``heap_trim_every`` forwards (5.7 ms, and the next two frames 3 ms slower each: about
12 microseconds a frame at 1000), which keeps the memory flat.

numpy's BLAS (OpenBLAS) keeps its worker threads spinning for a while after each call, and the
perception pipeline makes many small BLAS calls (point transforms) between two forwards: the
spinning threads then take the cores from torch's and slow the network down on a 2-core machine
(``bench/bench_mapping.py`` shows the effect). Those calls are far too
small to gain from threads, so :func:`limit_blas_threads` runs them on one thread, what
``OPENBLAS_NUM_THREADS=1`` would do at start-up (through threadpoolctl, which finds whichever
BLAS numpy loaded).
"""

import ctypes
import ctypes.util
import logging

import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

LOG = logging.getLogger(__name__)

# glibc mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD = -1
_M_TOP_PAD = -2
_M_MMAP_THRESHOLD = -3

MMAP_THRESHOLD = 1_000_000_000  # bytes; glibc caps it at HEAP_MAX (32 MiB on 64-bit): still far above our buffers
TRIM_THRESHOLD = 1_000_000_000  # bytes
TOP_PAD = 256 * 1024 * 1024  # bytes

_tuned = False
_blas_limited = False
_malloc_trim = None  # glibc's malloc_trim, False where there is none


def tune_malloc() -> bool:
    """Keep freed heap memory for reuse (process-wide, idempotent). Returns False where glibc's
    ``mallopt`` is unavailable (other libc), True otherwise."""
    global _tuned
    if _tuned:
        return True
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        LOG.warning("mallopt unavailable: CPU inference may be slowed by page faults")
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    ok = all(mallopt(p, v) == 1 for p, v in ((_M_MMAP_THRESHOLD, MMAP_THRESHOLD), (_M_TRIM_THRESHOLD, TRIM_THRESHOLD),
                                             (_M_TOP_PAD, TOP_PAD)))
    if not ok:
        # glibc rejects an mmap threshold above HEAP_MAX/2 on some versions; retry with its maximum
        mallopt(_M_MMAP_THRESHOLD, 32 * 1024 * 1024)
    _tuned = True
    return True


def trim_heap() -> bool:
    """Return the heap's free memory to the kernel (glibc ``malloc_trim(0)``, process-wide).
    Returns False where it is unavailable (another libc)."""
    global _malloc_trim
    if _malloc_trim is None:
        try:
            fn = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
        except (OSError, AttributeError):
            fn = False
        else:
            fn.argtypes = [ctypes.c_size_t]
            fn.restype = ctypes.c_int
        _malloc_trim = fn
    if _malloc_trim is False:
        return False
    _malloc_trim(0)
    return True


def limit_blas_threads(threads: int = 1) -> bool:
    """Limit numpy's BLAS to ``threads`` threads (process-wide; idempotent per process). Returns
    False, with a warning, where threadpoolctl finds no BLAS to limit or is not installed."""
    global _blas_limited
    if _blas_limited:
        return True
    try:
        from threadpoolctl import threadpool_info, threadpool_limits
    except ImportError:
        LOG.warning("threadpoolctl is not installed: numpy's BLAS threads may slow CPU inference (requirements.txt)")
        return False
    if not any(d.get("user_api") == "blas" for d in threadpool_info()):
        return False
    threadpool_limits(limits=int(threads), user_api="blas")
    _blas_limited = True
    return True


def route_grouped_pointwise_to_onednn(module: torch.nn.Module) -> int:
    """Set dilation 2 on every grouped 1x1 convolution of ``module`` (in place); returns how many.

    A 1x1 kernel never reads a neighbour, so dilation changes nothing in the result. It only
    changes the kernel PyTorch picks: with one thread, undilated 1x1 convolutions skip oneDNN
    and a grouped one runs group by group with copies (1.4-2.4x slower here). Apply it to a
    copy that is then deployed; the state dict is unchanged.
    """
    n = 0
    for m in module.modules():
        if isinstance(m, torch.nn.Conv2d) and m.kernel_size == (1, 1) and m.groups > 1 and m.padding == (0, 0):
            m.dilation = (2, 2)
            n += 1
    return n


def fold_batch_norms(module: nn.Module) -> int:
    """Fold every batch norm that directly follows a convolution in an ``nn.Sequential`` into
    that convolution (in place, for inference: the module must be in eval mode); returns how many.

    The folded convolution computes ``bn(conv(x))`` with the running statistics in one kernel
    (``torch.nn.utils.fusion.fuse_conv_bn_eval``); the batch norm becomes an ``nn.Identity``.
    Outputs equal the unfolded module's within float rounding. The state dict changes (the
    batch-norm entries are gone): fold a copy, never the network you save or train.
    """
    if module.training:
        raise ValueError("fold_batch_norms needs a module in eval mode (it folds the running statistics)")
    n = 0
    for seq in module.modules():
        if not isinstance(seq, nn.Sequential):
            continue
        for i in range(len(seq) - 1):
            conv, bn = seq[i], seq[i + 1]
            if isinstance(conv, nn.Conv2d) and isinstance(bn, nn.BatchNorm2d) and bn.track_running_stats:
                seq[i] = fuse_conv_bn_eval(conv, bn)
                seq[i + 1] = nn.Identity()
                n += 1
    return n


class DepthwiseGroupSum(nn.Module):
    """A grouped k x k convolution with one output channel per group (``groups == out_channels``)
    computed as a depth-wise convolution of every input channel with its own slice of the kernel,
    then the sum of each group's channels, plus the bias. Same result within float rounding.

    oneDNN runs such convolutions (5 input channels per group in ESPNetv2's pyramid merge) far
    below its depth-wise speed (one 80 -> 16 at 240x128: 8 ms, as depth-wise conv and sum 2.2 ms).
    Measured 2026-12-22 on 2 cores (README, Benchmarks): the compiled network with it and
    freezing 0.81x the time of the plain package; the eager network is slower with it, so only
    :mod:`trav_nav.model.compiled` uses it.
    """

    def __init__(self, conv: nn.Conv2d) -> None:
        super().__init__()
        if not self.applies_to(conv):
            raise ValueError(f"DepthwiseGroupSum needs a grouped conv with one output per group, got {conv}")
        if conv.padding_mode != "zeros" or isinstance(conv.padding, str):
            raise ValueError(f"DepthwiseGroupSum needs explicit zero padding, got {conv}")
        self.in_channels, self.out_channels = conv.in_channels, conv.out_channels
        self.per_group = conv.in_channels // conv.groups
        self.stride, self.padding, self.dilation = conv.stride, conv.padding, conv.dilation
        # (out, per_group, kh, kw) -> one (1, kh, kw) kernel per input channel, in input order
        self.register_buffer("weight", conv.weight.detach().reshape(conv.in_channels, 1, *conv.kernel_size).clone())
        bias = None if conv.bias is None else conv.bias.detach().view(1, -1, 1, 1).clone()
        self.register_buffer("bias", bias)

    @staticmethod
    def applies_to(module: nn.Module) -> bool:
        """Whether ``module`` is a convolution with one output channel per group and more than one
        input channel per group."""
        return isinstance(module, nn.Conv2d) and module.groups == module.out_channels and module.in_channels > module.groups

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.conv2d(x, self.weight, None, self.stride, self.padding, self.dilation, self.in_channels)
        b, _, h, w = y.shape
        y = y.view(b, self.out_channels, self.per_group, h, w).sum(2)
        return y if self.bias is None else y + self.bias


def grouped_convs_as_depthwise_sums(module: nn.Module) -> int:
    """Replace (in place) every grouped convolution of ``module`` with one output channel per
    group and more than one input channel per group by :class:`DepthwiseGroupSum`; returns how
    many. 1x1 and depth-wise convolutions stay. For a copy that is deployed (the state dict changes)."""
    n = 0
    for parent in list(module.modules()):
        for name, child in list(parent.named_children()):
            if DepthwiseGroupSum.applies_to(child) and child.groups > 1 and child.kernel_size != (1, 1):
                setattr(parent, name, DepthwiseGroupSum(child))
                n += 1
    return n
