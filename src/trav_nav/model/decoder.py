"""The ESPNetv2 segmentation decoder: Efficient point-wise convolution (EffPWConv) and
Efficient pyramid pooling (EffPyrPool), from Mehta et al., "ESPNetv2: A Light-weight, Power
Efficient, and General Purpose Convolutional Neural Network", CVPR 2019, with the auxiliary
branch of Matsuzaki et al. 2022 (IEEE Access) used for uncertainty estimation.

Decoder (channels at every scale; strides relative to the input image):

- EffPyrPool(level4 -> 64) at stride 16; bilinear x2, + EffPWConv(level3 -> 64), BR
- EffPyrPool(64 -> 48) at stride 8;      bilinear x2, + EffPWConv(level2 -> 48), BR
- EffPyrPool(48 -> 32) at stride 4;      bilinear x2, + EffPWConv(level1 -> 32), BR
- EffPyrPool(32 -> C) at stride 2 (main logits), and, on the stride-4 output,
  the auxiliary EffPyrPool(32 -> C) at stride 4 (aux logits).

All pyramids project to 16 channels, so each classifier sees 16-channel features; those of
the main and auxiliary heads are what the traversability module (TEM) consumes.
Upsampling is bilinear with ``align_corners=True`` to the skip feature's size.
"""

import math
from typing import List, NamedTuple, Sequence, Tuple

import torch
import torch.nn.functional as F
from torch import nn

from trav_nav.model.layers import BR, CBR

PYRAMID_SCALES: Tuple[float, ...] = (2.0, 1.5, 1.0, 0.5, 0.1)
PROJECTION_WIDTH = 16
DECODER_WIDTHS: Tuple[int, int, int] = (64, 48, 32)
MIN_PYRAMID_SIZE = 5


class EffPWConv(nn.Module):
    """Efficient point-wise convolution: a grouped 3x3 CBR (groups = gcd(in, out)) gated per
    channel by sigmoid(grouped 1x1 conv of the global average). (B, in, H, W) -> (B, out, H, W)."""

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__()
        groups = math.gcd(in_channels, out_channels)
        self.gate = nn.Sequential(
            nn.AdaptiveAvgPool2d(1),
            nn.Conv2d(in_channels, out_channels, 1, groups=groups, bias=False),
            nn.Sigmoid(),
        )
        self.expand = CBR(in_channels, out_channels, 3, groups=groups)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.expand(x) * self.gate(x)


class PyramidStage(nn.Module):
    """One pyramid level: resample (B, C, H, W) to ``scale`` x size (at least 5 px), a
    depth-wise 3x3 conv, resample back to (H, W). Up-sampling is bilinear, down-sampling is
    adaptive average pooling."""

    def __init__(self, channels: int, scale: float) -> None:
        super().__init__()
        self.scale = float(scale)
        self.min_size = MIN_PYRAMID_SIZE
        self.conv = nn.Conv2d(channels, channels, 3, padding=1, groups=channels, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[2], x.shape[3]
        hs = max(int(math.ceil(h * self.scale)), self.min_size)
        ws = max(int(math.ceil(w * self.scale)), self.min_size)
        if self.scale < 1.0:
            y = self.conv(pool_to(x, hs, ws))
            return F.interpolate(y, size=(h, w), mode="bilinear", align_corners=True)
        if self.scale > 1.0:
            y = self.conv(F.interpolate(x, size=(hs, ws), mode="bilinear", align_corners=True))
            return pool_to(y, h, w)
        return self.conv(x)


def pool_to(x: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """Adaptive average pooling of (B, C, H, W) to (B, C, h, w); a plain (faster) average
    pooling with the same result where H, W are multiples of h, w."""
    if x.shape[2] % h == 0 and x.shape[3] % w == 0:
        k = [x.shape[2] // h, x.shape[3] // w]
        return F.avg_pool2d(x, k, k)
    return F.adaptive_avg_pool2d(x, (h, w))


class EffPyrPool(nn.Module):
    """Efficient pyramid pooling. (B, in, H, W) -> (B, out, H, W).

    1x1 CBR projection to ``projection`` (P) channels, :data:`PYRAMID_SCALES` depth-wise
    pyramid stages, concatenation + channel shuffle, BR, grouped 3x3 CBR (P groups) back to P
    channels (the *features*), then a 1x1 conv to ``out`` channels (followed by BR unless
    ``last``: a classifier head has a biased 1x1 conv and nothing after it).

    ESPNetv2 applies BR before the shuffle; a per-channel BR commutes with a channel
    permutation, so we build the shuffled order directly (channel p * n + j = stage j's
    channel p, one copy instead of two) and apply BR after it: the same function family.
    """

    def __init__(self, in_channels: int, out_channels: int, projection: int = PROJECTION_WIDTH,
                 scales: Sequence[float] = PYRAMID_SCALES, last: bool = False) -> None:
        super().__init__()
        n = len(scales)
        self.project = CBR(in_channels, projection, 1)
        self.stages = nn.ModuleList(PyramidStage(projection, s) for s in scales)
        self.merge = nn.Sequential(BR(projection * n), CBR(projection * n, projection, 3, groups=projection))
        self.classify = nn.Conv2d(projection, out_channels, 1, bias=last)
        self.br = nn.Identity() if last else BR(out_channels)
        self.feature_channels = projection

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """The pre-classifier features (B, projection, H, W)."""
        x = self.project(x)
        pyramid: List[torch.Tensor] = []
        for stage in self.stages:
            pyramid.append(stage(x))
        # (B, P * n, H, W) with the stage index fastest, built in (B, H, W, C) order so that the
        # result is channels-last (the fast layout of the convolutions) for any input layout
        shuffled = torch.stack([t.permute(0, 2, 3, 1) for t in pyramid], 4).flatten(3).permute(0, 3, 1, 2)
        return self.merge(shuffled)

    def forward_features(self, x: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """Return (output (B, out, H, W), features (B, projection, H, W))."""
        features = self.features(x)
        return self.br(self.classify(features)), features

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.forward_features(x)[0]


class DecoderOutput(NamedTuple):
    """main_logits (B, C, H/2, W/2), main_features (B, 16, H/2, W/2),
    aux_logits (B, C, H/4, W/4), aux_features (B, 16, H/4, W/4)."""

    main_logits: torch.Tensor
    main_features: torch.Tensor
    aux_logits: torch.Tensor
    aux_features: torch.Tensor


def upsample_to(x: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """Bilinear (align_corners=True) resize of x to the spatial size of ``like``."""
    return F.interpolate(x, size=(like.shape[2], like.shape[3]), mode="bilinear", align_corners=True)


class SegmentationDecoder(nn.Module):
    """Decoder with auxiliary head. ``forward(l1, l2, l3, l4)`` takes the encoder levels
    (strides 2, 4, 8, 16; channels ``encoder_channels``) and returns :class:`DecoderOutput`."""

    def __init__(self, encoder_channels: Sequence[int], num_classes: int, widths: Sequence[int] = DECODER_WIDTHS,
                 projection: int = PROJECTION_WIDTH) -> None:
        super().__init__()
        c1, c2, c3, c4 = encoder_channels
        w16, w8, w4 = widths
        self.pyr16 = EffPyrPool(c4, w16, projection)
        self.merge8 = EffPWConv(c3, w16)
        self.br8 = BR(w16)
        self.pyr8 = EffPyrPool(w16, w8, projection)
        self.merge4 = EffPWConv(c2, w8)
        self.br4 = BR(w8)
        self.pyr4 = EffPyrPool(w8, w4, projection)
        self.merge2 = EffPWConv(c1, w4)
        self.br2 = BR(w4)
        self.head = EffPyrPool(w4, num_classes, projection, last=True)
        self.aux_head = EffPyrPool(w4, num_classes, projection, last=True)

    def stride4_output(self, l2: torch.Tensor, l3: torch.Tensor, l4: torch.Tensor) -> torch.Tensor:
        """The 32-channel decoder output at stride 4 (input of the auxiliary head)."""
        x = self.pyr16(l4)
        x = self.pyr8(self.br8(upsample_to(x, l3) + self.merge8(l3)))
        return self.pyr4(self.br4(upsample_to(x, l2) + self.merge4(l2)))

    def pyramid_input(self, l1: torch.Tensor, x4: torch.Tensor) -> torch.Tensor:
        """The stride-2 input of the main head: stride-4 output upsampled + EffPWConv(level1), BR."""
        return self.br2(upsample_to(x4, l1) + self.merge2(l1))

    def forward(self, l1: torch.Tensor, l2: torch.Tensor, l3: torch.Tensor, l4: torch.Tensor) -> DecoderOutput:
        x4 = self.stride4_output(l2, l3, l4)
        main_logits, main_features = self.head.forward_features(self.pyramid_input(l1, x4))
        aux_logits, aux_features = self.aux_head.forward_features(x4)
        return DecoderOutput(main_logits, main_features, aux_logits, aux_features)
