"""The plant level of a frame's traversability: one home for the rule that the map's date
alignment (:mod:`trav_nav.mapping.alignment`) and the calibration step
(:func:`trav_nav.training.tem.plant_levels`, the bundle's ``trav_level``) both apply.

The level is the median of ``logit(clip(t, LOGIT_EPS, 1 - LOGIT_EPS))`` over the pixels the SSM
calls plant, ``t`` the normalised traversability that the map receives.
"""

from typing import Optional

import numpy as np

from .classes import PLANT

#: Least plant pixels of a frame whose level counts.
MIN_PLANT_PIXELS = 100
#: Clip of the normalised traversability before its logit (the output saturates at 0 and 1).
LOGIT_EPS = 1e-4


def logit(t: np.ndarray, dtype=np.float32) -> np.ndarray:
    """Logit of ``t`` clipped to ``[LOGIT_EPS, 1 - LOGIT_EPS]``, as ``dtype``."""
    t = np.clip(np.asarray(t, dtype=dtype), LOGIT_EPS, 1.0 - LOGIT_EPS)
    return np.log(t) - np.log1p(-t)


def plant_logit_level(labels: np.ndarray, logits: np.ndarray, min_pixels: int = MIN_PLANT_PIXELS) -> Optional[float]:
    """Median of ``logits`` (:func:`logit` of the traversability) over the pixels ``labels`` calls
    plant, or None with fewer than ``min_pixels`` of them (both arrays of one shape)."""
    labels = np.asarray(labels)
    logits = np.asarray(logits)
    if labels.shape != logits.shape:
        raise ValueError(f"labels {labels.shape} and traversability {logits.shape} differ in shape")
    plant = labels == PLANT
    if int(np.count_nonzero(plant)) < max(1, int(min_pixels)):
        return None
    return float(np.median(logits[plant]))


def plant_level(labels: np.ndarray, traversability: np.ndarray, min_pixels: int = MIN_PLANT_PIXELS) -> Optional[float]:
    """The plant level of a frame: median logit of its normalised traversability over the pixels
    labelled plant, or None with fewer than ``min_pixels`` of them."""
    return plant_logit_level(labels, logit(traversability), min_pixels)


__all__ = ["LOGIT_EPS", "MIN_PLANT_PIXELS", "logit", "plant_level", "plant_logit_level"]
