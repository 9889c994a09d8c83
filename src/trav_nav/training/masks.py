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

Masks are uint8 PNGs (0/1) ``<out>/<frame>.png`` (default ``<recording>/trav_mask``). Against the
simulator's ground truth (evaluation only), :func:`evaluate_masks` reports the fraction of
ground-truth traversable pixels that the masks label (the paper saw 40-50 % of the traversable
plant regions) and the masks' precision.
"""

import logging
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Dict, Optional, Sequence, Tuple

import cv2
import numpy as np
from tqdm import tqdm

from ..base.camera import PinholeCamera
from ..base.geometry import make_transform, matrix_to_quaternion, transform_points, voxel_centres, voxel_keys
from ..base.io_utils import PathLike, atomic_path, write_json_atomic
from ..data.recording import Recording, RecordingError, read_tum

log = logging.getLogger(__name__)

MASK_DIR = "trav_mask"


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


def frame_keys(camera: PinholeCamera, depth: np.ndarray, T_map_camera: np.ndarray, cfg: MaskConfig,
               stride: int = 1) -> Tuple[np.ndarray, np.ndarray]:
    """Voxel keys of a frame's valid depth pixels and their flat pixel indices (of the full image)."""
    if stride > 1:
        sub = depth[::stride, ::stride]
        cam = PinholeCamera(camera.fx / stride, camera.fy / stride, camera.cx / stride, camera.cy / stride, sub.shape[1], sub.shape[0])
        points, idx = cam.backproject(sub, max_range=cfg.max_range)
        v, u = np.divmod(idx, sub.shape[1])
        idx = v * stride * depth.shape[1] + u * stride
    else:
        points, idx = camera.backproject(depth, max_range=cfg.max_range)
    return voxel_keys(transform_points(T_map_camera, points), cfg.voxel_size), idx


def build_voxel_map(recording, cfg: MaskConfig, show: bool = True) -> np.ndarray:
    """Sorted unique int64 voxel keys of all depth observations of a recording."""
    chunks = []
    merged = np.zeros(0, dtype=np.int64)
    for i in tqdm(range(len(recording)), desc="voxel map", disable=not show, leave=False, mininterval=2.0):
        keys, _ = frame_keys(recording.camera, recording.depth(i), recording.T_map_camera[i], cfg, cfg.map_pixel_stride)
        chunks.append(np.unique(keys))
        if len(chunks) >= 32:
            merged = np.unique(np.concatenate([merged] + chunks))
            chunks = []
    return np.unique(np.concatenate([merged] + chunks))


def frame_mask(camera: PinholeCamera, depth: np.ndarray, T_map_camera: np.ndarray, traversed: np.ndarray,
               cfg: MaskConfig) -> np.ndarray:
    """(H, W) uint8 0/1 mask: pixels whose observed surface lies in a traversed voxel (sorted keys)."""
    keys, idx = frame_keys(camera, depth, T_map_camera, cfg)
    mask = np.zeros(camera.height * camera.width, dtype=np.uint8)
    if traversed.size and keys.size:
        pos = np.clip(np.searchsorted(traversed, keys), 0, traversed.size - 1)
        mask[idx[traversed[pos] == keys]] = 1
    return mask.reshape(camera.height, camera.width)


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


@dataclass
class MaskResult:
    """Where the masks went and what the map held."""

    out_dir: Path
    frames: np.ndarray  #: (F,) indices of the recording frames that got a mask
    num_map_voxels: int
    num_traversed_voxels: int
    positive_fraction: float  #: mean fraction of mask pixels per frame


def make_masks(recording_dir: PathLike, cfg: MaskConfig, out_dir: Optional[PathLike] = None,
               trajectory: Optional[PathLike] = None, show: bool = True) -> MaskResult:
    """Build the traversability masks of a recording folder (see the module docstring).

    Args:
        recording_dir: a :mod:`trav_nav.data.recording` folder (a rosbag is converted to one by
            ``trav_nav bag-to-recording``).
        out_dir: where ``<frame:06d>.png`` masks go; default ``<recording_dir>/trav_mask``.
        trajectory: optional TUM file of base_link in the map frame replacing ``base_poses.txt``.
    """
    rec = Recording(recording_dir)
    source = TrajectoryOverride(rec, trajectory) if trajectory is not None else rec
    frames = source.frames if trajectory is not None else np.arange(len(rec))
    sweep_poses = source.trajectory if trajectory is not None else rec.T_map_base
    out = Path(out_dir) if out_dir is not None else Path(recording_dir) / MASK_DIR
    map_keys = build_voxel_map(source, cfg, show)
    traversed = swept_voxels(map_keys, sweep_poses, cfg)
    log.info("voxel map: %d voxels, %d traversed", map_keys.size, traversed.size)
    fractions = []
    for i in tqdm(range(len(source)), desc="masks", disable=not show, leave=False, mininterval=2.0):
        mask = frame_mask(rec.camera, source.depth(i), source.T_map_camera[i], traversed, cfg)
        fractions.append(float(mask.mean()))
        with atomic_path(out / f"{int(frames[i]):06d}.png") as tmp:
            if not cv2.imwrite(str(tmp), mask):
                raise RecordingError(f"could not write mask {out}")
    write_json_atomic(out / "masks.json", {"config": asdict(cfg), "frames": [int(f) for f in frames],
                                           "num_map_voxels": int(map_keys.size), "num_traversed_voxels": int(traversed.size),
                                           "recording": str(Path(recording_dir).resolve()),
                                           "trajectory": None if trajectory is None else str(trajectory)})
    return MaskResult(out, np.asarray(frames), int(map_keys.size), int(traversed.size), float(np.mean(fractions) if fractions else 0.0))


def read_mask(mask_dir: PathLike, frame: int) -> np.ndarray:
    """(H, W) uint8 0/1 mask of ``frame``."""
    path = Path(mask_dir) / f"{frame:06d}.png"
    m = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if m is None:
        raise RecordingError(f"missing or unreadable mask {path}")
    return (m > 0).astype(np.uint8)


def mask_frames(mask_dir: PathLike) -> Sequence[int]:
    """Frame indices that have a mask in ``mask_dir``."""
    return sorted(int(p.stem) for p in Path(mask_dir).glob("[0-9]*.png"))


def evaluate_masks(recording_dir: PathLike, mask_dir: Optional[PathLike] = None) -> Dict:
    """Mask coverage and precision against the simulator's ground truth (evaluation only).

    coverage = |mask & gt_trav| / |gt_trav| (gt_trav: traversable plant parts); precision =
    |mask & gt_trav| / |mask|. Counts are summed over all frames. Also per-frame means.
    """
    rec = Recording(recording_dir)
    if not rec.has_ground_truth:
        raise RecordingError(f"{recording_dir} has no simulator ground truth (gt_class/, gt_trav/)")
    mask_dir = Path(mask_dir) if mask_dir is not None else Path(recording_dir) / MASK_DIR
    tp = gt = pos = 0
    per_cov, per_prec = [], []
    for f in mask_frames(mask_dir):
        mask = read_mask(mask_dir, f).astype(bool)
        _, trav = rec.ground_truth(f)
        hit = int((mask & trav).sum())
        tp += hit
        gt += int(trav.sum())
        pos += int(mask.sum())
        if trav.any():
            per_cov.append(hit / trav.sum())
        if mask.any():
            per_prec.append(hit / mask.sum())
    return {
        "frames": len(mask_frames(mask_dir)),
        "coverage": tp / gt if gt else float("nan"),
        "precision": tp / pos if pos else float("nan"),
        "coverage_per_frame_mean": float(np.mean(per_cov)) if per_cov else float("nan"),
        "precision_per_frame_mean": float(np.mean(per_prec)) if per_prec else float("nan"),
        "mask_pixels": pos,
        "gt_traversable_pixels": gt,
    }


__all__ = ["MaskConfig", "MaskResult", "body_contains", "build_voxel_map", "evaluate_masks", "frame_mask", "make_masks",
           "mask_frames", "read_mask", "resample_poses", "swept_voxels"]
