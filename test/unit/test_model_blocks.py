"""Shapes and strides of the network blocks (ESPNetv2 layers, EESP, decoder)."""

import pytest
import torch

from trav_nav.model.decoder import EffPWConv, EffPyrPool, PyramidStage, SegmentationDecoder
from trav_nav.model.eesp import EESP, StridedEESP, branch_dilations
from trav_nav.model.espnetv2 import SCALES, ESPNetv2Encoder, scale_kwargs
from trav_nav.model.layers import BR, CB, CBR


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """One torch thread: these tiny tensors gain nothing from two, and two OpenMP threads
    stall badly when other processes share the 2 cores."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_conv_helpers_shapes_and_grouping():
    x = torch.randn(2, 8, 9, 11)
    assert CBR(8, 12, 3)(x).shape == (2, 12, 9, 11)
    assert CBR(8, 12, 3, stride=2)(x).shape == (2, 12, 5, 6)
    assert CB(8, 4, 1, groups=4)(x).shape == (2, 4, 9, 11)
    assert CB(8, 4, 1, groups=4)[0].weight.shape == (4, 2, 1, 1)
    assert BR(8)(x).shape == x.shape
    with pytest.raises(ValueError, match="divisible by groups"):
        CBR(6, 8, 1, groups=4)


def test_pyramid_merge_order_is_concat_then_channel_shuffle():
    pyr = EffPyrPool(8, 4, projection=3, scales=(2.0, 1.0), last=True)
    seen = {}
    pyr.merge.register_forward_pre_hook(lambda m, args: seen.setdefault("x", args[0]))
    x = torch.randn(1, 8, 6, 7)
    pyr(x)
    stages = [s(pyr.project(x)) for s in pyr.stages]
    # ShuffleNet's shuffle of cat(stages) with 2 groups: view (2, 3) -> transpose -> (3, 2)
    reference = torch.cat(stages, 1).view(1, 2, 3, 6, 7).transpose(1, 2).reshape(1, 6, 6, 7)
    torch.testing.assert_close(seen["x"], reference)


@pytest.mark.parametrize("limit, expected", [(13, [1, 2, 3, 4]), (11, [1, 2, 3, 4]), (9, [1, 2, 3, 4]), (7, [1, 1, 2, 3]),
                                             (5, [1, 1, 1, 2])])
def test_eesp_branch_dilations_follow_receptive_field_limit(limit, expected):
    assert branch_dilations(4, limit) == expected


def test_eesp_shapes_residual_and_stride():
    x = torch.randn(2, 16, 12, 10)
    unit = EESP(16, 16, stride=1, branches=4, receptive_field_limit=7)
    assert unit.residual and len(unit.branches) == 4
    assert [b.dilation[0] for b in unit.branches] == [1, 1, 2, 3]
    assert all(b.groups == 4 for b in unit.branches)  # depth-wise on out/K = 4 channels
    assert unit(x).shape == (2, 16, 12, 10)
    down = EESP(16, 16, stride=2)
    assert not down.residual and down(x).shape == (2, 16, 6, 5)
    with pytest.raises(ValueError, match="divisible"):
        EESP(16, 10)


def test_strided_eesp_halves_size_and_uses_the_image():
    torch.manual_seed(0)
    unit = StridedEESP(16, 32, branches=4, receptive_field_limit=13).eval()
    x = torch.randn(1, 16, 13, 9)
    image = torch.randn(1, 3, 7, 5)
    out = unit(x, image)
    assert out.shape == (1, 32, 7, 5)
    assert not torch.allclose(out, unit(x, image + 1.0))  # input reinforcement reaches the output
    with pytest.raises(ValueError, match="out_channels > in_channels"):
        StridedEESP(16, 16)


def test_effpwconv_and_effpyrpool_shapes():
    x = torch.randn(2, 24, 7, 9)
    assert EffPWConv(24, 36).expand[0].groups == 12
    assert EffPWConv(24, 36)(x).shape == (2, 36, 7, 9)
    pyr = EffPyrPool(24, 5, projection=16, last=True)
    out, features = pyr.forward_features(x)
    assert out.shape == (2, 5, 7, 9) and features.shape == (2, 16, 7, 9)
    assert pyr.classify.bias is not None and isinstance(pyr.br, torch.nn.Identity)
    assert EffPyrPool(24, 8)(x).shape == (2, 8, 7, 9)
    for scale in (2.0, 1.5, 1.0, 0.5, 0.1):
        assert PyramidStage(16, scale)(features).shape == features.shape


@pytest.mark.parametrize("scale", sorted(SCALES))
def test_encoder_levels_strides_and_channels(scale):
    enc = ESPNetv2Encoder.from_scale(scale)
    feats = enc(torch.randn(1, 3, 32, 48))
    channels = scale_kwargs(scale)["channels"]
    for level, stride, ch in zip(feats, (2, 4, 8, 16), channels):
        assert level.shape == (1, ch, 32 // stride, 48 // stride)


def test_encoder_at_s2_matches_the_authors_configuration():
    enc = ESPNetv2Encoder.from_scale(2.0)
    assert enc.channels == [32, 128, 256, 512]
    assert (len(enc.level2), len(enc.level3), len(enc.level4)) == (0, 3, 7)
    assert [b.dilation[0] for b in enc.level2_0.eesp.branches] == [1, 2, 3, 4]
    assert [b.dilation[0] for b in enc.level4[0].branches] == [1, 1, 2, 3]
    with pytest.raises(ValueError, match="unsupported ESPNetv2 scale"):
        scale_kwargs(0.75)


def test_encoder_handles_sizes_not_divisible_by_16():
    feats = ESPNetv2Encoder.from_scale(0.5)(torch.randn(1, 3, 37, 50))
    assert [tuple(f.shape[2:]) for f in feats] == [(19, 25), (10, 13), (5, 7), (3, 4)]


def test_decoder_output_strides_and_widths():
    channels = scale_kwargs(0.5)["channels"]
    dec = SegmentationDecoder(channels, num_classes=3)
    levels = [torch.randn(1, c, 64 // s, 96 // s) for c, s in zip(channels, (2, 4, 8, 16))]
    out = dec(*levels)
    assert out.main_logits.shape == (1, 3, 32, 48) and out.main_features.shape == (1, 16, 32, 48)
    assert out.aux_logits.shape == (1, 3, 16, 24) and out.aux_features.shape == (1, 16, 16, 24)
    assert dec.pyr16.classify.out_channels == 64 and dec.pyr8.classify.out_channels == 48
    assert dec.pyr4.classify.out_channels == 32 and dec.aux_head.project[0].in_channels == 32
