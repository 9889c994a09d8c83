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

from ..base.classes import IGNORE_INDEX, OTHER
from ..base.io_utils import PathLike, atomic_path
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


class VoteStatistics:
    """Agreement of the source models' votes and the classes of the pseudo-labels, accumulated
    image by image (no ground truth involved)."""

    def __init__(self, num_models: int, num_classes: int = OTHER + 1) -> None:
        self.num_models = int(num_models)
        self.num_classes = int(num_classes)
        self.pixels = 0
        self.labelled = 0
        self.all_agree = 0
        self.class_counts = np.zeros(self.num_classes, dtype=np.int64)
        self.label_agree = np.zeros(self.num_models, dtype=np.int64)
        self.pair_agree = np.zeros((self.num_models, self.num_models), dtype=np.int64)
        self.model_counts = np.zeros((self.num_models, self.num_classes), dtype=np.int64)

    def add(self, predictions: np.ndarray, labels: np.ndarray) -> None:
        """predictions: (M, H, W) per-model class maps; labels: (H, W) their :func:`vote`."""
        p = np.asarray(predictions).reshape(self.num_models, -1)
        labels = np.asarray(labels).ravel()
        if labels.size != p.shape[1]:
            raise ValueError(f"labels have {labels.size} pixels, the predictions {p.shape[1]}")
        k = self.num_classes
        valid = labels != IGNORE_INDEX
        self.pixels += labels.size
        self.labelled += int(valid.sum())
        self.class_counts += np.bincount(labels[valid], minlength=k)[:k]
        self.label_agree += (p[:, valid] == labels[valid][None]).sum(axis=1)
        self.all_agree += int((p == p[:1]).all(axis=0).sum())
        for a in range(self.num_models):
            self.pair_agree[a, a + 1:] += (p[a + 1:] == p[a][None]).sum(axis=1)
            self.model_counts[a] += np.bincount(p[a][p[a] < k], minlength=k)[:k]

    def summary(self) -> Dict:
        """Fractions (plain lists and floats):

        * ``labelled_fraction``: share of the pixels that got a label (enough votes);
        * ``class_fractions_of_labelled``: (K,) share of each label class among the labelled pixels;
        * ``model_agreement_with_labels``: (M,) share of the labelled pixels where model m voted the label;
        * ``source_agreement_all``: share of the pixels where all M models voted the same class;
        * ``source_agreement_pairwise``: (M, M) share of the pixels where models i and j voted the
          same class (1 on the diagonal);
        * ``model_class_fractions``: (M, K) share of the pixels that model m put in each class.
        """
        total = max(self.pixels, 1)
        pairwise = (self.pair_agree + self.pair_agree.T) / total
        np.fill_diagonal(pairwise, 1.0)
        return {
            "labelled_fraction": self.labelled / total,
            "class_fractions_of_labelled": (self.class_counts / max(self.labelled, 1)).tolist(),
            "model_agreement_with_labels": (self.label_agree / max(self.labelled, 1)).tolist(),
            "source_agreement_all": self.all_agree / total,
            "source_agreement_pairwise": pairwise.tolist(),
            "model_class_fractions": (self.model_counts / total).tolist(),
        }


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

    Returns statistics (``images``, ``mode`` and :meth:`VoteStatistics.summary`), none of them from
    ground truth.
    """
    if not models:
        raise ValueError("pseudo-labels need at least one source model")
    out_dir = Path(out_dir)
    preds = np.stack([predict_classes(m.to(device), images, device, batch_size, desc=f"source model {k}") for k, m in enumerate(models)])
    acc = VoteStatistics(len(models))
    for j, name in enumerate(names):
        labels = vote(preds[:, j], mode)
        write_label_png(out_dir / f"{name}.png", labels)
        acc.add(preds[:, j], labels)
    stats = {"images": len(names), "mode": mode, **acc.summary()}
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
