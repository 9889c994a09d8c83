"""Unseen objects: sampler, footprints, ground-truth segmentation, collisions, and their absence from training data."""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import colorsys  # noqa: E402
import math  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from trav_nav.base.classes import ARTIFICIAL  # noqa: E402
from trav_nav.base.geometry import invert, planar_transform, transform_points  # noqa: E402
from trav_nav.base.parts import NUM_PARTS, PART_IDS, PART_TO_CLASS, PART_TO_TRAVERSABLE  # noqa: E402
from trav_nav.data.sources import part_to_native_lut  # noqa: E402
from trav_nav.sim import greenhouse as greenhouse_module  # noqa: E402
from trav_nav.sim import sources as sources_module  # noqa: E402
from trav_nav.sim.render import Laser, LaserConfig, Renderer, kinect_v2_camera  # noqa: E402
from trav_nav.sim.simulator import Simulator, SimulatorConfig  # noqa: E402
from trav_nav.sim.unseen import convex_hull, front_edge_distance, hsv_to_rgb  # noqa: E402
from trav_nav.sim.world import (  # noqa: E402
    UNSEEN_KINDS,
    GreenhouseConfig,
    Obstacle,
    UnseenObject,
    build_greenhouse,
    front_edge_distances,
    look_pose,
    sample_unseen_objects,
)

UNSEEN = PART_IDS["unseen"]
W, H = 160, 120

#: one object of each kind, across the 1 m path at x = 2 m (the legs stand further back)
OBJECTS = [
    UnseenObject("post", x=2.0, y=0.36, radius=0.05, height=1.2, rgba=(0.3, 0.55, 0.15, 1), texture="plain", yaw=0.3),
    UnseenObject("pole", x=2.0, y=0.15, radius=0.04, height=1.5, rgba=(0.7, 0.75, 0.2, 1), texture="stripes"),
    UnseenObject("crate", x=2.0, y=-0.1, length=0.3, width=0.25, height=0.4, rgba=(0.2, 0.45, 0.15, 1), texture="checker", yaw=0.5),
    UnseenObject("bucket", x=2.0, y=-0.34, radius=0.13, height=0.35, rgba=(0.9, 0.5, 0.1, 1), texture="noise", texture_seed=3),
    UnseenObject("legs", x=3.0, y=0.0, radius=0.06, height=0.85, rgba=(0.2, 0.2, 0.4, 1), texture="plain", yaw=math.pi),
]


@pytest.fixture(scope="module")
def house():
    return build_greenhouse(GreenhouseConfig(seed=3, num_paths=1, path_length=4.0, clutter=False, unseen_objects=OBJECTS))


def test_the_part_is_a_colliding_artificial_object_with_source_labels():
    assert UNSEEN == NUM_PARTS - 1
    assert PART_TO_CLASS[UNSEEN] == ARTIFICIAL and not PART_TO_TRAVERSABLE[UNSEEN]
    for domain in ("camvid", "cityscapes", "freiburg_forest"):
        assert len(part_to_native_lut(domain)) == NUM_PARTS


def test_sampler_is_deterministic_and_draws_the_stated_ranges():
    cfg = GreenhouseConfig(num_paths=3, path_length=7.5)
    a = sample_unseen_objects(cfg, np.random.default_rng(4), 12, path_index=1, x_range=(1.0, 6.5))
    b = sample_unseen_objects(cfg, np.random.default_rng(4), 12, path_index=1, x_range=(1.0, 6.5))
    c = sample_unseen_objects(cfg, np.random.default_rng(5), 12, path_index=1, x_range=(1.0, 6.5))
    assert a == b and a != c
    objs = sample_unseen_objects(cfg, np.random.default_rng(0), 400, path_index=1, x_range=(1.0, 6.5), in_path_fraction=0.5)
    assert {o.kind for o in objs} == set(UNSEEN_KINDS)
    assert {o.texture for o in objs} == {"plain", "noise", "stripes", "checker"}
    yc, half = cfg.path_y(1), 0.5 * cfg.path_width
    n_touching = 0
    for o in objs:
        assert 1.0 <= o.x <= 6.5
        if o.kind in ("post", "pole"):
            assert 0.02 <= o.radius <= 0.08 and 0.5 <= o.height <= 2.0
        elif o.kind == "crate":
            assert 0.2 <= o.length <= 0.5 and 0.2 <= o.width <= 0.5 and 0.25 <= o.height <= 0.6
        elif o.kind == "bucket":
            assert 0.12 <= o.radius <= 0.2 and 0.25 <= o.height <= 0.4
        else:
            assert 0.05 <= o.radius <= 0.07 and 0.8 <= o.height <= 0.9 and 0.18 <= o.spacing <= 0.22
        fp = o.footprint()
        assert fp[:, 1].min() >= yc - half - 1e-9 and fp[:, 1].max() <= yc + half + 1e-9, "objects stay on the path floor"
        n_touching += min(fp[:, 1].min() - (yc - half), (yc + half) - fp[:, 1].max()) < 1e-9
    assert 150 < n_touching < 300, "about half beside the path, a few in it but as wide as the space left"
    # colours uniform in HSV: plant-like greens and yellows are among them
    hues = np.array([colorsys.rgb_to_hsv(*o.rgba[:3])[0] for o in objs])
    sats = np.array([colorsys.rgb_to_hsv(*o.rgba[:3])[1] for o in objs])
    plant_like = (hues > 0.15) & (hues < 0.42) & (sats > 0.3)
    assert 0.1 < plant_like.mean() < 0.35
    assert np.histogram(hues, bins=6, range=(0, 1))[0].min() > 40
    inside = sample_unseen_objects(cfg, np.random.default_rng(1), 50, path_index=1, in_path_fraction=1.0)
    assert all(abs(o.y - yc) <= 0.2 + 1e-9 for o in inside), "in the path: within 0.2 m of the centre line"
    beside = sample_unseen_objects(cfg, np.random.default_rng(1), 50, path_index=0, in_path_fraction=0.0)
    for o in beside:
        fp = o.footprint()
        assert min(abs(fp[:, 1].min() + half), abs(fp[:, 1].max() - half)) < 1e-9, "beside the path: touching the row edge"
    assert {np.sign(o.y) for o in beside} == {-1.0, 1.0}
    with pytest.raises(ValueError, match="path_index"):
        sample_unseen_objects(cfg, np.random.default_rng(0), 1, path_index=3)
    with pytest.raises(ValueError, match="kind"):
        UnseenObject("cone")


def test_hsv_conversion_matches_colorsys():
    hsv = np.random.default_rng(0).uniform(0.0, 1.0, (50, 3))
    expected = np.array([colorsys.hsv_to_rgb(*c) for c in hsv])
    np.testing.assert_allclose(hsv_to_rgb(hsv), expected, atol=1e-12)


def test_footprints_and_front_edge_distances():
    post = UnseenObject("post", x=2.0, y=0.0, radius=0.05, yaw=0.0)
    np.testing.assert_allclose(np.sort(post.footprint()[:, 0]), [1.95, 1.95, 2.05, 2.05])
    T = planar_transform(0.0, 0.0, 0.0)
    assert front_edge_distance(post.footprint(), T, 0.3, 0.25) == pytest.approx(1.65)
    # beside the robot's corridor: the distance to the edge's corner
    side = UnseenObject("post", x=1.3, y=1.25, radius=0.05)
    assert front_edge_distance(side.footprint(), T, 0.3, 0.25) == pytest.approx(math.hypot(0.95, 0.95))
    # overlapping and containing the edge
    assert front_edge_distance(UnseenObject("crate", x=0.3, y=0.0, length=0.3, width=0.2).footprint(), T, 0.3, 0.25) == 0.0
    assert front_edge_distance(UnseenObject("crate", x=0.3, y=0.0, length=0.3, width=0.8).footprint(), T, 0.3, 0.25) == 0.0
    # a pole: its footprint circumscribes the circle within 0.5 %
    pole = UnseenObject("pole", x=3.0, y=0.0, radius=0.1)
    assert front_edge_distance(pole.footprint(), T, 0.3, 0.25) == pytest.approx(3.0 - 0.1 - 0.3, abs=1e-3)
    # the robot turned and moved: the same distance in its own frame
    T2 = planar_transform(1.0, 2.0, 0.7)
    p = transform_points(T2, np.array([[2.0, 0.0, 0.0]]))[0]
    moved = UnseenObject("post", x=float(p[0]), y=float(p[1]), radius=0.05, yaw=0.7)
    assert front_edge_distance(moved.footprint(), T2, 0.3, 0.25) == pytest.approx(1.65)
    d = front_edge_distances([post, side], T, 0.3, 0.25)
    assert d.shape == (2,) and d[0] == pytest.approx(1.65)
    legs = UnseenObject("legs", x=0.0, y=0.0, radius=0.06, height=0.85, spacing=0.2)
    fp = legs.footprint()
    assert fp[:, 1].max() == pytest.approx(0.1 + 0.06 / math.cos(math.pi / 32))
    assert fp[:, 0].max() == pytest.approx(0.05 + 0.13)
    hull = convex_hull(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], float))
    assert len(hull) == 4


def test_scene_lists_the_objects_and_their_geoms_are_the_unseen_part(house):
    assert house.unseen_objects == OBJECTS and house.obstacles == []
    ids = np.flatnonzero(house.geom_part == UNSEEN)
    assert len(ids) == 1 + 1 + 1 + 2 + 4  # bucket: body + rim; legs: two legs, two shoes
    assert np.all(house.model.geom_conaffinity[ids] != 0) and np.all(house.model.geom_group[ids] == 0)
    plain = build_greenhouse(GreenhouseConfig(seed=3, num_paths=1, path_length=4.0, clutter=False))
    assert not (plain.geom_part == UNSEEN).any() and plain.unseen_objects == []


def test_objects_appear_in_the_segmentation_as_the_unseen_part(house):
    T = look_pose([0.0, 0.0, 0.7], 0.0, math.radians(10.0))
    with Renderer(house, W, H) as r:
        frame = r.render(T, None)
    cam = kinect_v2_camera(W, H)
    assert (frame.part == UNSEEN).sum() > 200
    for o in OBJECTS:
        centre = np.array([[o.x, o.y, 0.5 * min(o.height, 0.8)]])
        uv, z = cam.project(transform_points(invert(T), centre))
        u, v = np.round(uv[0]).astype(int)
        assert z[0] > 0 and 0 <= u < W and 0 <= v < H, o.kind
        window = frame.part[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2]
        assert (window == UNSEEN).any(), (o.kind, window)
    assert np.all(frame.cls[frame.part == UNSEEN] == ARTIFICIAL) and not frame.trav[frame.part == UNSEEN].any()
    # the green crate and post look like plants, but are labelled as what they are
    crate = OBJECTS[2]
    uv, _ = cam.project(transform_points(invert(T), np.array([[crate.x, crate.y, 0.2]])))
    u, v = np.round(uv[0]).astype(int)
    assert frame.part[v, u] == UNSEEN


def test_the_laser_sees_them(house):
    T = np.eye(4)
    T[:3, 3] = (0.0, -0.1, 0.3)
    parts = Laser(house, LaserConfig()).hit_parts(T)
    assert UNSEEN in parts


def test_the_robot_reports_collisions_with_them():
    obj = UnseenObject("crate", x=2.5, y=0.0, length=0.3, width=0.3, height=0.4, rgba=(0.3, 0.6, 0.2, 1))
    post = Obstacle("post", x=5.0, y=0.0, size=0.05)
    cfg = SimulatorConfig(seed=1, num_paths=1, unseen_objects=[obj], obstacles=[post], noise=False, start_offset=0.0)
    with Simulator(cfg) as sim:
        assert sim.scene.unseen_objects == [obj]
        assert [(o.x, o.y, o.size) for o in sim.scene.obstacles] == [(5.0, 0.0, 0.05)], "obstacles stay as they were"
        event = None
        for _ in range(200):
            event = sim.step(0.5, 0.0, 0.05)
            if event is not None:
                break
        assert event is not None and event.part == "unseen"
        front = sim.robot.x + sim.robot.config.length / 2
        assert abs(front - (obj.x - 0.15)) < 0.03
        hl, hw = sim.robot.config.length / 2, sim.robot.config.width / 2
        assert front_edge_distances(sim.scene.unseen_objects, sim.T_world_base, hl, hw)[0] < 0.03
        hits = sim.robot.contacts(obj.x, obj.y, 0.0)  # the body right over the crate
        assert hits and {int(sim.scene.geom_part[g]) for g, _, _ in hits} == {UNSEEN}


def test_config_accepts_plain_dicts():
    d = OBJECTS[1].as_dict()
    cfg = GreenhouseConfig(unseen_objects=[d])
    assert cfg.unseen_objects == [OBJECTS[1]]


def test_training_data_generation_never_places_unseen_objects(tmp_path, monkeypatch):
    """``trav_nav simulate-data`` (training/simdata.py) end to end at a tiny size: every scene it
    builds, the source-domain stand-ins and both greenhouse recordings, has no unseen geom."""
    from trav_nav.datagen.simdata import simulate_training_data
    from trav_nav.training.config import TrainingConfig, update_config

    built = []
    for module in (greenhouse_module, sources_module):
        original = module.compile_scene

        def capture(*args, _original=original, **kwargs):
            scene = _original(*args, **kwargs)
            built.append(scene)
            return scene

        monkeypatch.setattr(module, "compile_scene", capture)
    cfg = update_config(TrainingConfig(), {
        "input_width": 32,
        "input_height": 24,
        "simulate": {
            "greenhouse_seed": 0,
            "target_frames": 1,
            "source_frames": 1,
            "source_seed": 1,
            "camera_width": 32,
            "camera_height": 24,
            "traversal_rate": 2.0,
            "traversal_max_time": 0.4,
        },
        "sources": {"domains": ["camvid", "cityscapes", "freiburg_forest"]},
    })
    simulate_training_data(cfg, tmp_path)
    assert sorted(s.name for s in built) == ["camvid", "cityscapes", "freiburg_forest", "greenhouse_A", "greenhouse_B"]
    for scene in built:
        assert not (scene.geom_part == UNSEEN).any(), scene.name
        assert scene.unseen_objects == [], scene.name
