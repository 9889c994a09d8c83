"""Back-projection of per-pixel predictions into the map frame with a registered depth image.

The network predicts at its own input size (480x256 by default) while the depth image keeps the
camera's size (e.g. 640x480). Instead of up-sampling the predictions, the depth image is resized
to the prediction size (nearest pixel, or the minimum depth of the covered block) and the camera
intrinsics are scaled with :meth:`PinholeCamera.scaled`, so every predicted pixel gives at most
one point. When the prediction has more pixels than the depth image (e.g. a 320x240 camera), the
prediction is sampled at the depth pixels instead (nearest), so no depth is invented.

Frames: the camera frame is the optical frame (REP-103: z forward, x right, y down); the map
frame is whatever ``T_map_camera`` maps into (``odom`` in the perception node).
"""

from dataclasses import dataclass
from typing import Dict, Tuple

import numpy as np

from trav_nav.base.camera import PinholeCamera

#: Depth resizing modes of :func:`resize_depth`.
DEPTH_RESIZE_MODES = ("nearest", "min")


@dataclass
class Observation:
    """The points of one frame, ready for :meth:`VoxelMap.integrate`.

    Attributes:
        points_map: (N, 3) float32 points in the map frame [m].
        labels: (N,) uint8 predicted class per point (``trav_nav.base.classes`` order, < num_classes).
        traversability: (N,) float32 normalised traversability per point in [0, 1].
        sensor_origin_map: (3,) float64 position of the camera in the map frame [m].
    """

    points_map: np.ndarray
    labels: np.ndarray
    traversability: np.ndarray
    sensor_origin_map: np.ndarray

    def __post_init__(self) -> None:
        self.points_map = np.asarray(self.points_map, dtype=np.float32)
        if self.points_map.size == 0:
            self.points_map = self.points_map.reshape(0, 3)
        if self.points_map.ndim != 2 or self.points_map.shape[1] != 3:
            raise ValueError(f"points_map must be (N, 3), got shape {self.points_map.shape}")
        self.labels = np.asarray(self.labels, dtype=np.uint8).ravel()
        self.traversability = np.asarray(self.traversability, dtype=np.float32).ravel()
        self.sensor_origin_map = np.asarray(self.sensor_origin_map, dtype=np.float64).reshape(3)
        n = self.points_map.shape[0]
        if self.labels.shape[0] != n or self.traversability.shape[0] != n:
            raise ValueError(
                f"observation arrays disagree: {n} points, {self.labels.shape[0]} labels, "
                f"{self.traversability.shape[0]} traversability values"
            )

    @property
    def num_points(self) -> int:
        return int(self.points_map.shape[0])

    @classmethod
    def empty(cls, sensor_origin_map=(0.0, 0.0, 0.0)) -> "Observation":
        return cls(np.zeros((0, 3), np.float32), np.zeros(0, np.uint8), np.zeros(0, np.float32), np.asarray(sensor_origin_map))


def _block_starts(n_src: int, n_dst: int) -> np.ndarray:
    """First source index of each of ``n_dst`` contiguous blocks that tile ``n_src`` samples."""
    return np.floor(np.arange(n_dst) * (n_src / n_dst)).astype(np.int64)


def resize_depth(depth: np.ndarray, width: int, height: int, mode: str = "nearest") -> np.ndarray:
    """Resize an (H, W) depth image [m] to (height, width) without mixing depths across edges.

    Args:
        depth: (H, W) float depth [m]; 0, NaN and inf are invalid.
        mode: ``"nearest"`` takes the source pixel under each target pixel centre; ``"min"``
            takes the nearest valid depth of the block of source pixels that the target pixel
            covers (conservative: thin foreground objects survive down-sampling). For
            up-sampling both behave like nearest.
    Returns:
        (height, width) float32 depth [m]; invalid pixels are 0.
    """
    if mode not in DEPTH_RESIZE_MODES:
        raise ValueError(f"unknown depth resize mode {mode!r}; use one of {DEPTH_RESIZE_MODES}")
    depth = np.asarray(depth, dtype=np.float32)
    H, W = depth.shape
    if (W, H) == (width, height):
        return depth
    if mode == "nearest":
        rows = np.minimum(((np.arange(height) + 0.5) * (H / height)).astype(np.int64), H - 1)
        cols = np.minimum(((np.arange(width) + 0.5) * (W / width)).astype(np.int64), W - 1)
        return depth[rows[:, None], cols[None, :]]
    with np.errstate(invalid="ignore"):
        d = np.where(np.isfinite(depth) & (depth > 0), depth, np.float32(np.inf))
    d = np.minimum.reduceat(d, _block_starts(H, height), axis=0)
    d = np.minimum.reduceat(d, _block_starts(W, width), axis=1)
    d[np.isinf(d)] = 0.0
    return d


class DepthProjector:
    """Turns (depth, predictions, camera, pose) into an :class:`Observation`.

    Keeps the per-pixel viewing rays of each camera it has seen (a few MB at most), so repeated
    frames of the same camera pay only for the valid-pixel selection and the transform.

    Args:
        max_range: depth beyond this [m] is dropped.
        min_range: depth at or below this [m] is dropped (also 0 = no return).
        depth_resize: how depth is brought to the prediction size, see :func:`resize_depth`.
        num_classes: labels >= this (e.g. 255 = ignore) are dropped.
    """

    def __init__(self, max_range: float = 5.0, min_range: float = 0.1, depth_resize: str = "nearest", num_classes: int = 3):
        if not max_range > min_range >= 0.0:
            raise ValueError(f"need max_range > min_range >= 0, got max_range={max_range} min_range={min_range}")
        if depth_resize not in DEPTH_RESIZE_MODES:
            raise ValueError(f"unknown depth resize mode {depth_resize!r}; use one of {DEPTH_RESIZE_MODES}")
        self.max_range = float(max_range)
        self.min_range = float(min_range)
        self.depth_resize = depth_resize
        self.num_classes = int(num_classes)
        self._rays: Dict[PinholeCamera, Tuple[np.ndarray, np.ndarray]] = {}

    def _ray_grid(self, camera: PinholeCamera) -> Tuple[np.ndarray, np.ndarray]:
        rays = self._rays.get(camera)
        if rays is None:
            xr, yr = camera.ray_grid()
            rays = (np.ascontiguousarray(xr).ravel(), np.ascontiguousarray(yr).ravel())
            if len(self._rays) > 8:
                self._rays.clear()
            self._rays[camera] = rays
        return rays

    def prediction_camera(self, camera: PinholeCamera, labels_shape: Tuple[int, int]) -> PinholeCamera:
        """The camera of the prediction grid: ``camera`` scaled to the (h, w) ``labels_shape``."""
        h, w = labels_shape
        return camera if (camera.width, camera.height) == (w, h) else camera.scaled(w, h)

    def project(
        self,
        depth: np.ndarray,
        labels: np.ndarray,
        traversability: np.ndarray,
        camera: PinholeCamera,
        T_map_camera: np.ndarray,
    ) -> Observation:
        """Back-project every predicted pixel with a valid depth into the map frame.

        Args:
            depth: (H, W) depth [m] along the optical axis, registered to the RGB image;
                0, NaN, inf and values outside (min_range, max_range] are dropped.
            labels: (h, w) uint8 predicted classes; values >= num_classes are dropped. Any size
                with the image's field of view: the coarser of depth and prediction sets the grid.
            traversability: (h, w) float32 normalised traversability in [0, 1]; NaN is dropped.
            camera: intrinsics of the depth image (H, W).
            T_map_camera: (4, 4) transform from the camera optical frame to the map frame.
        Returns:
            The frame's :class:`Observation` (points in the map frame).
        """
        depth = np.asarray(depth)
        labels = np.asarray(labels)
        traversability = np.asarray(traversability)
        if depth.ndim != 2 or depth.shape != (camera.height, camera.width):
            raise ValueError(f"depth image has shape {depth.shape}, camera is {camera.width}x{camera.height}")
        if labels.ndim != 2 or traversability.shape != labels.shape:
            raise ValueError(f"labels {labels.shape} and traversability {traversability.shape} must be the same (h, w) shape")
        T_map_camera = np.asarray(T_map_camera, dtype=np.float64)
        if T_map_camera.shape != (4, 4) or not np.all(np.isfinite(T_map_camera)):
            raise ValueError("T_map_camera must be a finite (4, 4) transform")
        h, w = labels.shape
        H, W = depth.shape
        if h * w > H * W:
            # Predictions finer than the depth image: sample them at the depth pixels instead of
            # inventing depth (each depth pixel gives at most one point).
            rows = np.minimum(((np.arange(H) + 0.5) * (h / H)).astype(np.int64), h - 1)
            cols = np.minimum(((np.arange(W) + 0.5) * (w / W)).astype(np.int64), w - 1)
            labels = labels[rows[:, None], cols[None, :]]
            traversability = traversability[rows[:, None], cols[None, :]]
            h, w = H, W
        cam = self.prediction_camera(camera, (h, w))
        if depth.shape != (h, w):
            depth = resize_depth(depth, w, h, self.depth_resize)
        z = depth.astype(np.float32, copy=False).ravel()
        lab = labels.astype(np.uint8, copy=False).ravel()
        trav = traversability.astype(np.float32, copy=False).ravel()
        with np.errstate(invalid="ignore"):
            # NaN compares false, so NaN depth and NaN traversability drop out here.
            valid = (z > np.float32(self.min_range)) & (z <= np.float32(self.max_range)) & (lab < self.num_classes) & (trav >= -np.inf)
        index = np.flatnonzero(valid)
        zv = z[index]
        xr, yr = self._ray_grid(cam)
        R = T_map_camera[:3, :3].astype(np.float32)
        t = T_map_camera[:3, 3].astype(np.float32)
        # p_map = R @ (xr z, yr z, z) + t, computed column-wise without an (N, 3) camera copy.
        xc = xr[index] * zv
        yc = yr[index] * zv
        # Stored as (3, N) and handed out as its (N, 3) transpose: the map bins column by column.
        points_t = np.empty((3, index.size), dtype=np.float32)
        for i in range(3):
            np.multiply(xc, R[i, 0], out=points_t[i])
            points_t[i] += R[i, 1] * yc
            points_t[i] += R[i, 2] * zv
            points_t[i] += t[i]
        trav_v = np.clip(trav[index], 0.0, 1.0)
        return Observation(points_t.T, lab[index], trav_v, T_map_camera[:3, 3].copy())


def backproject_prediction(
    depth: np.ndarray,
    labels: np.ndarray,
    traversability: np.ndarray,
    camera: PinholeCamera,
    T_map_camera: np.ndarray,
    max_range: float = 5.0,
    min_range: float = 0.1,
    depth_resize: str = "nearest",
    num_classes: int = 3,
) -> Observation:
    """One-shot :meth:`DepthProjector.project` (see there); keep a projector for streams."""
    return DepthProjector(max_range, min_range, depth_resize, num_classes).project(depth, labels, traversability, camera, T_map_camera)
