import numpy as np
import pytest
import torch

from trav_nav.base.classes import PLANT
from trav_nav.base.constants import traversability_bins
from trav_nav.model.network import TravNet
from trav_nav.training.calibration import class_likelihood, mix_negative_likelihood, traversability_likelihood
from trav_nav.training.distributed import DistContext
from trav_nav.training.tem import (
    IGNORE,
    NEGATIVE,
    TemConfig,
    copy_split,
    counted_weight,
    cyclical_lr,
    estimate_c,
    known_negatives_only,
    mask_plant_share,
    pu_bce,
    split_blocks,
    ssm_plant_mask,
    tem_targets,
    train_tem,
    traversability_counts,
)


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
    assert traversability_bins(np.array([0.0, 0.049, 0.05, 0.999, 1.0])).tolist() == [0, 0, 1, 19, 19]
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


def test_copies_train_with_their_frames_and_held_out_frames_have_none(tmp_path):
    train, held = copy_split(np.array([0, 1, 3]), np.array([2]), frames=4, copies=2)
    assert train.tolist() == [0, 1, 3, 4, 5, 7, 8, 9, 11] and held.tolist() == [2]
    # train_tem on a cache of 4 frames and one copy each: 8 rows, the split is of the 4 frames
    feats = np.random.default_rng(0).normal(size=(8, 32, 4, 4)).astype(np.float16)
    masks = np.tile((np.arange(16).reshape(1, 4, 4) % 3 == 0).astype(np.uint8), (8, 1, 1))
    cfg = TemConfig(epochs=1, batch_size=2, heldout_fraction=0.25, heldout_block=1, crop_width=0, patience=0,
                    loss="bce", negatives="none")
    net = TravNet(num_classes=3, scale=0.5, tem_kernel=1)
    summary = train_tem(net, feats, masks, cfg, tmp_path / "a", DistContext(0, 1, torch.device("cpu")), frames=4)
    assert (summary["train_frames"], summary["heldout_frames"], summary["copies_per_frame"]) == (3, 1, 1)
    with pytest.raises(ValueError, match="whole number of copies"):
        train_tem(net, feats[:7], masks[:7], cfg, tmp_path / "b", DistContext(0, 1, torch.device("cpu")), frames=4)


def test_split_blocks_keeps_blocks_together():
    train, held = split_blocks(50, 0.2, 10)
    assert held.tolist() == list(range(40, 50))
    assert set(train) | set(held) == set(range(50)) and not set(train) & set(held)


def test_pu_bce_leaves_ignored_pixels_out_of_value_and_gradient():
    logit = torch.tensor([[2.0, -1.0, 0.5, 3.0]], requires_grad=True)
    target = torch.tensor([[1.0, 0.0, float(IGNORE), float(IGNORE)]])
    loss = pu_bce(logit, target)
    with torch.no_grad():
        expected = torch.nn.functional.binary_cross_entropy_with_logits(logit[:, :2], target[:, :2])
    assert loss.item() == pytest.approx(expected.item())
    loss.backward()
    assert logit.grad[0, 2:].abs().max() == 0.0 and logit.grad[0, :2].abs().min() > 0.0
    assert pu_bce(logit, target, reduction="sum").item() == pytest.approx(2 * expected.item())
    everything_ignored = pu_bce(logit, torch.full_like(target, float(IGNORE)))
    assert everything_ignored.item() == 0.0 and everything_ignored.requires_grad
    with pytest.raises(ValueError, match="reduction"):
        pu_bce(logit, target, reduction="none")


def test_pu_bce_weights_known_negatives():
    logit = torch.tensor([[0.0, 0.0, 2.0, 5.0]], requires_grad=True)
    target = torch.tensor([[1.0, 0.0, float(NEGATIVE), float(IGNORE)]])
    softplus2 = float(np.log1p(np.exp(2.0)))  # BCE of logit 2 against target 0
    total = 2 * np.log(2.0) + 3.0 * softplus2
    loss = pu_bce(logit, target, negative_weight=3.0)
    assert loss.item() == pytest.approx(total / 5.0)  # the mean over weights 1 + 1 + 3
    assert counted_weight(target, 3.0) == 5.0 and counted_weight(target) == 3.0
    assert pu_bce(logit, target, reduction="sum", negative_weight=3.0).item() == pytest.approx(total)
    loss.backward()
    sigmoid2 = 1.0 / (1.0 + np.exp(-2.0))
    assert logit.grad[0, 2].item() == pytest.approx(3.0 * sigmoid2 / 5.0)
    assert logit.grad[0, 3].item() == 0.0
    # weight 1: a known negative is an unlabelled pixel
    assert pu_bce(logit, target).item() == pytest.approx(pu_bce(logit, torch.tensor([[1.0, 0.0, 0.0, float(IGNORE)]])).item())
    with pytest.raises(ValueError, match="tem.negative_weight"):
        TemConfig(negative_weight=0.0)
    with pytest.raises(ValueError, match="tem.negatives"):
        TemConfig(negatives="stems")


def test_tem_targets_mark_negatives_on_counted_unmasked_pixels_only():
    net = _net_that_calls_plant_where_channel_0_is_positive()
    feats = np.zeros((1, 32, 2, 3), dtype=np.float16)
    feats[0, 0] = [[1, 1, -1], [-1, 1, 1]]
    masks = np.array([[[1, 0, 0], [0, 0, 0]]], dtype=np.uint8)
    negatives = np.array([[[1, 1, 1], [1, 0, 1]]], dtype=np.uint8)
    plant = tem_targets(net, feats, masks, "plant", torch.device("cpu"), negatives)
    # a mask pixel stays positive; off the SSM's plant the pixel stays ignored
    assert plant.tolist() == [[[1, NEGATIVE, IGNORE], [IGNORE, 0, NEGATIVE]]]
    every = tem_targets(net, feats, masks, "all", torch.device("cpu"), negatives)
    assert every.tolist() == [[[1, NEGATIVE, NEGATIVE], [NEGATIVE, 0, NEGATIVE]]]
    with pytest.raises(ValueError, match="negative masks"):
        tem_targets(net, feats, masks, "all", torch.device("cpu"), negatives[:, :1])


def test_mix_negative_likelihood_replaces_row_zero_by_the_mixture():
    unl = np.array([[0.5, 0.3, 0.2], [0.1, 0.2, 0.7]])
    neg = np.array([[0.9, 0.1, 0.0], [0.2, 0.2, 0.6]])
    mixed = mix_negative_likelihood(unl, neg, 0.25)
    np.testing.assert_allclose(mixed, [[0.6, 0.25, 0.15], [0.1, 0.2, 0.7]])
    np.testing.assert_allclose(mix_negative_likelihood(unl, neg, 0.0), unl)
    np.testing.assert_allclose(mix_negative_likelihood(unl, neg, 1.0)[0], neg[0])
    with pytest.raises(ValueError, match="share"):
        mix_negative_likelihood(unl, neg, 1.5)
    with pytest.raises(ValueError, match="tables"):
        mix_negative_likelihood(unl, neg[:, :2], 0.5)


def test_known_negatives_only_leaves_the_masks_and_the_negatives():
    targets = np.array([[[1, 0, NEGATIVE, IGNORE]]], dtype=np.uint8)
    assert known_negatives_only(targets).tolist() == [[[1, IGNORE, NEGATIVE, IGNORE]]]
    with pytest.raises(ValueError, match="calibration.negative_share: 0"):
        known_negatives_only(np.array([[[1, 0]]], dtype=np.uint8))


def test_known_negatives_move_the_tem_to_the_weighted_optimum(tmp_path):
    # Three looks, one-hot features, so a 1x1 TEM can fit each look's score on its own: leaves,
    # floor, and a stalk look shared by the path's leaf stalks (60 % of them labelled) and by
    # stems beside the path (never labelled). The BCE optimum of a look is its weighted share of
    # positives: for the stalk look pos / (stalks + stems) without negatives and
    # pos / (stalks + w * stems) with the stems known negatives of weight w.
    rng = np.random.default_rng(1)
    n, h, w = 6, 8, 8
    kind = rng.integers(0, 4, (n, h, w))  # 0 floor, 1 leaf, 2 stalk, 3 stem
    feats = np.zeros((n, 32, h, w), dtype=np.float16)
    feats[:, 1] = kind == 1
    feats[:, 2] = (kind == 2) | (kind == 3)
    feats[:, 3] = kind == 0
    masks = (((kind == 1) | (kind == 2)) & (rng.random((n, h, w)) < 0.6)).astype(np.uint8)
    weight = 3.0
    cfg = TemConfig(epochs=300, batch_size=4, lr=0.05, lr_factor=1.0, patience=0, heldout_fraction=0.34, heldout_block=1,
                    negative_weight=weight, loss="bce", negatives="none")
    train, _ = split_blocks(n, cfg.heldout_fraction, cfg.heldout_block)
    k, m = kind[train], masks[train]
    pos, stalks, stems = int((m[k == 2] == 1).sum()), int((k == 2).sum()), int((k == 3).sum())
    expected = {"none": pos / (stalks + stems), "standing": pos / (stalks + weight * stems)}
    for name, targets in (("none", masks), ("standing", np.where(kind == 3, NEGATIVE, masks).astype(np.uint8))):
        torch.manual_seed(0)
        net = TravNet(num_classes=3, scale=0.5, tem_kernel=1)
        summary = train_tem(net, feats, targets, cfg, tmp_path / name, DistContext(0, 1, torch.device("cpu")))
        with torch.no_grad():
            g = torch.sigmoid(net.forward_tem(torch.from_numpy(feats.astype(np.float32))))[:, 0].numpy()
        assert g[kind == 3].mean() == pytest.approx(expected[name], abs=0.02)
        assert summary["negative_pixel_fraction"] == pytest.approx((targets == NEGATIVE).mean())
    assert expected["standing"] < expected["none"] - 0.1


def _constant_tem(value: float) -> TravNet:
    net = TravNet(num_classes=3, scale=0.5, tem_kernel=1)
    with torch.no_grad():
        net.tem.weight.zero_()
        net.tem.bias.fill_(float(np.log(value / (1 - value))))
    return net


def test_c_and_calibration_skip_ignored_pixels():
    feats = np.zeros((1, 32, 2, 2), dtype=np.float16)
    masks = np.array([[[1, 0], [IGNORE, IGNORE]]], dtype=np.uint8)
    net = _constant_tem(0.4)
    assert estimate_c(net, feats, masks, np.array([0]), torch.device("cpu")) == pytest.approx(0.4, abs=1e-3)
    (acc,) = traversability_counts(net, feats, [masks], c=0.5, index=[0], device=torch.device("cpu"))
    assert acc.counts.sum() == 2  # the two ignored pixels are not counted
    assert acc.counts[1, 16] == 1 and acc.counts[0, 16] == 1  # 0.4 / 0.5 = 0.8 -> bin 16


def test_traversability_counts_fill_one_accumulator_per_mask_array_in_one_pass():
    rng = np.random.default_rng(2)
    feats = rng.standard_normal((5, 32, 4, 6)).astype(np.float16)
    net = TravNet(num_classes=3, scale=0.5, tem_kernel=1)
    first = rng.integers(0, 3, (5, 4, 6)).astype(np.uint8)  # 0, 1, IGNORE
    second = np.where(first == 0, IGNORE, first).astype(np.uint8)
    cpu = torch.device("cpu")
    both = traversability_counts(net, feats, [first, second], c=0.7, index=[0, 2, 4], device=cpu)
    alone = [traversability_counts(net, feats, [m], c=0.7, index=[0, 2, 4], device=cpu)[0] for m in (first, second)]
    assert len(both) == 2
    for a, b in zip(both, alone):
        np.testing.assert_array_equal(a.counts, b.counts)
    assert both[1].counts[0].sum() == 0 < both[0].counts[0].sum()
    with pytest.raises(TypeError, match="a list of"):
        traversability_counts(net, feats, first, c=0.7, index=[0], device=cpu)


def _net_that_calls_plant_where_channel_0_is_positive() -> TravNet:
    net = TravNet(num_classes=3, scale=0.5, tem_kernel=1)
    with torch.no_grad():
        for classify in (net.decoder.head.classify, net.decoder.aux_head.classify):
            classify.weight.zero_()
            if classify.bias is not None:
                classify.bias.zero_()
        net.decoder.head.classify.weight[PLANT, 0] = 1.0  # plant logit = main feature 0
        net.decoder.head.classify.weight[1, 0] = -1.0
    return net


def test_tem_targets_plant_ignores_pixels_the_ssm_does_not_call_plant():
    net = _net_that_calls_plant_where_channel_0_is_positive()
    feats = np.zeros((1, 32, 2, 3), dtype=np.float16)
    feats[0, 0] = [[1, 1, -1], [-1, 1, -1]]  # plant where positive
    masks = np.array([[[1, 0, 1], [0, 0, 0]]], dtype=np.uint8)
    targets = tem_targets(net, feats, masks, "plant", torch.device("cpu"))
    assert targets.tolist() == [[[1, 0, IGNORE], [IGNORE, 0, IGNORE]]]
    np.testing.assert_array_equal(tem_targets(net, feats, masks, "all", torch.device("cpu")), masks)
    with pytest.raises(ValueError, match="unlabeled"):
        tem_targets(net, feats, masks, "leaves", torch.device("cpu"))
    with pytest.raises(ValueError, match="tem.unlabeled"):
        TemConfig(unlabeled="leaves")


def test_the_ssm_plant_mask_is_computed_once_and_shared():
    net = _net_that_calls_plant_where_channel_0_is_positive()
    feats = np.zeros((1, 32, 2, 3), dtype=np.float16)
    feats[0, 0] = [[1, 1, -1], [-1, 1, -1]]
    masks = np.array([[[1, 0, 1], [0, 0, 0]]], dtype=np.uint8)
    plant = ssm_plant_mask(net, feats, torch.device("cpu"))
    # given the caller's plant mask, the targets are those it computes itself
    np.testing.assert_array_equal(tem_targets(net, feats, masks, "plant", torch.device("cpu"), plant=plant),
                                  tem_targets(net, feats, masks, "plant", torch.device("cpu")))
    assert mask_plant_share(plant, masks) == pytest.approx(0.5)  # of the 2 mask pixels, (0, 0) is plant
    assert mask_plant_share(plant, np.zeros_like(masks)) is None


def test_train_tem_on_plant_targets_learns_from_the_counted_pixels_only(tmp_path):
    # Channel 1 marks 'leaf-like' pixels. Every positive is one; the counted unlabeled pixels are
    # half leaf-like, half not. Whatever the ignored pixels hold, the TEM must come out the same.
    rng = np.random.default_rng(0)
    n, h, w = 6, 8, 8
    leafy = rng.random((n, h, w)) < 0.5
    masks = np.where(leafy & (rng.random((n, h, w)) < 0.6), 1, 0).astype(np.uint8)
    outside = np.zeros((n, h, w), bool)
    outside[:, :, :3] = True
    masks[outside] = IGNORE
    cfg = TemConfig(epochs=40, batch_size=2, lr=0.05, lr_factor=1.0, patience=0, heldout_fraction=0.34, heldout_block=1,
                    loss="bce", negatives="none")
    results = []
    for k, outside_value in enumerate((1.0, -1.0)):
        feats = np.zeros((n, 32, h, w), dtype=np.float16)
        feats[:, 1] = leafy * 2.0 - 1.0
        feats[:, 1][outside] = outside_value
        torch.manual_seed(0)
        net = TravNet(num_classes=3, scale=0.5, tem_kernel=1)
        summary = train_tem(net, feats, masks, cfg, tmp_path / f"ckpt{k}", DistContext(0, 1, torch.device("cpu")))
        with torch.no_grad():
            g = torch.sigmoid(net.forward_tem(torch.from_numpy(feats.astype(np.float32))))[:, 0].numpy()
        results.append((net.tem.weight.detach().clone(), summary))
        inside = ~outside
        assert g[inside & leafy].mean() > g[inside & ~leafy].mean() + 0.3
        assert summary["c"] == pytest.approx(g[masks == 1].mean(), abs=0.1)
        assert summary["ignored_pixel_fraction"] == pytest.approx(3 / 8)
    torch.testing.assert_close(results[0][0], results[1][0])
    assert results[0][1]["c"] == pytest.approx(results[1][1]["c"])


def _calibration_config(frames):
    from trav_nav.training.config import apply_overrides, load_config

    return apply_overrides(load_config(), [f"calibration.frames={frames}", "tem.heldout_fraction=0.2", "tem.heldout_block=2"])


def test_calibration_frames_are_the_tems_held_out_blocks():
    # 20 frames in blocks of 2, every 5th block held out: frames 8, 9, 18, 19, the TEM's split
    from trav_nav.training.pipeline import calibration_frames

    targets = np.zeros((20, 2, 2), np.uint8)
    targets[:, 0, 0] = 1
    frames = calibration_frames(_calibration_config("heldout"), targets)
    assert frames.tolist() == [8, 9, 18, 19]
    assert frames.tolist() == split_blocks(20, 0.2, 2)[1].tolist()
    assert calibration_frames(_calibration_config("all"), targets).tolist() == list(range(20))


def test_calibration_frames_fall_back_on_every_frame_without_a_held_out_mask_pixel(caplog):
    from trav_nav.training.pipeline import calibration_frames

    targets = np.zeros((20, 2, 2), np.uint8)
    targets[:8, 0, 0] = 1  # no mask pixel in frames 8, 9, 18, 19
    with caplog.at_level("WARNING"):
        frames = calibration_frames(_calibration_config("heldout"), targets)
    assert frames.tolist() == list(range(20)) and "held-out" in caplog.text


def test_calibration_frames_setting_is_checked():
    from trav_nav.training.config import ConfigError, apply_overrides, load_config, validate_config

    validate_config(_calibration_config("heldout"))
    with pytest.raises(ConfigError, match="calibration.frames must be one of all, heldout"):
        validate_config(apply_overrides(load_config(), ["calibration.frames=train"]))
