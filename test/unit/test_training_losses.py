import math

import numpy as np
import pytest
import torch

from trav_nav.base.classes import IGNORE_INDEX
from trav_nav.training.losses import enet_class_weights, segmentation_loss, uncertainty_weighted_loss


def _tiny():
    # B=1, C=2, H=1, W=2; pixel 0 labelled 0, pixel 1 ignored.
    main = torch.tensor([[[[0.0, 5.0]], [[0.0, -1.0]]]], requires_grad=True)
    aux = torch.tensor([[[[0.0, 2.0]], [[math.log(3.0), 0.0]]]], requires_grad=True)
    target = torch.tensor([[[0, IGNORE_INDEX]]])
    return main, aux, target


def test_uncertainty_weighted_loss_equals_hand_computed_value():
    main, aux, target = _tiny()
    # pixel 0: p_main = (1/2, 1/2), p_aux = (1/4, 3/4) -> kld = 1/2 ln(2) + 1/2 ln(2/3) = 1/2 ln(4/3)
    kld = 0.5 * math.log(4.0 / 3.0)
    # fused = main + 0.5 aux = (0, ln(3)/2) -> CE(y=0) = ln(1 + sqrt(3))
    ce = math.log(1.0 + math.sqrt(3.0))
    expected = ce * math.exp(-kld) + kld
    loss, stats = uncertainty_weighted_loss(main, aux, target)
    assert float(loss.detach()) == pytest.approx(expected, rel=1e-6)
    assert stats["kld"] == pytest.approx(kld, rel=1e-6)
    # class weights multiply the CE term only
    loss_w, _ = uncertainty_weighted_loss(main, aux, target, torch.tensor([2.0, 1.0]))
    assert float(loss_w.detach()) == pytest.approx(2 * ce * math.exp(-kld) + kld, rel=1e-6)


def test_kld_is_not_detached_and_ignored_pixels_get_no_gradient():
    main, aux, target = _tiny()
    loss, _ = uncertainty_weighted_loss(main, aux, target)
    loss.backward()
    assert aux.grad[0, :, 0, 0].abs().sum() > 0
    assert main.grad[0, :, 0, 0].abs().sum() > 0
    assert main.grad[0, :, 0, 1].abs().sum() == 0 and aux.grad[0, :, 0, 1].abs().sum() == 0


def test_all_ignored_gives_zero_loss_with_graph():
    main, aux, _ = _tiny()
    loss, _ = uncertainty_weighted_loss(main, aux, torch.full((1, 1, 2), IGNORE_INDEX))
    assert float(loss.detach()) == 0.0
    loss.backward()


def test_shape_mismatch_raises():
    main, aux, target = _tiny()
    with pytest.raises(ValueError, match="target must be"):
        uncertainty_weighted_loss(main, aux, target[:, :, :1])


def test_segmentation_loss_is_main_plus_half_aux_ce():
    main, aux, target = _tiny()
    loss, _ = segmentation_loss(main, aux, target)
    ce_main = math.log(2.0)
    ce_aux = math.log(4.0)
    assert float(loss.detach()) == pytest.approx(ce_main + 0.5 * ce_aux, rel=1e-6)


def test_enet_weights_favour_rare_classes_and_have_unit_mean():
    labels = np.array([0] * 90 + [1] * 10 + [IGNORE_INDEX] * 50, dtype=np.uint8)
    w = enet_class_weights(labels, 3)
    assert w[1] > w[0]
    assert w[2] == w.max()  # absent class
    assert 0.9 * w[0] + 0.1 * w[1] == pytest.approx(1.0, rel=1e-5)


def test_enet_weights_cap_clips_only_the_rare_class():
    labels = np.array([0] * 50 + [1] * 48 + [2] * 2, dtype=np.uint8)
    free = enet_class_weights(labels, 3)
    capped = enet_class_weights(labels, 3, max_weight=2.0)
    assert free[2] > 2.0
    assert capped[2] == pytest.approx(2.0)
    np.testing.assert_allclose(capped[:2], free[:2])
    with pytest.raises(ValueError):
        enet_class_weights(labels, 3, max_weight=-1.0)
