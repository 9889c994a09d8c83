import numpy as np
import pytest
import torch

from trav_nav.model.network import TravNet
from trav_nav.training.calibration import class_likelihood, trav_bins, traversability_likelihood
from trav_nav.training.tem import cyclical_lr, estimate_c, split_blocks


def test_class_likelihood_known_counts_rows_normalised_with_prior():
    labels = np.array([0, 0, 0, 0, 1, 1, 2, 3, 255])
    pred = np.array([0, 0, 0, 1, 1, 2, 2, 0, 1])
    table = class_likelihood(labels, pred, 3, prior=0.0)
    np.testing.assert_allclose(table, [[0.75, 0.25, 0.0], [0.0, 0.5, 0.5], [0.0, 0.0, 1.0]])
    smooth = class_likelihood(labels, pred, 3, prior=1.0)
    np.testing.assert_allclose(smooth[0], [4 / 7, 2 / 7, 1 / 7])
    assert (smooth > 0).all()
    np.testing.assert_allclose(smooth.sum(axis=1), 1.0)


def test_traversability_bins_and_histograms():
    assert trav_bins(np.array([0.0, 0.049, 0.05, 0.999, 1.0])).tolist() == [0, 0, 1, 19, 19]
    trav = np.array([0.0, 0.02, 0.97, 1.0, 0.5, 0.5])
    mask = np.array([0, 0, 1, 1, 1, 0])
    table = traversability_likelihood(trav, mask, prior=0.0)
    assert table.shape == (2, 20)
    expected0 = np.zeros(20)
    expected0[0], expected0[10] = 2 / 3, 1 / 3
    expected1 = np.zeros(20)
    expected1[19], expected1[10] = 2 / 3, 1 / 3
    np.testing.assert_allclose(table[0], expected0)
    np.testing.assert_allclose(table[1], expected1)
    assert (traversability_likelihood(trav, mask, prior=1.0) > 0).all()


def test_c_is_mean_sigmoid_over_mask_pixels():
    net = TravNet(num_classes=3, scale=0.5, tem_kernel=1)
    with torch.no_grad():
        net.tem.weight.zero_()
        net.tem.weight[0, 0] = 1.0  # logit = feature channel 0
        net.tem.bias.zero_()
    feats = np.zeros((2, 32, 4, 4), dtype=np.float16)
    feats[:, 0] = np.log(0.3 / 0.7)  # sigmoid = 0.3 ...
    feats[1, 0, :2] = np.log(0.9 / 0.1)  # ... except the top half of frame 1: 0.9
    masks = np.zeros((2, 4, 4), dtype=np.uint8)
    masks[0, 0, :] = 1  # 4 pixels at 0.3
    masks[1, 0, :] = 1  # 4 pixels at 0.9
    masks[1, 3, :2] = 1  # 2 pixels at 0.3
    c = estimate_c(net, feats, masks, np.array([0, 1]), torch.device("cpu"))
    assert c == pytest.approx((6 * 0.3 + 4 * 0.9) / 10, abs=2e-3)


def test_cyclical_lr_paper_schedule():
    assert cyclical_lr(0, 5e-5, 10, 10, 20) == pytest.approx(5e-5)
    assert cyclical_lr(10, 5e-5, 10, 10, 20) == pytest.approx(5e-4)
    assert cyclical_lr(5, 5e-5, 10, 10, 20) == pytest.approx(2.75e-4)
    assert cyclical_lr(20, 5e-5, 10, 10, 20) == pytest.approx(2.75e-4)
    assert cyclical_lr(30, 5e-5, 10, 10, 20) == pytest.approx(5e-5)


def test_split_blocks_keeps_blocks_together():
    train, held = split_blocks(50, 0.2, 10)
    assert held.tolist() == list(range(40, 50))
    assert set(train) | set(held) == set(range(50)) and not set(train) & set(held)
