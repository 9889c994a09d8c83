"""Simulated robot: collisions with a post, driving through leaves, determinism of the simulator."""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import math  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from trav_nav.base.parts import PART_IDS  # noqa: E402
from trav_nav.sim.render import SensorRig  # noqa: E402
from trav_nav.sim.robot import DiffDriveRobot, RobotConfig  # noqa: E402
from trav_nav.sim.simulator import Simulator, SimulatorConfig  # noqa: E402
from trav_nav.sim.world import GreenhouseConfig, Obstacle, build_greenhouse  # noqa: E402

POST_X = 3.0


@pytest.fixture(scope="module")
def house():
    cfg = GreenhouseConfig(
        seed=1, num_paths=2, path_length=5.0, path_coverage=1.0, obstacles=[Obstacle("post", x=POST_X, y=0.0, size=0.05)]
    )
    return build_greenhouse(cfg)


def _drive(robot, v, seconds, dt=0.05):
    events = []
    for k in range(int(seconds / dt)):
        e = robot.step(v, 0.0, dt, stamp=(k + 1) * dt)
        if e is not None:
            events.append(e)
    return events


def test_robot_stops_at_a_post_in_its_path(house):
    robot = DiffDriveRobot(house, RobotConfig(), x=-0.5, y=0.0, yaw=0.0)
    events = _drive(robot, 0.5, 12.0)
    assert events, "the robot must hit the post"
    assert events[0].part == "post"
    assert abs(events[0].position[0] - (POST_X - 0.05)) < 0.02
    front = robot.x + robot.config.length / 2
    assert POST_X - 0.05 - 0.03 < front <= POST_X - 0.05 + 1e-6
    assert robot.v == 0.0 and robot.in_collision
    # backing away works
    assert not _drive(robot, -0.3, 1.0)
    assert robot.x < POST_X - 0.05 - robot.config.length / 2 - 0.1


def test_robot_passes_through_leaves_that_cover_the_path(house):
    y = house.paths[1].start[1]
    robot = DiffDriveRobot(house, RobotConfig(), x=-0.5, y=y, yaw=0.0)
    events = _drive(robot, 0.5, (house.paths[1].length + 0.5) / 0.5)
    assert not events
    assert robot.x > house.paths[1].length - 0.2
    # leaf geometry really is inside the swept body volume
    m, d = house.model, house.data
    c = robot.config
    inside = 0
    for g in np.flatnonzero(house.geom_part == PART_IDS["leaf"]):
        mesh = m.geom_dataid[g]
        a, n = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
        v = m.mesh_vert[a : a + n] @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g]
        inside += int(
            np.sum(
                (np.abs(v[:, 1] - y) < c.width / 2)
                & (v[:, 2] > c.clearance)
                & (v[:, 2] < c.clearance + c.height)
                & (v[:, 0] > 0)
                & (v[:, 0] < robot.x)
            )
        )
    assert inside > 50, inside


def test_kinematics_and_limits(house):
    robot = DiffDriveRobot(house, RobotConfig(max_v=0.5, max_acc=100.0, max_alpha=100.0), x=-1.2, y=0.0, yaw=0.0)
    robot.step(2.0, 0.0, 1.0)
    assert abs(robot.x - (-0.7)) < 0.02  # clipped to 0.5 m/s
    robot.set_pose(-1.2, 0.0, 0.0)
    robot.step(0.0, 1.0, math.pi / 2)
    assert abs(robot.yaw - math.pi / 2) < 0.03 and abs(robot.x + 1.2) < 1e-9
    robot.step(float("nan"), float("inf"), 0.1)  # non-finite commands count as zero
    assert robot.v == 0.0 and robot.w == 0.0


def test_simulator_is_deterministic_for_a_seed():
    cfg = SimulatorConfig(seed=4, num_paths=1, rig=SensorRig(width=64, height=48))
    out = []
    for _ in range(2):
        with Simulator(cfg) as sim:
            for _ in range(5):
                sim.step(0.4, 0.1, 0.1)
            obs = sim.observe()
            out.append(obs)
    a, b = out
    np.testing.assert_array_equal(a.frame.rgb, b.frame.rgb)
    np.testing.assert_array_equal(a.frame.depth, b.frame.depth)
    np.testing.assert_array_equal(a.scan, b.scan)
    np.testing.assert_array_equal(a.T_odom_base, b.T_odom_base)
    assert a.stamp == pytest.approx(1.5)
    # odom starts at the start pose; the camera is ~0.7 m above the floor, looking forward and down
    T_odom_camera = a.T_odom_base @ a.T_base_camera
    assert 0.6 < T_odom_camera[2, 3] < 0.8
    assert T_odom_camera[:3, 2] @ np.array([1.0, 0.0, 0.0]) > 0.9 and T_odom_camera[2, 2] < 0


def test_teleport_keeps_odom_frame_and_refuses_a_pose_in_an_obstacle():
    y1 = GreenhouseConfig(seed=4, num_paths=2).path_y(1)
    cfg = SimulatorConfig(seed=4, num_paths=2, obstacles=[Obstacle("post", x=2.0, y=y1, size=0.05)], rig=SensorRig(width=32, height=24))
    with Simulator(cfg) as sim:
        T_world_odom = sim.T_world_odom.copy()
        path1 = sim.scene.paths[1]
        start = path1.point(-0.8)
        sim.teleport(float(start[0]), float(start[1]), path1.heading)
        # odom keeps its frame: odom pose = world pose in the unchanged odom frame
        np.testing.assert_array_equal(sim.T_world_odom, T_world_odom)
        np.testing.assert_allclose(sim.T_world_odom @ sim.T_odom_base, sim.T_world_base, atol=1e-12)
        assert sim.T_world_base[:2, 3] == pytest.approx(start[:2])
        assert sim.robot.v == 0.0 and sim.robot.w == 0.0
        sim.step(0.3, 0.0, 0.5)  # it drives on from there
        assert sim.robot.x > start[0] + 0.05
        # a pose whose body overlaps the post in path 1 is refused; the robot stays put
        before = sim.robot.pose
        with pytest.raises(ValueError, match="would touch an obstacle"):
            sim.teleport(2.1, y1, path1.heading)
        assert sim.robot.pose == before
        assert not sim.robot.contacts(*before)


def test_path_length_reaches_the_house():
    cfg = SimulatorConfig(seed=4, num_paths=1, path_length=12.0, rig=SensorRig(width=32, height=24))
    with Simulator(cfg) as sim:
        assert sim.scene.paths[0].length == pytest.approx(12.0)
    with pytest.raises(ValueError, match="path_length"):
        SimulatorConfig(path_length=60.0).greenhouse_config()
