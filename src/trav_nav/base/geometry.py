"""Rigid transforms and voxel indexing shared by the simulator, mapping and training.

Transforms are (4, 4) float64 homogeneous matrices named ``T_<target>_<source>``: they map
points expressed in ``source`` into ``target`` (``p_target = T_target_source @ p_source``).
Quaternions are (x, y, z, w), as in geometry_msgs.
"""

from typing import Sequence

import numpy as np


def quaternion_to_matrix(q: Sequence[float]) -> np.ndarray:
    """(3, 3) rotation matrix of a unit quaternion (x, y, z, w); the quaternion is normalised."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) with w >= 0 of a (3, 3) rotation matrix."""
    R = np.asarray(R, dtype=np.float64)
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def make_transform(translation: Sequence[float], quaternion: Sequence[float] = (0.0, 0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) transform from a translation [m] and a quaternion (x, y, z, w)."""
    T = np.eye(4)
    T[:3, :3] = quaternion_to_matrix(quaternion)
    T[:3, 3] = translation
    return T


def planar_transform(x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    """(4, 4) transform of a planar pose (x, y [m], yaw [rad] about +z)."""
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = (x, y, z)
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid (4, 4) transform."""
    R = T[:3, :3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a (4, 4) transform to (N, 3) points; returns float32 (N, 3)."""
    points = np.asarray(points)
    R = T[:3, :3].astype(np.float32)
    t = T[:3, 3].astype(np.float32)
    return points.astype(np.float32, copy=False) @ np.ascontiguousarray(R.T) + t  # a contiguous R^T: ~5x faster matmul


#: Optical frame (z forward, x right, y down) expressed in a body frame (x forward, y left, z up).
R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])

# Voxel keys pack three signed 21-bit voxel indices into one int64 (range +-2^20 voxels per
# axis, i.e. +-104 km at 0.1 m), so that maps can use fast 1-D sorting and searching.
_KEY_BITS = 21
_KEY_OFFSET = 1 << (_KEY_BITS - 1)
_KEY_MASK = (1 << _KEY_BITS) - 1


def voxel_indices(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """(N, 3) int64 voxel indices of (N, 3) points for cubic voxels of side ``voxel_size`` [m]."""
    return np.floor(np.asarray(points, dtype=np.float64) / voxel_size).astype(np.int64)


def pack_voxel_keys(indices: np.ndarray) -> np.ndarray:
    """Pack (N, 3) int64 voxel indices into (N,) int64 keys (order-preserving per axis)."""
    idx = np.asarray(indices, dtype=np.int64) + _KEY_OFFSET
    if idx.size and (idx.min() < 0 or idx.max() > _KEY_MASK):
        raise ValueError("voxel index out of the packable range (+-2^20 voxels per axis)")
    return (idx[:, 0] << (2 * _KEY_BITS)) | (idx[:, 1] << _KEY_BITS) | idx[:, 2]


def unpack_voxel_keys(keys: np.ndarray) -> np.ndarray:
    """Inverse of :func:`pack_voxel_keys`: (N,) int64 keys -> (N, 3) int64 indices."""
    keys = np.asarray(keys, dtype=np.int64)
    out = np.empty((keys.size, 3), dtype=np.int64)
    out[:, 0] = (keys >> (2 * _KEY_BITS)) & _KEY_MASK
    out[:, 1] = (keys >> _KEY_BITS) & _KEY_MASK
    out[:, 2] = keys & _KEY_MASK
    return out - _KEY_OFFSET


def voxel_column_keys(keys: np.ndarray) -> np.ndarray:
    """(N,) int64 keys of the (x, y) columns of voxel keys: equal for voxels stacked in z, and
    sorted keys give sorted column keys (each column's voxels adjacent, in z order)."""
    return np.asarray(keys, dtype=np.int64) >> _KEY_BITS


def voxel_keys(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """(N,) int64 voxel keys of (N, 3) points."""
    return pack_voxel_keys(voxel_indices(points, voxel_size))


def voxel_centres(keys: np.ndarray, voxel_size: float) -> np.ndarray:
    """(N, 3) float32 centres of the voxels with the given keys."""
    return ((unpack_voxel_keys(keys).astype(np.float64) + 0.5) * voxel_size).astype(np.float32)
