"""The Extremely Efficient Spatial Pyramid (EESP) unit and its strided variant with input
reinforcement, from Mehta et al., "ESPNetv2: A Light-weight, Power Efficient, and General
Purpose Convolutional Neural Network", CVPR 2019.

EESP: a grouped 1x1 projection to ``out/K`` channels, K depth-wise 3x3 branches with growing
dilation (their effective kernel sizes 3, 5, 7, ... capped by a receptive-field limit),
hierarchical feature fusion (each branch adds the previous one), concatenation, batch norm +
PReLU, a grouped 1x1 expansion, a residual connection when shapes match, and PReLU.

Strided EESP (:class:`StridedEESP`): halves H and W; concatenates an average-pooled copy of
its input with a stride-2 EESP (without residual) and reinforces the result with the input
image average-pooled to the same size, modelled by a 3x3 CBR and a 1x1 CB (ESPNetv2's long
shortcut from the image to every down-sampling unit), then PReLU.
"""

from typing import List

import torch
from torch import nn

from trav_nav.model.layers import BR, CB, CBR, conv2d


def branch_dilations(branches: int, receptive_field_limit: int) -> List[int]:
    """Dilations of the K depth-wise 3x3 branches of an EESP unit, in increasing order.

    Branch i has effective kernel 3 + 2i, or 3 if that exceeds ``receptive_field_limit``;
    dilation = (kernel - 1) / 2. E.g. K=4, limit 13 -> [1, 2, 3, 4]; limit 7 -> [1, 1, 2, 3].
    """
    sizes = sorted(3 + 2 * i if 3 + 2 * i <= receptive_field_limit else 3 for i in range(branches))
    return [(k - 1) // 2 for k in sizes]


class EESP(nn.Module):
    """EESP unit. (B, in, H, W) float32 -> (B, out, H/stride, W/stride).

    Args:
        in_channels, out_channels: channel counts; both divisible by ``branches``.
        stride: 1 or 2. With stride 2 (``residual=False`` then) the unit returns the expanded
            features before the activation, for :class:`StridedEESP` to concatenate.
        branches: K, the number of parallel dilated branches (4 in ESPNetv2).
        receptive_field_limit: largest effective kernel size of a branch (see :func:`branch_dilations`).
    """

    def __init__(self, in_channels: int, out_channels: int, stride: int = 1, branches: int = 4,
                 receptive_field_limit: int = 7) -> None:
        super().__init__()
        if out_channels % branches:
            raise ValueError(f"EESP out_channels={out_channels} must be divisible by branches={branches}")
        if stride not in (1, 2):
            raise ValueError(f"EESP stride must be 1 or 2, got {stride}")
        width = out_channels // branches
        self.stride = stride
        self.proj = CBR(in_channels, width, 1, groups=branches)
        self.branches = nn.ModuleList(
            conv2d(width, width, 3, stride=stride, groups=width, dilation=d)
            for d in branch_dilations(branches, receptive_field_limit)
        )
        self.br_after_cat = BR(out_channels)
        self.expand = CB(out_channels, out_channels, 1, groups=branches)
        self.strided = stride == 2
        self.residual = stride == 1 and in_channels == out_channels
        self.act = nn.Identity() if self.strided else nn.PReLU(out_channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        projected = self.proj(x)
        outputs: List[torch.Tensor] = []
        previous = torch.empty(0)
        for i, branch in enumerate(self.branches):
            out = branch(projected)
            if i > 0:
                out = out + previous  # hierarchical feature fusion
            outputs.append(out)
            previous = out
        expanded = self.expand(self.br_after_cat(torch.cat(outputs, 1)))
        if self.strided:
            return expanded
        if self.residual:
            expanded = expanded + x
        return self.act(expanded)


class StridedEESP(nn.Module):
    """Strided EESP with input reinforcement: halves H and W, in -> out channels.

    ``forward(x, image)``: x (B, in, H, W); image (B, 3, H/2, W/2), the network input
    average-pooled (3x3, stride 2, pad 1, repeatedly) to the output size.
    Returns (B, out, ceil(H/2), ceil(W/2)).
    """

    def __init__(self, in_channels: int, out_channels: int, branches: int = 4, receptive_field_limit: int = 9,
                 image_channels: int = 3) -> None:
        super().__init__()
        if out_channels <= in_channels:
            raise ValueError(f"StridedEESP needs out_channels > in_channels, got {in_channels}->{out_channels}")
        self.pool = nn.AvgPool2d(3, stride=2, padding=1)
        self.eesp = EESP(in_channels, out_channels - in_channels, stride=2, branches=branches,
                         receptive_field_limit=receptive_field_limit)
        self.reinforce = nn.Sequential(CBR(image_channels, image_channels, 3), CB(image_channels, out_channels, 1))
        self.act = nn.PReLU(out_channels)

    def forward(self, x: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
        out = torch.cat([self.pool(x), self.eesp(x)], 1)
        return self.act(out + self.reinforce(image))
