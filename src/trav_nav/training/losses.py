"""Losses of the manual-annotation-free training.

* :func:`uncertainty_weighted_loss`: the pseudo-label loss of Zheng & Yang 2021 ("Rectifying
  pseudo label learning via uncertainty estimation for domain adaptive semantic segmentation"),
  as the authors of the paper used it to train the SSM: the KL divergence between the main and
  the auxiliary heads estimates a per-pixel variance that down-weights the cross entropy.
* :func:`segmentation_loss`: plain deep-supervised cross entropy for the source models.
* :func:`enet_class_weights`: class weights from label frequencies, ``1 / ln(1.02 + p_c)``.
"""

from typing import Dict, Optional, Tuple

import numpy as np
import torch
import torch.nn.functional as F

from ..base.classes import IGNORE_INDEX
from ..base.constants import AUX_WEIGHT


def uncertainty_weighted_loss(
    main_logits: torch.Tensor,
    aux_logits: torch.Tensor,
    target: torch.Tensor,
    class_weights: Optional[torch.Tensor] = None,
    ignore_index: int = IGNORE_INDEX,
) -> Tuple[torch.Tensor, Dict[str, float]]:
    """Uncertainty-weighted pseudo-label loss.

    Per pixel: ``kld = sum_c p_main * (log p_main - log p_aux)`` (not detached),
    ``ce = w[y] * CE(main + 0.5 * aux, y)``. Loss = mean(ce * exp(-kld)) + mean(kld), both means
    over the pixels whose label is not ``ignore_index``.

    Args:
        main_logits, aux_logits: (B, C, H, W) float logits.
        target: (B, H, W) int64 labels in 0..C-1 or ``ignore_index``.
        class_weights: optional (C,) float weights w.
    Returns:
        the scalar loss and floats {"ce", "kld", "weight"} (means over valid pixels) for logging.
    """
    if main_logits.shape != aux_logits.shape:
        raise ValueError(f"main and aux logits differ in shape: {tuple(main_logits.shape)} vs {tuple(aux_logits.shape)}")
    if target.shape != main_logits.shape[:1] + main_logits.shape[2:]:
        raise ValueError(f"target must be (B, H, W) = {tuple(main_logits.shape[:1] + main_logits.shape[2:])}, got {tuple(target.shape)}")
    log_p_main = F.log_softmax(main_logits, dim=1)
    log_p_aux = F.log_softmax(aux_logits, dim=1)
    kld = (log_p_main.exp() * (log_p_main - log_p_aux)).sum(dim=1)
    fused = main_logits + AUX_WEIGHT * aux_logits
    ce = F.cross_entropy(fused, target, weight=class_weights, ignore_index=ignore_index, reduction="none")
    valid = target != ignore_index
    n = valid.sum()
    if int(n) == 0:
        zero = (main_logits.sum() + aux_logits.sum()) * 0.0
        return zero, {"ce": 0.0, "kld": 0.0, "weight": 0.0}
    weight = torch.exp(-kld)
    loss = (ce * weight)[valid].mean() + kld[valid].mean()
    with torch.no_grad():
        stats = {"ce": float(ce[valid].mean()), "kld": float(kld[valid].mean()), "weight": float(weight[valid].mean())}
    return loss, stats


def segmentation_loss(
    main_logits: torch.Tensor,
    aux_logits: torch.Tensor,
    target: torch.Tensor,
    class_weights: Optional[torch.Tensor] = None,
    ignore_index: int = IGNORE_INDEX,
) -> Tuple[torch.Tensor, Dict[str, float]]:
    """Supervised loss of a source model: CE(main) + 0.5 * CE(aux), means over valid pixels."""
    if int((target != ignore_index).sum()) == 0:
        zero = (main_logits.sum() + aux_logits.sum()) * 0.0
        return zero, {"ce": 0.0}
    ce_main = F.cross_entropy(main_logits, target, weight=class_weights, ignore_index=ignore_index)
    ce_aux = F.cross_entropy(aux_logits, target, weight=class_weights, ignore_index=ignore_index)
    loss = ce_main + AUX_WEIGHT * ce_aux
    return loss, {"ce": float(ce_main.detach())}


def enet_class_weights(labels: np.ndarray, num_classes: int, ignore_index: int = IGNORE_INDEX, c: float = 1.02,
                       max_weight: float = 0.0) -> np.ndarray:
    """(num_classes,) float32 weights ``w_k ∝ 1 / ln(c + p_k)`` from the label frequencies p_k.

    Scaled so that the frequency-weighted mean ``sum_k p_k w_k`` is 1 (the loss keeps the scale
    of an unweighted cross entropy). Labels outside 0..num_classes-1 (``ignore_index``, "other")
    are not counted. A class that never occurs gets the weight of frequency 0 (the largest).
    ``max_weight`` > 0 then clips every weight to at most that value (after the scaling; no
    re-scaling), so that a rare class of noisy pseudo-labels cannot get several times the weight
    of the others and be over-predicted.
    """
    labels = np.asarray(labels).ravel()
    counts = np.bincount(labels[labels < num_classes].astype(np.int64), minlength=num_classes)[:num_classes].astype(np.float64)
    p = counts / max(counts.sum(), 1.0)
    w = 1.0 / np.log(c + p)
    mean = float((p * w).sum())
    w = w / mean if mean > 0 else w
    if max_weight < 0:
        raise ValueError(f"max_weight must be >= 0 (0 = no cap), got {max_weight}")
    if max_weight > 0:
        w = np.minimum(w, max_weight)
    return w.astype(np.float32)
