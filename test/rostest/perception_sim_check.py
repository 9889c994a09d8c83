#!/usr/bin/env python3
"""rostest check: with the simulator and the trained bundle, leaves over the path are free while
a post in the path is an obstacle.

The robot stands at the entry of a path looking along it (no cmd_vel). The check transforms the
perception node's ``obstacle_cloud`` and ``map_cloud`` into ``world`` with tf at each cloud's
stamp and, once ``~warmup`` clouds have been fused, requires for ``~consecutive`` clouds in a row:
  * post: at least ``~min_post_points`` obstacle points within ``~post_radius + 0.1`` m (xy) of
    (``~post_x``, ``~post_y``) at heights [``~z_min``, ``~z_max``];
  * leaves over the path: in the box over the path (|y - ``~path_y``| < ``~path_half_width``,
    x in [``~x_start``, ``~post_x`` - 0.3], z in [``~z_min``, ``~z_max``]) the map holds at least
    ``~min_leaf_voxels`` voxels (there are leaves to see), and at most ``~max_obstacle_fraction``
    of them are in the obstacle cloud.
Parameters are world-frame metres; defaults match perception_sim.test (path 0 of seed 0 on the
world x axis, 1 m wide, post at x = 2.5 m); ``~timeout`` is in sim seconds.
"""

import sys
import threading
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from sensor_msgs.msg import PointCloud2

from trav_nav.base.geometry import transform_points
from trav_nav.ros.conversions import cloud_to_points
from trav_nav.ros.tf_utils import lookup_matrix


class PerceptionSimCheck(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("perception_sim_check")
        cls.p = {k: float(rospy.get_param("~" + k, v)) for k, v in {
            "post_x": 2.5, "post_y": 0.0, "post_radius": 0.05, "path_y": 0.0, "path_half_width": 0.35,
            "x_start": 0.3, "z_min": 0.15, "z_max": 1.0, "min_post_points": 3, "min_leaf_voxels": 5,
            "max_obstacle_fraction": 0.2, "warmup": 10, "consecutive": 3, "timeout": 60.0,
        }.items()}
        cls.world = rospy.get_param("~world_frame", "world")
        cls.tf_buffer = tf2_ros.Buffer()
        cls.tf_listener = tf2_ros.TransformListener(cls.tf_buffer)
        cls.lock = threading.Lock()
        cls.maps = {}  # stamp -> map points in world
        cls.obstacles = {}  # stamp -> obstacle points in world
        rospy.Subscriber("obstacle_cloud", PointCloud2, cls._on_cloud, callback_args=cls.obstacles, queue_size=20, buff_size=2**24)
        rospy.Subscriber("map_cloud", PointCloud2, cls._on_cloud, callback_args=cls.maps, queue_size=20, buff_size=2**24)

    @classmethod
    def _on_cloud(cls, msg, store):
        T = lookup_matrix(cls.tf_buffer, cls.world, msg.header.frame_id, msg.header.stamp, 1.0, "perception_sim_check",
                          consequence="cloud not used")
        if T is None:
            return
        points, _ = cloud_to_points(msg)
        with cls.lock:
            store[msg.header.stamp.to_sec()] = transform_points(T, points)

    def evaluate(self, obstacles, voxels):
        p = self.p
        z_ok = (obstacles[:, 2] >= p["z_min"]) & (obstacles[:, 2] <= p["z_max"])
        near_post = np.hypot(obstacles[:, 0] - p["post_x"], obstacles[:, 1] - p["post_y"]) < p["post_radius"] + 0.1
        post_points = int(np.count_nonzero(near_post & z_ok))

        def in_box(points):
            return (
                (np.abs(points[:, 1] - p["path_y"]) < p["path_half_width"])
                & (points[:, 0] >= p["x_start"]) & (points[:, 0] <= p["post_x"] - 0.3)
                & (points[:, 2] >= p["z_min"]) & (points[:, 2] <= p["z_max"])
            )

        leaf_voxels = int(np.count_nonzero(in_box(voxels)))
        leaf_obstacles = int(np.count_nonzero(in_box(obstacles)))
        ok = (
            post_points >= p["min_post_points"]
            and leaf_voxels >= p["min_leaf_voxels"]
            and leaf_obstacles <= p["max_obstacle_fraction"] * leaf_voxels
        )
        return ok, f"post points {post_points}, voxels over the path {leaf_voxels}, of which obstacles {leaf_obstacles}"

    def test_leaves_free_post_obstacle(self):
        p = self.p
        deadline = rospy.get_time() + p["timeout"]
        seen, streak, history = set(), 0, []
        while not rospy.is_shutdown() and rospy.get_time() < deadline and streak < p["consecutive"]:
            rospy.sleep(0.1)
            with self.lock:
                stamps = sorted(set(self.obstacles) & set(self.maps) - seen)
                pairs = [(s, self.obstacles[s], self.maps[s]) for s in stamps]
            for stamp, obstacles, voxels in pairs:
                seen.add(stamp)
                if len(seen) <= p["warmup"]:
                    continue
                ok, summary = self.evaluate(obstacles, voxels)
                history.append(f"t={stamp:.1f}: {summary}")
                rospy.loginfo("perception_sim_check: %s -> %s", history[-1], "ok" if ok else "not yet")
                streak = streak + 1 if ok else 0
        self.assertGreater(len(seen), p["warmup"], f"only {len(seen)} obstacle/map cloud pairs arrived")
        self.assertGreaterEqual(streak, p["consecutive"], "leaves over the path must be free and the post an obstacle; last clouds:\n"
                                + "\n".join(history[-5:]))


if __name__ == "__main__":
    rostest.rosrun("trav_nav", "perception_sim_check", PerceptionSimCheck, sys.argv)
