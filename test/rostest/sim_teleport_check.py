#!/usr/bin/env python3
"""rostest check of greenhouse_sim's ``~teleport``: the robot is carried to a pose given in world
or odom, odom keeps its frame (odom pose = the world pose in the unchanged odom frame), and a pose
in the post or in an unknown frame is refused, the robot staying where it was."""

import math
import sys
import threading
import time
import unittest

import rospy
import rostest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry

POST_X = 3.0  # the post of greenhouse_sim.test, in path 0 (y = 0)
TIMEOUT_S = 40.0


class SimTeleport(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("sim_teleport_check")
        cls.lock = threading.Lock()
        cls.last = {}
        rospy.Subscriber("ground_truth/odom", Odometry, cls._on, callback_args="world", queue_size=5)
        rospy.Subscriber("odom", Odometry, cls._on, callback_args="odom", queue_size=5)
        cls.pub = rospy.Publisher("greenhouse_sim/teleport", PoseStamped, queue_size=1)
        t0 = time.monotonic()
        while time.monotonic() - t0 < TIMEOUT_S and (len(cls.last) < 2 or cls.pub.get_num_connections() == 0):
            time.sleep(0.1)

    @classmethod
    def _on(cls, msg, frame):
        with cls.lock:
            cls.last[frame] = (msg.pose.pose.position.x, msg.pose.pose.position.y)

    def _pose(self, frame):
        with self.lock:
            return self.last.get(frame)

    def _send(self, frame, x, y, yaw=0.0):
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.pose.position.x, msg.pose.position.y = x, y
        msg.pose.orientation.z, msg.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        self.pub.publish(msg)

    def _wait_for(self, x, y, timeout=10.0):
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            p = self._pose("world")
            if p is not None and math.hypot(p[0] - x, p[1] - y) < 1e-3:
                return True
            time.sleep(0.05)
        return False

    def test_teleport(self):
        self.assertEqual(len(self.last), 2, "no odom / ground_truth/odom from greenhouse_sim")
        start_world, start_odom = self._pose("world"), self._pose("odom")
        self.assertAlmostEqual(start_odom[0], 0.0, places=6)  # odom starts at the start pose
        self._send("world", 2.0, 0.0)
        self.assertTrue(self._wait_for(2.0, 0.0), f"not carried to (2, 0): {self._pose('world')}")
        time.sleep(0.2)
        odom = self._pose("odom")  # the odom frame is still the start pose (heading +x)
        self.assertAlmostEqual(odom[0], 2.0 - start_world[0], places=3)
        self.assertAlmostEqual(odom[1], 0.0, places=3)
        self._send("odom", 0.5, 0.0)
        self.assertTrue(self._wait_for(start_world[0] + 0.5, 0.0), f"odom pose not applied: {self._pose('world')}")
        here = self._pose("world")
        self._send("world", POST_X + 0.05, 0.0)  # its body would overlap the post
        self._send("map", 1.0, 0.0)  # no such frame here
        self.assertFalse(self._wait_for(POST_X + 0.05, 0.0, timeout=2.0))
        self.assertFalse(self._wait_for(1.0, 0.0, timeout=1.0))
        self.assertLess(math.hypot(self._pose("world")[0] - here[0], self._pose("world")[1] - here[1]), 1e-3)


if __name__ == "__main__":
    rostest.rosrun("trav_nav", "sim_teleport", SimTeleport, sys.argv)
