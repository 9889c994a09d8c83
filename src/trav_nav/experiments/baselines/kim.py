"""Baseline after Kim et al. (ICRA 2006, IROS 2007): superpixel traversability from colour and texture.

Kim et al. classify image regions as traversable from hand-crafted colour and texture features
learned from a robot's traversal experience; their 2007 paper segments the image into
superpixels first. As in Matsuzaki et al. (2022), the baseline is trained with *ground-truth*
labels by 10-fold cross-validation over the test images, and the probability threshold of each
fold is the one that gives the best IoU on that fold's held-out images; the reported metrics are
the average over folds.

Our version:

* superpixels: SLIC (scikit-image), about ``n_segments`` per image;
* colour: per-superpixel mean and standard deviation of RGB and CIE Lab, the circular mean of
  hue, mean saturation and value, and normalized hue / saturation / value histograms;
* texture: histogram of uniform local binary patterns (P=8, R=1) of the grey image, and the mean,
  standard deviation and orientation histogram (magnitude-weighted) of Sobel gradients;
* classifier: a random forest (scikit-learn). Kim et al. used off-the-shelf discriminative
  classifiers on such features; a forest gives calibrated-enough class probabilities to threshold,
  needs no feature scaling, handles the mix of histogram and moment features, and trains on tens
  of thousands of superpixels in seconds on two cores. ``classifier="logistic"`` selects a
  (standardized) logistic regression, a linear alternative.

Every feature is computed for all superpixels at once with ``np.bincount``; nothing loops over
pixels or superpixels in Python.
"""

import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Tuple

import cv2
import numpy as np
from skimage.feature import local_binary_pattern
from skimage.segmentation import slic

from ..metrics import DEFAULT_THRESHOLDS, BinaryCounts, ThresholdSweep

HUE_BINS = 8
SAT_BINS = 4
VAL_BINS = 4
LBP_POINTS = 8
LBP_BINS = LBP_POINTS + 2  # "uniform" LBP codes 0..P+1
ORIENT_BINS = 6


@dataclass
class KimConfig:
    """Parameters of the Kim et al. baseline."""

    n_segments: int = 300  #: SLIC superpixels per image (about)
    compactness: float = 20.0  #: SLIC colour/space trade-off
    sigma: float = 1.0  #: SLIC Gaussian pre-smoothing [px]; without it sensor noise fragments superpixels
    classifier: str = "forest"  #: "forest" (random forest) or "logistic"
    n_estimators: int = 100  #: trees of the forest
    min_samples_leaf: int = 2
    folds: int = 10  #: cross-validation folds over the test images
    seed: int = 0
    n_jobs: int = 1  #: classifier threads (this machine's 2 cores are shared)


def superpixels(rgb: np.ndarray, config: KimConfig) -> np.ndarray:
    """SLIC superpixels of an (H, W, 3) uint8 RGB image -> (H, W) int64 labels 0..K-1 (consecutive)."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {rgb.shape} {rgb.dtype}")
    labels = slic(rgb, n_segments=config.n_segments, compactness=config.compactness, sigma=config.sigma, start_label=0, channel_axis=-1)
    _, labels = np.unique(labels, return_inverse=True)  # make ids consecutive
    return labels.reshape(rgb.shape[:2]).astype(np.int64)


def _means(labels: np.ndarray, counts: np.ndarray, channels: np.ndarray) -> np.ndarray:
    """(K, C) per-superpixel means of (N, C) pixel values for (N,) labels."""
    k = counts.size
    return np.stack([np.bincount(labels, weights=channels[:, j], minlength=k) for j in range(channels.shape[1])], axis=1) / counts[:, None]


def _histogram(labels: np.ndarray, counts: np.ndarray, bins: np.ndarray, num_bins: int, weights: Optional[np.ndarray] = None) -> np.ndarray:
    """(K, num_bins) per-superpixel normalized histogram of (N,) integer bins."""
    k = counts.size
    h = np.bincount(labels * num_bins + bins, weights=weights, minlength=k * num_bins).reshape(k, num_bins)
    total = h.sum(axis=1, keepdims=True)
    return h / np.where(total > 0, total, 1.0)


def superpixel_features(rgb: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Colour and texture features of every superpixel.

    Args:
        rgb: (H, W, 3) uint8 RGB.
        labels: (H, W) int superpixel ids 0..K-1 (every id present).

    Returns:
        (K, F) float64 features (see the module docstring; F = :func:`feature_size`).
    """
    if labels.shape != rgb.shape[:2]:
        raise ValueError(f"superpixel labels {labels.shape} do not match the image {rgb.shape[:2]}")
    lab_flat = labels.ravel().astype(np.int64)
    k = int(lab_flat.max()) + 1
    counts = np.bincount(lab_flat, minlength=k).astype(np.float64)
    if np.any(counts == 0):
        raise ValueError("superpixel ids must be consecutive (every id 0..K-1 present)")

    rgb_f = rgb.reshape(-1, 3).astype(np.float64) / 255.0
    lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB).reshape(-1, 3).astype(np.float64) / 255.0
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV_FULL).reshape(-1, 3).astype(np.float64)  # H, S, V in 0..255
    hue = hsv[:, 0] * (2.0 * np.pi / 256.0)
    colour = np.concatenate([rgb_f, lab], axis=1)
    mean = _means(lab_flat, counts, colour)
    sq = _means(lab_flat, counts, colour ** 2)
    std = np.sqrt(np.maximum(sq - mean ** 2, 0.0))
    hue_vec = _means(lab_flat, counts, np.stack([np.cos(hue), np.sin(hue)], axis=1))
    sv = _means(lab_flat, counts, hsv[:, 1:] / 255.0)
    h_hist = _histogram(lab_flat, counts, (hsv[:, 0].astype(np.int64) * HUE_BINS) // 256, HUE_BINS)
    s_hist = _histogram(lab_flat, counts, (hsv[:, 1].astype(np.int64) * SAT_BINS) // 256, SAT_BINS)
    v_hist = _histogram(lab_flat, counts, (hsv[:, 2].astype(np.int64) * VAL_BINS) // 256, VAL_BINS)

    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    lbp = local_binary_pattern(grey, LBP_POINTS, 1, method="uniform").astype(np.int64).ravel()
    lbp_hist = _histogram(lab_flat, counts, np.clip(lbp, 0, LBP_BINS - 1), LBP_BINS)
    g = grey.astype(np.float32) / 255.0
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3).ravel().astype(np.float64)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3).ravel().astype(np.float64)
    mag = np.hypot(gx, gy)
    mag_stats = _means(lab_flat, counts, np.stack([mag, mag ** 2], axis=1))
    mag_std = np.sqrt(np.maximum(mag_stats[:, 1] - mag_stats[:, 0] ** 2, 0.0))
    orient = np.mod(np.arctan2(gy, gx), np.pi)  # unsigned orientation in [0, pi)
    o_bins = np.minimum((orient * (ORIENT_BINS / np.pi)).astype(np.int64), ORIENT_BINS - 1)
    o_hist = _histogram(lab_flat, counts, o_bins, ORIENT_BINS, weights=mag)

    return np.concatenate(
        [mean, std, hue_vec, sv, h_hist, s_hist, v_hist, lbp_hist, mag_stats[:, :1], mag_std[:, None], o_hist], axis=1
    )


def feature_size() -> int:
    """F, the number of features per superpixel."""
    return 6 + 6 + 2 + 2 + HUE_BINS + SAT_BINS + VAL_BINS + LBP_BINS + 2 + ORIENT_BINS


@dataclass
class SuperpixelImage:
    """One image's superpixels, features and (for training) ground-truth labels."""

    labels: np.ndarray  #: (H, W) int64 superpixel ids
    features: np.ndarray  #: (K, F) float64
    traversable_fraction: Optional[np.ndarray] = None  #: (K,) fraction of truly traversable pixels


def prepare_image(rgb: np.ndarray, config: KimConfig, gt_traversable: Optional[np.ndarray] = None) -> SuperpixelImage:
    """Superpixels + features (+ per-superpixel GT traversable fraction if ``gt_traversable`` is given)."""
    labels = superpixels(rgb, config)
    feats = superpixel_features(rgb, labels)
    frac = None
    if gt_traversable is not None:
        if gt_traversable.shape != labels.shape:
            raise ValueError(f"ground truth {gt_traversable.shape} does not match the image {labels.shape}")
        flat = labels.ravel()
        counts = np.bincount(flat, minlength=feats.shape[0])
        frac = np.bincount(flat, weights=gt_traversable.ravel().astype(np.float64), minlength=feats.shape[0]) / counts
    return SuperpixelImage(labels, feats, frac)


@contextmanager
def _quiet_joblib():
    """Silence scikit-learn's per-task warning about joblib's Parallel (emitted thousands of times
    by forest fit/predict in some scikit-learn/joblib combinations; harmless here)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*sklearn.utils.parallel.delayed.*")
        yield


class KimClassifier:
    """Superpixel traversability classifier: fit on labelled images, predict per-pixel probabilities."""

    def __init__(self, config: Optional[KimConfig] = None) -> None:
        self.config = config or KimConfig()
        self._model = None

    def _make_model(self):
        c = self.config
        if c.classifier == "forest":
            from sklearn.ensemble import RandomForestClassifier

            return RandomForestClassifier(n_estimators=c.n_estimators, min_samples_leaf=c.min_samples_leaf,
                                          random_state=c.seed, n_jobs=c.n_jobs)
        if c.classifier == "logistic":
            from sklearn.linear_model import LogisticRegression
            from sklearn.pipeline import make_pipeline
            from sklearn.preprocessing import StandardScaler

            return make_pipeline(StandardScaler(), LogisticRegression(max_iter=2000))
        raise ValueError(f"unknown classifier {c.classifier!r} (expected 'forest' or 'logistic')")

    def fit(self, images: Sequence[SuperpixelImage]) -> "KimClassifier":
        """Train on superpixels labelled traversable where most of their pixels are (weighted by size)."""
        if any(im.traversable_fraction is None for im in images):
            raise ValueError("training images need ground-truth traversability")
        x = np.concatenate([im.features for im in images])
        frac = np.concatenate([im.traversable_fraction for im in images])
        size = np.concatenate([np.bincount(im.labels.ravel(), minlength=im.features.shape[0]) for im in images]).astype(np.float64)
        y = frac >= 0.5
        if y.all() or not y.any():
            raise ValueError("training superpixels are all of one class; need traversable and non-traversable regions")
        self._model = self._make_model()
        weight = size / size.mean()
        with _quiet_joblib():
            if self.config.classifier == "forest":
                self._model.fit(x, y, sample_weight=weight)
            else:
                self._model.fit(x, y, logisticregression__sample_weight=weight)
        return self

    def predict_superpixels(self, image: SuperpixelImage) -> np.ndarray:
        """(K,) float64 probability that each superpixel is traversable."""
        if self._model is None:
            raise RuntimeError("KimClassifier.fit() must be called before predicting")
        with _quiet_joblib():
            proba = self._model.predict_proba(image.features)
        return proba[:, list(self._model.classes_).index(True)]

    def predict(self, image: SuperpixelImage) -> np.ndarray:
        """(H, W) float32 per-pixel traversable probability (the superpixel's)."""
        return self.predict_superpixels(image)[image.labels].astype(np.float32)


@dataclass
class FoldResult:
    test_indices: List[int]
    threshold: float  #: best-IoU threshold on this fold's test images
    counts: BinaryCounts  #: confusion counts at that threshold


@dataclass
class KimCrossValidation:
    """Result of :func:`cross_validate`."""

    folds: List[FoldResult]
    probabilities: List[np.ndarray]  #: per image (H, W) float32, predicted by the fold that held it out
    thresholds: List[float]  #: per image, the threshold of the fold that held it out
    sweep: ThresholdSweep = field(repr=False, default=None)  #: pooled over all held-out predictions

    def mean_metrics(self) -> dict:
        """Metrics averaged over folds (the paper's protocol), as fractions; plus the mean threshold."""
        keys = ("iou", "accuracy", "precision", "recall")
        per_fold = [f.counts.metrics() for f in self.folds]
        out = {k: float(np.nanmean([m[k] for m in per_fold])) for k in keys}
        out["threshold"] = float(np.mean([f.threshold for f in self.folds]))
        return out


def cross_validate(
    images: Sequence[SuperpixelImage],
    gt: Sequence[np.ndarray],
    config: Optional[KimConfig] = None,
    thresholds: np.ndarray = DEFAULT_THRESHOLDS,
    progress: bool = True,
) -> KimCrossValidation:
    """K-fold cross-validation over images (each fold trains on the others' GT, tests on its own).

    Args:
        images: prepared images with ground truth (:func:`prepare_image`).
        gt: per image (H, W) bool true traversability (pixel-level, for the metrics).
        config: folds, classifier, seed.
        thresholds: grid searched for each fold's best-IoU threshold.
    """
    from sklearn.model_selection import KFold

    config = config or KimConfig()
    n = len(images)
    if n < 2:
        raise ValueError("cross-validation needs at least 2 images")
    folds = min(config.folds, n)
    splitter = KFold(n_splits=folds, shuffle=True, random_state=config.seed)
    probs: List[Optional[np.ndarray]] = [None] * n
    thr: List[float] = [0.0] * n
    results: List[FoldResult] = []
    pooled = ThresholdSweep(thresholds)
    splits: List[Tuple[np.ndarray, np.ndarray]] = list(splitter.split(np.arange(n)))
    if progress:
        from tqdm import tqdm

        splits = tqdm(splits, desc="Kim et al. folds", unit="fold")
    for train_idx, test_idx in splits:
        clf = KimClassifier(config).fit([images[i] for i in train_idx])
        sweep = ThresholdSweep(thresholds)
        for i in test_idx:
            probs[i] = clf.predict(images[i])
            sweep.add(probs[i], gt[i])
        pooled.merge(sweep)
        res = sweep.result()
        t = res.best_iou_threshold
        results.append(FoldResult([int(i) for i in test_idx], t, res.counts_at(t)))
        for i in test_idx:
            thr[i] = t
    return KimCrossValidation(results, probs, thr, pooled)
