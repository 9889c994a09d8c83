"""Traversability-aware laser filter (no ROS): drop laser returns on traversable plants.

The paper feeds move_base a 2D laser, marking only within 1.0 m, to cover the RGB-D camera's
blind spot in front of the robot. Where leaves hang down to the laser's plane (they do in our
simulated greenhouse, and in any crop whose lower leaves are not removed), the laser marks
them as lethal and the robot cannot enter the path, whatever the semantic map says.

This filter remembers, on a 2D grid in the fixed frame, where the semantic map saw traversable
plant (clearing-cloud points) and where it saw obstacles (obstacle-cloud points) in a height
band around the laser's plane. A laser return is dropped (set to NaN, REP-117 "no measurement")
when its cell or a neighbour was last seen as traversable plant within ``memory`` seconds, and
no cell of that 3x3 neighbourhood was seen as an obstacle more recently. Returns on things the
camera never saw (the blind spot) are kept, so the laser still does its job there.

Coordinates: (N, 2) or (N, 3) points in the fixed frame (``odom``) [m]; times [s].
"""

from dataclasses import dataclass
from typing import Optional

import numpy as np

_OFFSET = 1 << 30  # cell indices are packed as (ix + OFFSET) << 32 | (iy + OFFSET)


@dataclass
class ScanFilterConfig:
    """Parameters of :class:`TraversableScanFilter` (the ``filter:`` keys of ``config/scan_filter.yaml``)."""

    cell_size: float = 0.1  # grid cell side [m] (the voxel size)
    band_min: float = 0.1  # height band of map points used, fixed frame z from [m]
    band_max: float = 0.6  # ... to [m] (laser plane 0.3 m +- leaf height spread)
    memory: float = 30.0  # a cell's last observation is trusted this long [s]

    def validate(self) -> None:
        if self.cell_size <= 0:
            raise ValueError(f"cell_size must be > 0 m, got {self.cell_size}")
        if not self.band_min < self.band_max:
            raise ValueError(f"band_min must be < band_max, got {self.band_min}, {self.band_max}")
        if self.memory <= 0:
            raise ValueError(f"memory must be > 0 s, got {self.memory}")


def _keys(ix: np.ndarray, iy: np.ndarray) -> np.ndarray:
    return ((ix.astype(np.int64) + _OFFSET) << 32) | (iy.astype(np.int64) + _OFFSET)


class TraversableScanFilter:
    """Grid memory of traversable-plant and obstacle cells; decides which laser returns to drop."""

    def __init__(self, config: Optional[ScanFilterConfig] = None):
        self.config = config or ScanFilterConfig()
        self.config.validate()
        self.reset()

    def reset(self) -> None:
        self._keys = np.zeros(0, np.int64)  # sorted cell keys
        self._t_free = np.zeros(0, np.float64)  # last time seen as traversable plant (-inf: never)
        self._t_obstacle = np.zeros(0, np.float64)  # last time seen as obstacle (-inf: never)
        self._last_now: Optional[float] = None

    def __len__(self) -> int:
        return int(self._keys.shape[0])

    def _cells(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64)
        c = np.floor(p[:, :2] / self.config.cell_size).astype(np.int64)
        return _keys(c[:, 0], c[:, 1])

    def _band(self, points) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        z = p[:, 2]
        keep = np.isfinite(p).all(axis=1) & (z >= self.config.band_min) & (z <= self.config.band_max)
        return p[keep]

    def update(self, now: float, free_points: np.ndarray, obstacle_points: np.ndarray) -> None:
        """Record one map cycle: (N, 3) traversable-plant / (M, 3) obstacle points, fixed frame [m].

        Points outside the height band are ignored (ground, leaves far above the laser).
        Cells older than ``memory`` are forgotten. A clock jumping back resets the memory.
        """
        if self._last_now is not None and now < self._last_now:
            self.reset()
        self._last_now = now
        new_free = np.unique(self._cells(self._band(free_points)))
        new_obst = np.unique(self._cells(self._band(obstacle_points)))
        keys = np.unique(np.concatenate([self._keys, new_free, new_obst]))
        t_free = np.full(keys.shape, -np.inf)
        t_obst = np.full(keys.shape, -np.inf)
        if len(self._keys):
            idx = np.searchsorted(keys, self._keys)
            t_free[idx] = self._t_free
            t_obst[idx] = self._t_obstacle
        t_free[np.searchsorted(keys, new_free)] = now
        t_obst[np.searchsorted(keys, new_obst)] = now
        alive = np.maximum(t_free, t_obst) >= now - self.config.memory
        self._keys, self._t_free, self._t_obstacle = keys[alive], t_free[alive], t_obst[alive]

    def _lookup(self, keys: np.ndarray):
        """(t_free, t_obstacle) of each key (-inf where unknown)."""
        t_free = np.full(keys.shape, -np.inf)
        t_obst = np.full(keys.shape, -np.inf)
        if len(self._keys) == 0 or keys.size == 0:
            return t_free, t_obst
        idx = np.clip(np.searchsorted(self._keys, keys), 0, len(self._keys) - 1)
        hit = self._keys[idx] == keys
        t_free[hit] = self._t_free[idx[hit]]
        t_obst[hit] = self._t_obstacle[idx[hit]]
        return t_free, t_obst

    def traversable(self, now: float, endpoints: np.ndarray) -> np.ndarray:
        """(N,) bool: laser return endpoints (N, 2+) in the fixed frame [m] that lie on traversable plant.

        True when the endpoint's cell was last seen (within ``memory``) as traversable plant, or,
        for a cell not seen, when its 8 neighbours hold traversable plant and no obstacle.
        """
        p = np.asarray(endpoints, dtype=np.float64)
        n = p.shape[0]
        if n == 0 or len(self) == 0:
            return np.zeros(n, bool)
        finite = np.isfinite(p[:, :2]).all(axis=1)
        c = np.floor(np.where(finite[:, None], p[:, :2], 0.0) / self.config.cell_size).astype(np.int64)
        horizon = now - self.config.memory
        # Latest observation per cell: free (traversable plant) or obstacle, within the memory.
        own_free, own_obst = self._lookup(_keys(c[:, 0], c[:, 1]))
        own_known = np.maximum(own_free, own_obst) >= horizon
        own_is_free = own_known & (own_free > own_obst)
        any_free = np.zeros(n, bool)
        any_obst = np.zeros(n, bool)
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                if dx == 0 and dy == 0:
                    continue
                t_free, t_obst = self._lookup(_keys(c[:, 0] + dx, c[:, 1] + dy))
                known = np.maximum(t_free, t_obst) >= horizon
                any_free |= known & (t_free > t_obst)
                any_obst |= known & (t_obst >= t_free)
        # Own cell decides; an unseen cell takes a free neighbourhood without obstacles.
        return finite & (own_is_free | (~own_known & any_free & ~any_obst))

    def filter_ranges(self, now: float, ranges: np.ndarray, endpoints: np.ndarray) -> np.ndarray:
        """``ranges`` (N,) float32 with returns on traversable plant replaced by NaN (a copy).

        ``endpoints``: (N, 2+) fixed-frame points of the beams' returns (anything for beams
        without a return; those are left as they are).
        """
        r = np.array(ranges, dtype=np.float32, copy=True)
        ret = np.isfinite(r)
        drop = ret & self.traversable(now, endpoints)
        r[drop] = np.nan
        return r
