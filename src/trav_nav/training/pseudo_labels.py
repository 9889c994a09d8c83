"""Pseudo-labels of the unlabeled target images by agreement of the source models.

Each source model's fused output ``main + 0.5 * aux`` is arg-maxed into trav_nav classes
(plant, artificial, ground, other; the source models are trained on their dataset's labels
mapped to these classes, see :mod:`trav_nav.training.sources`). A pixel takes the class that has
at least the required number of votes: ``"majority"`` = more than half of the models,
``"unanimous"`` = all of them (the paper's rule). Otherwise it is ``IGNORE_INDEX``.
Pseudo-labels are uint8 PNGs ``<out>/<image name>.png``; "other" (sky, people) is kept as
``OTHER`` in the files and ignored by the SSM's loss.
"""

import logging
from pathlib import Path
from typing import Dict, List, Sequence

import cv2
import numpy as np
import torch

from ..classes import IGNORE_INDEX, OTHER
from ..io_utils import PathLike, atomic_path
from ..model.network import TravNet
from .common import predict_batches

log = logging.getLogger(__name__)

VOTE_MODES = ("majority", "unanimous")


def required_votes(num_models: int, mode: str) -> int:
    """Votes a class needs: ``floor(M / 2) + 1`` (majority) or ``M`` (unanimous)."""
    if mode == "majority":
        return num_models // 2 + 1
    if mode == "unanimous":
        return num_models
    raise ValueError(f"vote mode must be one of {VOTE_MODES}, got {mode!r}")


def vote(predictions: np.ndarray, mode: str = "majority", num_classes: int = OTHER + 1) -> np.ndarray:
    """Combine (M, H, W) per-model class maps into (H, W) uint8 pseudo-labels.

    Values outside 0..num_classes-1 in ``predictions`` count as no vote.
    """
    predictions = np.asarray(predictions)
    if predictions.ndim < 2:
        raise ValueError(f"predictions must be (M, ...) with one map per model, got {predictions.shape}")
    need = required_votes(predictions.shape[0], mode)
    counts = np.stack([(predictions == c).sum(axis=0) for c in range(num_classes)])  # (K, H, W)
    best = counts.argmax(axis=0)
    ok = counts.max(axis=0) >= need
    return np.where(ok, best, IGNORE_INDEX).astype(np.uint8)


@torch.no_grad()
def predict_classes(net: TravNet, images: np.ndarray, device: torch.device, batch_size: int = 4, desc: str = "predict") -> np.ndarray:
    """(N, H, W) uint8 argmax of the fused logits of ``net`` on (N, H, W, 3) uint8 images."""
    out = np.empty(images.shape[:3], dtype=np.uint8)
    for index, o in predict_batches(net, images, device, batch_size, desc):
        out[index] = o.fused.argmax(dim=1).to(torch.uint8).cpu().numpy()
    return out


def write_label_png(path: Path, labels: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), labels.astype(np.uint8)):
            raise OSError(f"could not write {path}")


def read_label_png(path: PathLike) -> np.ndarray:
    labels = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if labels is None or labels.ndim != 2:
        raise FileNotFoundError(f"missing or unreadable label image {path}")
    return labels


def generate_pseudo_labels(models: Sequence[TravNet], images: np.ndarray, names: Sequence[str], out_dir: PathLike,
                           device: torch.device, mode: str = "majority", batch_size: int = 4) -> Dict:
    """Label ``images`` (N, H, W, 3) uint8 by voting of ``models``; writes ``<out_dir>/<name>.png``.

    Returns statistics: fraction of labelled pixels, class fractions, per-model agreement with
    the result.
    """
    if not models:
        raise ValueError("pseudo-labels need at least one source model")
    out_dir = Path(out_dir)
    preds = np.stack([predict_classes(m.to(device), images, device, batch_size, desc=f"source model {k}") for k, m in enumerate(models)])
    labelled = 0
    class_counts = np.zeros(OTHER + 1, dtype=np.int64)
    agree = np.zeros(len(models), dtype=np.int64)
    for j, name in enumerate(names):
        labels = vote(preds[:, j], mode)
        write_label_png(out_dir / f"{name}.png", labels)
        valid = labels != IGNORE_INDEX
        labelled += int(valid.sum())
        class_counts += np.bincount(labels[valid], minlength=OTHER + 1)[: OTHER + 1]
        agree += (preds[:, j][:, valid] == labels[valid][None]).sum(axis=1)
    total = images.shape[0] * images.shape[1] * images.shape[2]
    stats = {
        "images": len(names),
        "mode": mode,
        "labelled_fraction": labelled / max(total, 1),
        "class_fractions_of_labelled": (class_counts / max(labelled, 1)).tolist(),
        "model_agreement_with_labels": (agree / max(labelled, 1)).tolist(),
    }
    log.info("pseudo-labels: %.1f %% of pixels labelled (%s)", 100 * stats["labelled_fraction"], mode)
    return stats


def load_pseudo_labels(label_dir: PathLike, names: Sequence[str], width: int, height: int) -> np.ndarray:
    """(N, H, W) uint8 pseudo-labels of ``names`` (resized with nearest neighbour if needed)."""
    out: List[np.ndarray] = []
    for name in names:
        lab = read_label_png(Path(label_dir) / f"{name}.png")
        if lab.shape != (height, width):
            lab = cv2.resize(lab, (width, height), interpolation=cv2.INTER_NEAREST)
        out.append(lab)
    return np.stack(out) if out else np.zeros((0, height, width), dtype=np.uint8)
