"""The plant level of a frame's traversability: one home for the rule that the map's date
alignment (:mod:`trav_nav.mapping.alignment`) and the calibration step
(:func:`trav_nav.training.tem.plant_levels`, the bundle's ``trav_level``) both apply.

The level is the median of ``logit(clip(t, LOGIT_EPS, 1 - LOGIT_EPS))`` over the pixels the SSM
calls plant, ``t`` the normalised traversability that the map receives (computed as the logit
of the median ``t``).
"""

from typing import Optional, Tuple

import numpy as np

from .classes import PLANT

#: Least plant pixels of a frame whose level counts.
MIN_PLANT_PIXELS = 100
#: Clip of the normalised traversability before its logit (the output saturates at 0 and 1).
LOGIT_EPS = 1e-4


def logit(t: np.ndarray, dtype=np.float64) -> np.ndarray:
    """Logit of ``t`` clipped to ``[LOGIT_EPS, 1 - LOGIT_EPS]``, as ``dtype``."""
    t = np.clip(np.asarray(t, dtype=dtype), LOGIT_EPS, 1.0 - LOGIT_EPS)
    return np.log(t) - np.log1p(-t)


def plant_level(labels: np.ndarray, traversability: np.ndarray, min_pixels: int = MIN_PLANT_PIXELS) -> Optional[float]:
    """The plant level of a frame: the logit of the median normalised traversability over the
    pixels ``labels`` calls plant (the median logit: the logit is monotonic), or None with fewer
    than ``min_pixels`` of them (both arrays of one shape)."""
    labels = np.asarray(labels)
    traversability = np.asarray(traversability)
    if labels.shape != traversability.shape:
        raise ValueError(f"labels {labels.shape} and traversability {traversability.shape} differ in shape")
    values = traversability[labels == PLANT]
    if values.size < max(1, int(min_pixels)):
        return None
    return float(logit(np.median(values)))


def level_summary(levels: np.ndarray) -> Optional[Tuple[float, float, float, int]]:
    """The level of a drive from its frames' levels ((F,), NaN: a frame without one): their
    median, 10 % and 90 % quantiles and the number of frames counted; None when no frame has one."""
    levels = np.asarray(levels, dtype=np.float64)
    counted = levels[np.isfinite(levels)]
    if counted.size == 0:
        return None
    lo, hi = np.quantile(counted, [0.1, 0.9])
    return float(np.median(counted)), float(lo), float(hi), int(counted.size)


__all__ = ["LOGIT_EPS", "MIN_PLANT_PIXELS", "level_summary", "logit", "plant_level"]
