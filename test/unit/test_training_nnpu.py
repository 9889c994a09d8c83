"""The TEM's non-negative PU risk (``tem.loss: nnpu``, Kiryo et al. 2017) against the paper's BCE."""

import numpy as np
import pytest
import torch

from trav_nav.model.network import TravNet
from trav_nav.training.config import ConfigError, config_problems, load_config
from trav_nav.training.distributed import DistContext
from trav_nav.training.tem import IGNORE, NEGATIVE, TemConfig, nnpu_loss, nnpu_sums, train_tem


def _softplus(x: float) -> float:
    return float(np.log1p(np.exp(x)))


def test_nnpu_risk_of_a_hand_example_and_its_ignored_pixels():
    logit = torch.tensor([[2.0, -1.0, 0.5, 4.0]], requires_grad=True)
    target = torch.tensor([[1.0, 0.0, 0.0, float(IGNORE)]])
    prior = 0.3
    loss, value = nnpu_loss(logit, target, prior)
    positive = prior * _softplus(-2.0)
    negative = (_softplus(2.0) + _softplus(-1.0) + _softplus(0.5)) / 3 - prior * _softplus(2.0)
    assert negative > 0
    assert value == pytest.approx(positive + negative) and loss.item() == pytest.approx(positive + negative)
    loss.backward()
    assert logit.grad[0, 3].item() == 0.0  # an ignored pixel adds nothing
    sig = 1.0 / (1.0 + np.exp(-0.5))
    assert logit.grad[0, 2].item() == pytest.approx(sig / 3)  # an unlabelled pixel: d softplus(f) / 3
    assert nnpu_sums(logit, target).tolist() == pytest.approx(
        [_softplus(-2.0), _softplus(2.0), 1.0, _softplus(2.0) + _softplus(-1.0) + _softplus(0.5), 3.0])


def test_nnpu_corrects_a_negative_risk_instead_of_descending_it():
    # A prior too large for the batch drives the negative risk below 0: the value keeps only the
    # positive part and the step is the gradient of -gamma * negative risk (Kiryo et al., Alg. 1).
    logit = torch.tensor([[3.0, 3.0, -3.0]], requires_grad=True)
    target = torch.tensor([[1.0, 1.0, 0.0]])
    prior, gamma = 0.9, 0.5
    loss, value = nnpu_loss(logit, target, prior, beta=0.0, gamma=gamma)
    negative = (2 * _softplus(3.0) + _softplus(-3.0)) / 3 - prior * _softplus(3.0)
    assert negative < 0
    assert value == pytest.approx(prior * _softplus(-3.0))
    assert loss.item() == pytest.approx(-gamma * negative)
    loss.backward()
    sig3 = 1.0 / (1.0 + np.exp(-3.0))
    # d(-gamma * negative) / d f_positive = -gamma * (sig / 3 - prior * sig / 2)
    assert logit.grad[0, 0].item() == pytest.approx(-gamma * (sig3 / 3 - prior * sig3 / 2))
    # with beta above the shortfall the ordinary risk is descended
    loss_b, _ = nnpu_loss(logit, target, prior, beta=1.0)
    positive = prior * _softplus(-3.0)
    assert loss_b.item() == pytest.approx(positive + negative)
    with pytest.raises(ValueError, match="known negatives"):
        nnpu_sums(logit, torch.tensor([[1.0, float(NEGATIVE), 0.0]]))


def test_nnpu_recovers_the_traversable_share_that_bce_scales_by_c(tmp_path):
    # Three looks, one-hot features, so a 1x1 TEM fits each look's score on its own: floor (never
    # traversable), leaves (80 % traversable) and stalks (50 %); half of the traversable pixels are
    # labelled (SCAR, c = 0.5). BCE's optimum of a look is its labelled share, c * p(y = 1 | look);
    # the nnPU risk with the true prior has its optimum at p(y = 1 | look) itself:
    # prior * (L_k / n_p) / (N_k / n_u) for L_k labelled of N_k pixels of look k.
    rng = np.random.default_rng(3)
    n, h, w = 4, 16, 16
    kind = rng.integers(0, 3, (n, h, w))
    share = np.array([0.0, 0.8, 0.5])
    truth = rng.random((n, h, w)) < share[kind]
    masks = (truth & (rng.random((n, h, w)) < 0.5)).astype(np.uint8)
    feats = np.zeros((n, 32, h, w), dtype=np.float16)
    for k in range(3):
        feats[:, k] = kind == k
    prior = float(truth.mean())
    n_p, n_u = int(masks.sum()), masks.size
    expected = [prior * (masks[kind == k].sum() / n_p) / ((kind == k).sum() / n_u) for k in range(3)]
    labelled = [masks[kind == k].mean() for k in range(3)]
    assert expected[2] == pytest.approx(0.5, abs=0.1) and labelled[2] == pytest.approx(0.25, abs=0.06)
    ctx = DistContext(0, 1, torch.device("cpu"))
    outputs, summaries = {}, {}
    for loss in ("bce", "nnpu"):
        cfg = TemConfig(epochs=400, batch_size=4, lr=0.05, lr_factor=1.0, patience=0, heldout_fraction=0.0,
                        loss=loss, negatives="none", prior=prior if loss == "nnpu" else 0.0)
        torch.manual_seed(0)
        net = TravNet(num_classes=3, scale=0.5, tem_kernel=1)
        summaries[loss] = train_tem(net, feats, masks, cfg, tmp_path / loss, ctx)
        with torch.no_grad():
            g = torch.sigmoid(net.forward_tem(torch.from_numpy(feats.astype(np.float32))))[:, 0].numpy()
        outputs[loss] = [float(g[kind == k].mean()) for k in range(3)]
    assert outputs["nnpu"] == pytest.approx(expected, abs=0.03)
    assert outputs["bce"] == pytest.approx(labelled, abs=0.03)
    nn, bce = summaries["nnpu"], summaries["bce"]
    assert nn["loss"] == "nnpu" and nn["c"] == 1.0 and nn["prior"] == prior
    assert nn["c_estimate"] == pytest.approx(float(np.mean([outputs["nnpu"][k] for k in kind[masks == 1]])), abs=0.01)
    assert bce["loss"] == "bce" and bce["labelled_share"] == pytest.approx(n_p / n_u)
    assert bce["implied_prior"] == pytest.approx(bce["labelled_share"] / bce["c"])
    assert "prior" not in bce and "implied_prior" not in nn
    # the held-out risk judged the epochs: it is the clamped risk of the best epoch, never below 0
    assert nn["best_loss"] == pytest.approx(min(nn["history"]["val_loss"])) and nn["best_loss"] > 0


@pytest.mark.parametrize("overrides, message", [
    (["tem.loss=nnpu", "tem.negatives=none"], "tem.loss nnpu needs tem.prior"),
    (["tem.loss=nnpu", "tem.negatives=none", "tem.prior=1.0"], "tem.loss nnpu needs tem.prior"),
    (["tem.loss=nnpu", "tem.prior=0.4"], "takes no known negatives"),  # the default negatives: standing
    (["tem.loss=nnpu", "tem.negatives=none", "tem.prior=0.4", "tem.nnpu_beta=-0.1"], "tem.nnpu_beta"),
    (["tem.loss=nnpu", "tem.negatives=none", "tem.prior=0.4", "tem.nnpu_gamma=0"], "tem.nnpu_gamma"),
])
def test_nnpu_settings_are_checked(overrides, message, tmp_path):
    cfg = load_config(overrides=overrides)  # set one by one, in any order; checked together
    assert any(message in p for p in config_problems(cfg))
    with pytest.raises(ValueError, match=message):
        train_tem(TravNet(num_classes=3, scale=0.5, tem_kernel=1), np.zeros((2, 32, 4, 4), np.float16),
                  np.zeros((2, 4, 4), np.uint8), cfg.tem, tmp_path, DistContext(0, 1, torch.device("cpu")))


def test_nnpu_settings_that_fit_pass_and_an_unknown_loss_fails_at_once():
    assert config_problems(load_config(overrides=["tem.loss=nnpu", "tem.prior=0.45", "tem.negatives=none"])) == []
    assert config_problems(load_config(overrides=["tem.negatives=none", "tem.prior=0.45", "tem.loss=nnpu"])) == []
    assert TemConfig(loss="bce", prior=0.0).prior == 0.0  # the prior is only read with nnpu
    with pytest.raises(ConfigError, match="tem.loss must be one of bce, nnpu"):
        load_config(overrides=["tem.loss=upu"])
    with pytest.raises(ValueError, match="tem.loss must be one of bce, nnpu"):
        TemConfig(loss="upu")
