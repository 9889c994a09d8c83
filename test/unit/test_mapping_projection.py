"""Back-projection of predictions with registered depth: invalid depth, poses, resolution mismatch."""

import numpy as np
import pytest

from trav_nav.base.camera import PinholeCamera
from trav_nav.base.classes import GROUND, IGNORE_INDEX, PLANT
from trav_nav.base.geometry import R_BODY_OPTICAL, invert, make_transform, planar_transform, transform_points
from trav_nav.mapping import DepthProjector, backproject_prediction, resize_depth


def camera(width=64, height=48) -> PinholeCamera:
    return PinholeCamera.from_fov(width, height, 90.0)


def test_invalid_depth_and_labels_are_dropped():
    cam = camera(4, 3)
    depth = np.full((3, 4), 2.0, np.float32)
    depth[0, 0] = np.nan
    depth[0, 1] = 0.0
    depth[0, 2] = np.inf
    depth[0, 3] = 9.0  # beyond max_range
    depth[1, 0] = 0.05  # inside min_range
    labels = np.full((3, 4), PLANT, np.uint8)
    labels[1, 1] = IGNORE_INDEX
    trav = np.full((3, 4), 0.5, np.float32)
    trav[1, 2] = np.nan
    trav[1, 3] = 1.7  # clipped to 1
    o = backproject_prediction(depth, labels, trav, cam, np.eye(4), max_range=5.0, min_range=0.1)
    assert o.num_points == 12 - 7
    assert np.all(o.points_map[:, 2] == pytest.approx(2.0))
    assert o.traversability.max() == pytest.approx(1.0)
    assert o.labels.tolist() == [PLANT] * 5


def test_points_land_in_the_map_frame():
    cam = camera(5, 5)
    depth = np.zeros((5, 5), np.float32)
    depth[2, 2] = 3.0  # the principal point: straight ahead along the optical axis
    T_map_camera = planar_transform(1.0, 2.0, np.pi / 2, z=0.5)
    T_map_camera[:3, :3] = T_map_camera[:3, :3] @ R_BODY_OPTICAL
    o = backproject_prediction(depth, np.zeros((5, 5), np.uint8), np.zeros((5, 5), np.float32), cam, T_map_camera)
    # Camera at (1, 2, 0.5) looking along +y of the map (yaw 90 degrees): the point is 3 m ahead.
    np.testing.assert_allclose(o.points_map, [[1.0, 5.0, 0.5]], atol=1e-5)
    np.testing.assert_allclose(o.sensor_origin_map, [1.0, 2.0, 0.5])


def test_backprojection_round_trips_through_projection():
    rng = np.random.default_rng(0)
    cam = camera()
    depth = rng.uniform(0.5, 4.0, (cam.height, cam.width)).astype(np.float32)
    T_map_camera = make_transform([0.3, -0.2, 0.8], [0.1, -0.2, 0.3, 0.9])
    o = backproject_prediction(depth, np.zeros(depth.shape, np.uint8), np.zeros(depth.shape, np.float32), cam, T_map_camera)
    points_camera = transform_points(invert(T_map_camera), o.points_map)
    uv, z = cam.project(points_camera)
    v, u = np.mgrid[0 : cam.height, 0 : cam.width]
    np.testing.assert_allclose(uv, np.stack([u.ravel(), v.ravel()], 1), atol=1e-3)
    np.testing.assert_allclose(z, depth.ravel(), rtol=1e-5)


def test_prediction_smaller_than_depth_scales_the_camera():
    cam = camera(64, 48)
    rng = np.random.default_rng(1)
    depth = rng.uniform(1.0, 3.0, (48, 64)).astype(np.float32)
    labels = np.full((24, 32), GROUND, np.uint8)
    trav = np.zeros((24, 32), np.float32)
    o = backproject_prediction(depth, labels, trav, cam, np.eye(4))
    assert o.num_points == 24 * 32
    small = cam.scaled(32, 24)
    uv, z = small.project(o.points_map)
    v, u = np.mgrid[0:24, 0:32]
    np.testing.assert_allclose(uv, np.stack([u.ravel(), v.ravel()], 1), atol=1e-3)
    # Nearest resizing: each prediction pixel took the depth under its centre (source pixel 2v+1, 2u+1).
    np.testing.assert_allclose(z, depth[1::2, 1::2].ravel(), rtol=1e-5)


def test_prediction_at_network_size_from_a_vga_depth_image():
    cam = PinholeCamera.from_fov(640, 480, 87.0)
    depth = np.full((480, 640), 2.5, np.float32)
    labels = np.zeros((256, 480), np.uint8)
    o = DepthProjector().project(depth, labels, np.zeros((256, 480), np.float32), cam, np.eye(4))
    assert o.num_points == 256 * 480
    net = cam.scaled(480, 256)
    assert o.points_map[:, 0].max() == pytest.approx((479 - net.cx) / net.fx * 2.5, rel=1e-5)


def test_resize_depth_min_keeps_the_nearest_valid_depth_of_each_block():
    depth = np.array([[1.0, 2.0, 5.0, 0.0], [3.0, np.nan, 0.0, 0.0]], np.float32)
    out = resize_depth(depth, 2, 1, "min")
    np.testing.assert_array_equal(out, [[1.0, 5.0]])
    out = resize_depth(np.zeros((2, 2), np.float32), 1, 1, "min")
    assert out[0, 0] == 0.0  # nothing valid stays invalid
    assert resize_depth(depth, 2, 1, "nearest").shape == (1, 2)
    with pytest.raises(ValueError, match="resize mode"):
        resize_depth(depth, 2, 1, "bilinear")


def test_projection_input_errors_are_specific():
    cam = camera(8, 6)
    good = np.ones((6, 8), np.float32)
    with pytest.raises(ValueError, match="depth image"):
        backproject_prediction(np.ones((5, 8)), good.astype(np.uint8), good, cam, np.eye(4))
    with pytest.raises(ValueError, match="same"):
        backproject_prediction(good, np.zeros((6, 8), np.uint8), np.zeros((3, 4), np.float32), cam, np.eye(4))
    bad_T = np.eye(4)
    bad_T[0, 3] = np.nan
    with pytest.raises(ValueError, match="T_map_camera"):
        backproject_prediction(good, good.astype(np.uint8), good, cam, bad_T)


def test_prediction_larger_than_depth_is_sampled_at_the_depth_pixels():
    cam = camera(32, 24)
    depth = np.full((24, 32), 2.0, np.float32)
    labels = np.zeros((48, 64), np.uint8)
    labels[:, 32:] = GROUND  # right half
    trav = np.zeros((48, 64), np.float32)
    o = backproject_prediction(depth, labels, trav, cam, np.eye(4))
    assert o.num_points == 24 * 32  # one point per depth pixel, no invented depth
    uv, _ = cam.project(o.points_map)
    np.testing.assert_array_equal(o.labels == GROUND, uv[:, 0] > 15.5)
