"""Pinhole camera model: back-projection of depth images and projection of points.

Frames follow REP-103: the optical frame has z forward, x right, y down. Depth images are
metric (metres, float32); invalid depth is 0 or NaN.
"""

from dataclasses import dataclass
from functools import lru_cache
from typing import Tuple

import numpy as np


@dataclass(frozen=True)
class PinholeCamera:
    """An undistorted pinhole camera.

    Attributes:
        fx, fy: focal lengths [px].
        cx, cy: principal point [px].
        width, height: image size [px].
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"camera image size must be positive, got {self.width}x{self.height}")
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"camera focal lengths must be positive, got fx={self.fx} fy={self.fy}")

    @property
    def K(self) -> np.ndarray:
        """The (3, 3) float64 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_K(cls, K: np.ndarray, width: int, height: int) -> "PinholeCamera":
        K = np.asarray(K, dtype=np.float64).reshape(3, 3)
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), int(width), int(height))

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float) -> "PinholeCamera":
        """A camera with square pixels, the given horizontal field of view and a centred principal point."""
        fx = 0.5 * width / np.tan(np.deg2rad(hfov_deg) / 2.0)
        return cls(fx, fx, (width - 1) / 2.0, (height - 1) / 2.0, width, height)

    def scaled(self, width: int, height: int) -> "PinholeCamera":
        """The same camera for an image resized to ``width`` x ``height``.

        Pixel centres are kept consistent (``u' + 0.5 = (u + 0.5) * sx``).
        """
        sx = width / self.width
        sy = height / self.height
        return PinholeCamera(
            self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5, int(width), int(height)
        )

    @property
    def size(self) -> Tuple[int, int]:
        """(width, height) [px]."""
        return self.width, self.height

    def ray_grid(self) -> Tuple[np.ndarray, np.ndarray]:
        """Per-pixel (x/z, y/z) of the viewing rays, each (H, W) float32, read-only.

        Cached per camera, since a node back-projects every frame with the same camera.
        """
        return _ray_grid(self)

    def backproject(self, depth: np.ndarray, max_range: float = np.inf, min_range: float = 0.0):
        """Back-project a metric depth image into the optical frame.

        Args:
            depth: (H, W) depth [m] along the optical axis; 0, NaN, inf and values outside
                ``[min_range, max_range]`` are invalid.
        Returns:
            points: (N, 3) float32 points in the optical frame [m].
            index: (N,) int64 flat pixel indices (``v * W + u``) of the valid pixels.
        """
        depth = np.asarray(depth)
        if depth.shape != (self.height, self.width):
            raise ValueError(f"depth image is {depth.shape[1]}x{depth.shape[0]}, camera is {self.width}x{self.height}")
        z = depth.astype(np.float32, copy=False).ravel()
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(z) & (z > max(min_range, 0.0)) & (z <= max_range)
        index = np.flatnonzero(valid)
        zv = z[index]
        xr, yr = self.ray_grid()
        points = np.empty((index.size, 3), dtype=np.float32)
        points[:, 0] = xr.reshape(-1)[index] * zv
        points[:, 1] = yr.reshape(-1)[index] * zv
        points[:, 2] = zv
        return points, index

    def project(self, points: np.ndarray):
        """Project (N, 3) optical-frame points to pixels.

        Returns:
            uv: (N, 2) float64 pixel coordinates (u right, v down).
            z: (N,) depth along the optical axis; points with z <= 0 are behind the camera.
        """
        points = np.asarray(points, dtype=np.float64)
        z = points[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx * points[:, 0] / z + self.cx
            v = self.fy * points[:, 1] / z + self.cy
        return np.stack([u, v], axis=1), z


@lru_cache(maxsize=8)
def _ray_grid(camera: PinholeCamera) -> Tuple[np.ndarray, np.ndarray]:
    u = (np.arange(camera.width, dtype=np.float32) - np.float32(camera.cx)) / np.float32(camera.fx)
    v = (np.arange(camera.height, dtype=np.float32) - np.float32(camera.cy)) / np.float32(camera.fy)
    xr = np.ascontiguousarray(np.broadcast_to(u[None, :], (camera.height, camera.width)))
    yr = np.ascontiguousarray(np.broadcast_to(v[:, None], (camera.height, camera.width)))
    xr.flags.writeable = False
    yr.flags.writeable = False
    return xr, yr
