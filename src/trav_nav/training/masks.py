"""Traversability masks from a recorded traversal (paper Sec. III-A).

1. Voxel map of the traversal: every frame's depth is back-projected into the map frame
   (``T_map_camera``) and quantised into voxels (keys from :mod:`trav_nav.base.geometry`).
2. Body sweep: the robot body is a box in ``base_link`` (x forward, y left, z up) of
   ``body_length`` x ``body_width``, from ``body_z_min`` to ``body_z_max`` above the base frame,
   centred ``body_x_offset`` ahead of it. The base trajectory is resampled so that consecutive
   poses are at most ``sweep_step`` apart; a map voxel is *traversed* when its centre lies inside
   the box at one of these poses. ``body_z_min`` > 0 keeps the floor out of the masks.
3. Masks: each frame's pixels are back-projected with their own depth and labelled 1 when the
   voxel they fall in is traversed. This is the projection of the traversed voxels into the
   frame with a depth test at voxel resolution: a traversed voxel hidden behind a nearer surface
   is not labelled, because the pixel sees that surface.
4. Negative evidence (an addition to the paper): the voxels of the traversal's map that lie in a
   column *standing* on the floor, by the perception map's own safety-net rule
   (:mod:`trav_nav.base.standing`, with its default band and foot: stems, posts, pipes on their
   supports), and that the body never swept, are projected
   into every frame the same way. Every traversed voxel lies in the path, so the masks alone
   label no plant part beside it; the standing voxels give the TEM examples of what the robot
   must not push through (``tem.negatives: standing``).

Masks are uint8 PNGs (0/1) ``<out>/<frame>.png`` (default ``<recording>/trav_mask``), the negative
masks likewise in ``<out>/standing/``. Against the simulator's ground truth (evaluation only),
:func:`evaluate_masks` reports the fraction of ground-truth traversable pixels that the masks
label (the paper saw 40-50 % of the traversable plant regions) and the masks' precision, and the
same within the *swept corridor* (:func:`swept_corridor`: what the body box swept along the
drive, traced at 1 cm instead of by voxel centres): the ground truth counts every leaf in view,
most of them in rows the body never entered, which no mask of a traversal can label.
:func:`evaluate_negatives` gives the negative masks' precision and coverage of the non-traversable
plant pixels.
"""

import json
import logging
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Dict, Optional, Sequence, Tuple

import cv2
import numpy as np
from tqdm import tqdm

from ..base.camera import PinholeCamera
from ..base.classes import PLANT
from ..base.geometry import make_transform, matrix_to_quaternion, transform_points, voxel_centres, voxel_keys
from ..base.io_utils import PathLike, atomic_path, write_json_atomic
from ..base.standing import (
    STANDING_FOOT_HEIGHT,
    STANDING_FOOT_POINTS,
    STANDING_FOOT_TOP,
    STANDING_MAX_HEIGHT,
    STANDING_MIN_HEIGHT,
    standing_cells,
    standing_columns,
)
from ..base.standing import foot_band as standing_foot_band
from ..data.recording import Recording, RecordingError, read_tum

log = logging.getLogger(__name__)

MASK_DIR = "trav_mask"
#: Sub-folder of a mask folder with the negative (standing) masks.
NEGATIVE_DIR = "standing"
#: The standing rule of the negative masks (:mod:`trav_nav.base.standing`'s defaults; recorded in masks.json).
STANDING_RULE = {"standing_min_height": STANDING_MIN_HEIGHT, "standing_max_height": STANDING_MAX_HEIGHT,
                 "standing_foot_height": STANDING_FOOT_HEIGHT, "standing_foot_top": STANDING_FOOT_TOP,
                 "standing_foot_points": STANDING_FOOT_POINTS}


@dataclass(frozen=True)
class MaskConfig:
    """Parameters of the traversability masks (lengths in metres); the defaults are
    config/training.yaml's ``masks`` (:class:`~trav_nav.training.config.MasksConfig` adds the inputs)."""

    voxel_size: float = 0.05  #: [m]
    body_length: float = 0.60  #: [m] along base_link x
    body_width: float = 0.50  #: [m] along base_link y
    body_z_min: float = 0.05  #: [m] lower face of the body box above base_link (keeps the floor out)
    body_z_max: float = 1.10  #: [m] upper face of the body box
    body_x_offset: float = 0.0  #: [m] box centre ahead of base_link
    sweep_step: float = 0.025  #: [m] max distance between resampled base poses
    max_range: float = 6.0  #: [m] depth beyond this is not mapped nor labelled
    map_pixel_stride: int = 1  #: back-project every n-th pixel row/column when building the map (1: all; >1 may miss thin leaves)


def _slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    dot = float(np.dot(q0, q1))
    if dot < 0:
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = q0[None] + t[:, None] * (q1 - q0)[None]
    else:
        theta = np.arccos(dot)
        q = (np.sin((1 - t) * theta)[:, None] * q0 + np.sin(t * theta)[:, None] * q1) / np.sin(theta)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def resample_poses(poses: np.ndarray, step: float) -> np.ndarray:
    """(N, 4, 4) poses -> (M, 4, 4) poses with consecutive translations at most ``step`` apart.

    Translation is interpolated linearly, rotation by slerp; the input poses are all kept.
    """
    poses = np.asarray(poses, dtype=np.float64)
    if len(poses) < 2:
        return poses.copy()
    out = [poses[:1]]
    for a, b in zip(poses[:-1], poses[1:]):  # per trajectory segment
        n = max(1, int(np.ceil(np.linalg.norm(b[:3, 3] - a[:3, 3]) / step)))
        t = np.arange(1, n + 1) / n
        seg = np.repeat(np.eye(4)[None], n, axis=0)
        seg[:, :3, 3] = a[:3, 3] + t[:, None] * (b[:3, 3] - a[:3, 3])
        q = _slerp(matrix_to_quaternion(a[:3, :3]), matrix_to_quaternion(b[:3, :3]), t)
        seg[:, :3, :3] = np.stack([make_transform((0, 0, 0), qi)[:3, :3] for qi in q])
        out.append(seg)
    return np.concatenate(out)


def body_contains(points_base: np.ndarray, cfg: MaskConfig) -> np.ndarray:
    """(N,) bool: which (N, 3) points in base_link lie inside the body box."""
    p = points_base
    return (
        (np.abs(p[:, 0] - cfg.body_x_offset) <= cfg.body_length / 2)
        & (np.abs(p[:, 1]) <= cfg.body_width / 2)
        & (p[:, 2] >= cfg.body_z_min)
        & (p[:, 2] <= cfg.body_z_max)
    )


def swept_voxels(map_keys: np.ndarray, T_map_base: np.ndarray, cfg: MaskConfig) -> np.ndarray:
    """Sorted unique keys of the map voxels whose centre is inside the body at some pose.

    Args:
        map_keys: (K,) int64 voxel keys of the map. T_map_base: (N, 4, 4) base trajectory;
            it is resampled to ``cfg.sweep_step``.
    """
    keys = np.unique(np.asarray(map_keys, dtype=np.int64))
    if keys.size == 0 or len(T_map_base) == 0:
        return np.zeros(0, dtype=np.int64)
    centres = voxel_centres(keys, cfg.voxel_size).astype(np.float64)
    poses = resample_poses(T_map_base, cfg.sweep_step)
    # Only voxels within the box's bounding radius (in xy) of a pose can be inside it: bucket the
    # voxels into xy cells of that size and test, per pose, the voxels of the 3 x 3 cells around it.
    radius = np.hypot(abs(cfg.body_x_offset) + cfg.body_length / 2, cfg.body_width / 2) + 1e-6
    cell_xy = np.floor(centres[:, :2] / radius).astype(np.int64)
    cell = cell_xy[:, 0] * 1_000_003 + cell_xy[:, 1]
    order = np.argsort(cell, kind="stable")
    cell_sorted = cell[order]
    inside = np.zeros(keys.size, dtype=bool)
    offsets = np.array([dx * 1_000_003 + dy for dx in (-1, 0, 1) for dy in (-1, 0, 1)], dtype=np.int64)
    for T in poses:  # per pose; the tests over voxels are vectorised
        pc = np.floor(T[:2, 3] / radius).astype(np.int64)
        wanted = pc[0] * 1_000_003 + pc[1] + offsets
        lo = np.searchsorted(cell_sorted, wanted, side="left")
        hi = np.searchsorted(cell_sorted, wanted, side="right")
        if not (hi > lo).any():
            continue
        cand = order[np.concatenate([np.arange(a, b) for a, b in zip(lo, hi) if b > a])]
        cand = cand[~inside[cand]]
        if cand.size:
            p_base = (centres[cand] - T[:3, 3]) @ T[:3, :3]  # R^T (p - t)
            inside[cand[body_contains(p_base, cfg)]] = True
    return keys[inside]


def _frame_keys_z(camera: PinholeCamera, depth: np.ndarray, T_map_camera: np.ndarray, cfg: MaskConfig,
                  stride: int = 1) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`frame_keys` and the points' map-frame heights [m]."""
    if stride > 1:
        sub = depth[::stride, ::stride]
        cam = PinholeCamera(camera.fx / stride, camera.fy / stride, camera.cx / stride, camera.cy / stride, sub.shape[1], sub.shape[0])
        points, idx = cam.backproject(sub, max_range=cfg.max_range)
        v, u = np.divmod(idx, sub.shape[1])
        idx = v * stride * depth.shape[1] + u * stride
    else:
        points, idx = camera.backproject(depth, max_range=cfg.max_range)
    points_map = transform_points(T_map_camera, points)
    return voxel_keys(points_map, cfg.voxel_size), idx, points_map[:, 2]


def frame_keys(camera: PinholeCamera, depth: np.ndarray, T_map_camera: np.ndarray, cfg: MaskConfig,
               stride: int = 1) -> Tuple[np.ndarray, np.ndarray]:
    """Voxel keys of a frame's valid depth pixels and their flat pixel indices (of the full image)."""
    keys, idx, _ = _frame_keys_z(camera, depth, T_map_camera, cfg, stride)
    return keys, idx


def build_voxel_map(recording, cfg: MaskConfig, show: bool = True,
                    foot_band: Optional[Tuple[float, float]] = None) -> Tuple[np.ndarray, Optional[np.ndarray]]:
    """Sorted unique int64 voxel keys of all depth observations of a recording, and with
    ``foot_band`` = (z_min, z_max) [m] the number of points per voxel whose map-frame height lies
    in ``[z_min, z_max)`` (int64, aligned with the keys; None without ``foot_band``)."""
    chunks, foot_chunks = [], []
    merged, merged_foot = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)

    def merge(keys_list, foot_list, keys0, foot0):
        keys = np.concatenate([keys0] + keys_list)
        if foot_band is None:
            return np.unique(keys), foot0
        unique, inverse = np.unique(keys, return_inverse=True)
        counts = np.bincount(inverse, weights=np.concatenate([foot0] + foot_list), minlength=unique.size)
        return unique, counts.astype(np.int64)

    for i in tqdm(range(len(recording)), desc="voxel map", disable=not show, leave=False, mininterval=2.0):
        keys, _, z = _frame_keys_z(recording.camera, recording.depth(i), recording.T_map_camera[i], cfg, cfg.map_pixel_stride)
        unique, inverse = np.unique(keys, return_inverse=True)
        chunks.append(unique)
        if foot_band is not None:
            in_foot = (z >= foot_band[0]) & (z < foot_band[1])
            foot_chunks.append(np.bincount(inverse, weights=in_foot, minlength=unique.size).astype(np.int64))
        if len(chunks) >= 32:
            merged, merged_foot = merge(chunks, foot_chunks, merged, merged_foot)
            chunks, foot_chunks = [], []
    merged, merged_foot = merge(chunks, foot_chunks, merged, merged_foot)
    return merged, (merged_foot if foot_band is not None else None)


def standing_voxels(map_keys: np.ndarray, foot: np.ndarray, traversed: np.ndarray, voxel_size: float) -> np.ndarray:
    """Sorted keys of the map voxels in a standing column (the perception map's safety-net rule
    with its default band and foot, :func:`~trav_nav.base.standing.standing_columns`) that are not
    ``traversed`` (sorted keys).

    Args:
        map_keys: (K,) sorted unique voxel keys of the traversal's map, of side ``voxel_size`` [m].
        foot: (K,) points per voxel in the default foot band (:func:`~trav_nav.base.standing.foot_band`).
    """
    map_keys = np.asarray(map_keys, dtype=np.int64)
    if map_keys.size == 0:
        return map_keys.copy()
    z_lo, z_hi = standing_cells(voxel_size)
    stands = standing_columns(map_keys, z_lo, z_hi, foot=np.asarray(foot), min_foot=STANDING_FOOT_POINTS)
    stands &= ~np.isin(map_keys, traversed)
    return map_keys[stands]


def frame_mask(camera: PinholeCamera, depth: np.ndarray, T_map_camera: np.ndarray, traversed: np.ndarray,
               cfg: MaskConfig) -> np.ndarray:
    """(H, W) uint8 0/1 mask: pixels whose observed surface lies in a traversed voxel (sorted keys)."""
    return frame_masks(camera, depth, T_map_camera, (traversed,), cfg)[0]


def frame_masks(camera: PinholeCamera, depth: np.ndarray, T_map_camera: np.ndarray, voxel_sets: Sequence[np.ndarray],
                cfg: MaskConfig) -> Tuple[np.ndarray, ...]:
    """One (H, W) uint8 0/1 mask per set of sorted voxel keys: pixels whose observed surface lies in
    a voxel of the set (the frame is back-projected once)."""
    keys, idx = frame_keys(camera, depth, T_map_camera, cfg)
    out = []
    for voxels in voxel_sets:
        mask = np.zeros(camera.height * camera.width, dtype=np.uint8)
        if voxels.size and keys.size:
            pos = np.clip(np.searchsorted(voxels, keys), 0, voxels.size - 1)
            mask[idx[voxels[pos] == keys]] = 1
        out.append(mask.reshape(camera.height, camera.width))
    return tuple(out)


class TrajectoryOverride:
    """A recording whose base trajectory is replaced by a TUM file (e.g. RTAB-Map's optimised poses).

    The TUM poses (of base_link, in the map frame) are interpolated to the frame stamps;
    ``T_map_camera = T_map_base @ T_base_camera``. Frames outside the file's time span are dropped.
    """

    def __init__(self, recording: Recording, tum_path: PathLike) -> None:
        stamps, poses = read_tum(tum_path)
        if len(stamps) < 2:
            raise RecordingError(f"{tum_path}: a trajectory needs at least 2 poses")
        self.recording = recording
        self.camera = recording.camera
        keep = np.flatnonzero((recording.stamps >= stamps[0]) & (recording.stamps <= stamps[-1]))
        if keep.size == 0:
            raise RecordingError(f"{tum_path}: its time span [{stamps[0]:.3f}, {stamps[-1]:.3f}] s covers no frame of {recording.root}")
        self.frames = keep
        self.stamps = recording.stamps[keep]
        self.T_map_base = np.stack([_interpolate_pose(stamps, poses, t) for t in self.stamps])
        self.T_map_camera = self.T_map_base @ recording.T_base_camera
        self.trajectory = poses

    def __len__(self) -> int:
        return len(self.frames)

    def depth(self, i: int) -> np.ndarray:
        return self.recording.depth(int(self.frames[i]))


def _interpolate_pose(stamps: np.ndarray, poses: np.ndarray, t: float) -> np.ndarray:
    j = int(np.clip(np.searchsorted(stamps, t), 1, len(stamps) - 1))
    a, b = poses[j - 1], poses[j]
    span = stamps[j] - stamps[j - 1]
    s = 0.0 if span <= 0 else float(np.clip((t - stamps[j - 1]) / span, 0.0, 1.0))
    T = np.eye(4)
    T[:3, 3] = a[:3, 3] + s * (b[:3, 3] - a[:3, 3])
    q = _slerp(matrix_to_quaternion(a[:3, :3]), matrix_to_quaternion(b[:3, :3]), np.array([s]))[0]
    T[:3, :3] = make_transform((0, 0, 0), q)[:3, :3]
    return T


def _pose_source(rec: Recording, trajectory: Optional[PathLike]) -> Tuple[object, np.ndarray, np.ndarray]:
    """(the source of the frames' depth and poses, their recording frame indices, the trajectory the
    body sweeps): the recording itself, or with a TUM ``trajectory`` a :class:`TrajectoryOverride`."""
    if trajectory is None:
        return rec, np.arange(len(rec)), rec.T_map_base
    source = TrajectoryOverride(rec, trajectory)
    return source, source.frames, source.trajectory


@dataclass
class MaskResult:
    """Where the masks went and what the map held."""

    out_dir: Path
    frames: np.ndarray  #: (F,) indices of the recording frames that got a mask
    num_map_voxels: int
    num_traversed_voxels: int
    positive_fraction: float  #: mean fraction of mask pixels per frame
    num_standing_voxels: int = 0
    negative_fraction: float = 0.0  #: mean fraction of negative (standing) mask pixels per frame


def make_masks(recording_dir: PathLike, cfg: MaskConfig, out_dir: Optional[PathLike] = None,
               trajectory: Optional[PathLike] = None, show: bool = True) -> MaskResult:
    """Build the traversability masks of a recording folder (see the module docstring).

    Args:
        recording_dir: a :mod:`trav_nav.data.recording` folder (a rosbag is converted to one by
            ``trav_nav bag-to-recording``).
        out_dir: where ``<frame:06d>.png`` masks go (the negative masks into its ``standing/``);
            default ``<recording_dir>/trav_mask``.
        trajectory: optional TUM file of base_link in the map frame replacing ``base_poses.txt``.
    """
    rec = Recording(recording_dir)
    source, frames, sweep_poses = _pose_source(rec, trajectory)
    out = Path(out_dir) if out_dir is not None else Path(recording_dir) / MASK_DIR
    map_keys, foot = build_voxel_map(source, cfg, show, foot_band=standing_foot_band())
    traversed = swept_voxels(map_keys, sweep_poses, cfg)
    standing = standing_voxels(map_keys, foot, traversed, cfg.voxel_size)
    log.info("voxel map: %d voxels, %d traversed, %d standing", map_keys.size, traversed.size, standing.size)
    fractions, negative_fractions = [], []
    for i in tqdm(range(len(source)), desc="masks", disable=not show, leave=False, mininterval=2.0):
        mask, negative = frame_masks(rec.camera, source.depth(i), source.T_map_camera[i], (traversed, standing), cfg)
        fractions.append(float(mask.mean()))
        negative_fractions.append(float(negative.mean()))
        for folder, image in ((out, mask), (out / NEGATIVE_DIR, negative)):
            with atomic_path(folder / f"{int(frames[i]):06d}.png") as tmp:
                if not cv2.imwrite(str(tmp), image):
                    raise RecordingError(f"could not write mask {tmp}")
    write_json_atomic(out / "masks.json", {"config": asdict(cfg), "frames": [int(f) for f in frames],
                                           "num_map_voxels": int(map_keys.size), "num_traversed_voxels": int(traversed.size),
                                           "num_standing_voxels": int(standing.size),
                                           "standing_rule": STANDING_RULE,
                                           "recording": str(Path(recording_dir).resolve()),
                                           "trajectory": None if trajectory is None else str(trajectory)})
    return MaskResult(out, np.asarray(frames), int(map_keys.size), int(traversed.size), float(np.mean(fractions) if fractions else 0.0),
                      int(standing.size), float(np.mean(negative_fractions) if negative_fractions else 0.0))


def read_mask(mask_dir: PathLike, frame: int) -> np.ndarray:
    """(H, W) uint8 0/1 mask of ``frame``."""
    path = Path(mask_dir) / f"{frame:06d}.png"
    m = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if m is None:
        raise RecordingError(f"missing or unreadable mask {path}")
    return (m > 0).astype(np.uint8)


def read_negative(mask_dir: PathLike, frame: int) -> np.ndarray:
    """(H, W) uint8 0/1 negative (standing) mask of ``frame`` from ``<mask_dir>/standing``."""
    folder = Path(mask_dir) / NEGATIVE_DIR
    if not folder.is_dir():
        raise RecordingError(f"{mask_dir} has no negative masks ({NEGATIVE_DIR}/): they are written by `trav_nav make-masks` "
                             "since 2026-12-18; run it again, or train the TEM with tem.negatives: none")
    return read_mask(folder, frame)


def mask_frames(mask_dir: PathLike) -> Sequence[int]:
    """Frame indices that have a mask in ``mask_dir``."""
    return sorted(int(p.stem) for p in Path(mask_dir).glob("[0-9]*.png"))


#: Cell size [m] of the footprint raster of :func:`swept_corridor`.
CORRIDOR_RESOLUTION = 0.01
#: Most cells of that raster; a longer drive gets coarser cells.
CORRIDOR_MAX_CELLS = 40_000_000


@dataclass(frozen=True)
class SweptCorridor:
    """The volume the body box swept along a planar drive: the union of its footprints at the
    resampled poses, rasterised in the map's xy plane (a cell is in when the footprint covers its
    centre), between ``z_min`` and ``z_max`` [m] in the map frame."""

    origin: np.ndarray  #: (2,) map xy [m] of the centre of cell (row 0, column 0)
    resolution: float  #: [m] cell size
    grid: np.ndarray  #: (rows, columns) bool; rows along map y, columns along map x
    z_min: float
    z_max: float

    def contains(self, points_map: np.ndarray) -> np.ndarray:
        """(N,) bool: which (N, 3) map-frame points lie in the corridor."""
        p = np.asarray(points_map, dtype=np.float64).reshape(-1, 3)
        cell = np.round((p[:, :2] - self.origin) / self.resolution).astype(np.int64)
        rows, cols = self.grid.shape
        ok = (cell[:, 0] >= 0) & (cell[:, 0] < cols) & (cell[:, 1] >= 0) & (cell[:, 1] < rows)
        ok &= (p[:, 2] >= self.z_min) & (p[:, 2] <= self.z_max)
        out = np.zeros(p.shape[0], dtype=bool)
        out[ok] = self.grid[cell[ok, 1], cell[ok, 0]]
        return out


def swept_corridor(T_map_base: np.ndarray, cfg: MaskConfig, resolution: float = CORRIDOR_RESOLUTION) -> SweptCorridor:
    """What the body box swept along the base trajectory (resampled to ``cfg.sweep_step``), traced
    at ``resolution`` [m] (coarser where the raster would exceed :data:`CORRIDOR_MAX_CELLS`).

    A ground robot's drive: the box turns with the base's heading only, and its height band
    ``[body_z_min, body_z_max]`` is measured from the trajectory's median base height.
    :func:`swept_voxels` decides the same by voxel centres; this is the reference that
    :func:`evaluate_masks` measures the masks against.
    """
    poses = resample_poses(np.asarray(T_map_base, dtype=np.float64).reshape(-1, 4, 4), cfg.sweep_step)
    if len(poses) == 0:
        raise ValueError("swept_corridor needs at least one pose")
    hx, hy = cfg.body_length / 2, cfg.body_width / 2
    box = np.array([[hx, hy], [hx, -hy], [-hx, -hy], [-hx, hy]]) + (cfg.body_x_offset, 0.0)
    heading = np.arctan2(poses[:, 1, 0], poses[:, 0, 0])
    cos, sin = np.cos(heading)[:, None], np.sin(heading)[:, None]
    corners = np.stack([cos * box[:, 0] - sin * box[:, 1], sin * box[:, 0] + cos * box[:, 1]], -1) + poses[:, None, :2, 3]
    lo, hi = corners.reshape(-1, 2).min(0), corners.reshape(-1, 2).max(0)
    area = float(np.prod(hi - lo + 2 * resolution))
    resolution = max(float(resolution), float(np.sqrt(area / CORRIDOR_MAX_CELLS)))
    origin = lo - resolution
    cols, rows = (np.ceil((hi - origin) / resolution).astype(int) + 2).tolist()
    grid = np.zeros((rows, cols), dtype=np.uint8)
    shift = 4  # fractional bits of the polygon corners: footprints at a sixteenth of a cell
    pixels = np.round((corners - origin) / resolution * (1 << shift)).astype(np.int32)
    for quad in pixels:  # per pose; each footprint is filled by OpenCV
        cv2.fillConvexPoly(grid, quad, 1, lineType=cv2.LINE_8, shift=shift)
    z0 = float(np.median(poses[:, 2, 3]))
    return SweptCorridor(origin, resolution, grid.astype(bool), z0 + cfg.body_z_min, z0 + cfg.body_z_max)


def _mask_source(recording_dir: PathLike, mask_dir: Path) -> Tuple[Recording, object, np.ndarray, Optional[MaskConfig], np.ndarray]:
    """(the recording, the source of the frames' depth and poses the masks were made with, their
    recording frame indices, their config, the sweep's trajectory), from the mask folder's
    masks.json; the config is None where that file is missing or unreadable (masks of other origin)."""
    rec = Recording(recording_dir)
    try:
        doc = json.loads((mask_dir / "masks.json").read_text())
        names = {f.name for f in fields(MaskConfig)}
        cfg = MaskConfig(**{k: v for k, v in doc["config"].items() if k in names})
        trajectory = doc.get("trajectory")
    except (OSError, ValueError, KeyError, TypeError) as e:
        log.warning("%s: no readable masks.json (%s); the swept corridor is not measured", mask_dir, e)
        cfg, trajectory = None, None
    source, frames, sweep = _pose_source(rec, trajectory)
    return rec, source, frames, cfg, sweep


def evaluate_masks(recording_dir: PathLike, mask_dir: Optional[PathLike] = None) -> Dict:
    """Mask coverage and precision against the simulator's ground truth (evaluation only).

    coverage = |mask & gt_trav| / |gt_trav| (gt_trav: traversable plant parts); precision =
    |mask & gt_trav| / |mask|. Counts are summed over all frames. Also per-frame means.
    Within the swept corridor (:func:`swept_corridor` of the masks' own body box and trajectory,
    from ``masks.json``; NaN without it): ``corridor_coverage`` = |mask & gt_trav & corridor| /
    |gt_trav & corridor|, ``corridor_share`` = the share of gt_trav pixels in the corridor,
    ``corridor_mask_share`` = the share of mask pixels in it.
    """
    mask_dir = Path(mask_dir) if mask_dir is not None else Path(recording_dir) / MASK_DIR
    rec, source, source_frames, cfg, sweep = _mask_source(recording_dir, mask_dir)
    if not rec.has_ground_truth:
        raise RecordingError(f"{recording_dir} has no simulator ground truth (gt_class/, gt_trav/)")
    corridor = swept_corridor(sweep, cfg) if cfg is not None else None
    position = {int(f): i for i, f in enumerate(source_frames)}  # recording frame -> index into source
    tp = gt = pos = 0
    in_gt = in_tp = in_pos = 0
    per_cov, per_prec = [], []
    frames = mask_frames(mask_dir)
    for f in frames:
        mask = read_mask(mask_dir, f).astype(bool)
        _, trav = rec.ground_truth(f)
        trav = trav.astype(bool)
        hit = int((mask & trav).sum())
        tp += hit
        gt += int(trav.sum())
        pos += int(mask.sum())
        if trav.any():
            per_cov.append(hit / trav.sum())
        if mask.any():
            per_prec.append(hit / mask.sum())
        i = position.get(f)
        if corridor is not None and i is not None:
            points, idx = rec.camera.backproject(source.depth(i))
            inside = np.zeros(mask.size, dtype=bool)
            inside[idx[corridor.contains(transform_points(source.T_map_camera[i], points))]] = True
            inside = inside.reshape(mask.shape)
            in_gt += int((trav & inside).sum())
            in_tp += int((mask & trav & inside).sum())
            in_pos += int((mask & inside).sum())
    nan = float("nan")
    measured = corridor is not None
    return {
        "frames": len(frames),
        "coverage": tp / gt if gt else nan,
        "precision": tp / pos if pos else nan,
        "coverage_per_frame_mean": float(np.mean(per_cov)) if per_cov else nan,
        "precision_per_frame_mean": float(np.mean(per_prec)) if per_prec else nan,
        "mask_pixels": pos,
        "gt_traversable_pixels": gt,
        "corridor_coverage": in_tp / in_gt if measured and in_gt else nan,
        "corridor_share": in_gt / gt if measured and gt else nan,
        "corridor_mask_share": in_pos / pos if measured and pos else nan,
        "corridor_traversable_pixels": in_gt if measured else -1,
    }


def evaluate_negatives(recording_dir: PathLike, mask_dir: Optional[PathLike] = None) -> Dict:
    """The negative (standing) masks against the simulator's ground truth (evaluation only).

    Over all frames' pixels that the ground truth calls plant: ``precision`` = the share of the
    negative ones that are not traversable, ``coverage`` = the share of the non-traversable ones
    that are negative, ``traversable_hit`` = the share of the traversable ones that are negative;
    ``plant_share`` = the share of all negative pixels that are plant.
    """
    rec = Recording(recording_dir)
    if not rec.has_ground_truth:
        raise RecordingError(f"{recording_dir} has no simulator ground truth (gt_class/, gt_trav/)")
    mask_dir = Path(mask_dir) if mask_dir is not None else Path(recording_dir) / MASK_DIR
    neg_plant_trav = neg_plant = neg_all = plant_trav = plant_non = 0
    for f in mask_frames(mask_dir):
        negative = read_negative(mask_dir, f).astype(bool)
        cls, trav = rec.ground_truth(f)
        plant = cls == PLANT
        neg_all += int(negative.sum())
        neg_plant += int((negative & plant).sum())
        neg_plant_trav += int((negative & plant & trav).sum())
        plant_trav += int((plant & trav).sum())
        plant_non += int((plant & ~trav).sum())
    nan = float("nan")
    return {
        "precision": 1.0 - neg_plant_trav / neg_plant if neg_plant else nan,
        "coverage": (neg_plant - neg_plant_trav) / plant_non if plant_non else nan,
        "traversable_hit": neg_plant_trav / plant_trav if plant_trav else nan,
        "plant_share": neg_plant / neg_all if neg_all else nan,
        "plant_pixels": neg_plant,
    }


__all__ = ["CORRIDOR_RESOLUTION", "MaskConfig", "MaskResult", "NEGATIVE_DIR", "SweptCorridor", "body_contains", "build_voxel_map",
           "evaluate_masks", "evaluate_negatives", "frame_mask", "frame_masks", "make_masks", "mask_frames", "read_mask",
           "read_negative", "resample_poses", "standing_voxels", "swept_corridor", "swept_voxels"]
