"""The Kim et al. baseline: superpixel features on tiny images and cross-validation."""

import numpy as np
import pytest

from trav_nav.experiments.baselines.kim import (
    HUE_BINS,
    LBP_BINS,
    KimClassifier,
    KimConfig,
    cross_validate,
    feature_size,
    prepare_image,
    superpixel_features,
)


def _two_colour_image():
    """4x6 image: left 3 columns pure red (superpixel 0), right 3 columns pure blue (superpixel 1)."""
    rgb = np.zeros((4, 6, 3), dtype=np.uint8)
    rgb[:, :3] = (255, 0, 0)
    rgb[:, 3:] = (0, 0, 255)
    labels = np.zeros((4, 6), dtype=np.int64)
    labels[:, 3:] = 1
    return rgb, labels


def test_colour_features_of_flat_superpixels():
    rgb, labels = _two_colour_image()
    f = superpixel_features(rgb, labels)
    assert f.shape == (2, feature_size())
    assert np.allclose(f[0, :3], [1, 0, 0]) and np.allclose(f[1, :3], [0, 0, 1])  # mean RGB
    assert np.allclose(f[:, 6:9], 0)  # std of RGB inside each flat region
    # circular mean of hue: red at 0 deg -> (cos, sin) = (1, 0); blue at ~240 deg
    assert np.allclose(f[0, 12:14], [1, 0], atol=1e-6)
    blue = 171 * 2 * np.pi / 256  # OpenCV HSV_FULL hue of pure blue
    assert np.allclose(f[1, 12:14], [np.cos(blue), np.sin(blue)], atol=1e-6)
    hue_hist = f[:, 16:16 + HUE_BINS]
    assert hue_hist[0, 0] == pytest.approx(1.0) and hue_hist[1, 5] == pytest.approx(1.0)
    lbp_start = 16 + HUE_BINS + 4 + 4
    assert np.allclose(f[:, lbp_start:lbp_start + LBP_BINS].sum(axis=1), 1.0)


def test_texture_features_tell_flat_from_striped():
    rgb = np.full((8, 16, 3), 128, dtype=np.uint8)
    rgb[:, 8:][:, (np.arange(8) // 2) % 2 == 0] = 255  # vertical stripes (period 4) in the right half
    labels = np.zeros((8, 16), dtype=np.int64)
    labels[:, 8:] = 1
    f = superpixel_features(rgb, labels)
    grad_mean = f[:, feature_size() - 6 - 2]
    assert grad_mean[1] > 4 * grad_mean[0]  # the flat half has gradient only at the shared edge
    # the striped region's gradients are horizontal (orientation bin 0 or the last, i.e. ~0 or ~pi)
    o_hist = f[1, -6:]
    assert o_hist[0] + o_hist[-1] > 0.9


def test_non_consecutive_superpixel_ids_raise():
    rgb, labels = _two_colour_image()
    with pytest.raises(ValueError, match="consecutive"):
        superpixel_features(rgb, labels * 2)


def _synthetic(seed, shape=(64, 96)):
    """Grey background with green 'leaf' blocks that are traversable."""
    r = np.random.default_rng(seed)
    rgb = np.full(shape + (3,), 120, dtype=np.uint8)
    gt = np.zeros(shape, dtype=bool)
    for _ in range(3):
        y, x = r.integers(0, shape[0] - 20), r.integers(0, shape[1] - 24)
        gt[y:y + 20, x:x + 24] = True
    rgb[gt] = (40, 170, 40)
    rgb = np.clip(rgb + r.normal(0, 8, rgb.shape), 0, 255).astype(np.uint8)
    return rgb, gt


def test_cross_validation_learns_a_separable_scene():
    config = KimConfig(n_segments=60, folds=3, n_estimators=20, n_jobs=1)
    data = [_synthetic(s) for s in range(6)]
    images = [prepare_image(rgb, config, gt) for rgb, gt in data]
    cv = cross_validate(images, [gt for _, gt in data], config, progress=False)
    assert len(cv.folds) == 3
    held_out = sorted(i for f in cv.folds for i in f.test_indices)
    assert held_out == list(range(6))  # every image is predicted by exactly one fold
    m = cv.mean_metrics()
    assert m["iou"] > 0.8 and m["accuracy"] > 0.9
    for f in cv.folds:
        assert all(cv.thresholds[i] == f.threshold for i in f.test_indices)
    assert all(p.shape == (64, 96) and p.min() >= 0 and p.max() <= 1 for p in cv.probabilities)


def test_classifier_needs_both_classes_and_fitting():
    config = KimConfig(n_segments=30, n_estimators=5, n_jobs=1)
    rgb, gt = _synthetic(0)
    with pytest.raises(ValueError, match="one class"):
        KimClassifier(config).fit([prepare_image(rgb, config, np.zeros_like(gt))])
    with pytest.raises(RuntimeError, match="fit"):
        KimClassifier(config).predict(prepare_image(rgb, config))
    with pytest.raises(ValueError, match="classifier"):
        KimClassifier(KimConfig(classifier="boost")).fit([prepare_image(rgb, config, gt)])
