"""Fixtures shared by the unit tests."""

import pytest


def _trained_like_net(seed=0, scale=0.5):
    """A TravNet (3 classes, eval mode) with non-trivial batch-norm statistics and PReLU slopes,
    as after training: folding or saving a freshly initialised one would hide mistakes."""
    import torch

    from trav_nav.model.network import TravNet

    torch.manual_seed(seed)
    net = TravNet(num_classes=3, scale=scale, tem_kernel=3)
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.2, 0.2)
                m.running_var.uniform_(0.5, 2.0)
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.2, 0.2)
            elif isinstance(m, torch.nn.PReLU):
                m.weight.uniform_(0.0, 0.5)
    return net.eval()


@pytest.fixture(scope="session")
def trained_like_net():
    """``trained_like_net(seed=0, scale=0.5)`` -> a new network (see :func:`_trained_like_net`)."""
    return _trained_like_net
