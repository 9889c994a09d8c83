"""SSM training on the target images with pseudo-labels and the uncertainty-weighted loss.

The SSM (3 classes: plant, artificial, ground) learns from the voted pseudo-labels of the
unlabeled target images; pixels without agreement and "other" pixels are ignored. The loss is
:func:`~trav_nav.training.losses.uncertainty_weighted_loss` (KL divergence of the main and
auxiliary heads as the per-pixel uncertainty) with ENet class weights of the pseudo-labels.

Initialisation: the encoder and decoder start from a source model's weights (all tensors whose
shapes match, i.e. all but the final classifiers of the two heads); the paper's network starts
from ImageNet weights, which we do not have, and a source model is the nearest equivalent. It
uses no target label.
"""

import logging
from pathlib import Path
from typing import Dict, Optional

import numpy as np
import torch

from ..base.classes import IGNORE_INDEX, NUM_SSM_CLASSES
from ..model.network import TravNet
from .checkpoint import load_checkpoint, save_checkpoint
from .common import FitConfig, SegmentationArrays, fit_segmentation
from .distributed import DistContext, barrier
from .losses import enet_class_weights, uncertainty_weighted_loss

log = logging.getLogger(__name__)

MODEL_FILE = "model.pt"


def ssm_labels(pseudo: np.ndarray) -> np.ndarray:
    """Pseudo-labels -> SSM training labels: classes >= NUM_SSM_CLASSES ("other") become IGNORE_INDEX."""
    return np.where(pseudo < NUM_SSM_CLASSES, pseudo, IGNORE_INDEX).astype(np.uint8)


def init_from(net: TravNet, state_dict: Dict[str, torch.Tensor]) -> int:
    """Copy the tensors of ``state_dict`` whose names and shapes match ``net``'s; returns how many."""
    own = net.state_dict()
    matched = {k: v for k, v in state_dict.items() if k in own and own[k].shape == v.shape}
    own.update(matched)
    net.load_state_dict(own)
    return len(matched)


def train_ssm(train: SegmentationArrays, val: Optional[SegmentationArrays], cfg: FitConfig, out_dir: Path, ctx: DistContext,
              scale: float, tem_kernel: int, init_model: Optional[Path] = None, resume: bool = False) -> Dict:
    """Train the SSM on (image, pseudo-label) pairs; writes ``<out_dir>/model.pt``. Returns a summary.

    ``train.labels`` / ``val.labels`` are pseudo-labels (OTHER and IGNORE_INDEX are ignored).
    """
    torch.manual_seed(cfg.seed)
    net = TravNet(num_classes=NUM_SSM_CLASSES, scale=scale, tem_kernel=tem_kernel)
    copied = 0
    if init_model is not None:
        copied = init_from(net, load_checkpoint(init_model)["model"])
        log.info("SSM initialised from %s (%d tensors)", init_model, copied)
    train = SegmentationArrays(train.images, ssm_labels(train.labels))
    val = None if val is None else SegmentationArrays(val.images, ssm_labels(val.labels))
    weights = torch.from_numpy(enet_class_weights(train.labels, NUM_SSM_CLASSES, max_weight=cfg.class_weight_max)).to(ctx.device)

    def loss_fn(out, y):
        return uncertainty_weighted_loss(out.main_logits, out.aux_logits, y, weights)

    summary = fit_segmentation(net, train, val, loss_fn, cfg, Path(out_dir) / "checkpoints", ctx, resume, desc="SSM")
    if ctx.is_main:
        save_checkpoint(Path(out_dir) / MODEL_FILE, {"model": net.state_dict(), "net_config": net.config()})
    barrier(ctx)  # model.pt exists for every rank once this returns
    summary.update(class_weights=weights.cpu().tolist(), init_tensors_copied=copied,
                   init_model=None if init_model is None else str(init_model))
    return summary
