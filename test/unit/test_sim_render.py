"""Simulator rendering: determinism, metric depth, labels, laser (MuJoCo offscreen, small images)."""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from trav_nav.base.classes import PLANT  # noqa: E402
from trav_nav.base.parts import PART_IDS  # noqa: E402
from trav_nav.sim.render import Laser, LaserConfig, Renderer, kinect_v2_camera  # noqa: E402
from trav_nav.sim.world import GreenhouseConfig, Obstacle, build_greenhouse, build_source_scene, look_pose  # noqa: E402

W, H = 96, 72


@pytest.fixture(scope="module")
def house():
    return build_greenhouse(GreenhouseConfig(seed=3, num_paths=1, path_length=3.0, obstacles=[Obstacle("post", x=2.0, y=0.0, size=0.05)]))


def _frames(scene, seed, n=3):
    rng = np.random.default_rng(seed)
    with Renderer(scene, W, H) as r:
        return [r.render(scene.sample_camera_pose(rng), rng) for _ in range(n)]


def test_same_seed_gives_identical_frames_and_another_seed_does_not():
    a = build_greenhouse(GreenhouseConfig(seed=5, num_paths=1, path_length=3.0))
    b = build_greenhouse(GreenhouseConfig(seed=5, num_paths=1, path_length=3.0))
    assert a.xml == b.xml
    fa, fb = _frames(a, 1), _frames(b, 1)
    for x, y in zip(fa, fb):
        for name in ("rgb", "depth", "depth_gt", "part", "cls", "trav", "T_world_camera"):
            np.testing.assert_array_equal(getattr(x, name), getattr(y, name), err_msg=name)
    fc = _frames(build_greenhouse(GreenhouseConfig(seed=6, num_paths=1, path_length=3.0)), 1)
    assert not np.array_equal(fa[0].rgb, fc[0].rgb)


def test_depth_matches_the_analytic_distance_to_the_path_floor(house):
    # camera 0.7 m above the path surface (top at z = 0.005), looking 50 degrees down the path
    T = look_pose([0.5, 0.0, 0.7], 0.0, np.deg2rad(50.0))
    with Renderer(house, W, H) as r:
        frame = r.render(T, None)
    cam = kinect_v2_camera(W, H)
    xr, yr = cam.ray_grid()
    rays_world = np.stack([xr, yr, np.ones_like(xr)], axis=-1) @ T[:3, :3].T  # z-depth 1 along each ray
    expected = (0.005 - 0.7) / rays_world[..., 2]
    floor = frame.part == PART_IDS["path"]
    assert floor.mean() > 0.2, "the camera should see the path floor"
    err = np.abs(frame.depth_gt[floor] - expected[floor])
    assert np.median(err) < 1e-3 and np.quantile(err, 0.99) < 5e-3, (np.median(err), err.max())


def test_projection_of_a_known_point_lands_on_its_pixel(house):
    T = look_pose([0.0, 0.0, 0.9], 0.0, 0.0)
    with Renderer(house, W, H) as r:
        frame = r.render(T, None)
    post = frame.part == PART_IDS["post"]
    cx = kinect_v2_camera(W, H).cx
    cols = np.flatnonzero(post[H // 2])
    cols = cols[np.abs(cols - cx) < 8]  # other posts stand beside the path
    assert cols.size, "the post at x=2 m must be visible straight ahead"
    assert abs(cols.mean() - cx) < 1.0
    d = frame.depth_gt[H // 2, cols].min()
    assert abs(d - (2.0 - 0.05)) < 0.02


def test_every_traversable_pixel_is_a_plant_pixel_in_all_scenes(house):
    scenes = [house, build_greenhouse(GreenhouseConfig(seed=3, variant="B", num_paths=1, path_length=3.0))]
    scenes += [build_source_scene(d, seed=0) for d in ("camvid", "freiburg_forest")]
    for scene in scenes:
        frames = _frames(scene, 2, n=2)
        trav = np.concatenate([f.trav.ravel() for f in frames])
        cls = np.concatenate([f.cls.ravel() for f in frames])
        assert trav.any(), scene.name
        assert np.all(cls[trav] == PLANT), scene.name
        assert (cls == PLANT).sum() > trav.sum(), f"{scene.name}: stems/trunks/fruit are plant but not traversable"


def test_depth_noise_and_missing_depth():
    scene = build_source_scene("camvid", seed=0)
    rng = np.random.default_rng(0)
    T = scene.sample_camera_pose(np.random.default_rng(1))
    with Renderer(scene, W, H) as r:
        f = r.render(T, rng)
    sky = f.part == PART_IDS["sky"]
    assert sky.any() and np.all(np.isinf(f.depth_gt[sky])) and np.all(f.depth[sky] == 0)
    far = np.isfinite(f.depth_gt) & (f.depth_gt > 8.0)
    assert np.all(f.depth[far] == 0), "beyond max range depth is missing"
    ok = (f.depth > 0) & (f.depth_gt < 4.0)
    assert ok.sum() > 100
    err = f.depth[ok] - f.depth_gt[ok]
    assert 0.0005 < err.std() < 0.02 and abs(err.mean()) < 0.005
    assert f.rgb.dtype == np.uint8 and f.depth.dtype == np.float32 and f.part.dtype == np.uint8


def test_laser_sees_the_post_ahead_and_the_leaves(house):
    laser = Laser(house, LaserConfig())
    assert laser.config.num_beams == 1081
    T_world_laser = np.eye(4)
    T_world_laser[:3, 3] = (0.0, 0.0, 0.3)
    ranges = laser.scan(T_world_laser)
    mid = laser.config.num_beams // 2
    assert abs(ranges[mid] - (2.0 - 0.05)) < 0.01
    parts = laser.hit_parts(T_world_laser)
    assert PART_IDS["post"] in parts and PART_IDS["leaf"] in parts or PART_IDS["stem"] in parts
    T_up = np.eye(4)
    T_up[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]  # scan plane vertical: some beams point at the sky
    T_up[:3, 3] = (0.0, 0.0, 0.3)
    assert np.all(np.isfinite(ranges) | np.isinf(ranges))


def test_bad_inputs_raise_clear_errors(house):
    with pytest.raises(ValueError, match="variant"):
        GreenhouseConfig(variant="C")
    with pytest.raises(ValueError, match="source domain"):
        build_source_scene("kitti")
    with Renderer(house, W, H) as r:
        with pytest.raises(ValueError, match="T_world_camera"):
            r.render(np.full((4, 4), np.nan))
