"""Source models: one segmentation network per labelled source dataset.

Each model is a :class:`~trav_nav.model.network.TravNet` whose SSM predicts the four trav_nav
label classes (plant, artificial, ground, other) directly; the dataset's native labels are
mapped to these classes when read (:mod:`trav_nav.data.sources`). Choice: training on the
mapped classes rather than on the native ones and mapping the argmax afterwards gives the
votes in the same space, puts all of a dataset's e.g. vegetation-like classes (Tree,
VegetationMisc) into one output whose probability is their sum, needs no per-dataset head,
and spends no capacity on distinctions (car vs truck) that the vote throws away. "Other"
(sky, people, void) is kept as a class so that sky is voted "other" and ignored by the SSM
rather than forced into plant/artificial/ground.
"""

import logging
from pathlib import Path
from typing import Dict, Optional

import torch

from ..base.classes import OTHER
from ..model.network import TravNet
from .checkpoint import load_checkpoint, save_checkpoint
from .common import FitConfig, SegmentationArrays, fit_segmentation
from .distributed import DistContext, barrier
from .losses import enet_class_weights, segmentation_loss

log = logging.getLogger(__name__)

NUM_SOURCE_CLASSES = OTHER + 1  # plant, artificial, ground, other
MODEL_FILE = "model.pt"


def train_source_model(train: SegmentationArrays, val: Optional[SegmentationArrays], cfg: FitConfig, out_dir: Path,
                       ctx: DistContext, scale: float, resume: bool = False, domain: str = "source") -> Dict:
    """Train one source model; writes ``<out_dir>/model.pt`` (and checkpoints). Returns a summary."""
    torch.manual_seed(cfg.seed)
    net = TravNet(num_classes=NUM_SOURCE_CLASSES, scale=scale)
    weights = torch.from_numpy(enet_class_weights(train.labels, NUM_SOURCE_CLASSES, max_weight=cfg.class_weight_max)).to(ctx.device)

    def loss_fn(out, y):
        return segmentation_loss(out.main_logits, out.aux_logits, y, weights)

    summary = fit_segmentation(net, train, val, loss_fn, cfg, Path(out_dir) / "checkpoints", ctx, resume, desc=f"source {domain}")
    if ctx.is_main:
        save_checkpoint(Path(out_dir) / MODEL_FILE, {"model": net.state_dict(), "net_config": net.config(), "domain": domain})
    barrier(ctx)  # model.pt exists for every rank once this returns
    summary["class_weights"] = weights.cpu().tolist()
    return summary


def load_model_file(path: Path, device: torch.device) -> TravNet:
    """A :class:`TravNet` from a ``model.pt`` written by the training steps (eval mode)."""
    state = load_checkpoint(path, map_location=device)
    net = TravNet(**state["net_config"])
    net.load_state_dict(state["model"])
    return net.to(device).eval()
