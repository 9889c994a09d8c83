"""Metrics of binary traversability estimation (the paper's "Performance of TEM" table).

All metrics are of the *traversable* class, computed from confusion counts pooled over every
evaluated pixel of every test image (not averaged per image):

    IoU = TP / (TP + FP + FN)      accuracy = (TP + TN) / N
    precision = TP / (TP + FP)     recall = TP / (TP + FN)

An undefined ratio (0 / 0) is ``nan``.

:class:`ThresholdSweep` evaluates all thresholds of a grid in one pass over the pixels: each
pixel's score is binned by the largest grid threshold it reaches (``np.searchsorted``), positives
and negatives are histogrammed with ``np.bincount``, and reversed cumulative sums give TP and FP
at every threshold. A pixel is predicted traversable at threshold ``t`` iff ``score >= t``.
"""

from dataclasses import dataclass
from typing import Dict, Optional

import numpy as np


def _checked_pixels(values: np.ndarray, gt, valid, name: str):
    """``values`` and bool ``gt`` of the same shape, restricted to ``valid`` if given; ValueError otherwise."""
    gt = np.asarray(gt, dtype=bool)
    if values.shape != gt.shape:
        raise ValueError(f"{name} shape {values.shape} != ground-truth shape {gt.shape}")
    if valid is None:
        return values, gt
    valid = np.asarray(valid, dtype=bool)
    if valid.shape != gt.shape:
        raise ValueError(f"valid-mask shape {valid.shape} != ground-truth shape {gt.shape}")
    return values[valid], gt[valid]


def _ratio(num, den):
    """num / den elementwise as float64, nan where den == 0."""
    num = np.asarray(num, dtype=np.float64)
    den = np.asarray(den, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)
    return out if out.ndim else float(out)


@dataclass
class BinaryCounts:
    """Confusion counts of the traversable class (pixels)."""

    tp: int = 0
    fp: int = 0
    fn: int = 0
    tn: int = 0

    @classmethod
    def from_masks(cls, pred: np.ndarray, gt: np.ndarray, valid: Optional[np.ndarray] = None) -> "BinaryCounts":
        """Count pixels of a predicted vs. true traversability mask.

        Args:
            pred: (...) bool, predicted traversable.
            gt: (...) bool, truly traversable; same shape as ``pred``.
            valid: optional (...) bool; pixels where it is False are not counted.
        """
        pred, gt = _checked_pixels(np.asarray(pred, dtype=bool), gt, valid, "prediction")
        # code = 2 * gt + pred: 0 TN, 1 FP, 2 FN, 3 TP
        counts = np.bincount((gt.astype(np.int64) * 2 + pred).ravel(), minlength=4)
        return cls(tp=int(counts[3]), fp=int(counts[1]), fn=int(counts[2]), tn=int(counts[0]))

    def __add__(self, other: "BinaryCounts") -> "BinaryCounts":
        return BinaryCounts(self.tp + other.tp, self.fp + other.fp, self.fn + other.fn, self.tn + other.tn)

    @property
    def total(self) -> int:
        return self.tp + self.fp + self.fn + self.tn

    @property
    def iou(self) -> float:
        return _ratio(self.tp, self.tp + self.fp + self.fn)

    @property
    def accuracy(self) -> float:
        return _ratio(self.tp + self.tn, self.total)

    @property
    def precision(self) -> float:
        return _ratio(self.tp, self.tp + self.fp)

    @property
    def recall(self) -> float:
        return _ratio(self.tp, self.tp + self.fn)

    def metrics(self) -> Dict[str, float]:
        """{"iou", "accuracy", "precision", "recall"} as fractions in [0, 1] (nan if undefined)."""
        return dict(iou=self.iou, accuracy=self.accuracy, precision=self.precision, recall=self.recall)


#: Default threshold grid: 0.00, 0.01, ..., 1.00.
DEFAULT_THRESHOLDS = np.round(np.linspace(0.0, 1.0, 101), 10)


@dataclass
class SweepResult:
    """Confusion counts at every threshold of a grid; arrays of shape (T,)."""

    thresholds: np.ndarray  #: (T,) float64, increasing
    tp: np.ndarray  #: (T,) int64
    fp: np.ndarray
    fn: np.ndarray
    tn: np.ndarray

    @property
    def iou(self) -> np.ndarray:
        return _ratio(self.tp, self.tp + self.fp + self.fn)

    @property
    def accuracy(self) -> np.ndarray:
        return _ratio(self.tp + self.tn, self.tp + self.fp + self.fn + self.tn)

    @property
    def precision(self) -> np.ndarray:
        return _ratio(self.tp, self.tp + self.fp)

    @property
    def recall(self) -> np.ndarray:
        return _ratio(self.tp, self.tp + self.fn)

    def counts_at(self, threshold: float) -> BinaryCounts:
        """Counts at a grid threshold (the grid point nearest ``threshold``; it must be on the grid)."""
        k = int(np.argmin(np.abs(self.thresholds - threshold)))
        if not np.isclose(self.thresholds[k], threshold, atol=1e-9):
            raise ValueError(f"threshold {threshold} is not on the sweep grid")
        return BinaryCounts(int(self.tp[k]), int(self.fp[k]), int(self.fn[k]), int(self.tn[k]))

    def best_iou_index(self) -> int:
        """Index of the threshold with the highest IoU (the lowest such threshold on ties)."""
        iou = self.iou
        if np.all(np.isnan(iou)):
            raise ValueError("IoU is undefined at every threshold (no traversable pixel predicted or true)")
        return int(np.nanargmax(iou))

    @property
    def best_iou_threshold(self) -> float:
        return float(self.thresholds[self.best_iou_index()])

    def to_dict(self) -> Dict[str, list]:
        return dict(thresholds=self.thresholds.tolist(), tp=self.tp.tolist(), fp=self.fp.tolist(),
                    fn=self.fn.tolist(), tn=self.tn.tolist())


class ThresholdSweep:
    """Accumulate per-threshold confusion counts over many images in one pass each.

    Usage::

        sweep = ThresholdSweep()
        for score, gt in images:
            sweep.add(score, gt)
        result = sweep.result()
        result.best_iou_threshold, result.precision, result.recall

    Args:
        thresholds: (T,) increasing thresholds; a pixel is positive at ``t`` iff ``score >= t``.
    """

    def __init__(self, thresholds: np.ndarray = DEFAULT_THRESHOLDS) -> None:
        self.thresholds = np.asarray(thresholds, dtype=np.float64)
        if self.thresholds.ndim != 1 or self.thresholds.size == 0 or np.any(np.diff(self.thresholds) <= 0):
            raise ValueError("thresholds must be a non-empty, strictly increasing 1-D array")
        # bin 0: below every threshold; bin k (1..T): reaches thresholds[k-1] but not thresholds[k]
        self._pos = np.zeros(self.thresholds.size + 1, dtype=np.int64)
        self._neg = np.zeros(self.thresholds.size + 1, dtype=np.int64)

    def add(self, score: np.ndarray, gt: np.ndarray, valid: Optional[np.ndarray] = None) -> None:
        """Add one image (or any batch of pixels).

        Args:
            score: (...) float traversability score; NaN or -inf counts as never traversable.
            gt: (...) bool true traversability, same shape.
            valid: optional (...) bool; pixels where it is False are skipped.
        """
        score, gt = _checked_pixels(np.asarray(score, dtype=np.float64), gt, valid, "score")
        score = np.where(np.isnan(score), -np.inf, score).ravel()
        bins = np.searchsorted(self.thresholds, score, side="right")  # number of thresholds <= score
        gt = gt.ravel()
        n = self.thresholds.size + 1
        self._pos += np.bincount(bins[gt], minlength=n)
        self._neg += np.bincount(bins[~gt], minlength=n)

    def merge(self, other: "ThresholdSweep") -> None:
        if not np.array_equal(self.thresholds, other.thresholds):
            raise ValueError("cannot merge sweeps over different threshold grids")
        self._pos += other._pos
        self._neg += other._neg

    def result(self) -> SweepResult:
        # positives at threshold k (0-based) = pixels in bins k+1 .. T
        tp = np.cumsum(self._pos[::-1])[::-1][1:]
        fp = np.cumsum(self._neg[::-1])[::-1][1:]
        n_pos, n_neg = int(self._pos.sum()), int(self._neg.sum())
        return SweepResult(self.thresholds.copy(), tp, fp, n_pos - tp, n_neg - fp)
