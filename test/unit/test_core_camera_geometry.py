import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trav_nav.base.camera import PinholeCamera
from trav_nav.base.geometry import (
    invert,
    make_transform,
    matrix_to_quaternion,
    pack_voxel_keys,
    planar_transform,
    quaternion_to_matrix,
    transform_points,
    unpack_voxel_keys,
    voxel_centres,
    voxel_keys,
)


def test_backproject_project_round_trip_and_invalid_depth():
    cam = PinholeCamera(500.0, 510.0, 319.5, 239.5, 640, 480)
    depth = np.full((480, 640), 2.0, dtype=np.float32)
    depth[0, 0] = np.nan
    depth[0, 1] = 0.0
    depth[0, 2] = 50.0
    depth[0, 3] = np.inf
    points, index = cam.backproject(depth, max_range=10.0)
    assert points.dtype == np.float32 and points.shape == (640 * 480 - 4, 3)
    assert not np.isin([0, 1, 2, 3], index).any()
    uv, z = cam.project(points)
    v, u = np.divmod(index, 640)
    np.testing.assert_allclose(uv[:, 0], u, atol=1e-3)
    np.testing.assert_allclose(uv[:, 1], v, atol=1e-3)
    np.testing.assert_allclose(z, 2.0)


def test_backproject_rejects_wrong_size():
    cam = PinholeCamera(500.0, 500.0, 10.0, 10.0, 20, 20)
    with pytest.raises(ValueError, match="depth image is 21x20"):
        cam.backproject(np.ones((20, 21), np.float32))


def test_scaled_camera_keeps_rays():
    cam = PinholeCamera(525.0, 525.0, 319.5, 239.5, 640, 480)
    small = cam.scaled(320, 240)
    # the centre of pixel (u, v) at half size covers pixels 2u..2u+1 at full size
    ray_small = (np.array([10.0]) - small.cx) / small.fx
    ray_full = (np.array([20.5]) - cam.cx) / cam.fx
    np.testing.assert_allclose(ray_small, ray_full)
    assert small.size == (320, 240)


def test_camera_rejects_bad_intrinsics():
    with pytest.raises(ValueError):
        PinholeCamera(0.0, 1.0, 0.0, 0.0, 10, 10)
    with pytest.raises(ValueError):
        PinholeCamera(1.0, 1.0, 0.0, 0.0, 0, 10)


unit_quaternions = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1)


@settings(max_examples=200, deadline=None)
@given(unit_quaternions)
def test_quaternion_matrix_round_trip(q):
    q = np.asarray(q) / np.linalg.norm(q)
    q = -q if q[3] < 0 else q
    R = quaternion_to_matrix(q)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
    np.testing.assert_allclose(quaternion_to_matrix(matrix_to_quaternion(R)), R, atol=1e-9)


def test_transforms_compose_and_invert():
    T = make_transform([1.0, 2.0, 3.0], [0.0, 0.0, np.sin(0.3), np.cos(0.3)])
    p = np.array([[0.5, -1.0, 2.0]], dtype=np.float32)
    np.testing.assert_allclose(transform_points(invert(T), transform_points(T, p)), p, atol=1e-5)
    P = planar_transform(1.0, 0.0, np.pi / 2)
    np.testing.assert_allclose(transform_points(P, np.array([[1.0, 0.0, 0.0]])), [[1.0, 1.0, 0.0]], atol=1e-6)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(*[st.integers(-(2**20), 2**20 - 1)] * 3), min_size=1, max_size=50))
def test_voxel_keys_round_trip(indices):
    idx = np.asarray(indices, dtype=np.int64)
    np.testing.assert_array_equal(unpack_voxel_keys(pack_voxel_keys(idx)), idx)


def test_voxel_keys_and_centres():
    pts = np.array([[0.05, 0.05, 0.05], [-0.05, 0.15, 0.99]], dtype=np.float32)
    keys = voxel_keys(pts, 0.1)
    np.testing.assert_allclose(voxel_centres(keys, 0.1), [[0.05, 0.05, 0.05], [-0.05, 0.15, 0.95]], atol=1e-6)
    with pytest.raises(ValueError, match="packable range"):
        pack_voxel_keys(np.array([[2**21, 0, 0]]))
