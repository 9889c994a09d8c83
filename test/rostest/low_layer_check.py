#!/usr/bin/env python3
"""rostest check of the shipped low_obstacle_layer in costmap_2d's own node: a heating pipe that
has left the camera's view stays marked while the camera's rays pass over it.

The pipes (z 0.09-0.15 m) lie below the laser plane, and within about 1 m of the robot in the
camera's blind spot: once the robot is close, the perception map no longer holds their voxels,
and the costmap's low layer is their only memory. A 2D layer (costmap_2d::ObstacleLayer) clears
every cell under a ray's line, so a ray to a freed leaf or to the floor beyond the pipe cleared
the pipe's cell (README, "Subgoal navigation"). The check starts ``costmap_2d_node`` with the
layer exactly as config/ ships it (its plugin type from local_costmap_params.yaml, its
parameters from costmap_common_params.yaml), and feeds it the perception node's clouds in a
camera frame 0.7 m up:

  0. a leaf in the floor band in the obstacle cloud only (the structure cloud carries no plant):
     the layer does not mark it;
  1. the pipe in the structure cloud: its cell is lethal;
  2. the pipe gone from the clouds (out of view), clearing points on the pipe's bearing twice as far
     (floor and a freed leaf): their rays pass 0.35 m and more above the pipe, whose cell must stay lethal;
  3. a floor point just behind the pipe, whose ray passes through the pipe's height: the cell is
     cleared (the layer does clear along rays that go through what it marked).

Skips with a clear reason where costmap_2d is not installed.
"""

import os
import subprocess
import sys
import threading
import unittest
from pathlib import Path
from typing import Optional

import numpy as np
import rospkg
import rospy
import rostest
import tf2_ros
import yaml
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import OccupancyGrid
from sensor_msgs.msg import PointCloud2

from trav_nav.ros.conversions import occupancy_grid_to_array, points_to_cloud

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from move_base_check import report_skip  # noqa: E402  (a sibling test script)

CFG = Path(rospkg.RosPack().get_path("trav_nav")) / "config"
NODE = "low_layer_costmap"
CAMERA = np.array([0.25, 0.0, 0.7])  # camera frame origin in odom (= base_link), the simulated robot's
PIPE = np.array([1.025, 0.575, 0.12])  # a cell centre (grid origin -3 m, 0.05 m cells), a pipe's height
LETHAL = 100  # LETHAL_OBSTACLE as nav_msgs/OccupancyGrid carries it
RATE = 5.0  # [Hz] clouds, as the perception node publishes them (the sources expect 1.0 s)
PHASE = 3.0  # [s] each step's length: several costmap updates at 5 Hz


def _costmap_params() -> dict:
    """The ~costmap parameters: the shipped low layer alone, on a fixed 6 m x 6 m grid in odom."""
    with open(CFG / "costmap_common_params.yaml") as f:
        common = yaml.safe_load(f)
    with open(CFG / "local_costmap_params.yaml") as f:
        (_, local), = yaml.safe_load(f).items()
    plugin = [p for p in local["plugins"] if p["name"] == "low_obstacle_layer"]
    return {
        "footprint": common["footprint"],
        "low_obstacle_layer": common["low_obstacle_layer"],
        "plugins": plugin,
        "global_frame": "odom",
        "robot_base_frame": "base_link",
        "rolling_window": False,
        "track_unknown_space": False,
        "width": 6.0,
        "height": 6.0,
        "origin_x": -3.0,
        "origin_y": -3.0,
        "resolution": 0.05,
        "update_frequency": 5.0,
        "publish_frequency": 5.0,
        "always_send_full_costmap": True,
        "transform_tolerance": 0.5,
    }


class LowLayerKeepsPipes(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("low_layer_check")
        cls.node = None
        cls.tf = tf2_ros.StaticTransformBroadcaster()
        frames = []
        for parent, child, xyz in (("odom", "base_link", (0.0, 0.0, 0.0)), ("base_link", "camera", (CAMERA[0], 0.0, CAMERA[2]))):
            t = TransformStamped()
            t.header.stamp = rospy.Time.now()
            t.header.frame_id, t.child_frame_id = parent, child
            t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = xyz
            t.transform.rotation.w = 1.0
            frames.append(t)
        cls.tf.sendTransform(frames)
        try:
            rospkg.RosPack().get_path("costmap_2d")
        except rospkg.ResourceNotFound:
            return
        rospy.set_param(f"/{NODE}/costmap", _costmap_params())
        cls.node = subprocess.Popen(["rosrun", "costmap_2d", "costmap_2d_node", f"__name:={NODE}"])
        cls.lock = threading.Lock()
        cls.grid = None
        rospy.Subscriber(f"/{NODE}/costmap/costmap", OccupancyGrid, cls._on_grid, queue_size=2)
        cls.obstacle_pub = rospy.Publisher("obstacle_cloud", PointCloud2, queue_size=2)
        cls.structure_pub = rospy.Publisher("structure_cloud", PointCloud2, queue_size=2)
        cls.clearing_pub = rospy.Publisher("clearing_cloud", PointCloud2, queue_size=2)

    @classmethod
    def tearDownClass(cls):
        if cls.node is not None:
            cls.node.terminate()
            cls.node.wait(10)

    @classmethod
    def _on_grid(cls, msg):
        with cls.lock:
            cls.grid = msg

    def _cell(self) -> int:
        """The cost of the pipe's cell in the latest full costmap."""
        with self.lock:
            msg = self.grid
        self.assertIsNotNone(msg, "no costmap received")
        info = msg.info
        i = int((PIPE[0] - info.origin.position.x) / info.resolution)
        j = int((PIPE[1] - info.origin.position.y) / info.resolution)
        return int(occupancy_grid_to_array(msg)[j, i])

    def _publish(self, structure: np.ndarray, clearing: np.ndarray, seconds: float, plant: Optional[np.ndarray] = None) -> None:
        """The clouds (odom points, sent in the camera frame) at RATE for ``seconds``: the obstacle
        cloud holds the structure and the ``plant`` obstacles, as the perception node's does."""
        rate = rospy.Rate(RATE)
        end = rospy.get_time() + seconds
        obstacle = structure if plant is None else np.concatenate([structure, plant])
        while rospy.get_time() < end and not rospy.is_shutdown():
            stamp = rospy.Time.now()
            for pub, pts in ((self.obstacle_pub, obstacle), (self.structure_pub, structure), (self.clearing_pub, clearing)):
                pub.publish(points_to_cloud((pts - CAMERA).astype(np.float32), frame_id="camera", stamp=stamp))
            rate.sleep()
        rospy.sleep(2.0 / RATE)  # the next costmap publication after the last cloud

    def test_a_pipe_out_of_view_stays_marked_under_rays_that_pass_over_it(self):
        if self.node is None:
            report_skip("costmap_2d not installed (no ros-noetic-navigation, and no navigation source for make setup to build)")
            return
        deadline = rospy.get_time() + 30.0
        while (self.structure_pub.get_num_connections() == 0 or self.clearing_pub.get_num_connections() == 0
               or self.grid is None) and rospy.get_time() < deadline:
            rospy.sleep(0.1)
        self.assertIsNotNone(self.grid, f"{NODE} published no costmap within 30 s")
        none = np.zeros((0, 3))
        bearing = PIPE[:2] - CAMERA[:2]

        leaf = np.repeat(PIPE[None], 4, axis=0)  # a low leaf where the pipe will be
        self._publish(none, none, PHASE, plant=leaf)
        self.assertEqual(self._cell(), 0, "a plant obstacle (not in the structure cloud) was marked")

        pipe = np.repeat(PIPE[None], 4, axis=0)
        self._publish(pipe, none, PHASE)
        self.assertEqual(self._cell(), LETHAL, "the pipe in the structure cloud is not marked")

        far = CAMERA[:2] + 2.0 * bearing  # the rays cross the pipe's cell 0.35 m (floor) and 0.55 m (leaf) up
        over = np.array([[far[0], far[1], 0.0], [far[0], far[1], 0.4]])
        self._publish(none, over, PHASE)
        self.assertEqual(self._cell(), LETHAL, "rays that pass over the pipe cleared its cell")

        behind = CAMERA[:2] + bearing / 0.82  # the ray crosses the pipe's cell at 0.7 * 0.18 = 0.13 m
        self._publish(none, np.array([[behind[0], behind[1], 0.0]]), PHASE)
        self.assertEqual(self._cell(), 0, "a ray through the pipe's height did not clear its cell")


if __name__ == "__main__":
    rostest.rosrun("trav_nav", "low_layer_check", LowLayerKeepsPipes)
