"""Likelihood tables of the semantic voxel map (paper Sec. III-C).

* :func:`class_likelihood`: P(z_o | l), the confusion matrix of SSM predictions z_o against
  pseudo-labels l on held-out target images (rows l, columns z, each row sums to 1).
* :func:`traversability_likelihood`: P(z_tau | tau), histograms over the :data:`~trav_nav.base.constants.TRAV_BINS` bins of the
  normalised traversability ``clamp(sigmoid / c, 0, 1)`` over mask == 1 (tau = 1) and mask == 0
  (tau = 0) pixels, each row normalised; with ``tem.unlabeled: plant`` only over the pixels the
  SSM calls plant, the ones the TEM was trained on (``valid``).

The tau = 0 row may mix in the histogram of known negatives (:func:`mix_negative_likelihood`,
``calibration.negative_share``): the unmasked pixels are unlabelled, and most plant pixels beside
the path are traversable leaves, so their histogram is a poor picture of what is not traversable;
the known negatives of the masks step (plant standing on the floor) are a better one.

Both add a small Laplace prior (``prior`` counts per cell) so that no likelihood is zero: a zero
would make a voxel's posterior unrecoverable after one unlucky observation. Both accumulate
over many images without keeping them (:class:`ClassLikelihoodAccumulator`,
:class:`TraversabilityLikelihoodAccumulator`).
"""

from typing import Optional

import numpy as np

from ..base.constants import TRAV_BINS, traversability_bins


class ClassLikelihoodAccumulator:
    """Counts (label, predicted) pixel pairs. Labels >= num_labels (other, ignore) are skipped."""

    def __init__(self, num_labels: int = 3, num_predicted: Optional[int] = None) -> None:
        self.num_labels = int(num_labels)
        self.num_predicted = int(num_predicted if num_predicted is not None else num_labels)
        self.counts = np.zeros((self.num_labels, self.num_predicted), dtype=np.int64)

    def add(self, labels: np.ndarray, predicted: np.ndarray) -> None:
        """labels, predicted: integer arrays of the same shape (e.g. (H, W))."""
        labels = np.asarray(labels).ravel().astype(np.int64)
        predicted = np.asarray(predicted).ravel().astype(np.int64)
        if labels.shape != predicted.shape:
            raise ValueError(f"labels and predictions differ in size: {labels.size} vs {predicted.size}")
        keep = (labels < self.num_labels) & (labels >= 0) & (predicted >= 0) & (predicted < self.num_predicted)
        flat = labels[keep] * self.num_predicted + predicted[keep]
        self.counts += np.bincount(flat, minlength=self.counts.size).reshape(self.counts.shape)

    def likelihood(self, prior: float = 1.0) -> np.ndarray:
        """(num_labels, num_predicted) float64 P(z | l); rows sum to 1."""
        table = self.counts.astype(np.float64) + float(prior)
        return table / table.sum(axis=1, keepdims=True)


class TraversabilityLikelihoodAccumulator:
    """Histograms of normalised traversability over mask == 0 (row 0) and mask == 1 (row 1)."""

    def __init__(self, num_bins: int = TRAV_BINS) -> None:
        self.num_bins = int(num_bins)
        self.counts = np.zeros((2, self.num_bins), dtype=np.int64)

    def add(self, trav: np.ndarray, mask: np.ndarray, valid: Optional[np.ndarray] = None) -> None:
        """trav: normalised traversability in [0, 1]; mask: 0/1 (or bool); valid: optional bool, pixels to count."""
        trav = np.asarray(trav)
        mask = np.asarray(mask).astype(bool)
        if trav.shape != mask.shape:
            raise ValueError(f"traversability {trav.shape} and mask {mask.shape} differ in shape")
        bins = traversability_bins(trav, self.num_bins).ravel()
        m = mask.ravel()
        keep = np.ones_like(m) if valid is None else np.asarray(valid, dtype=bool).ravel()
        flat = m[keep].astype(np.int64) * self.num_bins + bins[keep]
        self.counts += np.bincount(flat, minlength=self.counts.size).reshape(self.counts.shape)

    def likelihood(self, prior: float = 1.0) -> np.ndarray:
        """(2, num_bins) float64 P(bin | tau), row tau = 0 and row tau = 1; rows sum to 1."""
        table = self.counts.astype(np.float64) + float(prior)
        return table / table.sum(axis=1, keepdims=True)


def mix_negative_likelihood(likelihood: np.ndarray, negative_likelihood: np.ndarray, share: float) -> np.ndarray:
    """P(z_tau | tau) of ``likelihood`` (2, bins) with its tau = 0 row replaced by
    ``share * negative_likelihood[0] + (1 - share) * likelihood[0]``; row tau = 1 is kept.

    Both tables are normalised per row (:meth:`TraversabilityLikelihoodAccumulator.likelihood`);
    so is the result. ``share`` in [0, 1]: 0 returns ``likelihood``, 1 the known negatives' row.
    """
    likelihood = np.asarray(likelihood, dtype=np.float64)
    negative_likelihood = np.asarray(negative_likelihood, dtype=np.float64)
    if likelihood.shape != negative_likelihood.shape or likelihood.ndim != 2 or likelihood.shape[0] != 2:
        raise ValueError(f"need two (2, bins) tables of one shape, got {likelihood.shape} and {negative_likelihood.shape}")
    if not 0.0 <= share <= 1.0:
        raise ValueError(f"share must be in [0, 1], got {share}")
    out = likelihood.copy()
    out[0] = share * negative_likelihood[0] + (1.0 - share) * likelihood[0]
    return out


def class_likelihood(labels: np.ndarray, predicted: np.ndarray, num_labels: int = 3, prior: float = 1.0) -> np.ndarray:
    """P(z_o | l) from label and prediction arrays of the same shape; see :class:`ClassLikelihoodAccumulator`."""
    acc = ClassLikelihoodAccumulator(num_labels)
    acc.add(labels, predicted)
    return acc.likelihood(prior)


def traversability_likelihood(trav: np.ndarray, mask: np.ndarray, num_bins: int = TRAV_BINS, prior: float = 1.0) -> np.ndarray:
    """P(z_tau | tau) (2, num_bins) from traversability and mask arrays; see :class:`TraversabilityLikelihoodAccumulator`."""
    acc = TraversabilityLikelihoodAccumulator(num_bins)
    acc.add(trav, mask)
    return acc.likelihood(prior)


__all__ = [
    "ClassLikelihoodAccumulator",
    "TraversabilityLikelihoodAccumulator",
    "class_likelihood",
    "mix_negative_likelihood",
    "traversability_likelihood",
]
