"""Baseline "Semantic segmentation" of Matsuzaki et al. (2022): traversability as a fourth class.

The same network as the SSM is trained to segment *traversable plant*, *other plant*,
*artificial object* and *ground*. Its labels are the TEM training images' pseudo-labels with
the traversability masks merged in: a pseudo-labelled plant pixel whose mask value is 1 becomes
"traversable plant". As in the paper, the network is initialized by pre-training on Greenhouse A
(we start from the trained SSM, which is exactly that: trained on Greenhouse A's pseudo-labels;
the new class's classifier rows start as copies of the plant rows) and trained with a constant
learning rate. A pixel is traversable where the argmax is "traversable plant".

Class indices: 0 plant (i.e. other plant), 1 artificial, 2 ground (as in trav_nav.base.classes), and
:data:`TRAVERSABLE_PLANT` = 3.
"""

import hashlib
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Dict, Optional, Tuple

import numpy as np
import torch

from ...base.classes import CLASS_COLOURS, IGNORE_INDEX, PLANT, SSM_CLASSES, TRAVERSABLE_PLANT_COLOUR
from ...base.io_utils import PathLike
from ...model.network import NetOutput, TravNet

if TYPE_CHECKING:
    from ...training.common import FitConfig

log = logging.getLogger(__name__)

TRAVERSABLE_PLANT = 3
SEGMENTATION_CLASSES: Tuple[str, ...] = SSM_CLASSES + ("traversable_plant",)
SEGMENTATION_COLOURS = [list(CLASS_COLOURS[n]) for n in SSM_CLASSES] + [list(TRAVERSABLE_PLANT_COLOUR)]
#: classifier parameters whose first dimension is the class
_CLASSIFIER_KEYS = ("decoder.head.classify.weight", "decoder.head.classify.bias",
                    "decoder.aux_head.classify.weight", "decoder.aux_head.classify.bias")


def file_sha256(path: PathLike) -> str:
    """SHA-256 (hex) of a file: ties a baseline bundle to the TEM bundle it was initialized from."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def merge_masks(pseudo_labels: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """4-class labels: pseudo-labelled plant pixels with mask == 1 become :data:`TRAVERSABLE_PLANT`.

    Args:
        pseudo_labels: (..., H, W) uint8 pseudo-labels (PLANT, ARTIFICIAL, GROUND, IGNORE_INDEX;
            OTHER counts as ignored).
        masks: (..., H, W) traversability masks (bool or 0/1), same shape.

    Returns:
        (..., H, W) uint8 labels in {0, 1, 2, 3, IGNORE_INDEX}.
    """
    pseudo_labels = np.asarray(pseudo_labels)
    masks = np.asarray(masks)
    if pseudo_labels.shape != masks.shape:
        raise ValueError(f"pseudo-labels {pseudo_labels.shape} and masks {masks.shape} differ in shape")
    out = np.where(pseudo_labels < len(SSM_CLASSES), pseudo_labels, IGNORE_INDEX).astype(np.uint8)
    out[(pseudo_labels == PLANT) & (masks.astype(bool))] = TRAVERSABLE_PLANT
    return out


def init_from_ssm(ssm: TravNet) -> TravNet:
    """A 4-class :class:`TravNet` with the SSM's weights; the new class's classifier rows copy the plant rows.

    At initialization "traversable plant" and "plant" have equal logits (the network is the
    pre-trained SSM, undecided between the two); training separates them.
    """
    if ssm.num_classes != len(SSM_CLASSES):
        raise ValueError(f"expected a {len(SSM_CLASSES)}-class SSM, got {ssm.num_classes} classes")
    net = TravNet(num_classes=len(SEGMENTATION_CLASSES), scale=ssm.scale, tem_kernel=ssm.tem_kernel)
    state = {k: v.clone() for k, v in ssm.state_dict().items()}
    for key in _CLASSIFIER_KEYS:
        old = state[key]
        state[key] = torch.cat([old, old[PLANT:PLANT + 1]], dim=0)
    net.load_state_dict(state)
    return net


def segmentation_loss_fn(labels: np.ndarray):
    """The SSM's training loss (uncertainty-weighted CE with ENet class weights) for the 4 classes."""
    from ...training.losses import enet_class_weights, uncertainty_weighted_loss

    weights = torch.from_numpy(enet_class_weights(labels, len(SEGMENTATION_CLASSES)))

    def loss_fn(out: NetOutput, target: torch.Tensor):
        return uncertainty_weighted_loss(out.main_logits, out.aux_logits, target, weights.to(out.main_logits.device))

    return loss_fn


def train_segmentation_baseline(
    ssm_bundle: PathLike,
    images: np.ndarray,
    pseudo_labels: np.ndarray,
    masks: np.ndarray,
    out_path: PathLike,
    fit_config: "FitConfig",
    work_dir: Optional[PathLike] = None,
    device: str = "cpu",
    resume: bool = True,
    val_fraction: float = 0.1,
    provenance: Optional[Dict] = None,
) -> Path:
    """Train the baseline and write it as a model bundle (4 classes; its TEM head is unused).

    Args:
        ssm_bundle: the TEM bundle whose SSM initializes the network (pre-trained on Greenhouse A).
        images: (N, H, W, 3) uint8 RGB of the TEM training images (Greenhouse B), at 480x256.
        pseudo_labels: (N, H, W) uint8 their pseudo-labels; masks: (N, H, W) their traversability masks.
        out_path: the bundle to write.
        fit_config: the schedule, constant learning rate (:func:`.segmentation_data.baseline_fit_config`).
        work_dir: checkpoints (resumable); default ``<out_path>.work``.
    """
    from ...model.bundle import BundleMeta, load_network, save_bundle
    from ...training.common import SegmentationArrays, fit_segmentation, seed_everything
    from ...training.distributed import init_distributed

    cfg = fit_config
    seed_everything(cfg.seed)
    ssm, ssm_meta = load_network(ssm_bundle)
    net = init_from_ssm(ssm)
    labels = merge_masks(pseudo_labels, masks)
    n = len(images)
    order = np.random.default_rng(cfg.seed).permutation(n)
    n_val = int(round(val_fraction * n)) if n >= 10 else 0
    data = SegmentationArrays(np.asarray(images), labels)
    train, val = data.subset(np.sort(order[n_val:])), (data.subset(np.sort(order[:n_val])) if n_val else None)
    counts = np.bincount(labels[labels != IGNORE_INDEX].ravel(), minlength=len(SEGMENTATION_CLASSES))
    log.info("segmentation baseline: %d train / %d held-out images; label pixels per class %s", len(train), n_val,
             dict(zip(SEGMENTATION_CLASSES, counts.tolist())))
    ctx = init_distributed(device)
    work = Path(work_dir) if work_dir is not None else Path(str(out_path) + ".work")
    summary = fit_segmentation(net, train, val, segmentation_loss_fn(train.labels), cfg, work, ctx, resume=resume,
                               desc="segmentation baseline")
    prov = dict(provenance or {})
    prov.update(baseline="semantic segmentation with a traversable-plant class (Matsuzaki et al. 2022, Sec. Baselines)",
                init=str(ssm_bundle), init_sha256=file_sha256(ssm_bundle), fit=dict(vars(cfg)), label_pixels=counts.tolist(),
                best_epoch=summary["best_epoch"], epochs_run=summary["epochs_run"], note="TEM head unused (untrained)")
    meta = BundleMeta(classes=list(SEGMENTATION_CLASSES), colours=SEGMENTATION_COLOURS, input_size=ssm_meta.input_size,
                      mean=ssm_meta.mean, std=ssm_meta.std, c=1.0, provenance=prov)
    save_bundle(out_path, net.cpu().eval(), meta)
    return Path(out_path)
