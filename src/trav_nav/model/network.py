"""The recognition network of Matsuzaki et al., "Image-based scene recognition for robot
navigation considering traversable plants and its manual annotation-free training", IEEE
Access 2022: an ESPNetv2 segmentation network with an auxiliary head (together the semantic
segmentation module, SSM) and the traversability estimation module (TEM).

- SSM: :class:`~trav_nav.model.espnetv2.ESPNetv2Encoder` + :class:`~trav_nav.model.decoder.SegmentationDecoder`.
  Fused logits everywhere (pseudo-labels, loss input, deployment) are ``main + 0.5 * aux``.
- TEM: one k x k conv (k = 3 as in the paper, 1 as in the authors' deployed model) from the
  32 channels of the detached, input-size-resized, concatenated 16-channel features before the
  main and auxiliary classifiers, to one traversability logit; or (``tem_hidden`` > 0) a 1x1
  conv to ``tem_hidden`` channels, ReLU, then that k x k conv: a pixel-wise MLP on the same
  features, for parts (stems, leaf stalks) that the frozen features do not separate linearly.
- :class:`DeployModel`: what the bundle's weights run as (eager, or compiled for the machine): raw RGB in, normalisation
  inside, class probabilities and calibrated traversability ``clamp(sigmoid(logit) / c, 0, 1)`` out.
"""

from typing import Any, Dict, Iterator, NamedTuple, Optional, Sequence, Tuple

import torch
import torch.nn.functional as F
from torch import nn

from trav_nav.base.constants import AUX_WEIGHT
from trav_nav.model.decoder import PROJECTION_WIDTH, SegmentationDecoder
from trav_nav.model.espnetv2 import ESPNetv2Encoder, scale_kwargs

TEM_IN_CHANNELS = 2 * PROJECTION_WIDTH
IMAGENET_MEAN: Tuple[float, float, float] = (0.485, 0.456, 0.406)
IMAGENET_STD: Tuple[float, float, float] = (0.229, 0.224, 0.225)


class NetOutput(NamedTuple):
    """Outputs of :class:`TravNet` for an input (B, 3, H, W); all float32 at (H, W).

    main_logits (B, C, H, W), aux_logits (B, C, H, W), fused = main + 0.5 * aux (B, C, H, W),
    tem_logit (B, 1, H, W) (pre-sigmoid), features (B, 32, H, W): the TEM input (detached).
    """

    main_logits: torch.Tensor
    aux_logits: torch.Tensor
    fused: torch.Tensor
    tem_logit: torch.Tensor
    features: torch.Tensor


def _resize(x: torch.Tensor, h: int, w: int) -> torch.Tensor:
    return F.interpolate(x, size=(h, w), mode="bilinear", align_corners=True)


def _bias(bias: Optional[torch.Tensor], n: int) -> torch.Tensor:
    if bias is None:
        return torch.zeros(n)
    return bias


class TravNet(nn.Module):
    """SSM + TEM. ``forward(x)`` with x (B, 3, H, W) float32, ImageNet-normalised RGB, returns
    :class:`NetOutput`. Any H, W >= 16 work; 480x256 (W x H) is the deployed size.

    Args:
        num_classes: SSM classes C (3: plant, artificial, ground).
        scale: ESPNetv2 width scale, one of 0.5, 1.0, 1.5, 2.0.
        tem_kernel: TEM conv kernel size, 3 (paper) or 1.
        tem_hidden: 0 (paper): the TEM is one conv; > 0: a 1x1 conv to this many channels and a
            ReLU before it (:meth:`set_tem`).
    """

    def __init__(self, num_classes: int = 3, scale: float = 2.0, tem_kernel: int = 3, tem_hidden: int = 0) -> None:
        super().__init__()
        if num_classes < 1:
            raise ValueError(f"num_classes must be >= 1, got {num_classes}")
        kwargs = scale_kwargs(scale)
        self.num_classes = int(num_classes)
        self.scale = float(scale)
        self.aux_weight = AUX_WEIGHT
        self.feature_width = PROJECTION_WIDTH
        self.encoder = ESPNetv2Encoder(**kwargs)
        self.decoder = SegmentationDecoder(kwargs["channels"], num_classes)
        self.set_tem(tem_kernel, tem_hidden)

    def set_tem(self, kernel: int, hidden: int = 0) -> None:
        """A new, freshly initialised TEM (torch's default init, from torch's global generator):
        ``kernel`` 3 or 1; ``hidden`` 0 for one conv, else 1x1 conv (32 -> hidden), ReLU, conv."""
        if kernel not in (1, 3):
            raise ValueError(f"tem_kernel must be 1 or 3, got {kernel}")
        if isinstance(hidden, bool) or int(hidden) != hidden or hidden < 0:
            raise ValueError(f"tem_hidden must be an integer >= 0, got {hidden!r}")
        self.tem_kernel, self.tem_hidden = int(kernel), int(hidden)
        if self.tem_hidden == 0:
            self.tem = nn.Conv2d(TEM_IN_CHANNELS, 1, kernel, padding=kernel // 2, bias=True)
        else:
            self.tem = nn.Sequential(nn.Conv2d(TEM_IN_CHANNELS, self.tem_hidden, 1, bias=True), nn.ReLU(),
                                     nn.Conv2d(self.tem_hidden, 1, kernel, padding=kernel // 2, bias=True))

    def config(self) -> Dict[str, Any]:
        """The constructor kwargs: ``TravNet(**net.config())`` builds the same architecture."""
        return {"num_classes": self.num_classes, "scale": self.scale, "tem_kernel": self.tem_kernel, "tem_hidden": self.tem_hidden}

    def forward(self, x: torch.Tensor) -> NetOutput:
        h, w = x.shape[2], x.shape[3]
        enc = self.encoder(x)
        dec = self.decoder(enc.level1, enc.level2, enc.level3, enc.level4)
        main = _resize(dec.main_logits, h, w)
        aux = _resize(dec.aux_logits, h, w)
        features = torch.cat([_resize(dec.main_features, h, w), _resize(dec.aux_features, h, w)], 1).detach()
        return NetOutput(main, aux, main + self.aux_weight * aux, self.tem(features), features)

    def forward_deploy(self, x: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """(fused (B, C, H, W), tem_logit (B, 1, H, W)) equal to :meth:`forward`'s, computed
        without the full-resolution 32-channel features.

        TEM's k x k conv of the upsampled features is a sum over its k*k taps of shifted maps
        ``w_tap . up(f)``; channel projection commutes with bilinear resizing, so each branch
        projects its 16 features to k*k tap maps at its own resolution (together with its
        classifier, one 1x1 conv), upsamples those, and one one-hot k x k conv sums the shifted taps.
        With a hidden layer, its 1x1 conv is the projection instead (``tem_hidden`` maps, its bias
        once: resizing keeps a constant), and ReLU and the k x k conv run on the upsampled sum.
        """
        h, w = x.shape[2], x.shape[3]
        enc = self.encoder(x)
        x4 = self.decoder.stride4_output(enc.level2, enc.level3, enc.level4)
        main_features = self.decoder.head.features(self.decoder.pyramid_input(enc.level1, x4))
        aux_features = self.decoder.aux_head.features(x4)
        c = self.num_classes
        if self.tem_hidden:
            first = self.tem[0]
            proj, proj_b = first.weight.flatten(1), first.bias  # (hidden, 32), (hidden,)
        else:
            proj, proj_b = self.tem.weight[0].flatten(1).t(), None  # (k*k, 32): tap t = (dy * k + dx)
        head, aux_head = self.decoder.head.classify, self.decoder.aux_head.classify
        zeros = torch.zeros(proj.shape[0], dtype=x.dtype, device=x.device)
        main_w = torch.cat([head.weight.flatten(1), proj[:, :self.feature_width]], 0)[:, :, None, None]
        aux_w = torch.cat([self.aux_weight * aux_head.weight.flatten(1), proj[:, self.feature_width:]], 0)[:, :, None, None]
        main_b = torch.cat([_bias(head.bias, c), zeros if proj_b is None else proj_b], 0)
        aux_b = torch.cat([self.aux_weight * _bias(aux_head.bias, c), zeros], 0)
        combined = _resize(F.conv2d(main_features, main_w, main_b), h, w) + _resize(F.conv2d(aux_features, aux_w, aux_b), h, w)
        if self.tem_hidden:
            return combined[:, :c], self.tem[2](F.relu(combined[:, c:]))
        k = self.tem_kernel
        onehot = torch.eye(k * k, dtype=x.dtype, device=x.device).view(1, k * k, k, k)
        tem = F.conv2d(combined[:, c:], onehot, self.tem.bias, padding=k // 2)
        return combined[:, :c], tem

    def classify_features(self, features: torch.Tensor) -> torch.Tensor:
        """Fused segmentation logits (B, C, H, W) from the TEM input features (B, 32, H, W).

        Both classifiers are 1x1 convs, which commute with the bilinear upsampling, so this equals
        :meth:`forward`'s ``fused`` for ``features = NetOutput.features``.
        """
        head, aux_head = self.decoder.head.classify, self.decoder.aux_head.classify
        c = self.num_classes
        main = F.conv2d(features[:, :self.feature_width], head.weight, _bias(head.bias, c).to(features))
        aux = F.conv2d(features[:, self.feature_width:], aux_head.weight, _bias(aux_head.bias, c).to(features))
        return main + self.aux_weight * aux

    def forward_tem(self, features: torch.Tensor) -> torch.Tensor:
        """TEM alone: features (B, 32, H, W) (``NetOutput.features``) -> logit (B, 1, H, W)."""
        return self.tem(features)

    def ssm_parameters(self) -> Iterator[nn.Parameter]:
        """Parameters of the SSM (encoder + both decoder heads)."""
        yield from self.encoder.parameters()
        yield from self.decoder.parameters()

    def tem_parameters(self) -> Iterator[nn.Parameter]:
        """Parameters of the TEM (one conv, or the hidden layer's and the output conv's)."""
        return self.tem.parameters()

    def freeze_ssm(self) -> None:
        """Stop gradients into the SSM and put it in eval mode (batch-norm statistics fixed).

        A later ``net.train()`` would switch the SSM's batch norms back to training; call
        this again after it (the training loop of TEM does).
        """
        for p in self.ssm_parameters():
            p.requires_grad_(False)
        self.encoder.eval()
        self.decoder.eval()


class DeployModel(nn.Module):
    """The deployed network (:func:`trav_nav.model.bundle.deploy_module` builds it from a bundle).

    ``forward(image)``: image (1 or B, 3, H, W) RGB, float32 in [0, 255] or uint8.
    Returns (class_probs (B, C, H, W) float32 = softmax of the fused logits,
    traversability (B, 1, H, W) float32 = clamp(sigmoid(tem_logit) / c, 0, 1)).

    Args:
        net: the trained network (kept as a submodule ``net``: its state_dict keys match TravNet's).
        c: the PU-learning constant, 0 < c <= 1 (mean sigmoid over held-out mask pixels).
        mean, std: per-channel normalisation of RGB in [0, 1].
        fast: use :meth:`TravNet.forward_deploy` (same outputs, less full-resolution work);
            False runs :meth:`TravNet.forward`, the reference.
    """

    def __init__(self, net: TravNet, c: float = 1.0, mean: Sequence[float] = IMAGENET_MEAN,
                 std: Sequence[float] = IMAGENET_STD, fast: bool = True) -> None:
        super().__init__()
        if not 0.0 < float(c) <= 1.0:
            raise ValueError(f"c must be in (0, 1], got {c}")
        self.net = net
        self.c = float(c)
        self.fast = bool(fast)
        mean_t = torch.tensor([float(m) for m in mean], dtype=torch.float32).view(1, 3, 1, 1)
        std_t = torch.tensor([float(s) for s in std], dtype=torch.float32).view(1, 3, 1, 1)
        # x_norm = (x / 255 - mean) / std = x * scale + shift
        self.register_buffer("in_scale", 1.0 / (255.0 * std_t))
        self.register_buffer("in_shift", -mean_t / std_t)

    def forward(self, image: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        x = image.to(torch.float32) * self.in_scale + self.in_shift
        if self.fast:
            fused, tem_logit = self.net.forward_deploy(x)
        else:
            out = self.net(x)
            fused, tem_logit = out.fused, out.tem_logit
        probs = torch.softmax(fused, dim=1)
        trav = torch.clamp(torch.sigmoid(tem_logit) / self.c, 0.0, 1.0)
        return probs, trav
