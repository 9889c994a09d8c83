"""The 4-class segmentation baseline: label merging and initialization from the SSM."""

import numpy as np
import pytest
import torch

from trav_nav.base.classes import ARTIFICIAL, GROUND, IGNORE_INDEX, OTHER, PLANT
from trav_nav.experiments.baselines.segmentation import TRAVERSABLE_PLANT, init_from_ssm, merge_masks
from trav_nav.model.network import TravNet


def test_merge_masks_only_turns_plant_pixels_traversable():
    pseudo = np.array([[PLANT, PLANT, ARTIFICIAL, GROUND, OTHER, IGNORE_INDEX]], dtype=np.uint8)
    mask = np.array([[1, 0, 1, 1, 1, 1]], dtype=np.uint8)
    merged = merge_masks(pseudo, mask)
    assert merged.tolist() == [[TRAVERSABLE_PLANT, PLANT, ARTIFICIAL, GROUND, IGNORE_INDEX, IGNORE_INDEX]]
    with pytest.raises(ValueError, match="shape"):
        merge_masks(pseudo, mask.T)


def test_init_from_ssm_copies_weights_and_splits_plant():
    torch.manual_seed(0)
    ssm = TravNet(num_classes=3, scale=0.5).eval()
    net = init_from_ssm(ssm).eval()
    assert net.num_classes == 4
    x = torch.randn(1, 3, 64, 96)
    with torch.no_grad():
        a, b = ssm(x), net(x)
    assert torch.allclose(b.fused[:, :3], a.fused, atol=1e-5)
    assert torch.allclose(b.fused[:, TRAVERSABLE_PLANT], a.fused[:, PLANT], atol=1e-5)
    with pytest.raises(ValueError, match="3-class"):
        init_from_ssm(TravNet(num_classes=4, scale=0.5))


def test_baseline_schedule_keeps_the_papers_ratios_to_the_ssm():
    from trav_nav.experiments.baselines.segmentation_data import baseline_fit_config
    from trav_nav.training.config import TrainingConfig, update_config

    cfg = update_config(TrainingConfig(), {"seed": 0, "ssm": {"fit": {"epochs": 12, "lr": 5e-4, "batch_size": 8, "patience": 3}}})
    fit = baseline_fit_config(cfg)
    assert fit.lr == pytest.approx(1e-3) and fit.epochs == 3 and fit.patience == 0 and fit.batch_size == 8
    cfg = update_config(cfg, {"ssm": {"fit": {"epochs": 2}}})
    assert baseline_fit_config(cfg).epochs == 2  # at least 2 epochs
