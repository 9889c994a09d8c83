"""The ESPNetv2 encoder without its level 5 (Mehta et al., "ESPNetv2: A Light-weight, Power
Efficient, and General Purpose Convolutional Neural Network", CVPR 2019), as used for
segmentation by Matsuzaki et al. 2022.

Levels (strides relative to the input, channels at s = 2.0):

==========  ======  ========  ==============================================
level       stride  channels  layers
==========  ======  ========  ==============================================
1           2       32        3x3 CBR, stride 2
2           4       128       StridedEESP (limit 13)
3           8       256       StridedEESP (limit 11) + 3 x EESP (limit 9)
4           16      512       StridedEESP (limit 9) + 7 x EESP (limit 7)
==========  ======  ========  ==============================================

Repetitions [0, 3, 7, 3] (level 2, 3, 4, 5; level 5 is dropped), K = 4 branches everywhere.
The channels for other scales s come from ESPNetv2's rule: base = ceil(int(32 s) / K) * K,
level 1 = min(base, 32), level i = base * 2^(i-1); see :data:`SCALES`.
"""

from typing import Dict, List, NamedTuple, Tuple

import torch
from torch import nn

from trav_nav.model.eesp import EESP, StridedEESP
from trav_nav.model.layers import CBR

#: Variants of the encoder as small dicts of kwargs for :class:`ESPNetv2Encoder`.
SCALES: Dict[float, Dict[str, Tuple[int, ...]]] = {
    0.5: {"channels": (16, 32, 64, 128)},
    1.0: {"channels": (32, 64, 128, 256)},
    1.5: {"channels": (32, 96, 192, 384)},
    2.0: {"channels": (32, 128, 256, 512)},
}
REPETITIONS: Tuple[int, int, int] = (0, 3, 7)  # EESP units after the strided unit of levels 2, 3, 4
RECEPTIVE_FIELD_LIMITS: Tuple[int, int, int, int, int] = (13, 11, 9, 7, 5)
BRANCHES = 4


def scale_kwargs(scale: float) -> Dict[str, Tuple[int, ...]]:
    """The kwargs of the encoder for width scale ``scale`` (one of :data:`SCALES`)."""
    try:
        return dict(SCALES[float(scale)])
    except KeyError:
        raise ValueError(f"unsupported ESPNetv2 scale {scale!r}; choose one of {sorted(SCALES)}") from None


class EncoderFeatures(NamedTuple):
    """Encoder outputs: level1 (B, c1, H/2, W/2), level2 (B, c2, H/4, W/4),
    level3 (B, c3, H/8, W/8), level4 (B, c4, H/16, W/16) (sizes rounded up)."""

    level1: torch.Tensor
    level2: torch.Tensor
    level3: torch.Tensor
    level4: torch.Tensor


class ESPNetv2Encoder(nn.Module):
    """ESPNetv2 levels 1-4. Input (B, 3, H, W) normalized float32 -> :class:`EncoderFeatures`."""

    def __init__(self, channels: Tuple[int, ...] = SCALES[2.0]["channels"], branches: int = BRANCHES) -> None:
        super().__init__()
        c1, c2, c3, c4 = channels
        lim = RECEPTIVE_FIELD_LIMITS
        self.channels: List[int] = [c1, c2, c3, c4]
        self.level1 = CBR(3, c1, 3, stride=2)
        self.level2_0 = StridedEESP(c1, c2, branches, lim[0])
        self.level2 = nn.Sequential(*[EESP(c2, c2, 1, branches, lim[1]) for _ in range(REPETITIONS[0])])
        self.level3_0 = StridedEESP(c2, c3, branches, lim[1])
        self.level3 = nn.Sequential(*[EESP(c3, c3, 1, branches, lim[2]) for _ in range(REPETITIONS[1])])
        self.level4_0 = StridedEESP(c3, c4, branches, lim[2])
        self.level4 = nn.Sequential(*[EESP(c4, c4, 1, branches, lim[3]) for _ in range(REPETITIONS[2])])
        self.image_pool = nn.AvgPool2d(3, stride=2, padding=1)

    @classmethod
    def from_scale(cls, scale: float) -> "ESPNetv2Encoder":
        return cls(**scale_kwargs(scale))

    def forward(self, x: torch.Tensor) -> EncoderFeatures:
        # the input at strides 4, 8, 16 for input reinforcement
        image4 = self.image_pool(self.image_pool(x))
        image8 = self.image_pool(image4)
        image16 = self.image_pool(image8)
        l1 = self.level1(x)
        l2 = self.level2(self.level2_0(l1, image4))
        l3 = self.level3(self.level3_0(l2, image8))
        l4 = self.level4(self.level4_0(l3, image16))
        return EncoderFeatures(l1, l2, l3, l4)
