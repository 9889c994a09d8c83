"""Date alignment of the TEM's output before the map (an addition to the paper).

The TEM's output moves with the greenhouse's date as a whole: with the default bundle (its TEM
and tables from house 0's date B drive) the median logit of the plant pixels is about 2.4 on date A
and 1.1-1.5 on date B, and leaves, leaf stalks and stems move alike (README, "One level for both
dates"). One likelihood table P(z_tau | tau) then fits one date only. :class:`TraversabilityAligner`
shifts each frame's output in logit space so that the running median of the frames' plant
level (:func:`plant_level`) sits at a reference: the level of the bundle's calibration drive
(``BundleMeta.trav_level``) plus an offset (``VoxelMapConfig.trav_align_offset``), a setting of
the map's operating point as the threshold is. The shift is one number a frame: the ranking of
the pixels within a frame, and so what the TEM tells apart, is unchanged.

The level (:func:`trav_nav.base.levels.plant_level`) is the median logit of the normalised
traversability over the pixels the SSM calls plant; a frame with fewer than
:data:`~trav_nav.base.levels.MIN_PLANT_PIXELS` plant pixels adds no level (the last shift holds).
"""

import math
from collections import deque
from typing import Optional, Sequence, Tuple

import numpy as np

from trav_nav.base.levels import MIN_PLANT_PIXELS, plant_level


class TraversabilityAligner:
    """Shift a stream of frames' traversability to one plant level.

    Args:
        reference: target level [logit]: the calibration drive's plant level plus the map's offset.
        window: frames whose levels make the running median (>= 1).
        min_pixels: least plant pixels of a frame that adds a level.
    """

    def __init__(self, reference: float, window: int = 10, min_pixels: int = MIN_PLANT_PIXELS):
        if not np.isfinite(reference):
            raise ValueError(f"reference level must be finite, got {reference!r}")
        if int(window) < 1:
            raise ValueError(f"window must be >= 1 frame, got {window!r}")
        self.reference = float(reference)
        self.min_pixels = int(min_pixels)
        self._levels: deque = deque(maxlen=int(window))
        self.shift = 0.0

    def reset(self) -> None:
        """Forget the levels seen (a new drive, a map reset): the next frame starts anew."""
        self._levels.clear()
        self.shift = 0.0

    def __call__(self, labels: np.ndarray, traversability: np.ndarray) -> Tuple[np.ndarray, float]:
        """The frame's traversability shifted by the current shift (float32, same shape), and the shift [logit].

        Before any frame with enough plant pixels the output is the input (shift 0)."""
        level = plant_level(labels, traversability, self.min_pixels)
        if level is not None:
            self._levels.append(level)
            self.shift = self.reference - float(np.median(self._levels))
        t = np.asarray(traversability, dtype=np.float32)
        if not self._levels:
            return t, 0.0
        # sigmoid(logit(t) + shift) = t / (t + (1 - t) exp(-shift)): no logarithm per pixel; 0 and 1 stay
        scale = np.float32(math.exp(-self.shift))
        denominator = np.subtract(np.float32(1.0), t)
        denominator *= scale
        denominator += t
        return np.divide(t, denominator, out=denominator), self.shift


def drive_plant_levels(predictor, recording, frames: Optional[Sequence[int]] = None, progress: bool = False) -> np.ndarray:
    """(F,) float64 plant level of each of a recorded drive's frames (all, or ``frames``) as
    ``predictor.predict`` (a model bundle) sees them; NaN for a frame with too few plant pixels.
    Their median is the bundle's ``trav_level`` (``trav_nav bundle-level``)."""
    index = list(range(len(recording))) if frames is None else [int(f) for f in frames]
    if progress:
        from tqdm import tqdm

        index = tqdm(index, desc="plant level", unit="frame")
    out = []
    for i in index:
        pred = predictor.predict(recording.rgb(i))
        level = plant_level(pred.labels, pred.traversability)
        out.append(np.nan if level is None else level)
    return np.asarray(out, dtype=np.float64)


__all__ = ["TraversabilityAligner", "drive_plant_levels"]
