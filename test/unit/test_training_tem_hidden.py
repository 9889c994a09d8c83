"""The TEM with a hidden layer (``tem.hidden``): a pixel-wise MLP before the paper's conv, for
parts whose frozen features do not separate linearly."""

import numpy as np
import pytest
import torch

from trav_nav.model.network import TravNet
from trav_nav.training.config import ConfigError, load_config
from trav_nav.training.distributed import DistContext
from trav_nav.training.tem import NEGATIVE, TemConfig, train_tem


def _xor_looks(seed: int = 3):
    """Two feature channels of signs +-1: the path's leaves where the signs agree (mask pixels),
    stems where they differ (known negatives). No line in the feature space parts them; the
    best one-conv TEM scores every pixel alike."""
    rng = np.random.default_rng(seed)
    n, h, w = 4, 12, 12
    a, b = rng.choice([-1.0, 1.0], (n, h, w)), rng.choice([-1.0, 1.0], (n, h, w))
    feats = np.zeros((n, 32, h, w), np.float16)
    feats[:, 0], feats[:, 1] = a, b
    leaf = a == b
    targets = np.where(leaf, 1, NEGATIVE).astype(np.uint8)
    return feats, targets, leaf


def _train(feats, targets, hidden, tmp_path):
    cfg = TemConfig(epochs=300, batch_size=4, lr=0.02, lr_factor=1.0, patience=0, heldout_fraction=0.0,
                    negatives="standing", loss="pn", hidden=hidden)
    torch.manual_seed(0)
    net = TravNet(num_classes=3, scale=0.5, tem_kernel=1, tem_hidden=hidden)
    summary = train_tem(net, feats, targets, cfg, tmp_path, DistContext(0, 1, torch.device("cpu")))
    with torch.no_grad():
        g = torch.sigmoid(net.forward_tem(torch.from_numpy(feats.astype(np.float32))))[:, 0].numpy()
    return g, summary


def test_a_hidden_layer_separates_what_one_conv_cannot(tmp_path):
    feats, targets, leaf = _xor_looks()
    g_linear, _ = _train(feats, targets, 0, tmp_path / "linear")
    g_mlp, summary = _train(feats, targets, 8, tmp_path / "mlp")
    # one conv: the balanced classes' optimum is 0.5 everywhere
    assert abs(float(g_linear[leaf].mean()) - float(g_linear[~leaf].mean())) < 0.05
    # the hidden layer: leaves high, stems low, every pixel on its side
    assert g_mlp[leaf].min() > 0.9 and g_mlp[~leaf].max() < 0.1
    assert summary["best_loss"] < 0.1


def test_tem_hidden_setting_is_checked():
    with pytest.raises(ConfigError, match="tem.hidden must be an integer >= 0"):
        load_config(overrides=["tem.hidden=-1"])
    assert load_config(overrides=["tem.hidden=0"]).tem.hidden == 0
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="tem.hidden must be an integer"):
            TemConfig(hidden=bad)


def test_train_tem_refuses_a_network_without_the_configured_hidden_layer(tmp_path):
    feats, targets, _ = _xor_looks()
    net = TravNet(num_classes=3, scale=0.5, tem_kernel=1)  # the paper's TEM
    cfg = TemConfig(epochs=1, heldout_fraction=0.0, negatives="standing", loss="pn", hidden=8)
    with pytest.raises(ValueError, match=r"tem.hidden is 8 but the network's TEM has 0 hidden channels: build it with "
                                         r"net.set_tem\(kernel, 8\) first"):
        train_tem(net, feats, targets, cfg, tmp_path, DistContext(0, 1, torch.device("cpu")))
