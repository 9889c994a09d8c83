"""Device selection and optional multi-GPU data parallelism (torch.distributed).

Single process (the default): ``trav_nav train-ssm --device cpu|cuda``. Several GPUs: launch the
same command with ``torchrun --nproc_per_node=N -m trav_nav.cli train-ssm --device cuda``;
torchrun sets ``WORLD_SIZE``/``RANK``/``LOCAL_RANK``, each process then trains on its shard of
every epoch (:func:`make_sampler` -> DistributedSampler), gradients are averaged by DDP, and only
rank 0 writes checkpoints, images and reports (:attr:`DistContext.is_main`).

What is averaged: the SSM's gradients by DDP (the mean of the ranks' per-batch mean losses);
batch-norm statistics are per process in each forward and rank 0's running statistics are the
ones kept (DDP broadcasts them before every forward, :func:`broadcast_state` at every epoch end);
the TEM's gradients by :func:`average_gradients`, weighted by each rank's counted pixels, which
makes N processes with batch b step exactly as one process with batch N * b; reported losses by
:func:`reduce_mean`. Tested on CPU with gloo under torchrun in test/unit/test_training_distributed.py.
"""

import os
from dataclasses import dataclass
from datetime import timedelta
from typing import Iterable, Optional

import torch
import torch.distributed as dist
from torch import nn

#: How long a collective waits for the other processes. The ranks wait at a barrier while rank 0
#: alone simulates, pseudo-labels, makes masks, caches TEM features or writes the bundle, which can
#: take longer than torch's defaults (NCCL 10 min, gloo 30 min).
TIMEOUT = timedelta(hours=1)


@dataclass
class DistContext:
    """rank / world_size of this process (0 / 1 without torchrun) and its torch device."""

    rank: int
    world_size: int
    device: torch.device

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1


def init_distributed(device: str = "cpu") -> DistContext:
    """Resolve ``device`` ("cpu", "cuda", "cuda:1") and join the process group under torchrun."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise RuntimeError(f"--device {device} requested but CUDA is not available (torch {torch.__version__})")
    if world > 1:
        local_rank = int(os.environ.get("LOCAL_RANK", "0"))
        if device.startswith("cuda"):
            torch.cuda.set_device(local_rank)
            dev = torch.device("cuda", local_rank)
        else:
            dev = torch.device("cpu")
        if not dist.is_initialized():
            dist.init_process_group(backend="nccl" if dev.type == "cuda" else "gloo", timeout=TIMEOUT)
        return DistContext(dist.get_rank(), dist.get_world_size(), dev)
    return DistContext(0, 1, torch.device(device))


def wrap_model(model: nn.Module, ctx: DistContext) -> nn.Module:
    """DDP-wrap ``model`` (already on ``ctx.device``) when distributed, else return it."""
    if not ctx.distributed:
        return model
    ids = [ctx.device.index] if ctx.device.type == "cuda" else None
    return nn.parallel.DistributedDataParallel(model, device_ids=ids, find_unused_parameters=True)


def unwrap_model(model: nn.Module) -> nn.Module:
    return model.module if isinstance(model, nn.parallel.DistributedDataParallel) else model


def make_sampler(dataset, ctx: DistContext, shuffle: bool, seed: int) -> Optional[torch.utils.data.Sampler]:
    """A DistributedSampler when distributed (call ``set_epoch``), else None (the loader shuffles)."""
    if not ctx.distributed:
        return None
    return torch.utils.data.distributed.DistributedSampler(dataset, ctx.world_size, ctx.rank, shuffle=shuffle, seed=seed)


def reduce_sum(values: torch.Tensor, ctx: DistContext) -> torch.Tensor:
    """``values`` (a tensor of sums) summed over all processes (a copy; the tensor itself without distribution)."""
    if not ctx.distributed:
        return values
    out = values.clone()
    dist.all_reduce(out)
    return out


def reduce_mean(value: float, weight: float, ctx: DistContext) -> float:
    """Weighted mean of ``value`` over all processes (weight = e.g. number of samples)."""
    if not ctx.distributed:
        return value
    t = reduce_sum(torch.tensor([value * weight, weight], dtype=torch.float64, device=ctx.device), ctx)
    return float(t[0] / max(float(t[1]), 1e-12))


def broadcast_state(module: nn.Module, ctx: DistContext, buffers_only: bool = False) -> None:
    """Copy rank 0's buffers (and parameters unless ``buffers_only``) of ``module`` to every process."""
    if not ctx.distributed:
        return
    tensors = list(module.buffers()) if buffers_only else [*module.parameters(), *module.buffers()]
    with torch.no_grad():
        for t in tensors:
            dist.broadcast(t.data, 0)


def average_gradients(params: Iterable[nn.Parameter], weight: float, ctx: DistContext) -> None:
    """Replace the gradients of ``params`` by their mean over the processes weighted by ``weight``
    (this process's share of the loss' denominator, e.g. its counted pixels): sum_r w_r g_r / sum_r w_r.

    With per-process losses that are means over w_r items this is the gradient of the mean over all
    items, i.e. what one process computes on the union of the batches. A process whose batch is empty
    passes weight 0 (missing gradients count as zeros). One all_reduce for all ``params``.
    """
    params = list(params)
    if not ctx.distributed:
        return
    flat = [(p.grad if p.grad is not None else torch.zeros_like(p)).reshape(-1) * weight for p in params]
    t = torch.cat(flat + [torch.tensor([float(weight)], dtype=flat[0].dtype, device=ctx.device)])
    dist.all_reduce(t)
    total = max(float(t[-1]), 1e-12)
    offset = 0
    for p in params:
        n = p.numel()
        p.grad = (t[offset:offset + n] / total).view_as(p).clone()
        offset += n


def barrier(ctx: DistContext) -> None:
    if ctx.distributed:
        dist.barrier()
