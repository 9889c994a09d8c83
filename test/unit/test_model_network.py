"""TravNet: outputs, fused logits, TEM on detached features, parameter groups, the inference optimisations."""

import pytest
import torch

from trav_nav.model.network import DeployModel, NetOutput, TravNet


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """One torch thread: these tiny tensors gain nothing from two, and two OpenMP threads
    stall badly when other processes share the 2 cores."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def net():
    torch.manual_seed(0)
    return TravNet(num_classes=3, scale=0.5).eval()


def test_output_shapes_and_fusion(net):
    x = torch.randn(2, 3, 48, 64)
    with torch.no_grad():
        out = net(x)
    assert isinstance(out, NetOutput)
    assert out.main_logits.shape == out.aux_logits.shape == out.fused.shape == (2, 3, 48, 64)
    assert out.tem_logit.shape == (2, 1, 48, 64) and out.features.shape == (2, 32, 48, 64)
    torch.testing.assert_close(out.fused, out.main_logits + 0.5 * out.aux_logits)
    torch.testing.assert_close(net.forward_tem(out.features), out.tem_logit)


@pytest.mark.parametrize("k", [1, 3])
def test_tem_kernel(k):
    net = TravNet(scale=0.5, tem_kernel=k)
    assert net.tem.kernel_size == (k, k) and net.tem.in_channels == 32 and net.tem.out_channels == 1
    assert net.forward_tem(torch.randn(1, 32, 8, 10)).shape == (1, 1, 8, 10)
    with pytest.raises(ValueError, match="tem_kernel"):
        TravNet(scale=0.5, tem_kernel=5)


def test_tem_hidden_layer_is_a_pixelwise_mlp_before_the_conv():
    torch.manual_seed(0)
    net = TravNet(scale=0.5, tem_kernel=1, tem_hidden=4).eval()
    first, out_conv = net.tem[0], net.tem[2]
    assert (first.in_channels, first.out_channels, first.kernel_size) == (32, 4, (1, 1))
    assert (out_conv.in_channels, out_conv.out_channels) == (4, 1)
    f = torch.randn(2, 32, 5, 7)
    with torch.no_grad():
        hidden = torch.relu(torch.einsum("hc,bcyx->bhyx", first.weight[:, :, 0, 0], f) + first.bias[:, None, None])
        expected = torch.einsum("h,bhyx->byx", out_conv.weight[0, :, 0, 0], hidden)[:, None] + out_conv.bias
        torch.testing.assert_close(net.forward_tem(f), expected, rtol=0, atol=1e-5)
    assert net.config()["tem_hidden"] == 4 and TravNet(**net.config()).config() == net.config()
    assert TravNet(scale=0.5).config()["tem_hidden"] == 0  # the paper's TEM
    for bad in (-1, 2.5, True):
        with pytest.raises(ValueError, match="tem_hidden"):
            TravNet(scale=0.5, tem_hidden=bad)


def test_set_tem_keeps_the_ssm_and_replaces_only_the_head():
    torch.manual_seed(0)
    net = TravNet(scale=0.5)
    ssm = {k: v.clone() for k, v in net.state_dict().items() if not k.startswith("tem.")}
    net.set_tem(3, 8)
    assert net.config()["tem_hidden"] == 8 and len(list(net.tem_parameters())) == 4
    after = net.state_dict()
    assert all(torch.equal(after[k], v) for k, v in ssm.items())
    assert sorted(k for k in after if k.startswith("tem.")) == ["tem.0.bias", "tem.0.weight", "tem.2.bias", "tem.2.weight"]


def test_backward_reaches_ssm_from_segmentation_but_not_from_tem():
    torch.manual_seed(0)
    net = TravNet(scale=0.5).train()
    out = net(torch.randn(2, 3, 32, 48))
    out.tem_logit.sum().backward()
    assert all(p.grad is None for p in net.ssm_parameters())  # features are detached
    assert all(p.grad is not None for p in net.tem_parameters())
    out = net(torch.randn(2, 3, 32, 48))
    out.fused.logsumexp(1).mean().backward()
    grads = [p.grad for p in net.ssm_parameters()]
    assert all(g is not None for g in grads) and any(g.abs().sum() > 0 for g in grads)


def test_parameter_groups_partition_and_freeze():
    net = TravNet(scale=0.5).train()
    ssm, tem = list(net.ssm_parameters()), list(net.tem_parameters())
    assert len(ssm) + len(tem) == len(list(net.parameters()))
    net.freeze_ssm()
    assert not any(p.requires_grad for p in ssm) and all(p.requires_grad for p in tem)
    assert not net.encoder.training and not net.decoder.training


def test_folding_batch_norms_keeps_outputs_and_refuses_training_mode(trained_like_net):
    import copy

    from trav_nav.model.runtime import fold_batch_norms

    net = trained_like_net(seed=1)
    folded = copy.deepcopy(net)
    n_bn = sum(isinstance(m, torch.nn.BatchNorm2d) for m in net.modules())
    n = fold_batch_norms(folded)
    left = sum(isinstance(m, torch.nn.BatchNorm2d) for m in folded.modules())
    assert n > 0 and left == n_bn - n  # the batch norms after a PReLU-less conv are folded; BR's stay
    x = torch.randn(1, 3, 40, 56)
    with torch.no_grad():
        ref, got = net(x), folded(x)
    for a, b in zip(ref, got):
        torch.testing.assert_close(a, b, rtol=0, atol=1e-5)
    with pytest.raises(ValueError, match="eval mode"):
        fold_batch_norms(copy.deepcopy(net).train())


def test_deploy_model_normalises_and_calibrates(net):
    deploy = DeployModel(net, c=0.5, fast=False).eval()
    image = torch.randint(0, 256, (1, 3, 32, 48), dtype=torch.uint8)
    with torch.no_grad():
        probs, trav = deploy(image)
        mean = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
        std = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)
        out = net((image.float() / 255.0 - mean) / std)
    torch.testing.assert_close(probs, torch.softmax(out.fused, 1), rtol=0, atol=1e-5)
    torch.testing.assert_close(trav, torch.clamp(torch.sigmoid(out.tem_logit) / 0.5, 0, 1), rtol=0, atol=1e-5)
    with pytest.raises(ValueError, match="c must be"):
        DeployModel(net, c=0.0)


@pytest.mark.parametrize("k, hidden", [(1, 0), (3, 0), (1, 6), (3, 6)])
def test_deploy_fast_path_equals_reference_forward(k, hidden):
    torch.manual_seed(1)
    net = TravNet(scale=0.5, tem_kernel=k, tem_hidden=hidden).eval()
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_var.uniform_(0.5, 2.0)
                m.bias.uniform_(-0.5, 0.5)
        for conv in [m for m in net.tem.modules() if isinstance(m, torch.nn.Conv2d)]:
            conv.weight.normal_(0.0, 1.0)
            conv.bias.normal_(0.0, 0.5)  # the hidden layer's bias: some units off, some on, everywhere
        x = torch.randn(2, 3, 37, 61)  # sizes not divisible by 16 (resizes are not 2x)
        out = net(x)
        fused, tem = net.forward_deploy(x)
    assert out.tem_logit.abs().max() > 0.1
    torch.testing.assert_close(fused, out.fused, rtol=0, atol=1e-5)
    torch.testing.assert_close(tem, out.tem_logit, rtol=0, atol=1e-5)


def test_dilating_grouped_pointwise_convs_keeps_outputs(net):
    import copy

    from trav_nav.model.runtime import route_grouped_pointwise_to_onednn

    routed = copy.deepcopy(net)
    assert route_grouped_pointwise_to_onednn(routed) > 0
    assert routed.encoder.level3[0].proj[0].dilation == (2, 2) and routed.encoder.level1[0].dilation == (1, 1)
    x = torch.randn(1, 3, 32, 48)
    with torch.no_grad():
        for a, b in zip(net(x), routed(x)):
            torch.testing.assert_close(a, b, rtol=0, atol=1e-5)


@pytest.mark.parametrize("cin,cout,k,stride,dilation,bias", [(80, 16, 3, 1, 1, True), (12, 4, 3, 2, 2, False), (6, 3, 5, 1, 1, True)])
def test_depthwise_group_sum_equals_the_grouped_conv(cin, cout, k, stride, dilation, bias):
    from trav_nav.model.runtime import DepthwiseGroupSum

    torch.manual_seed(0)
    conv = torch.nn.Conv2d(cin, cout, k, stride=stride, padding=k // 2 * dilation, dilation=dilation, groups=cout, bias=bias)
    x = torch.randn(2, cin, 23, 31)
    with torch.no_grad():
        ref = conv(x)
        got = DepthwiseGroupSum(conv)(x)
        got_nhwc = DepthwiseGroupSum(conv)(x.contiguous(memory_format=torch.channels_last))
    assert got.shape == ref.shape
    torch.testing.assert_close(got, ref, rtol=0, atol=1e-5)
    torch.testing.assert_close(got_nhwc, ref, rtol=0, atol=1e-5)


def test_depthwise_group_sum_refuses_other_convs():
    from trav_nav.model.runtime import DepthwiseGroupSum

    for conv in (torch.nn.Conv2d(8, 8, 3, groups=8), torch.nn.Conv2d(8, 4, 3, groups=2), torch.nn.Conv2d(8, 4, 3)):
        with pytest.raises(ValueError, match="one output per group"):
            DepthwiseGroupSum(conv)


def test_grouped_convs_rewritten_in_the_network_keep_its_outputs(trained_like_net):
    import copy

    from trav_nav.model.runtime import DepthwiseGroupSum, fold_batch_norms, grouped_convs_as_depthwise_sums

    net = trained_like_net(seed=2)
    fold_batch_norms(net)
    rewritten = copy.deepcopy(net)
    # ESPNetv2's pyramid merges (5 pyramids, 5 inputs per group) and the 256 -> 64 level-3 merge at scale 2
    n = grouped_convs_as_depthwise_sums(rewritten)
    assert n == sum(isinstance(m, DepthwiseGroupSum) for m in rewritten.modules()) and n >= 5
    assert isinstance(rewritten.decoder.head.merge[1][0], DepthwiseGroupSum)
    assert not any(isinstance(m, torch.nn.Conv2d) and 1 < m.groups == m.out_channels < m.in_channels
                   and m.kernel_size != (1, 1) for m in rewritten.modules())
    x = torch.randn(1, 3, 40, 56)
    with torch.no_grad():
        for a, b in zip(net(x), rewritten(x)):
            torch.testing.assert_close(a, b, rtol=0, atol=1e-4)


def test_classify_features_gives_the_fused_logits():
    torch.manual_seed(0)
    net = TravNet(num_classes=3, scale=0.5).eval()
    with torch.no_grad():
        out = net(torch.randn(1, 3, 64, 96))
        torch.testing.assert_close(net.classify_features(out.features), out.fused, atol=1e-4, rtol=1e-4)
