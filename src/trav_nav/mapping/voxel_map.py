"""The semantic 3D voxel map of Matsuzaki et al. 2022 (section "3D semantic voxel map").

Each frame's points (from :mod:`trav_nav.mapping.projection`) fall into cubic voxels. Per frame
and voxel, the mode of the class histogram is the class observation ``z^o`` (ties go to the lower
class index) and the mean traversability is the traversability observation ``z^tau``. Both are
fused per voxel with Bayes' rule and the bundle's calibrated likelihoods:

    P(l | z^o_1..t)   = eta P(z^o_t | l) P(l | z^o_1..t-1)          (class, C states)
    P(tau | z^tau_1..t) = eta P(bin(z^tau_t) | tau) P(tau | ...)    (traversable or not, 20 bins)

One addition to the paper: a point labelled ground that lies higher than ``ground_max_height``
above the map frame's z = 0 plane (the floor) casts no class vote; the geometry contradicts the
label. Segmentation bleeds the floor's label into the edges of leaves hanging just above it, and
those votes would otherwise keep a leaf voxel "ground", i.e. an obstacle. The point still counts
for the voxel's traversability and centroid. ``ground_max_height = inf`` restores the paper.

The structural safety net, another addition (``standing_net``, on by default; off = the paper):
a voxel column that rises from the floor is *standing* (a post, a pole, a stem, a crate, a
person's legs), and no voxel of it is ever freed, whatever the network says. Rising from the
floor means both: a foot, at least ``standing_foot_points`` points seen between
``standing_foot_height`` (above the floor's depth noise) and ``standing_foot_top`` (or the
band's bottom, if lower), and a voxel
in every cell of the band ``[standing_min_height, standing_max_height)``. Plant parts that hang
into the path from above leave a gap over the floor and are freed as before, also a leaf whose
tip hangs down into the band. The lid of a standing object over cells the camera cannot see (a
crate's) stands with it (:func:`spread_to_roofs`). A column once seen standing stays
standing while any of its voxels is in the map: close to the robot the camera no longer sees an
object's foot, whose voxels then go stale and are removed, while the object's upper voxels are
still observed. The net rests on geometry alone, so an object of a colour or shape that no
training image showed, which the network may call traversable plant, still stops the robot. Its
cost: a leaf that hangs down to the foot's height (touches the floor, nearly) stays an obstacle
over its whole column.

Class posteriors are kept as normalised log-probabilities, traversability as log-odds; both are
clamped to ``[min_probability, 1 - min_probability]`` so that a voxel can still change its mind.
Priors are uniform (1/C per class, 0.5 traversable). A voxel's point is the centroid of all
points that ever fell into it. A voxel not observed for ``stale_frames`` consecutive frames is
removed, so the map stays local and bounded.

Outputs (at the voxel centroids):
  * obstacle cloud: every voxel except "free" ones, free = most probable class plant and
    P(traversable) > threshold and (with the safety net) not in a standing column. Ground voxels
    are obstacles here, as in the paper ("the others as obstacles"); consumers drop them by
    height (costmap ``min_obstacle_height``, the safety controller's height band).
  * clearing cloud: free voxels and ground voxels, for costmap ray-tracing (a cloud of only
    obstacles never clears a cell; see DESIGN.md).
  * colours for rviz: plant blue, artificial red, ground yellow, free (traversable plant) green.

Geometry-only mode (the paper's navigation baseline, "considers all the voxels as obstacles"):
every voxel is in the obstacle cloud and the clearing cloud is also every voxel, i.e. the same
cloud marks and clears, which is how a plain depth camera is configured in a costmap. The floor
is left to the consumer's height filter, exactly as in the semantic mode, so both modes differ
only in the semantics. Classes are still fused (for the rviz colours).

Storage: voxel keys (``trav_nav.base.geometry.pack_voxel_keys``) kept sorted, with parallel numpy
arrays; a frame is merged with ``searchsorted`` and bincounts, no per-voxel Python.
"""

import math
import time
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from trav_nav.base.camera import PinholeCamera
from trav_nav.base.classes import CLASS_COLOURS, GROUND, PLANT, SSM_CLASSES, TRAVERSABLE_PLANT_COLOUR
from trav_nav.base.constants import TRAV_BINS, traversability_bins
from trav_nav.base.geometry import pack_voxel_keys, unpack_voxel_keys
from trav_nav.base.standing import (
    STANDING_FOOT_HEIGHT,
    STANDING_FOOT_POINTS,
    STANDING_FOOT_TOP,
    STANDING_MAX_HEIGHT,
    STANDING_MIN_HEIGHT,
    column_index,
    foot_band,
    standing_cells,
    standing_columns,
)
from trav_nav.mapping.projection import DepthProjector, Observation

#: Per-frame voxel boxes up to this many cells are binned with a dense bincount; larger ones sort.
_DENSE_BINNING_MAX_CELLS = 2_000_000


@dataclass
class VoxelMapConfig:
    """Parameters of :class:`VoxelMap` and of the back-projection that feeds it.

    Attributes:
        voxel_size: voxel side [m] (paper: 0.1).
        max_range: depth beyond this is dropped [m].
        min_range: depth at or below this is dropped [m].
        stale_frames: a voxel unobserved for this many consecutive frames is removed (paper: 10).
        threshold: P(traversable) above which a plant voxel is free. 0.5, the decision for equal
            costs of the two errors, is applied to the fused posterior. The paper uses 0.75, the
            threshold it chose for single pixels of the TEM output (the bundle's ``threshold``);
            ``trav_nav map-threshold`` measures both on the voxel map (docs in its module).
        geometry_only: the baseline: every voxel is an obstacle (and clears, see module doc).
        num_classes: number of SSM classes C (plant, artificial, ground).
        trav_bins: number of equal-width traversability bins of the likelihood table.
        min_probability: posterior clamp: no class / traversability posterior goes below this.
        likelihood_floor: likelihood table entries are raised to at least this (then renormalised)
            so that a single observation never drives a posterior to 0.
        depth_resize: ``"nearest"`` or ``"min"``: how depth is resized to the prediction size.
        ground_max_height: a point labelled ground higher than this above the map frame's
            z = 0 plane (the floor, as costmap_2d's obstacle heights also assume) casts no class
            vote: the geometry contradicts the label [m]. It still counts for traversability and
            the centroid. ``inf`` = the paper's fusion, every label counts. Dropping these votes
            can only keep a voxel from being ground (never free); it is freed only if plant wins
            (a voxel with no vote at all stays uniform, which ties to plant) and its
            traversability is above ``threshold``.
        standing_net: the structural safety net (module doc): voxels of columns standing on the
            floor are never freed. False = the paper's map, which frees every traversable plant voxel.
        standing_min_height, standing_max_height: the band [m above the map frame's z = 0] in
            which every voxel cell of a column must be occupied for the column to stand. The
            lower edge lies at the top of the floor's own voxels; the upper one at the top of the
            lowest objects that the robot must not push (buckets, crates).
        standing_foot_height, standing_foot_top: a column's foot: points from this height [m]
            up to this one (exclusive; ``standing_min_height`` where that is lower). The bottom lies above
            the floor's depth noise at the mapping range, so that the floor itself is no foot;
            the top below the tips of leaves that hang down towards the floor and do not reach it.
        standing_foot_points: foot points (accumulated over frames, summed over the column)
            that a standing column needs.
        standing_roof_height, standing_roof_rings: lids of standing objects (a crate's, over
            cells the camera cannot see) lower than this [m] stand too, up to this many voxels
            from a standing column's top (:func:`spread_to_roofs`); 0 rings: off.
        standing_lid_thickness: a lid on the boundary between two voxel layers fills two voxels
            of its column, whose centroids lie at most this far apart [m] (less than
            ``voxel_size``); 0: one-voxel lids only.
        trav_align_window: the date alignment of the TEM's output before this map
            (:mod:`trav_nav.mapping.alignment`, applied by :class:`~trav_nav.mapping.pipeline.PerceptionPipeline`
            for a bundle with a ``trav_level``): frames whose plant levels make the running median;
            0: off (the paper's map, and every bundle without a level).
        trav_align_offset: the aligned level sits this far above the calibration drive's level
            [logit]: the map's operating point on the TEM's output (higher: more plant freed).
    """

    voxel_size: float = 0.1
    max_range: float = 5.0
    min_range: float = 0.1
    stale_frames: int = 10
    threshold: float = 0.5
    geometry_only: bool = False
    num_classes: int = 3
    trav_bins: int = TRAV_BINS
    min_probability: float = 1e-3
    likelihood_floor: float = 1e-4
    depth_resize: str = "nearest"
    ground_max_height: float = 0.2
    standing_net: bool = True
    standing_min_height: float = STANDING_MIN_HEIGHT
    standing_max_height: float = STANDING_MAX_HEIGHT
    standing_foot_height: float = STANDING_FOOT_HEIGHT
    standing_foot_top: float = STANDING_FOOT_TOP
    standing_foot_points: int = STANDING_FOOT_POINTS
    standing_roof_height: float = 0.6
    standing_roof_rings: int = 4
    standing_lid_thickness: float = 0.03
    trav_align_window: int = 10
    trav_align_offset: float = 1.4

    def __post_init__(self) -> None:
        if not self.voxel_size > 0:
            raise ValueError(f"voxel_size must be positive, got {self.voxel_size}")
        if not self.max_range > self.min_range >= 0:
            raise ValueError(f"need max_range > min_range >= 0, got {self.max_range}, {self.min_range}")
        if self.stale_frames < 1:
            raise ValueError(f"stale_frames must be >= 1, got {self.stale_frames}")
        if not 0.0 <= self.threshold <= 1.0:
            raise ValueError(f"threshold must be in [0, 1], got {self.threshold}")
        if self.num_classes < 1 or self.num_classes > 255 or self.trav_bins < 1:
            raise ValueError(f"bad num_classes={self.num_classes} or trav_bins={self.trav_bins}")
        if not 0.0 < self.min_probability < 0.5:
            raise ValueError(f"min_probability must be in (0, 0.5), got {self.min_probability}")
        if not 0.0 <= self.likelihood_floor < 1.0:
            raise ValueError(f"likelihood_floor must be in [0, 1), got {self.likelihood_floor}")
        if not self.ground_max_height > 0:  # also rejects NaN; inf disables the check
            raise ValueError(f"ground_max_height must be positive (inf: off), got {self.ground_max_height}")
        if not 0.0 <= self.standing_min_height < self.standing_max_height < math.inf:
            raise ValueError(
                f"need 0 <= standing_min_height < standing_max_height (finite), got {self.standing_min_height}, {self.standing_max_height}"
            )

        if not 0.0 <= self.standing_foot_height < min(self.standing_foot_top, self.standing_min_height):
            raise ValueError("need 0 <= standing_foot_height < standing_foot_top and standing_min_height, got "
                             f"{self.standing_foot_height}, {self.standing_foot_top}, {self.standing_min_height}")
        if self.standing_foot_points < 1:
            raise ValueError(f"standing_foot_points must be >= 1, got {self.standing_foot_points}")
        if self.standing_roof_rings < 0 or not self.standing_roof_height >= 0:
            raise ValueError(f"need standing_roof_rings >= 0 and standing_roof_height >= 0, got {self.standing_roof_rings}, "
                             f"{self.standing_roof_height}")
        if not 0.0 <= self.standing_lid_thickness < self.voxel_size:
            raise ValueError(f"need 0 <= standing_lid_thickness < voxel_size, got {self.standing_lid_thickness}")
        if self.trav_align_window < 0 or not math.isfinite(self.trav_align_offset):
            raise ValueError(f"need trav_align_window >= 0 (0: off) and a finite trav_align_offset, got {self.trav_align_window}, "
                             f"{self.trav_align_offset}")

    def standing_cells(self) -> Tuple[int, int]:
        """The voxel z indices ``[lo, hi)`` of the standing band (at least one cell)."""
        return standing_cells(self.voxel_size, self.standing_min_height, self.standing_max_height)

    def foot_band(self) -> Tuple[float, float]:
        """The heights ``[lo, hi)`` [m] of a column's foot points: ``standing_foot_height`` up to
        ``standing_foot_top``, or up to the band's bottom where that is lower
        (:func:`trav_nav.base.standing.foot_band`)."""
        return foot_band(self.standing_foot_height, self.standing_foot_top, self.standing_min_height)


@dataclass
class IntegrationResult:
    """What one :meth:`VoxelMap.integrate` call did (counts and stage times [s]; ``time_prune_s``
    covers the removal of stale voxels and the standing-column update)."""

    frame: int
    num_points: int
    num_frame_voxels: int
    num_new_voxels: int
    num_removed_voxels: int
    num_voxels: int
    time_binning_s: float
    time_update_s: float
    time_prune_s: float


@dataclass
class VoxelSnapshot:
    """The map's voxels at one moment, all arrays of length M (number of voxels).

    Attributes:
        keys: (M,) int64 sorted voxel keys.
        centroids: (M, 3) float32 centroid of all points seen in each voxel, map frame [m].
        class_probs: (M, C) float32 posterior class probabilities.
        labels: (M,) uint8 most probable class.
        p_traversable: (M,) float32 posterior P(traversable).
        free: (M,) bool traversable plant (never set in geometry-only mode).
        standing: (M,) bool in a column that stands on the floor (safety net; all False when off).
        obstacle: (M,) bool voxels of the obstacle cloud.
        clearing: (M,) bool voxels of the clearing cloud.
        num_points: (M,) int64 points accumulated per voxel.
    """

    keys: np.ndarray
    centroids: np.ndarray
    class_probs: np.ndarray
    labels: np.ndarray
    p_traversable: np.ndarray
    free: np.ndarray
    standing: np.ndarray
    obstacle: np.ndarray
    clearing: np.ndarray
    num_points: np.ndarray

    @property
    def obstacle_points(self) -> np.ndarray:
        """(K, 3) float32 obstacle cloud, map frame [m]."""
        return self.centroids[self.obstacle]

    @property
    def clearing_points(self) -> np.ndarray:
        """(L, 3) float32 clearing cloud, map frame [m]."""
        return self.centroids[self.clearing]

    def colours(self) -> np.ndarray:
        """(M, 3) uint8 RGB per voxel: the paper's class colours, free voxels green."""
        table = np.zeros((256, 3), dtype=np.uint8)
        for index, name in enumerate(SSM_CLASSES):
            table[index] = CLASS_COLOURS[name]
        rgb = table[self.labels]
        rgb[self.free] = TRAVERSABLE_PLANT_COLOUR
        return rgb

    def __len__(self) -> int:
        return int(self.keys.shape[0])


def _normalised_rows(table: np.ndarray, floor: float, name: str, shape: Sequence[int]) -> np.ndarray:
    table = np.asarray(table, dtype=np.float64)
    if table.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {table.shape}")
    if not np.all(np.isfinite(table)) or np.any(table < 0) or np.any(table.sum(axis=1) <= 0):
        raise ValueError(f"{name} must be finite, non-negative, with a positive sum in every row")
    table = table / table.sum(axis=1, keepdims=True)
    if floor > 0:
        table = np.maximum(table, floor)
        table = table / table.sum(axis=1, keepdims=True)
    return table


def _log_normalise(log_p: np.ndarray) -> np.ndarray:
    """Normalise (K, C) log-probabilities along axis 1 (log-sum-exp)."""
    m = log_p.max(axis=1, keepdims=True)
    return log_p - (m + np.log(np.exp(log_p - m).sum(axis=1, keepdims=True)))


#: The 8 horizontal neighbours of a voxel (dx, dy, 0).
_RING = np.array([[dx, dy, 0] for dx in (-1, 0, 1) for dy in (-1, 0, 1) if dx or dy], dtype=np.int64)


def spread_to_roofs(keys: np.ndarray, standing: np.ndarray, z_floor: int, z_top: int, rings: int,
                    centroid_z: Optional[np.ndarray] = None, lid_thickness: float = 0.0) -> np.ndarray:
    """Extend ``standing`` over the lids of standing objects.

    The camera sees the lid of a crate or a bucket, but not the cells below it: those columns
    hold the lid (lower than ``z_top``, above ``z_floor``) and nothing else. The lid is one voxel,
    or two when it lies on the boundary between two voxel layers: then the points of both voxels
    lie within ``lid_thickness`` of each other (their centroids, ``centroid_z``). A lid whose top
    voxel lies next to the top voxel of a standing column, at the same height, stands too (the
    whole lid column); repeated ``rings`` times across the lid. A column that holds anything else
    (a leaf over the floor it was seen against, a canopy over a leaf, a leaf across a layer
    boundary whose points lie farther apart) never takes part, nor does a lid beside a standing
    column's side rather than its top (a thin leaf sloping up from a standing one).

    Args:
        keys: (M,) int64 sorted unique voxel keys.
        standing: (M,) bool.
        z_floor: voxel z index of the floor's top cell; z_top: lids lower than this z index.
        rings: number of one-voxel steps.
        centroid_z: (M,) height of each voxel's centroid [m]; needed when ``lid_thickness > 0``.
        lid_thickness: a two-voxel column is a lid when its centroids lie at most this far apart
            [m]; 0: one-voxel lids only.
    Returns:
        (M,) bool, a superset of ``standing``.
    """
    keys = np.asarray(keys, dtype=np.int64)
    out = np.asarray(standing, dtype=bool).copy()
    if keys.size == 0 or rings < 1 or not out.any():
        return out
    first, column = column_index(keys)
    top = np.empty(keys.shape[0], dtype=bool)  # keys sorted: a column's last voxel is its highest
    top[-1] = True
    top[:-1] = first[1:]
    idx = unpack_voxel_keys(keys)
    size = np.bincount(column)
    inside = np.bincount(column, weights=(idx[:, 2] > z_floor) & (idx[:, 2] < z_top)) == size
    lid_column = (size == 1) & inside
    if lid_thickness > 0:
        cz = None if centroid_z is None else np.asarray(centroid_z)
        if cz is None or cz.shape != keys.shape:
            raise ValueError("lid_thickness > 0 needs centroid_z of the keys' shape")
        two = np.flatnonzero(first & ~top)  # the lower voxel of a column with at least two
        pair = two[(size[column[two]] == 2) & (idx[two + 1, 2] == idx[two, 2] + 1)
                   & (np.abs(cz[two + 1] - cz[two]) <= lid_thickness)]
        lid_column[column[pair]] = inside[column[pair]]
    lid = lid_column[column]
    candidate = np.flatnonzero(lid & top)  # a lid's top voxel meets its neighbours' tops
    for _ in range(int(rings)):
        todo = candidate[~out[candidate]]
        if todo.size == 0:
            break
        neighbours = pack_voxel_keys((idx[todo, None, :] + _RING[None]).reshape(-1, 3))
        pos = np.minimum(np.searchsorted(keys, neighbours), keys.size - 1)
        hit = (keys[pos] == neighbours) & out[pos] & top[pos]
        grown = todo[hit.reshape(todo.size, -1).any(axis=1)]
        if grown.size == 0:
            break
        out[grown] = True
    return out | (lid & out[np.flatnonzero(top)][column])  # a lid stands as a whole


class VoxelMap:
    """A local semantic voxel map with Bayes-fused classes and traversability.

    Args:
        config: map parameters.
        class_likelihood: (C, C) P(observed class z | true class l), indexed ``[l, z]``
            (the bundle's ``meta.class_likelihood``); rows are normalised here.
        trav_likelihood: (2, bins) P(traversability bin | tau), indexed ``[tau, bin]``
            (tau = 0 not traversable, 1 traversable; the bundle's ``meta.trav_likelihood``).
    """

    def __init__(self, config: VoxelMapConfig, class_likelihood: np.ndarray, trav_likelihood: np.ndarray):
        self.config = config
        C, B = config.num_classes, config.trav_bins
        cls_lik = _normalised_rows(class_likelihood, config.likelihood_floor, "class_likelihood", (C, C))
        trav_lik = _normalised_rows(trav_likelihood, config.likelihood_floor, "trav_likelihood", (2, B))
        #: (C_obs, C_true) log P(z | l): row z is the update of an observation z.
        self._log_class_update = np.ascontiguousarray(np.log(cls_lik).T)
        #: (B,) log P(bin | 1) - log P(bin | 0): the log-odds update of a bin.
        self._logodds_update = np.log(trav_lik[1]) - np.log(trav_lik[0])
        self._log_pmin = float(np.log(config.min_probability))
        #: Back-projects frames with this map's range limits and depth resizing.
        self.projector = DepthProjector(config.max_range, config.min_range, config.depth_resize, config.num_classes)
        self._logodds_max = float(np.log((1.0 - config.min_probability) / config.min_probability))
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget every voxel and restart the frame counter."""
        C = self.config.num_classes
        self._keys = np.zeros(0, dtype=np.int64)
        self._log_class = np.zeros((0, C), dtype=np.float64)
        self._logodds = np.zeros(0, dtype=np.float64)
        self._sum_xyz = np.zeros((0, 3), dtype=np.float64)
        self._count = np.zeros(0, dtype=np.int64)
        self._last_seen = np.zeros(0, dtype=np.int64)
        self._foot = np.zeros(0, dtype=np.int64)
        self._standing = np.zeros(0, dtype=bool)
        self._frame = 0
        self._snapshot: Optional[VoxelSnapshot] = None

    def __len__(self) -> int:
        return int(self._keys.shape[0])

    @property
    def frame(self) -> int:
        """Number of frames integrated since construction or the last :meth:`reset`."""
        return self._frame

    @property
    def nbytes(self) -> int:
        """Bytes held by the voxel arrays."""
        arrays = (self._keys, self._log_class, self._logodds, self._sum_xyz, self._count, self._last_seen, self._foot,
                  self._standing)
        return sum(a.nbytes for a in arrays)

    # ---------------------------------------------------------------- binning
    def _bin_frame(self, obs: Observation):
        """Group a frame's points by voxel.

        Returns sorted unique keys (V,), per-voxel class histograms (V, C) int64 (without the
        ground votes above ``ground_max_height``), point counts (V,) int64, traversability sums
        (V,) float64, coordinate sums (V, 3) float64 and foot points (V,) int64 (heights in
        :meth:`VoxelMapConfig.foot_band`).
        """
        C = self.config.num_classes
        P = obs.points_map
        inv_size = np.float32(1.0 / self.config.voxel_size)
        # Column by column (reductions along axis 0 of an (N, 3) array are slow in numpy), in
        # float32: voxel indices are integers far below 2**24, so they are exact.
        cols = []
        for i in range(3):
            c = P[:, i] * inv_size
            np.floor(c, out=c)
            cols.append(c)
        lo = np.array([c.min() for c in cols], dtype=np.float64).astype(np.int64)
        dims = np.array([c.max() for c in cols], dtype=np.float64).astype(np.int64) - lo + 1
        num_cells = int(np.prod(dims))
        if num_cells <= _DENSE_BINNING_MAX_CELLS:
            # Linear index in a box around the frame, in (x, y, z) row-major order: increasing
            # linear index == increasing packed key, so the occupied cells come out sorted.
            # All values stay below num_cells <= 2**21, exact in float32.
            for c, offset in zip(cols, lo):
                c -= np.float32(offset)
            lin_f = cols[0]
            lin_f *= np.float32(dims[1])
            lin_f += cols[1]
            lin_f *= np.float32(dims[2])
            lin_f += cols[2]
            lin = lin_f.astype(np.int64)
            occupied = np.zeros(num_cells, dtype=bool)
            occupied[lin] = True
            cells = np.flatnonzero(occupied)
            vid = (np.cumsum(occupied) - 1)[lin]
            cell_idx = np.stack(np.unravel_index(cells, tuple(int(d) for d in dims)), axis=1) + lo
            keys = pack_voxel_keys(cell_idx)
        else:
            keys, vid = np.unique(pack_voxel_keys(np.stack([c.astype(np.int64) for c in cols], axis=1)), return_inverse=True)
            vid = vid.ravel()
        V = keys.shape[0]
        votes = vid * C + obs.labels
        gmax = self.config.ground_max_height
        if GROUND < C and np.isfinite(gmax):
            votes = votes[(obs.labels != GROUND) | (P[:, 2] <= gmax)]
        hist = np.bincount(votes, minlength=V * C).reshape(V, C)
        counts = np.bincount(vid, minlength=V)
        trav_sum = np.bincount(vid, weights=obs.traversability, minlength=V)
        xyz_sum = np.empty((V, 3), dtype=np.float64)
        for i in range(3):
            xyz_sum[:, i] = np.bincount(vid, weights=obs.points_map[:, i], minlength=V)
        z = P[:, 2]
        foot_lo, foot_hi = self.config.foot_band()
        in_foot = (z >= np.float32(foot_lo)) & (z < np.float32(foot_hi))
        foot = np.bincount(vid[in_foot], minlength=V)
        return keys, hist, counts, trav_sum, xyz_sum, foot

    # ------------------------------------------------------------------ merge
    def _insert(self, keys: np.ndarray) -> Tuple[np.ndarray, int]:
        """Make sure every key of the sorted unique ``keys`` exists; return their indices and the number added."""
        M = self._keys.shape[0]
        pos = np.searchsorted(self._keys, keys)
        found = np.zeros(keys.shape[0], dtype=bool)
        inside = pos < M
        found[inside] = self._keys[pos[inside]] == keys[inside]
        new = ~found
        num_new = int(new.sum())
        index = pos + np.cumsum(new) - new
        if num_new:
            C = self.config.num_classes
            is_new_slot = np.zeros(M + num_new, dtype=bool)
            is_new_slot[index[new]] = True
            old_slot = ~is_new_slot

            def grow(old: np.ndarray, fill) -> np.ndarray:
                out = np.empty((M + num_new,) + old.shape[1:], dtype=old.dtype)
                out[old_slot] = old
                out[is_new_slot] = fill
                return out

            self._keys = grow(self._keys, keys[new])
            self._log_class = grow(self._log_class, -np.log(C))
            self._logodds = grow(self._logodds, 0.0)
            self._sum_xyz = grow(self._sum_xyz, 0.0)
            self._count = grow(self._count, 0)
            self._last_seen = grow(self._last_seen, self._frame)
            self._foot = grow(self._foot, 0)
            self._standing = grow(self._standing, False)
        return index, num_new

    def observe(
        self, depth: np.ndarray, labels: np.ndarray, traversability: np.ndarray, camera: PinholeCamera, T_map_camera: np.ndarray
    ) -> Observation:
        """Back-project a predicted frame with this map's range limits (see :meth:`DepthProjector.project`).

        Args:
            depth: (H, W) depth [m] registered to the RGB image, of ``camera``'s size.
            labels: (h, w) uint8 predicted classes (any size; depth is resized to it).
            traversability: (h, w) float32 normalised traversability in [0, 1].
            camera: intrinsics of the depth image.
            T_map_camera: (4, 4) camera optical frame -> map frame.
        """
        return self.projector.project(depth, labels, traversability, camera, T_map_camera)

    def integrate(self, obs: Observation) -> IntegrationResult:
        """Fuse one frame into the map, then drop stale voxels.

        Every call counts as a frame for staleness, also one without points.
        """
        cfg = self.config
        C = cfg.num_classes
        t0 = time.perf_counter()
        n = obs.num_points
        num_frame_voxels = num_new = 0
        if n:
            if int(obs.labels.max()) >= C:
                raise ValueError(f"observation labels must be < num_classes={C}, got {int(obs.labels.max())}")
            if not np.all(np.isfinite(obs.points_map)):
                raise ValueError("observation points must be finite")
            keys, hist, counts, trav_sum, xyz_sum, foot = self._bin_frame(obs)
            num_frame_voxels = keys.shape[0]
        t1 = time.perf_counter()
        if n:
            index, num_new = self._insert(keys)
            # Class: the mode of the frame's histogram (argmax: ties to the lower class index);
            # voxels whose every vote was dropped (ground above ground_max_height) keep theirs.
            voted = hist.any(axis=1)
            vi = index[voted]
            z_class = hist[voted].argmax(axis=1)
            log_post = self._log_class[vi] + self._log_class_update[z_class]
            self._log_class[vi] = _log_normalise(np.maximum(_log_normalise(log_post), self._log_pmin))
            # Traversability: the frame's mean, binned, as a log-odds update.
            mean_trav = trav_sum / counts
            bins = traversability_bins(mean_trav, cfg.trav_bins)
            self._logodds[index] = np.clip(self._logodds[index] + self._logodds_update[bins], -self._logodds_max, self._logodds_max)
            self._sum_xyz[index] += xyz_sum
            self._count[index] += counts
            self._foot[index] += foot
            self._last_seen[index] = self._frame
        t2 = time.perf_counter()
        stale = (self._frame - self._last_seen) >= cfg.stale_frames
        num_removed = int(np.count_nonzero(stale))
        if num_removed:
            keep = ~stale
            self._keys = self._keys[keep]
            self._log_class = self._log_class[keep]
            self._logodds = self._logodds[keep]
            self._sum_xyz = self._sum_xyz[keep]
            self._count = self._count[keep]
            self._last_seen = self._last_seen[keep]
            self._foot = self._foot[keep]
            self._standing = self._standing[keep]
        if cfg.standing_net and not cfg.geometry_only:
            z_lo, z_hi = cfg.standing_cells()
            self._standing = standing_columns(self._keys, z_lo, z_hi, foot=self._foot, min_foot=cfg.standing_foot_points,
                                              sticky=self._standing)
            z_roof = int(math.ceil(cfg.standing_roof_height / cfg.voxel_size - 1e-9))
            centroid_z = self._sum_xyz[:, 2] / np.maximum(self._count, 1) if cfg.standing_lid_thickness > 0 else None
            self._standing = spread_to_roofs(self._keys, self._standing, z_lo - 1, z_roof, cfg.standing_roof_rings,
                                             centroid_z, cfg.standing_lid_thickness)
        t3 = time.perf_counter()
        frame = self._frame
        self._frame += 1
        self._snapshot = None
        return IntegrationResult(frame, n, num_frame_voxels, num_new, num_removed, len(self), t1 - t0, t2 - t1, t3 - t2)

    # ---------------------------------------------------------------- outputs
    def snapshot(self) -> VoxelSnapshot:
        """The current voxels with their classes, traversability and cloud membership (cached)."""
        if self._snapshot is None:
            cfg = self.config
            labels = self._log_class.argmax(axis=1).astype(np.uint8) if len(self) else np.zeros(0, np.uint8)
            p_trav = 1.0 / (1.0 + np.exp(-self._logodds))
            centroids = (self._sum_xyz / np.maximum(self._count, 1)[:, None]).astype(np.float32)
            standing = self._standing.copy()
            if cfg.geometry_only:
                free = np.zeros(len(self), dtype=bool)
                obstacle = np.ones(len(self), dtype=bool)
                clearing = np.ones(len(self), dtype=bool)
            else:
                free = (labels == PLANT) & (p_trav > cfg.threshold) & ~standing
                obstacle = ~free
                clearing = free | (labels == GROUND) if cfg.num_classes > GROUND else free
            self._snapshot = VoxelSnapshot(
                keys=self._keys.copy(),
                centroids=centroids,
                class_probs=np.exp(self._log_class).astype(np.float32),
                labels=labels,
                p_traversable=p_trav.astype(np.float32),
                free=free,
                standing=standing,
                obstacle=obstacle,
                clearing=clearing,
                num_points=self._count.copy(),
            )
        return self._snapshot


__all__ = ["IntegrationResult", "VoxelMap", "VoxelMapConfig", "VoxelSnapshot", "spread_to_roofs", "standing_columns"]
