"""Convolution building blocks of ESPNetv2 (Mehta et al., "ESPNetv2: A Light-weight, Power
Efficient, and General Purpose Convolutional Neural Network", CVPR 2019).

Every layer works on (B, C, H, W) float32 tensors. Convolutions have no bias because a batch
norm follows; batch norms use eps = 1e-3 as in ESPNetv2; activations are channel-wise PReLU.

- :class:`CBR`: conv -> batch norm -> PReLU
- :class:`CB`: conv -> batch norm
- :class:`BR`: batch norm -> PReLU
"""

from torch import nn

BN_EPS = 1e-3


def same_padding(kernel_size: int, dilation: int = 1) -> int:
    """Padding that keeps the spatial size of a stride-1 conv (odd kernels)."""
    return (kernel_size - 1) // 2 * dilation


def conv2d(in_channels: int, out_channels: int, kernel_size: int, stride: int = 1, groups: int = 1,
           dilation: int = 1, bias: bool = False) -> nn.Conv2d:
    """A (possibly grouped, dilated) conv with "same" padding; stride 2 halves H and W (rounding up)."""
    if in_channels % groups or out_channels % groups:
        raise ValueError(f"channels {in_channels}->{out_channels} are not divisible by groups={groups}")
    return nn.Conv2d(in_channels, out_channels, kernel_size, stride=stride, padding=same_padding(kernel_size, dilation),
                     dilation=dilation, groups=groups, bias=bias)


class CBR(nn.Sequential):
    """Conv (no bias) -> BatchNorm -> PReLU. (B, in, H, W) -> (B, out, H/stride, W/stride)."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, stride: int = 1, groups: int = 1,
                 dilation: int = 1) -> None:
        super().__init__(
            conv2d(in_channels, out_channels, kernel_size, stride, groups, dilation),
            nn.BatchNorm2d(out_channels, eps=BN_EPS),
            nn.PReLU(out_channels),
        )


class CB(nn.Sequential):
    """Conv (no bias) -> BatchNorm. (B, in, H, W) -> (B, out, H/stride, W/stride)."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, stride: int = 1, groups: int = 1,
                 dilation: int = 1) -> None:
        super().__init__(
            conv2d(in_channels, out_channels, kernel_size, stride, groups, dilation),
            nn.BatchNorm2d(out_channels, eps=BN_EPS),
        )


class BR(nn.Sequential):
    """BatchNorm -> PReLU; keeps the shape (B, C, H, W)."""

    def __init__(self, channels: int) -> None:
        super().__init__(nn.BatchNorm2d(channels, eps=BN_EPS), nn.PReLU(channels))
