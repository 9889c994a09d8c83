"""The TEM learnt positive against known negative (``tem.loss: pn``): mask pixels against the
standing columns of the drive, the unlabelled pixels left out."""

import numpy as np
import pytest
import torch

from trav_nav.model.network import TravNet
from trav_nav.training.config import config_problems, load_config
from trav_nav.training.distributed import DistContext
from trav_nav.training.tem import IGNORE, NEGATIVE, TemConfig, pn_negative_weight, train_tem


def _looks(unlabelled_leaf_share: float, seed: int = 5):
    """One-hot features of three looks, so that a 1x1 TEM fits each look's score on its own:
    leaves (35 % mask pixels, 5 % known negatives, the rest unlabelled: the rows' leaves),
    stems (5 % mask, 45 % known negatives) and floor (not plant: ignored). Of the leaves' pixels
    that are not mask or negative, ``unlabelled_leaf_share`` are unlabelled and the others ignored,
    so the unlabelled set can grow without changing the labelled ones."""
    rng = np.random.default_rng(seed)
    n, h, w = 4, 16, 16
    kind = rng.integers(0, 3, (n, h, w))
    u = rng.random((n, h, w))
    targets = np.full((n, h, w), IGNORE, np.uint8)
    leaf, stem = kind == 0, kind == 1
    targets[leaf & (u < 0.35)] = 1
    targets[leaf & (u >= 0.35) & (u < 0.40)] = NEGATIVE
    targets[leaf & (u >= 0.40) & (u < 0.40 + 0.60 * unlabelled_leaf_share)] = 0
    targets[stem & (u < 0.05)] = 1
    targets[stem & (u >= 0.05) & (u < 0.50)] = NEGATIVE
    targets[stem & (u >= 0.50)] = 0
    feats = np.zeros((n, 32, h, w), dtype=np.float16)
    for k in range(3):
        feats[:, k] = kind == k
    return kind, targets, feats


def _train(feats, targets, tmp_path, **kw):
    cfg = TemConfig(epochs=400, batch_size=4, lr=0.05, lr_factor=1.0, patience=0, heldout_fraction=0.0,
                    negatives="standing", **kw)
    torch.manual_seed(0)
    net = TravNet(num_classes=3, scale=0.5, tem_kernel=1)
    summary = train_tem(net, feats, targets, cfg, tmp_path, DistContext(0, 1, torch.device("cpu")))
    with torch.no_grad():
        g = torch.sigmoid(net.forward_tem(torch.from_numpy(feats.astype(np.float32))))[:, 0].numpy()
    return g, summary


def test_pn_fits_the_weighted_share_of_masks_among_masks_and_negatives_whatever_the_unlabelled(tmp_path):
    # The optimum of a look k is P_k / (P_k + w N_k) with w = P / N over the training frames: the
    # unlabelled pixels, however many, do not move it. The BCE with the same known negatives
    # (weight 1) counts them as 0 and its leaves' score falls as the unlabelled set grows.
    outputs = {}
    for share in (0.2, 1.0):
        kind, targets, feats = _looks(share)
        w = pn_negative_weight(targets)
        assert w == pytest.approx((targets == 1).sum() / (targets == NEGATIVE).sum())
        expected = [(targets[kind == k] == 1).sum() / ((targets[kind == k] == 1).sum() + w * (targets[kind == k] == NEGATIVE).sum())
                    for k in range(2)]
        g, summary = _train(feats, targets, tmp_path / f"pn{share}", loss="pn")
        outputs[share] = [float(g[kind == k].mean()) for k in range(2)]
        assert outputs[share] == pytest.approx(expected, abs=0.03)
        assert summary["loss"] == "pn" and summary["c"] == 1.0
        assert summary["negative_weight"] == pytest.approx(w)
        assert summary["c_estimate"] == pytest.approx(float(g[targets == 1].mean()), abs=0.01)
        g_bce, _ = _train(feats, targets, tmp_path / f"bce{share}", loss="bce", negative_weight=1.0)
        counted = [(targets[kind == k] != IGNORE).sum() for k in range(2)]
        bce_expected = [(targets[kind == k] == 1).sum() / counted[k] for k in range(2)]
        assert [float(g_bce[kind == k].mean()) for k in range(2)] == pytest.approx(bce_expected, abs=0.03)
        outputs[f"bce{share}"] = bce_expected
    # the same mask and negative pixels in both runs (the ignored ones became unlabelled)
    assert outputs[0.2] == pytest.approx(outputs[1.0], abs=0.01)
    assert outputs["bce1.0"][0] < outputs["bce0.2"][0] - 0.15
    assert outputs[1.0][0] > 0.8 > 0.3 > outputs[1.0][1]  # leaves high, stems low


def test_pn_needs_known_negatives_and_mask_pixels(tmp_path):
    cfg = load_config(overrides=["tem.negatives=none"])  # the default loss is pn
    assert any("tem.loss pn learns the mask pixels against the known negatives: set tem.negatives: standing" in p
               for p in config_problems(cfg))
    assert config_problems(load_config()) == []
    feats = np.zeros((2, 32, 4, 4), np.float16)
    ctx = DistContext(0, 1, torch.device("cpu"))
    net = TravNet(num_classes=3, scale=0.5, tem_kernel=1)
    with pytest.raises(ValueError, match="set tem.negatives: standing"):
        train_tem(net, feats, np.zeros((2, 4, 4), np.uint8), cfg.tem, tmp_path, ctx)
    cfg = TemConfig(loss="pn", negatives="standing", heldout_fraction=0.0)
    no_negatives = np.zeros((2, 4, 4), np.uint8)
    no_negatives[:, 0] = 1
    with pytest.raises(ValueError, match="tem.loss pn needs known negatives"):
        train_tem(net, feats, no_negatives, cfg, tmp_path, ctx)
    with pytest.raises(ValueError, match="needs mask pixels and known negatives"):
        pn_negative_weight(np.full((1, 2, 2), NEGATIVE, np.uint8))
