"""TEM training with the SSM frozen (paper Sec. III-B2, PU learning after Elkan & Noto 2008).

The SSM is frozen while the TEM trains, so its TEM input features (the detached 32-channel
``NetOutput.features`` at input size) are computed once per image and cached as float16 in a
memory-mapped file (:func:`cache_features`, 7.9 MB per 480x256 frame). The TEM (one k x k conv)
then trains on those features only:

* loss: BCE-with-logits, traversability-mask pixels = 1, all other pixels = 0 (unlabeled
  treated as s = 0: the classifier models g(x) = p(s = 1 | x));
* which pixels count as unlabeled (``unlabeled``): ``all`` (the paper) or ``plant``, only the
  pixels the frozen SSM calls plant; the others get :data:`IGNORE` and are left out of the loss,
  of c and of the calibration. The map asks the TEM about plant voxels only, and with ``all`` the
  easy negatives (floor, walls, sky) dominate the unlabeled set, so the classifier learns
  "plant in the path" against "not plant" more than leaves against stems (see the README);
* negative evidence (``negatives``, an addition to the paper): with ``standing`` the pixels of
  the negative masks (:mod:`~trav_nav.training.masks`: voxels of columns standing on the floor
  that the body never swept, mostly stems) are known negatives, target 0 with weight
  ``negative_weight``, where they are counted at all (with ``plant``, on SSM plant pixels).
  Every mask pixel lies in the path, where PU learning assumes the labelled positives a random
  sample of all of them; so nothing in the masks tells a stem beside the path from a leaf
  beside it. A known negative was an unlabelled pixel (target 0) already: weight 1 is the loss
  of ``none``, the paper's; the weight is what adds the evidence. The negatives change neither
  c (mask pixels only) nor the calibration's split (they count as not traversable);
* c = p(s = 1 | y = 1) ~ mean of sigmoid(logit) over the mask pixels of a held-out split
  (frames in blocks, so that near-duplicate neighbouring frames do not straddle the split);
  deployment uses clamp(sigmoid / c, 0, 1);
* the loss (``loss``): ``bce`` above (the paper), or ``nnpu``, the non-negative PU risk of
  Kiryo et al. 2017 ("Positive-unlabeled learning with non-negative risk estimator") with the
  class prior ``prior`` (share of traversable pixels among the counted ones): the mask pixels are
  the positive sample, every counted pixel (mask pixels included) the sample of the whole
  distribution, and the classifier models p(y = 1 | x) itself, so c is 1 (``c_estimate`` keeps
  the held-out mean for the report). No known negatives with it. A ``bce`` run reports the prior
  its c implies under SCAR (``implied_prior`` = share of mask pixels among the counted ones / c);
  or ``pn``, the default: the mask pixels against the known negatives alone (``negatives: standing``), every
  unlabelled pixel left out (:func:`known_negatives_only`). The PU losses learn "in the path" against
  "anywhere else", so the rows' leaves, which are traversable, train as negatives; here the
  negatives are what the drive saw standing on the floor (mostly stems), and the leaves beside the
  path are not in the loss at all. The two classes weigh the same in total (a known negative
  weighs positives / negatives of the training frames, :func:`pn_negative_weight`;
  ``negative_weight`` is not used); the output is p(path leaf | leaf or standing part), so c is 1;
* learning rate: the paper's cyclical schedule (Smith 2017, triangular): from ``lr`` up by
  ``lr_factor`` (x10) over ``lr_up_epochs`` and back over ``lr_down_epochs``, repeated. The
  paper used 10 and 20 epochs of a 200-epoch run; shorter runs scale both by epochs / 200;
* early stop when the held-out loss has not improved for ``patience`` epochs; the best epoch's
  TEM is kept; resumable checkpoints ``last.pt`` / ``best.pt``.
"""

import logging
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from ..base.classes import PLANT
from ..base.constants import TRAV_BINS
from ..base.levels import plant_level
from ..model.network import TEM_IN_CHANNELS, TravNet
from .calibration import TraversabilityLikelihoodAccumulator
from .checkpoint import CheckpointError, latest_checkpoint, load_checkpoint, save_checkpoint
from .common import DERIVED, predict_batches
from .distributed import DistContext, average_gradients, barrier, broadcast_state, reduce_mean, reduce_sum
from .masks import read_mask, read_negative

log = logging.getLogger(__name__)

#: Mask value of pixels left out of the TEM loss, of c and of P(z_tau | tau).
IGNORE = 2
#: Target value of known negatives (BCE target 0, weight ``negative_weight``).
NEGATIVE = 3
UNLABELED_CHOICES = ("all", "plant")
NEGATIVES_CHOICES = ("none", "standing")
LOSS_CHOICES = ("bce", "nnpu", "pn")


@dataclass(frozen=True)
class TemConfig:
    """Hyper-parameters of the TEM training; the defaults are config/training.yaml's ``tem``."""

    epochs: int = 120  #: most epochs to train (the best held-out epoch is kept)
    batch_size: int = 8
    lr: float = 5e-5  #: base learning rate of the cyclical schedule (paper: 5e-5)
    lr_factor: float = 10.0  #: peak = lr * lr_factor (paper: x10)
    lr_up_epochs: float = 6.0  #: epochs from base to peak (paper: 10 of 200 epochs; scaled by epochs / 200)
    lr_down_epochs: float = 12.0  #: epochs from peak back to base (paper: 20 of 200 epochs; scaled likewise)
    patience: int = 25  #: epochs without held-out improvement before stopping; 0 = never
    heldout_fraction: float = 0.2  #: fraction of the frames (in blocks) for early stopping and c
    heldout_block: int = 10  #: consecutive frames per split block
    crop_width: int = 240  #: random crops of the cached features [px]; 0 = whole frames
    crop_height: int = 128  #: [px]
    unlabeled: str = "plant"  #: unmasked pixels that are unlabeled: all (paper) | plant (SSM plant pixels; the rest ignored)
    negatives: str = "standing"  #: known negatives: none (paper) | standing (the masks step's standing columns)
    negative_weight: float = 20.0  #: BCE weight of a known negative pixel (an unlabelled one weighs 1; 1 = the loss of none)
    #: bce (paper: unlabelled = 0, then c) | nnpu (non-negative PU risk with ``prior``; c = 1) | pn (mask pixels against
    #: the known negatives, unlabelled pixels left out; needs ``negatives: standing``; c = 1)
    loss: str = "pn"
    prior: float = 0.0  #: nnpu: share of traversable pixels among the counted ones, in (0, 1)
    nnpu_beta: float = 0.0  #: nnpu: the negative risk may go down to -beta before the correction step
    nnpu_gamma: float = 1.0  #: nnpu: step size factor of the correction step (gradient of -gamma * negative risk)
    #: strength in [0, 1] of the camera effects on the traversal frames' copies (0 = no copies); the
    #: copies' features are cached beside the frames' and train with the frames' masks
    photometric: float = 0.0
    photometric_copies: int = 2  #: camera-effect copies of every training frame (with ``photometric`` > 0)
    #: 0 = the paper's TEM, one conv on the frozen features; > 0: a 1x1 conv to this many channels and a ReLU before it
    #: (``trav_nav train-tem`` builds it on the SSM; :func:`train_tem` trains a network that has it)
    hidden: int = 0
    seed: int = field(default=0, metadata={DERIVED: "the pipeline derives it from the top-level seed"})

    def __post_init__(self) -> None:
        if self.unlabeled not in UNLABELED_CHOICES:
            raise ValueError(f"tem.unlabeled must be one of {', '.join(UNLABELED_CHOICES)}, got {self.unlabeled!r}")
        if self.negatives not in NEGATIVES_CHOICES:
            raise ValueError(f"tem.negatives must be one of {', '.join(NEGATIVES_CHOICES)}, got {self.negatives!r}")
        if not (self.negative_weight > 0 and math.isfinite(self.negative_weight)):
            raise ValueError(f"tem.negative_weight must be a positive number, got {self.negative_weight!r}")
        if self.loss not in LOSS_CHOICES:  # the settings that go with nnpu: loss_problem (they may be set one by one)
            raise ValueError(f"tem.loss must be one of {', '.join(LOSS_CHOICES)}, got {self.loss!r}")
        if not 0.0 <= self.photometric <= 1.0:
            raise ValueError(f"tem.photometric must be in [0, 1], got {self.photometric!r}")
        if self.photometric_copies < 1:
            raise ValueError(f"tem.photometric_copies must be at least 1, got {self.photometric_copies!r}")
        if isinstance(self.hidden, bool) or not isinstance(self.hidden, int) or self.hidden < 0:
            raise ValueError(f"tem.hidden must be an integer >= 0 (0 = the paper's one conv), got {self.hidden!r}")

    @property
    def copies(self) -> int:
        """Camera-effect copies per frame in the feature cache: ``photometric_copies``, or 0 without ``photometric``."""
        return self.photometric_copies if self.photometric > 0 else 0


def loss_problem(loss: str, prior: float, negatives: str, beta: float, gamma: float) -> Optional[str]:
    """What is wrong with the TEM loss settings (``tem.loss``, ``tem.prior``, ...), or None."""
    if loss not in LOSS_CHOICES:
        return f"tem.loss must be one of {', '.join(LOSS_CHOICES)}, got {loss!r}"
    if loss == "pn":
        if negatives != "standing":
            return (f"tem.loss pn learns the mask pixels against the known negatives: set tem.negatives: standing "
                    f"(got {negatives!r})")
        return None
    if loss != "nnpu":
        return None
    if not 0.0 < prior < 1.0:
        return (f"tem.loss nnpu needs tem.prior, the share of traversable pixels among the counted ones, in (0, 1), got "
                f"{prior!r} (a bce run's report gives the prior its c implies: train_tem.implied_prior)")
    if negatives != "none":
        return f"tem.loss nnpu takes no known negatives: set tem.negatives: none (got {negatives!r})"
    if not (beta >= 0 and math.isfinite(beta)):
        return f"tem.nnpu_beta must be a number >= 0, got {beta!r}"
    if not (gamma > 0 and math.isfinite(gamma)):
        return f"tem.nnpu_gamma must be a positive number, got {gamma!r}"
    return None


def cyclical_lr(epoch: float, base: float, factor: float, up: float, down: float) -> float:
    """Triangular cyclical learning rate at (fractional) ``epoch``: base -> base*factor in ``up``
    epochs, back to base in ``down`` epochs, repeated."""
    period = up + down
    p = epoch % period
    peak = base * factor
    if p < up:
        return base + (peak - base) * p / up
    return peak - (peak - base) * (p - up) / down


def split_blocks(n: int, fraction: float, block: int) -> Tuple[np.ndarray, np.ndarray]:
    """(train, held-out) frame indices: consecutive blocks of ``block`` frames, every k-th block held out."""
    if n < 2 or fraction <= 0:
        return np.arange(n), np.zeros(0, dtype=np.int64)
    every = max(2, int(round(1.0 / fraction)))
    blocks = np.arange(n) // max(1, block)
    held = (blocks % every) == every - 1
    if not held.any():
        held[-max(1, int(round(n * fraction))):] = True
    if held.all():
        held[0] = False
    return np.flatnonzero(~held), np.flatnonzero(held)


def heldout_blocks(masks: np.ndarray, n: int, fraction: float, block: int) -> Tuple[np.ndarray, np.ndarray]:
    """(train, held-out) frames of :func:`split_blocks` over the first ``n`` frames; the held-out
    ones empty when none of their ``masks`` pixels is a mask pixel (== 1), so that the TEM's early
    stopping and c (:func:`train_tem`) and the tables of ``calibration.frames: heldout`` fall back alike."""
    train, held = split_blocks(n, fraction, block)
    if held.size and not (masks[held] == 1).any():
        held = held[:0]
    return train, held


@torch.no_grad()
def cache_features(net: TravNet, images: np.ndarray, path: Path, device: torch.device, batch_size: int = 4) -> np.memmap:
    """Compute the TEM input features of (N, H, W, 3) uint8 images once; float16 memmap (N, 32, H, W) at ``path``."""
    n, h, w = images.shape[:3]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    feats = np.lib.format.open_memmap(str(tmp), mode="w+", dtype=np.float16, shape=(n, TEM_IN_CHANNELS, h, w))
    for index, out in predict_batches(net, images, device, batch_size, desc="TEM features"):
        feats[index] = out.features.to(torch.float16).cpu().numpy()
    feats.flush()
    del feats
    tmp.replace(path)
    return np.load(str(path), mmap_mode="r")


def _crop_offsets(shape: Tuple[int, ...], n: int, rng, cw: int, ch: int):
    """(xs, ys) of ``n`` random crops of frames ``shape`` (N, C, H, W), or None for whole frames."""
    h, w = shape[2], shape[3]
    if cw <= 0 or ch <= 0 or (cw >= w and ch >= h):
        return None
    cw, ch = min(cw, w), min(ch, h)
    return rng.integers(0, w - cw + 1, n), rng.integers(0, h - ch + 1, n)


def _crop(features: np.ndarray, masks: np.ndarray, index: np.ndarray, offsets, cw: int, ch: int):
    if offsets is None:
        return np.asarray(features[np.sort(index)]), masks[np.sort(index)]
    h, w = features.shape[2], features.shape[3]
    cw, ch = min(cw, w), min(ch, h)
    xs, ys = offsets
    f = np.stack([features[i, :, y:y + ch, x:x + cw] for i, x, y in zip(index, xs, ys)])
    m = np.stack([masks[i, y:y + ch, x:x + cw] for i, x, y in zip(index, xs, ys)])
    return f, m


def _batches(index: np.ndarray, size: int):
    for s in range(0, len(index), size):
        yield index[s:s + size]


def _feature_tensor(feats: np.ndarray, device: torch.device) -> torch.Tensor:
    return torch.from_numpy(np.asarray(feats, dtype=np.float32)).to(device)


def _tem_logits(net: TravNet, feats: np.ndarray, device: torch.device) -> torch.Tensor:
    return net.forward_tem(_feature_tensor(feats, device))


def pu_bce(logit: torch.Tensor, target: torch.Tensor, reduction: str = "mean", negative_weight: float = 1.0) -> torch.Tensor:
    """BCE-with-logits of targets 1 (mask), 0 (unlabelled) and :data:`NEGATIVE` (a known
    negative: target 0, weight ``negative_weight``); pixels with target :data:`IGNORE` add nothing.

    ``mean`` divides by the summed weights of the counted pixels (an all-ignored batch gives 0 with a graph).
    """
    weight = _pixel_weights(target, negative_weight, logit.dtype)
    loss = F.binary_cross_entropy_with_logits(logit, (target == 1).to(logit.dtype), reduction="none") * weight
    if reduction == "sum":
        return loss.sum()
    if reduction == "mean":
        return loss.sum() / weight.sum().clamp(min=1.0)
    raise ValueError(f"reduction must be mean or sum, got {reduction!r}")


def nnpu_sums(logit: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The five sums the non-negative PU risk is made of, over one batch: sum softplus(-f) and sum
    softplus(f) over the mask pixels (target 1), their number, sum softplus(f) over the counted
    pixels (every target but :data:`IGNORE`, mask pixels included), their number."""
    if bool((target == NEGATIVE).any()):
        raise ValueError("the nnPU risk takes no known negatives (tem.negatives: none)")
    pos = (target == 1).to(logit.dtype)
    counted = (target != IGNORE).to(logit.dtype)
    as_neg = F.softplus(logit)
    return torch.stack([(F.softplus(-logit) * pos).sum(), (as_neg * pos).sum(), pos.sum(), (as_neg * counted).sum(), counted.sum()])


def nnpu_parts(sums: torch.Tensor, prior: float) -> Tuple[torch.Tensor, torch.Tensor]:
    """(positive risk prior * E_P[softplus(-f)], negative risk E_U[softplus(f)] - prior * E_P[softplus(f)])
    from :func:`nnpu_sums`; a sample without mask pixels has positive terms 0."""
    n_p, n_u = sums[2].clamp(min=1.0), sums[4].clamp(min=1.0)
    return prior * sums[0] / n_p, sums[3] / n_u - prior * sums[1] / n_p


def nnpu_loss(logit: torch.Tensor, target: torch.Tensor, prior: float, beta: float = 0.0,
              gamma: float = 1.0) -> Tuple[torch.Tensor, float]:
    """Non-negative PU risk of Kiryo et al. 2017 (logistic loss) on one batch: (the tensor to
    back-propagate, the risk's value ``positive + max(0, negative)``).

    While the negative risk stays at or above ``-beta`` the tensor is the risk, positive + negative;
    below it, the tensor is ``-gamma * negative`` (their Algorithm 1: a step that raises the
    negative risk back instead of overfitting the unlabelled pixels as negatives)."""
    positive, negative = nnpu_parts(nnpu_sums(logit, target), prior)
    value = float(positive.detach() + negative.detach().clamp(min=0.0))
    if float(negative.detach()) < -beta:
        return -gamma * negative, value
    return positive + negative, value


def _pixel_weights(target: torch.Tensor, negative_weight: float, dtype: torch.dtype) -> torch.Tensor:
    """Per-pixel loss weights: 0 for :data:`IGNORE`, ``negative_weight`` for :data:`NEGATIVE`, else 1."""
    counted = (target != IGNORE).to(dtype)
    return torch.where(target == NEGATIVE, torch.full_like(counted, float(negative_weight)), counted)


def counted_weight(target: torch.Tensor, negative_weight: float = 1.0) -> float:
    """The summed loss weights of ``target``'s counted pixels (the divisor of :func:`pu_bce`'s mean)."""
    return float(_pixel_weights(target, negative_weight, torch.float64).sum())


@torch.no_grad()
def ssm_plant_mask(net: TravNet, features: np.ndarray, device: torch.device, batch_size: int = 8) -> np.ndarray:
    """(N, H, W) bool: pixels the frozen SSM's fused output calls plant, from the cached TEM features."""
    n, _, h, w = features.shape
    out = np.empty((n, h, w), dtype=bool)
    for b in _batches(np.arange(n), batch_size):
        out[b] = (net.classify_features(_feature_tensor(features[b], device)).argmax(1) == PLANT).cpu().numpy()
    return out


def mask_plant_share(plant: np.ndarray, masks: np.ndarray) -> Optional[float]:
    """Share of the mask pixels (``masks`` == 1) that the frozen SSM calls plant (``plant``, from
    :func:`ssm_plant_mask`; None without mask pixels): a check of the masks without ground truth,
    since what the body pushed through is plant. Far below 1, the masks land on floor or walls: a
    trajectory that lags the images, a wrong camera extrinsic, or an SSM that does not know these
    plants."""
    on = np.asarray(masks) == 1
    total = int(on.sum())
    if total == 0:
        return None
    return float(np.asarray(plant)[on].sum() / total)


def tem_targets(net: TravNet, features: np.ndarray, masks: np.ndarray, unlabeled: str, device: torch.device,
                negatives: Optional[np.ndarray] = None, plant: Optional[np.ndarray] = None) -> np.ndarray:
    """The TEM's (N, H, W) uint8 targets: the 0/1 masks, with :data:`IGNORE` outside the SSM's plant
    pixels when ``unlabeled`` is ``plant`` (the masks themselves for ``all``), and with
    ``negatives`` ((N, H, W) 0/1 or None) :data:`NEGATIVE` on its counted pixels that are not in
    the mask. ``plant``: the SSM's plant pixels of ``features`` if the caller has them
    (:func:`ssm_plant_mask`), else computed here when needed."""
    if unlabeled not in UNLABELED_CHOICES:
        raise ValueError(f"unlabeled must be one of {', '.join(UNLABELED_CHOICES)}, got {unlabeled!r}")
    targets = np.asarray(masks, dtype=np.uint8).copy()
    if unlabeled == "plant":
        if plant is None:
            plant = ssm_plant_mask(net, features, device)
        log.info("TEM: %.1f %% of the pixels are SSM plant, %.1f %% of the mask pixels", 100 * plant.mean(),
                 100 * (mask_plant_share(plant, masks) or 0.0))
        targets[~plant] = IGNORE
    if negatives is not None:
        if negatives.shape != masks.shape:
            raise ValueError(f"negative masks are {negatives.shape}, the masks {masks.shape}")
        known = negatives.astype(bool) & (targets == 0)
        targets[known] = NEGATIVE
        counted = targets != IGNORE
        log.info("TEM: %.2f %% of the counted pixels are known negatives", 100 * known.sum() / max(int(counted.sum()), 1))
    return targets


def known_negatives_only(targets: np.ndarray, needed_by: str = "calibration.negative_share > 0",
                         fix: str = "set calibration.negative_share: 0") -> np.ndarray:
    """``targets`` with the unlabelled pixels (0) set to :data:`IGNORE`: mask pixels and known
    negatives remain, for the known negatives' histogram of P(z_tau | tau = 0)
    (``calibration.negative_share``) and for the loss of ``tem.loss: pn``. ``needed_by`` and
    ``fix`` name the setting in the error when no known negative is left."""
    if not (targets == NEGATIVE).any():
        raise ValueError(f"{needed_by} needs known negatives, and the negative masks mark none of the counted pixels; {fix}")
    return np.where(targets == 0, IGNORE, targets).astype(np.uint8)


def pn_negative_weight(targets: np.ndarray) -> float:
    """The weight of a known negative with which both classes of ``targets`` weigh the same in
    total (``tem.loss: pn``): mask pixels / known negatives (:data:`NEGATIVE`)."""
    positives, negatives = int((targets == 1).sum()), int((targets == NEGATIVE).sum())
    if positives == 0 or negatives == 0:
        raise ValueError(f"tem.loss pn needs mask pixels and known negatives in the training frames, got {positives} and "
                         f"{negatives}")
    return positives / negatives


@torch.no_grad()
def heldout_loss(net: TravNet, features: np.ndarray, masks: np.ndarray, index: np.ndarray, cfg: TemConfig, ctx: DistContext) -> float:
    """The held-out loss of ``cfg.loss``: the BCE's weighted mean, or the non-negative PU risk over all held-out pixels."""
    nnpu = cfg.loss == "nnpu"
    # nnPU: the risk's five sums (nnpu_sums); BCE: the summed loss and its weight
    sums = torch.zeros(5 if nnpu else 2, dtype=torch.float64, device=ctx.device)
    for b in _batches(index[ctx.rank::ctx.world_size], cfg.batch_size):
        logit = _tem_logits(net, features[np.sort(b)], ctx.device)
        y = torch.from_numpy(masks[np.sort(b)].astype(np.float32)).to(ctx.device)[:, None]
        if nnpu:
            sums += nnpu_sums(logit, y).to(torch.float64)
        else:
            sums[0] += float(pu_bce(logit, y, reduction="sum", negative_weight=cfg.negative_weight))
            sums[1] += counted_weight(y, cfg.negative_weight)
    sums = reduce_sum(sums, ctx)
    if nnpu:
        positive, negative = nnpu_parts(sums, cfg.prior)
        return float(positive + negative.clamp(min=0.0))
    return float(sums[0] / max(float(sums[1]), 1.0))


@torch.no_grad()
def estimate_c(net: TravNet, features: np.ndarray, masks: np.ndarray, index: np.ndarray, device: torch.device,
               batch_size: int = 8) -> float:
    """c = mean sigmoid(TEM logit) over the mask pixels (== 1) of frames ``index`` (Elkan & Noto's estimator e1)."""
    total, count = 0.0, 0
    for b in _batches(np.sort(index), batch_size):
        g = torch.sigmoid(_tem_logits(net, features[b], device))[:, 0].cpu().numpy()
        m = masks[b] == 1
        total += float(g[m].sum(dtype=np.float64))
        count += int(m.sum())
    if count == 0:
        raise ValueError("c needs held-out frames with mask pixels; none of the held-out masks has any")
    return total / count


def copy_split(train: np.ndarray, held: np.ndarray, frames: int, copies: int) -> Tuple[np.ndarray, np.ndarray]:
    """(train, held-out) rows of a feature cache that holds ``frames`` frames and then ``copies``
    copies of them (copy k of frame i in row ``(k + 1) * frames + i``): the training frames and
    all their copies train; the held-out frames are held out as they are, without their copies
    (no copy of a held-out frame trains, none judges the epochs or c)."""
    train = np.asarray(train, dtype=np.int64)
    return np.concatenate([train + k * frames for k in range(copies + 1)]), np.asarray(held, dtype=np.int64)


def train_tem(net: TravNet, features: np.ndarray, masks: np.ndarray, cfg: TemConfig, ckpt_dir: Path, ctx: DistContext,
              resume: bool = False, frames: Optional[int] = None) -> Dict:
    """Train ``net``'s TEM (SSM frozen; ``cfg.hidden`` must be its hidden layer's width) on cached
    ``features`` (N, 32, H, W) and ``masks`` (N, H, W) uint8 0/1, :data:`IGNORE` or :data:`NEGATIVE`
    (see :func:`tem_targets`). ``frames``: the number of recorded frames when the rows after them
    are camera-effect copies (:func:`copy_split`); None: every row is a frame.

    At the end ``net`` holds the best TEM. Returns a summary with the history, the best epoch and
    its held-out loss, ``epochs_run`` (by this call) and ``last_epoch`` (the last epoch trained,
    counting resumed ones; equal to ``best_epoch`` when the held-out loss was still falling), c and
    the split.
    """
    problem = loss_problem(cfg.loss, cfg.prior, cfg.negatives, cfg.nnpu_beta, cfg.nnpu_gamma)
    if problem:
        raise ValueError(problem)
    if net.tem_hidden != cfg.hidden:
        raise ValueError(f"tem.hidden is {cfg.hidden} but the network's TEM has {net.tem_hidden} hidden channels: build it "
                         f"with net.set_tem(kernel, {cfg.hidden}) first (the train-tem step does)")
    ckpt_dir = Path(ckpt_dir)
    net.to(ctx.device)
    net.freeze_ssm()
    tem_params = list(net.tem_parameters())
    for p in tem_params:
        p.requires_grad_(True)
    opt = torch.optim.Adam(tem_params, lr=cfg.lr)
    n = len(features) if frames is None else int(frames)
    if n < 1 or len(features) % n:
        raise ValueError(f"{len(features)} feature rows are not a whole number of copies of {n} frames")
    train_idx, held_idx = heldout_blocks(masks, n, cfg.heldout_fraction, cfg.heldout_block)
    if held_idx.size == 0:
        log.warning("TEM: the held-out split has no mask pixels; early stopping and c use the training frames")
        held_idx = train_idx
    copies = len(features) // n - 1
    train_idx, held_idx = copy_split(train_idx, held_idx, n, copies)
    if cfg.loss == "pn":  # the mask pixels against the known negatives; the unlabelled pixels are left out
        masks = known_negatives_only(masks, "tem.loss pn", "check the masks step's standing columns, or use tem.loss: bce")
        cfg = replace(cfg, negative_weight=pn_negative_weight(masks[train_idx]))
        log.info("TEM (pn): a known negative weighs %.4f", cfg.negative_weight)
    history: Dict[str, list] = {"train_loss": [], "val_loss": [], "lr": []}
    start, best_loss, best_epoch = 0, math.inf, -1
    if resume and latest_checkpoint(ckpt_dir) is not None:
        state = load_checkpoint(ckpt_dir / "last.pt", map_location=ctx.device)
        try:
            net.tem.load_state_dict(state["tem"])
            opt.load_state_dict(state["optimizer"])
        except (RuntimeError, KeyError, ValueError) as exc:
            raise CheckpointError(f"{ckpt_dir / 'last.pt'} does not fit this TEM: {exc}") from None
        start, best_loss, best_epoch = int(state["epoch"]), float(state["best_loss"]), int(state["best_epoch"])
        history = {k: list(v) for k, v in state["history"].items()}
        log.info("TEM: resumed at epoch %d", start)
    # Distributed: step s takes the global batch order[s*B:(s+1)*B], B = batch_size * world_size, and
    # its crops from the (seed, epoch) generator that every rank shares; rank r trains on every
    # world_size-th of them and the gradients are averaged weighted by counted pixels, so that N
    # processes with batch b step as one process with batch N * b (same frames, crops, learning rate).
    broadcast_state(net.tem, ctx)
    step_size = cfg.batch_size * ctx.world_size
    steps = int(math.ceil(len(train_idx) / step_size))
    t0 = time.time()
    epochs_run = 0
    bar = tqdm(range(start, cfg.epochs), desc="TEM", disable=not ctx.is_main, mininterval=2.0)
    for epoch in bar:
        rng = np.random.default_rng([cfg.seed, epoch])
        order = rng.permutation(train_idx)
        total, count = 0.0, 0
        for s in range(steps):
            lr = cyclical_lr(epoch + s / max(steps, 1), cfg.lr, cfg.lr_factor, cfg.lr_up_epochs, cfg.lr_down_epochs)
            for g in opt.param_groups:
                g["lr"] = lr
            batch = order[s * step_size:(s + 1) * step_size]
            offsets = _crop_offsets(features.shape, len(batch), rng, cfg.crop_width, cfg.crop_height)
            b = batch[ctx.rank::ctx.world_size]  # may be empty on the last step; the rank still joins the all_reduce
            opt.zero_grad(set_to_none=True)
            counted = 0
            if len(b):
                mine = None if offsets is None else (offsets[0][ctx.rank::ctx.world_size], offsets[1][ctx.rank::ctx.world_size])
                f, m = _crop(features, masks, b, mine, cfg.crop_width, cfg.crop_height)
                logit = _tem_logits(net, f, ctx.device)
                y = torch.from_numpy(m.astype(np.float32)).to(ctx.device)[:, None]
                if cfg.loss == "nnpu":
                    loss, value = nnpu_loss(logit, y, cfg.prior, cfg.nnpu_beta, cfg.nnpu_gamma)
                else:
                    loss = pu_bce(logit, y, negative_weight=cfg.negative_weight)
                    value = float(loss.detach())
                loss.backward()
                counted = counted_weight(y, cfg.negative_weight)
                total += value * len(b)
                count += len(b)
            average_gradients(tem_params, counted, ctx)
            opt.step()
        train_loss = reduce_mean(total / max(count, 1), count, ctx)
        val_loss = heldout_loss(net, features, masks, held_idx, cfg, ctx)
        history["train_loss"].append(train_loss)
        history["val_loss"].append(val_loss)
        history["lr"].append(cyclical_lr(epoch, cfg.lr, cfg.lr_factor, cfg.lr_up_epochs, cfg.lr_down_epochs))
        improved = val_loss < best_loss
        if improved:
            best_loss, best_epoch = val_loss, epoch + 1
        epochs_run += 1
        bar.set_postfix(train=f"{train_loss:.4f}", held_out=f"{val_loss:.4f}", best=best_epoch)
        if ctx.is_main:
            state = {"tem": net.tem.state_dict(), "optimizer": opt.state_dict(), "epoch": epoch + 1, "best_loss": best_loss,
                     "best_epoch": best_epoch, "history": history}
            save_checkpoint(ckpt_dir / "last.pt", state)
            if improved:
                save_checkpoint(ckpt_dir / "best.pt", state)
        barrier(ctx)
        if cfg.patience > 0 and epoch + 1 - best_epoch >= cfg.patience:
            log.info("TEM: early stop after epoch %d (best %d)", epoch + 1, best_epoch)
            break
    if (ckpt_dir / "best.pt").is_file():
        net.tem.load_state_dict(load_checkpoint(ckpt_dir / "best.pt", map_location=ctx.device)["tem"])
    c_estimate = estimate_c(net, features, masks, held_idx, ctx.device, cfg.batch_size)
    counted = int((masks[:n] != IGNORE).sum())
    labelled = float((masks[:n] == 1).sum() / counted) if counted else 0.0
    if cfg.loss == "bce":
        c = float(min(max(c_estimate, 1e-3), 1.0))
        prior = {"implied_prior": min(labelled / c, 1.0)}
    else:  # nnpu: p(y = 1 | x) itself; pn: p(path leaf | leaf or standing part); no labelling frequency to divide by
        c, prior = 1.0, ({"prior": cfg.prior} if cfg.loss == "nnpu" else {})
    if cfg.negatives == "standing":
        prior["negative_weight"] = cfg.negative_weight  # the weight used (pn: the one that balances the classes)
    return {"history": history, "best_epoch": best_epoch, "best_loss": best_loss, "epochs_run": epochs_run,
            "last_epoch": start + epochs_run, "loss": cfg.loss, "c": c, "c_estimate": c_estimate,
            "labelled_share": labelled, **prior, "seconds": time.time() - t0,
            "train_frames": int(len(train_idx)) // (copies + 1), "heldout_frames": int(len(held_idx)),
            "copies_per_frame": copies,
            "mask_pixel_fraction": float((masks == 1).mean()) if masks.size else 0.0,
            "negative_pixel_fraction": float((masks == NEGATIVE).mean()) if masks.size else 0.0,
            "ignored_pixel_fraction": float((masks == IGNORE).mean()) if masks.size else 0.0}


def _normalised(tem_logits: torch.Tensor, c: float) -> np.ndarray:
    """(B, H, W) float32 normalised traversability clamp(sigmoid / c, 0, 1) of (B, 1, H, W) TEM logits, as deployment computes it."""
    return np.clip(torch.sigmoid(tem_logits)[:, 0].cpu().numpy() / c, 0.0, 1.0)


@torch.no_grad()
def traversability_counts(net: TravNet, features: np.ndarray, masks: Sequence[np.ndarray], c: float, index: Sequence[int],
                          device: torch.device, batch_size: int = 8,
                          num_bins: int = TRAV_BINS) -> List[TraversabilityLikelihoodAccumulator]:
    """For each array of ``masks``, histograms of the normalised traversability clamp(sigmoid / c,
    0, 1) over its mask == 1 and mask == 0 pixels of frames ``index`` (P(z_tau | tau) is their
    ``likelihood``; pixels with mask :data:`IGNORE` are not counted): one accumulator per array,
    from one pass of the TEM over the frames."""
    if isinstance(masks, np.ndarray):  # one (N, H, W) array would be taken as N arrays of one frame
        raise TypeError("traversability_counts takes a list of (N, H, W) mask arrays, got one array")
    accs = [TraversabilityLikelihoodAccumulator(num_bins) for _ in masks]
    for b in _batches(np.sort(np.asarray(index)), batch_size):
        t = _normalised(_tem_logits(net, features[b], device), c)
        for acc, mask in zip(accs, masks):
            m = mask[b]
            acc.add(t, m == 1, valid=m != IGNORE)
    return accs


@torch.no_grad()
def plant_levels(net: TravNet, features: np.ndarray, c: float, index: Sequence[int], device: torch.device,
                 batch_size: int = 8) -> np.ndarray:
    """(len(index),) float64 plant level of frames ``index`` (in that order;
    :func:`trav_nav.base.levels.plant_level` of the normalised traversability clamp(sigmoid / c,
    0, 1) over the pixels the frozen SSM's fused output calls plant; NaN for a frame with too few):
    what the map's date alignment measures in deployment, from the cached features."""
    index = np.asarray(index, dtype=np.int64)
    out = np.full(index.shape[0], np.nan)
    for b in _batches(np.arange(index.shape[0]), batch_size):
        feats = _feature_tensor(features[index[b]], device)
        t = _normalised(net.forward_tem(feats), c)
        labels = net.classify_features(feats).argmax(1).cpu().numpy()
        for j, k in enumerate(b):
            level = plant_level(labels[j], t[j])
            out[k] = np.nan if level is None else level
    return out


def load_masks(mask_dir: Path, frames: Sequence[int], width: int, height: int, negative: bool = False) -> np.ndarray:
    """(N, H, W) uint8 0/1 masks of ``frames`` (``negative``: the negative masks) resized (nearest) to width x height."""
    out = np.empty((len(frames), height, width), dtype=np.uint8)
    read = read_negative if negative else read_mask
    for j, f in enumerate(frames):
        m = read(mask_dir, int(f))
        out[j] = m if m.shape == (height, width) else cv2.resize(m, (width, height), interpolation=cv2.INTER_NEAREST)
    return out
