"""Device selection and optional multi-GPU data parallelism (torch.distributed).

Single process (the default): ``trav_nav train-ssm --device cpu|cuda``. Several GPUs: launch the
same command with ``torchrun --nproc_per_node=N -m trav_nav.cli train-ssm --device cuda``;
torchrun sets ``WORLD_SIZE``/``RANK``/``LOCAL_RANK``, each process then trains on its shard of
every epoch (:func:`make_sampler` -> DistributedSampler), gradients are averaged by DDP, and only
rank 0 writes checkpoints, images and reports (:attr:`DistContext.is_main`).
"""

import os
from dataclasses import dataclass
from typing import Optional

import torch
import torch.distributed as dist
from torch import nn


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
            dist.init_process_group(backend="nccl" if dev.type == "cuda" else "gloo")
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


def reduce_mean(value: float, weight: float, ctx: DistContext) -> float:
    """Weighted mean of ``value`` over all processes (weight = e.g. number of samples)."""
    if not ctx.distributed:
        return value
    t = torch.tensor([value * weight, weight], dtype=torch.float64, device=ctx.device)
    dist.all_reduce(t)
    return float(t[0] / max(float(t[1]), 1e-12))


def barrier(ctx: DistContext) -> None:
    if ctx.distributed:
        dist.barrier()
