"""Shared pieces of the training steps: input conversion, random crops, the epoch loop with
held-out loss, early stopping and resumable checkpoints, and batched inference.

Resolution: the deployed network runs on 480x256 (W x H) images. Training on whole images
downscaled to 240x128 would show the network objects at half their deployed pixel size; the
network is fully convolutional, but its filters learn a scale. So training instead uses random
``crop_width`` x ``crop_height`` crops of the 480x256 images (same pixel scale as deployment, a
quarter of the cost per step), and everything that is not a gradient step (pseudo-labels,
features for TEM, calibration) runs on the full 480x256 images.
"""

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, Iterator, List, Optional, Tuple

import cv2
import numpy as np
import torch
from tqdm import tqdm

from ..model.network import IMAGENET_MEAN, IMAGENET_STD, NetOutput, TravNet
from .checkpoint import CheckpointError, latest_checkpoint, load_checkpoint, save_checkpoint
from .distributed import DistContext, barrier, broadcast_state, make_sampler, reduce_mean, wrap_model

log = logging.getLogger(__name__)

_MEAN = np.array(IMAGENET_MEAN, dtype=np.float32) * 255.0
_STD = np.array(IMAGENET_STD, dtype=np.float32) * 255.0


def to_input(rgb: np.ndarray, device: torch.device) -> torch.Tensor:
    """(B, H, W, 3) or (H, W, 3) uint8 RGB -> (B, 3, H, W) float32 ImageNet-normalised tensor."""
    rgb = np.asarray(rgb)
    if rgb.ndim == 3:
        rgb = rgb[None]
    if rgb.ndim != 4 or rgb.shape[3] != 3:
        raise ValueError(f"expected (B, H, W, 3) RGB, got {rgb.shape}")
    x = (rgb.astype(np.float32) - _MEAN) / _STD
    return torch.from_numpy(np.ascontiguousarray(x.transpose(0, 3, 1, 2))).to(device)


@dataclass
class SegmentationArrays:
    """Images and labels in memory: images (N, H, W, 3) uint8 RGB, labels (N, H, W) uint8."""

    images: np.ndarray
    labels: np.ndarray

    def __post_init__(self) -> None:
        if self.images.ndim != 4 or self.images.shape[3] != 3:
            raise ValueError(f"images must be (N, H, W, 3), got {self.images.shape}")
        if self.labels.shape != self.images.shape[:3]:
            raise ValueError(f"labels must be (N, H, W) = {self.images.shape[:3]}, got {self.labels.shape}")

    def __len__(self) -> int:
        return len(self.images)

    def subset(self, index: np.ndarray) -> "SegmentationArrays":
        return SegmentationArrays(self.images[index], self.labels[index])


#: Metadata key of a config dataclass field that is no setting: it is neither read from nor written to
#: the YAML (:mod:`trav_nav.training.config`); its value says where the field's value comes from.
DERIVED = "trav_nav.training.derived"


@dataclass(frozen=True)
class FitConfig:
    """Hyper-parameters of one segmentation training run (a source model, the SSM, the
    segmentation baseline).

    No defaults: each use has its own values, ``sources.fit`` and ``ssm.fit`` of
    :class:`~trav_nav.training.config.TrainingConfig` (= config/training.yaml).
    """

    epochs: int  #: most epochs to train (the best held-out epoch is kept)
    batch_size: int
    lr: float  #: Adam learning rate, constant
    weight_decay: float  #: Adam weight decay
    crop_width: int  #: random training crops of the full-size images [px] (see the module docstring)
    crop_height: int  #: [px]
    hflip: bool  #: flip half of the crops horizontally
    patience: int  #: epochs without held-out improvement before stopping; 0 = never stop early
    max_steps_per_epoch: int  #: 0 = whole training set per epoch
    class_weight_max: float  #: cap of the ENet class weights (frequency-weighted mean 1); 0 = no cap
    #: strength in [0, 1] of the camera effects on the training crops (:func:`photometric_jitter`); 0 = none
    photometric: float = 0.0
    seed: int = field(default=0, metadata={DERIVED: "the pipeline derives it from the top-level seed"})


def random_crops(data: SegmentationArrays, index: np.ndarray, rng: np.random.Generator, width: int, height: int,
                 hflip: bool) -> Tuple[np.ndarray, np.ndarray]:
    """Random crops (and horizontal flips) of the samples ``index``; images smaller than the crop are used whole."""
    n, h, w = data.labels.shape
    cw, ch = min(width, w), min(height, h)
    x0 = rng.integers(0, w - cw + 1, len(index))
    y0 = rng.integers(0, h - ch + 1, len(index))
    flips = rng.random(len(index)) < 0.5 if hflip else np.zeros(len(index), dtype=bool)
    imgs = np.empty((len(index), ch, cw, 3), dtype=np.uint8)
    labs = np.empty((len(index), ch, cw), dtype=np.uint8)
    for j, (i, x, y, f) in enumerate(zip(index, x0, y0, flips)):  # per sample, not per pixel
        im = data.images[i, y:y + ch, x:x + cw]
        lb = data.labels[i, y:y + ch, x:x + cw]
        imgs[j] = im[:, ::-1] if f else im
        labs[j] = lb[:, ::-1] if f else lb
    return imgs, labs


def photometric_jitter(images: np.ndarray, rng: np.random.Generator, strength: float) -> np.ndarray:
    """Camera effects on a batch of (B, H, W, 3) uint8 RGB crops, one draw per crop: exposure (gain
    of log-std 0.4 s), white balance (per-channel log-std 0.12 s), contrast (x exp(N(0, 0.25 s)) about
    the crop's mean), gamma (exp(N(0, 0.2 s))), Gaussian blur (probability 0.4 s, sigma 0.5-1.5 px)
    and sensor noise (std up to 8 s grey levels), for ``s = strength`` in [0, 1]; 0 returns the
    input unchanged. Labels are untouched: none of these moves a pixel."""
    if not 0.0 <= strength <= 1.0:
        raise ValueError(f"photometric strength must be in [0, 1], got {strength}")
    images = np.asarray(images)
    if images.ndim != 4 or images.shape[3] != 3 or images.dtype != np.uint8:
        raise ValueError(f"expected (B, H, W, 3) uint8 images, got {images.shape} {images.dtype}")
    if strength == 0.0 or not len(images):
        return images
    s, n = float(strength), len(images)
    x = images.astype(np.float32) / 255.0
    gain = np.exp(rng.normal(0.0, 0.4 * s, (n, 1, 1, 1)) + rng.normal(0.0, 0.12 * s, (n, 1, 1, 3))).astype(np.float32)
    x *= gain
    mean = x.mean(axis=(1, 2, 3), keepdims=True)
    x = mean + (x - mean) * np.exp(rng.normal(0.0, 0.25 * s, (n, 1, 1, 1))).astype(np.float32)
    np.clip(x, 0.0, 1.0, out=x)
    x **= np.exp(rng.normal(0.0, 0.2 * s, (n, 1, 1, 1))).astype(np.float32)
    blur = rng.random(n) < 0.4 * s
    sigmas = rng.uniform(0.5, 1.5, n)
    for j in np.flatnonzero(blur):  # per crop, not per pixel
        x[j] = cv2.GaussianBlur(x[j], (0, 0), float(sigmas[j]))
    x += rng.normal(0.0, 1.0, x.shape).astype(np.float32) * (rng.uniform(0.0, 8.0 * s, (n, 1, 1, 1)) / 255.0).astype(np.float32)
    return np.clip(x * 255.0 + 0.5, 0, 255).astype(np.uint8)


LossFn = Callable[[NetOutput, torch.Tensor], Tuple[torch.Tensor, Dict[str, float]]]


class _Indices(torch.utils.data.Dataset):
    def __init__(self, n: int) -> None:
        self.n = n

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> int:
        return i


def _epoch_order(n: int, epoch: int, cfg: FitConfig, ctx: DistContext, sampler) -> np.ndarray:
    if sampler is not None:
        sampler.set_epoch(epoch)
        return np.fromiter(iter(sampler), dtype=np.int64)
    return np.random.default_rng([cfg.seed, epoch]).permutation(n)


def fit_segmentation(net: TravNet, train: SegmentationArrays, val: Optional[SegmentationArrays], loss_fn: LossFn,
                     cfg: FitConfig, ckpt_dir: Path, ctx: DistContext, resume: bool = False, desc: str = "train") -> Dict:
    """Train the SSM of ``net`` on random crops; checkpoints in ``ckpt_dir`` (last.pt, best.pt).

    The held-out loss (fixed centre crops of ``val``) picks ``best.pt`` and drives early stopping;
    at the end ``net`` holds the best weights (the last ones without ``val``).
    Returns a summary dict (history, best_epoch, best_loss, epochs_run (by this call), last_epoch
    (the last epoch trained, counting resumed ones), seconds, train_images, val_images).
    """
    ckpt_dir = Path(ckpt_dir)
    net.to(ctx.device)
    model = wrap_model(net, ctx)
    params = [p for p in net.ssm_parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    history: Dict[str, List[float]] = {"train_loss": [], "val_loss": []}
    start_epoch, best_loss, best_epoch = 0, math.inf, -1
    if resume and latest_checkpoint(ckpt_dir) is not None:
        state = load_checkpoint(ckpt_dir / "last.pt", map_location=ctx.device)
        try:
            net.load_state_dict(state["model"])
            opt.load_state_dict(state["optimizer"])
        except (RuntimeError, KeyError, ValueError) as exc:
            raise CheckpointError(f"{ckpt_dir / 'last.pt'} does not fit this model/config: {exc}") from None
        start_epoch, best_loss, best_epoch = int(state["epoch"]), float(state["best_loss"]), int(state["best_epoch"])
        history = {k: list(v) for k, v in state["history"].items()}
        log.info("%s: resumed from %s at epoch %d", desc, ckpt_dir / "last.pt", start_epoch)
    sampler = make_sampler(_Indices(len(train)), ctx, shuffle=True, seed=cfg.seed)
    t0 = time.time()
    epochs_run = 0
    for epoch in range(start_epoch, cfg.epochs):
        order = _epoch_order(len(train), epoch, cfg, ctx, sampler)
        steps = int(math.ceil(len(order) / cfg.batch_size))
        if cfg.max_steps_per_epoch > 0:
            steps = min(steps, cfg.max_steps_per_epoch)
        rng = np.random.default_rng([cfg.seed, epoch, ctx.rank, 1])
        model.train()
        total, count = 0.0, 0
        bar = tqdm(range(steps), desc=f"{desc} {epoch + 1}/{cfg.epochs}", disable=not ctx.is_main, leave=False, mininterval=2.0)
        for s in bar:
            index = order[s * cfg.batch_size:(s + 1) * cfg.batch_size]
            imgs, labs = random_crops(train, index, rng, cfg.crop_width, cfg.crop_height, cfg.hflip)
            if cfg.photometric > 0:
                imgs = photometric_jitter(imgs, rng, cfg.photometric)
            x = to_input(imgs, ctx.device)
            y = torch.from_numpy(labs.astype(np.int64)).to(ctx.device)
            loss, stats = loss_fn(model(x), y)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(index)
            count += len(index)
            bar.set_postfix(loss=f"{total / max(count, 1):.3f}", **{k: f"{v:.3f}" for k, v in stats.items()})
        train_loss = reduce_mean(total / max(count, 1), count, ctx)
        # parameters agree (DDP), batch-norm running statistics are each process's own: keep rank 0's,
        # as DDP does before every forward, so that the held-out loss and the checkpoint see one model
        broadcast_state(net, ctx, buffers_only=True)
        val_loss = evaluate_loss(net, val, loss_fn, cfg, ctx) if val is not None and len(val) else math.nan
        history["train_loss"].append(train_loss)
        history["val_loss"].append(val_loss)
        improved = val is None or not len(val) or val_loss < best_loss
        if improved:
            best_loss, best_epoch = (val_loss if not math.isnan(val_loss) else train_loss), epoch + 1
        epochs_run += 1
        if ctx.is_main:
            log.info("%s epoch %d/%d: train loss %.4f, held-out loss %.4f%s", desc, epoch + 1, cfg.epochs, train_loss, val_loss,
                     " (best)" if improved else "")
            state = {"model": net.state_dict(), "optimizer": opt.state_dict(), "epoch": epoch + 1, "best_loss": best_loss,
                     "best_epoch": best_epoch, "history": history, "net_config": net.config()}
            save_checkpoint(ckpt_dir / "last.pt", state)
            if improved:
                save_checkpoint(ckpt_dir / "best.pt", state)
        barrier(ctx)
        if cfg.patience > 0 and epoch + 1 - best_epoch >= cfg.patience:
            log.info("%s: early stop after epoch %d (best %d)", desc, epoch + 1, best_epoch)
            break
    best = ckpt_dir / "best.pt"
    if best.is_file():
        net.load_state_dict(load_checkpoint(best, map_location=ctx.device)["model"])
    return {"history": history, "best_epoch": best_epoch, "best_loss": best_loss, "epochs_run": epochs_run,
            "last_epoch": start_epoch + epochs_run, "seconds": time.time() - t0, "train_images": len(train),
            "val_images": 0 if val is None else len(val)}


def _centre_crops(data: SegmentationArrays, width: int, height: int) -> SegmentationArrays:
    n, h, w = data.labels.shape
    cw, ch = min(width, w), min(height, h)
    x0, y0 = (w - cw) // 2, (h - ch) // 2
    return SegmentationArrays(data.images[:, y0:y0 + ch, x0:x0 + cw], data.labels[:, y0:y0 + ch, x0:x0 + cw])


@torch.no_grad()
def evaluate_loss(net: TravNet, data: SegmentationArrays, loss_fn: LossFn, cfg: FitConfig, ctx: DistContext) -> float:
    """Mean loss over centre crops of ``data`` (eval mode), averaged over processes."""
    net.eval()
    crops = _centre_crops(data, cfg.crop_width, cfg.crop_height)
    index = np.arange(ctx.rank, len(crops), ctx.world_size)
    total, count = 0.0, 0
    for s in range(0, len(index), cfg.batch_size):
        i = index[s:s + cfg.batch_size]
        x = to_input(crops.images[i], ctx.device)
        y = torch.from_numpy(crops.labels[i].astype(np.int64)).to(ctx.device)
        loss, _ = loss_fn(net(x), y)
        total += float(loss) * len(i)
        count += len(i)
    return reduce_mean(total / max(count, 1), count, ctx)


@torch.no_grad()
def predict_batches(net: TravNet, images: np.ndarray, device: torch.device, batch_size: int = 4,
                    desc: str = "predict", show: bool = True) -> Iterator[Tuple[np.ndarray, NetOutput]]:
    """Run ``net`` (eval mode) over (N, H, W, 3) uint8 images; yields (index, NetOutput) per batch."""
    net.eval()
    for s in tqdm(range(0, len(images), batch_size), desc=desc, disable=not show, leave=False, mininterval=2.0):
        index = np.arange(s, min(s + batch_size, len(images)))
        yield index, net(to_input(images[index], device))


def set_threads(threads: int) -> None:
    """Limit torch's CPU threads (0 = leave torch's default)."""
    if threads > 0:
        torch.set_num_threads(threads)


def seed_everything(seed: int) -> None:
    """Seed torch (CPU and CUDA); numpy randomness uses explicit generators seeded per epoch."""
    torch.manual_seed(seed)


__all__ = ["DERIVED", "FitConfig", "SegmentationArrays", "fit_segmentation", "evaluate_loss", "predict_batches", "random_crops",
           "to_input", "set_threads", "seed_everything"]
