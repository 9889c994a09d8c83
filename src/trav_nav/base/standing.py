"""The structural safety net's rule: which voxel columns stand on the floor.

One home for the rule that the perception map (:mod:`trav_nav.mapping.voxel_map`, its
``standing_*`` settings default to the constants here) and the training's negative masks
(:mod:`trav_nav.training.masks`) both apply: a column stands when it has a foot, at least
:data:`STANDING_FOOT_POINTS` points seen from :data:`STANDING_FOOT_HEIGHT` (above the floor's
depth noise) up to :data:`STANDING_FOOT_TOP`, and a voxel in every cell of the band
``[STANDING_MIN_HEIGHT, STANDING_MAX_HEIGHT)``. Heights are metres above the map frame's z = 0
(the floor).
"""

import math
from typing import Optional, Tuple

import numpy as np

from .geometry import unpack_voxel_keys, voxel_column_keys

#: Bottom of the band a standing column fills [m].
STANDING_MIN_HEIGHT = 0.1
#: Top of the band [m] (exclusive): buckets and crates from 0.25 m stand.
STANDING_MAX_HEIGHT = 0.3
#: Lowest foot point [m]: 99 % of the simulated floor points lie below 0.015 m at 3-5 m.
STANDING_FOOT_HEIGHT = 0.04
#: Top of the foot [m] (exclusive; at most :data:`STANDING_MIN_HEIGHT`). 0.05-0.07 m frees the tips of
#: leaves that hang down towards the floor without reaching it (many of Greenhouse B's end at 0.04-0.1 m)
#: and held the same object frames on house 1 (bench/bench_safety_net.py), but freed 1-2 points more of
#: the stems and lost a demo trial (README, The safety net): not the default.
STANDING_FOOT_TOP = 0.1
#: Foot points (accumulated over frames, summed over the column) that a standing column needs.
STANDING_FOOT_POINTS = 20


def standing_cells(voxel_size: float, min_height: float = STANDING_MIN_HEIGHT,
                   max_height: float = STANDING_MAX_HEIGHT) -> Tuple[int, int]:
    """The voxel z indices ``[lo, hi)`` of the standing band for voxels of ``voxel_size`` (at least one cell)."""
    lo = int(math.floor(min_height / voxel_size + 1e-9))
    hi = max(lo + 1, int(math.ceil(max_height / voxel_size - 1e-9)))
    return lo, hi


def foot_band(foot_height: float = STANDING_FOOT_HEIGHT, foot_top: float = STANDING_FOOT_TOP,
              min_height: float = STANDING_MIN_HEIGHT) -> Tuple[float, float]:
    """The heights ``[lo, hi)`` [m] of a column's foot points: ``foot_height`` up to ``foot_top``,
    or up to the band's bottom ``min_height`` where that is lower."""
    return foot_height, min(foot_top, min_height)


def column_index(keys: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """For (M,) sorted non-empty voxel keys: (M,) bool first voxel of its (x, y) column (the
    lowest), and (M,) int64 column index 0..K-1."""
    column = voxel_column_keys(keys)
    first = np.empty(keys.shape[0], dtype=bool)
    first[0] = True
    np.not_equal(column[1:], column[:-1], out=first[1:])
    return first, np.cumsum(first) - 1


def standing_columns(keys: np.ndarray, z_lo: int, z_hi: int, foot: Optional[np.ndarray] = None, min_foot: int = 1,
                     sticky: Optional[np.ndarray] = None) -> np.ndarray:
    """Which voxels lie in a standing column: one with a voxel in every z cell of ``[z_lo, z_hi)``
    and (with ``foot``) at least ``min_foot`` foot points, or (with ``sticky``) one that holds a
    voxel already marked standing.

    Args:
        keys: (M,) int64 sorted unique voxel keys (:func:`trav_nav.base.geometry.pack_voxel_keys`:
            the voxels of one (x, y) column are adjacent, ordered by z).
        z_lo, z_hi: the band of voxel z indices.
        foot: (M,) foot points per voxel (summed over the column), or None: no foot needed.
        min_foot: foot points a column needs.
        sticky: (M,) bool voxels known to stand, or None.
    Returns:
        (M,) bool.
    """
    keys = np.asarray(keys, dtype=np.int64)
    if keys.size == 0:
        return np.zeros(0, dtype=bool)
    _, column_id = column_index(keys)
    num_columns = int(column_id[-1]) + 1
    z = unpack_voxel_keys(keys)[:, 2]
    in_band = (z >= z_lo) & (z < z_hi)
    stands = np.bincount(column_id[in_band], minlength=num_columns) == z_hi - z_lo
    if foot is not None:
        stands &= np.bincount(column_id, weights=foot, minlength=num_columns) >= min_foot
    if sticky is not None:
        stands |= np.bincount(column_id, weights=sticky, minlength=num_columns) > 0
    return stands[column_id]


__all__ = ["STANDING_FOOT_HEIGHT", "STANDING_FOOT_POINTS", "STANDING_FOOT_TOP", "STANDING_MAX_HEIGHT", "STANDING_MIN_HEIGHT",
           "column_index", "standing_cells", "standing_columns"]
