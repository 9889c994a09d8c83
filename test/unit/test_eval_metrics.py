"""Metrics of the traversable class and the histogram threshold sweep."""

import math

import numpy as np
import pytest

from trav_nav.experiments.metrics import DEFAULT_THRESHOLDS, BinaryCounts, ThresholdSweep


def test_counts_match_hand_computed_confusion_matrix():
    pred = np.array([[1, 1, 0], [0, 1, 0]], dtype=bool)
    gt = np.array([[1, 0, 1], [0, 1, 0]], dtype=bool)
    c = BinaryCounts.from_masks(pred, gt)
    assert (c.tp, c.fp, c.fn, c.tn) == (2, 1, 1, 2)
    assert c.iou == pytest.approx(2 / 4)
    assert c.accuracy == pytest.approx(4 / 6)
    assert c.precision == pytest.approx(2 / 3)
    assert c.recall == pytest.approx(2 / 3)


def test_counts_second_hand_computed_case_and_valid_mask():
    # 10 pixels: TP 1, FP 4, FN 3, TN 2, plus 2 invalid pixels that would be TPs
    pred = np.array([1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 1, 1], dtype=bool)
    gt = np.array([1, 0, 0, 0, 0, 1, 1, 1, 0, 0, 1, 1], dtype=bool)
    valid = np.ones(12, dtype=bool)
    valid[10:] = False
    c = BinaryCounts.from_masks(pred, gt, valid)
    assert (c.tp, c.fp, c.fn, c.tn) == (1, 4, 3, 2)
    m = c.metrics()
    assert m["iou"] == pytest.approx(1 / 8)
    assert m["accuracy"] == pytest.approx(3 / 10)
    assert m["precision"] == pytest.approx(1 / 5)
    assert m["recall"] == pytest.approx(1 / 4)
    total = c + BinaryCounts(1, 0, 0, 0)
    assert (total.tp, total.fp, total.fn, total.tn) == (2, 4, 3, 2)


def test_undefined_ratios_are_nan():
    c = BinaryCounts.from_masks(np.zeros(4, bool), np.zeros(4, bool))
    assert math.isnan(c.precision) and math.isnan(c.recall) and math.isnan(c.iou)
    assert c.accuracy == 1.0


def test_shape_mismatch_raises():
    with pytest.raises(ValueError, match="shape"):
        BinaryCounts.from_masks(np.zeros((2, 3), bool), np.zeros((3, 2), bool))
    with pytest.raises(ValueError, match="shape"):
        ThresholdSweep().add(np.zeros((2, 3)), np.zeros((3, 2), bool))


def test_sweep_finds_known_best_threshold():
    # positives: 30 at 0.75, 10 at 0.60; negatives: 20 at 0.74, 100 at 0.10
    # t = 0.75 -> IoU 30/40 = 0.75; 0.61..0.74 -> 30/60; 0.60 -> 40/60; <= 0.10 -> 40/160
    score = np.r_[np.full(30, 0.75), np.full(10, 0.60), np.full(20, 0.74), np.full(100, 0.10)]
    gt = np.r_[np.ones(40, bool), np.zeros(120, bool)]
    sweep = ThresholdSweep()
    # split over two "images" to exercise accumulation
    sweep.add(score[:70], gt[:70])
    sweep.add(score[70:], gt[70:])
    result = sweep.result()
    assert result.best_iou_threshold == pytest.approx(0.75)
    assert result.iou[result.best_iou_index()] == pytest.approx(0.75)
    c = result.counts_at(0.75)
    assert (c.tp, c.fp, c.fn, c.tn) == (30, 0, 10, 120)
    assert result.counts_at(0.60).iou == pytest.approx(40 / 60)
    assert result.counts_at(0.70).iou == pytest.approx(30 / 60)
    assert result.counts_at(0.0).iou == pytest.approx(40 / 160)


def test_sweep_equals_brute_force_thresholding():
    rng = np.random.default_rng(3)
    score = rng.random((4, 17, 23))
    score[0, :5] = DEFAULT_THRESHOLDS[rng.integers(0, 101, size=(5, 23))]  # values exactly on the grid
    score[1, 0, :3] = [np.nan, -np.inf, 1.5]
    gt = rng.random(score.shape) < 0.3
    valid = rng.random(score.shape) < 0.9
    sweep = ThresholdSweep()
    for s, g, v in zip(score, gt, valid):
        sweep.add(s, g, v)
    result = sweep.result()
    for k, t in enumerate(result.thresholds):
        ref = BinaryCounts.from_masks(np.nan_to_num(score, nan=-np.inf) >= t, gt, valid)
        assert (result.tp[k], result.fp[k], result.fn[k], result.tn[k]) == (ref.tp, ref.fp, ref.fn, ref.tn), t
    # curves are consistent with the counts
    assert np.allclose(result.recall[np.isfinite(result.recall)], (result.tp / (result.tp + result.fn))[np.isfinite(result.recall)])
    assert np.all(np.diff(result.tp) <= 0) and np.all(np.diff(result.fp) <= 0)


def test_sweep_merge_and_bad_grid():
    a, b = ThresholdSweep(), ThresholdSweep()
    a.add(np.array([0.2, 0.9]), np.array([False, True]))
    b.add(np.array([0.8]), np.array([True]))
    a.merge(b)
    c = a.result().counts_at(0.5)
    assert (c.tp, c.fp, c.fn, c.tn) == (2, 0, 0, 1)
    with pytest.raises(ValueError, match="increasing"):
        ThresholdSweep(np.array([0.5, 0.2]))
    with pytest.raises(ValueError, match="grid"):
        a.result().counts_at(0.123)
