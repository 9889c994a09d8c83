"""The voxel map on simulator frames, with ground-truth classes and traversability as predictions:
leaves hanging over the path are free while a post in the path is an obstacle; the geometry-only
baseline blocks the path. (The rostest perception_sim.test checks the same with the network.)"""

import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
pytest.importorskip("mujoco")

from trav_nav.mapping import VoxelMap, VoxelMapConfig  # noqa: E402
from trav_nav.sim.scene import Obstacle  # noqa: E402
from trav_nav.sim.simulator import Simulator, SimulatorConfig  # noqa: E402

POST_X = 2.5


def likelihoods():
    class_lik = np.full((3, 3), 0.1) + 0.7 * np.eye(3)
    bins = (np.arange(20) + 0.5) / 20
    trav_lik = np.stack([np.exp(-3 * bins), np.exp(3 * bins)])
    return class_lik, trav_lik / trav_lik.sum(1, keepdims=True)


@pytest.fixture(scope="module")
def frames():
    """Ten frames of the robot standing at the entry of path 0 (world x axis), a post at x = 2.5."""
    with Simulator(SimulatorConfig(seed=0, obstacles=[Obstacle("post", POST_X, 0.0, 0.05, 1.5)])) as sim:
        out = []
        for _ in range(10):
            f = sim.render_camera()
            out.append((f.depth, f.cls, f.trav.astype(np.float32), f.camera, f.T_world_camera))
            sim.step(0.0, 0.0, 0.2)
        return out


def over_path(points):
    in_x = (points[:, 0] >= 0.3) & (points[:, 0] <= POST_X - 0.3)
    return (np.abs(points[:, 1]) < 0.35) & in_x & (points[:, 2] >= 0.15) & (points[:, 2] <= 1.0)


def near_post(points):
    return (np.hypot(points[:, 0] - POST_X, points[:, 1]) < 0.15) & (points[:, 2] >= 0.15) & (points[:, 2] <= 1.0)


@pytest.mark.parametrize("geometry_only", [False, True])
def test_leaves_over_the_path_are_free_and_the_post_is_an_obstacle(frames, geometry_only):
    m = VoxelMap(VoxelMapConfig(geometry_only=geometry_only), *likelihoods())
    for depth, cls, trav, camera, T_world_camera in frames:
        m.integrate(m.observe(depth, cls, trav, camera, T_world_camera))
    s = m.snapshot()
    leaf_voxels = int(np.count_nonzero(over_path(s.centroids)))
    leaf_obstacles = int(np.count_nonzero(over_path(s.obstacle_points)))
    assert leaf_voxels >= 10, "the scene should have leaves hanging over the path"
    assert np.count_nonzero(near_post(s.obstacle_points)) >= 5
    if geometry_only:
        assert leaf_obstacles == leaf_voxels  # the baseline stops for the leaves
    else:
        assert leaf_obstacles <= 0.05 * leaf_voxels
        assert np.count_nonzero(over_path(s.clearing_points)) >= 0.9 * leaf_voxels
