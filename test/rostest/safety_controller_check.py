#!/usr/bin/env python3
"""rostest check of the safety_controller node's contract (box, hold-off, watchdog, no tf)."""

import json
import sys
import threading
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from geometry_msgs.msg import TransformStamped, Twist
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from trav_nav.base.geometry import R_BODY_OPTICAL, matrix_to_quaternion
from trav_nav.ros.conversions import points_to_cloud

CAMERA_XYZ = np.array([0.25, 0.0, 0.7])  # camera optical frame origin in base_link [m]
TIMEOUT_S = 15.0


def _optical_points(points_base):
    """base_link points -> camera optical frame of the static transform below."""
    return ((np.asarray(points_base, float) - CAMERA_XYZ) @ R_BODY_OPTICAL).astype(np.float32)


class SafetyControllerContract(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("safety_controller_check")
        cls.lock = threading.Lock()
        cls.cmds = []  # (receive time, linear.x, angular.z)
        cls.states = []
        rospy.Subscriber("cmd_vel", Twist, cls._on_cmd, queue_size=50)
        rospy.Subscriber("safety_controller/state", String, cls._on_state, queue_size=50)
        cls.cloud_pub = rospy.Publisher("obstacle_cloud", PointCloud2, queue_size=2)
        cls.tf_pub = tf2_ros.StaticTransformBroadcaster()
        t = TransformStamped()
        t.header.stamp = rospy.Time.now()
        t.header.frame_id = "base_link"
        t.child_frame_id = "camera_optical"
        t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = CAMERA_XYZ
        q = matrix_to_quaternion(R_BODY_OPTICAL)
        t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w = q
        cls.tf_pub.sendTransform(t)
        cls.cloud_points = None  # base_link points to publish, None = stop publishing
        cls.cloud_frame = "camera_optical"
        cls.publisher = rospy.Timer(rospy.Duration(0.1), cls._publish)

    @classmethod
    def _on_cmd(cls, msg):
        with cls.lock:
            cls.cmds.append((rospy.get_time(), msg.linear.x, msg.angular.z))

    @classmethod
    def _on_state(cls, msg):
        with cls.lock:
            cls.states.append(json.loads(msg.data))

    @classmethod
    def _publish(cls, event):
        with cls.lock:
            pts, frame = cls.cloud_points, cls.cloud_frame
        if pts is None:
            return
        cls.cloud_pub.publish(points_to_cloud(_optical_points(pts).reshape(-1, 3), frame_id=frame, stamp=rospy.Time.now()))

    def _set_cloud(self, points, frame="camera_optical"):
        with self.lock:
            type(self).cloud_points = None if points is None else np.asarray(points, float).reshape(-1, 3)
            type(self).cloud_frame = frame

    def _wait_state(self, state, timeout=TIMEOUT_S):
        """Wait until the node reports ``state``; returns (time, state dict)."""
        deadline = rospy.get_time() + timeout
        while rospy.get_time() < deadline and not rospy.is_shutdown():
            with self.lock:
                last = self.states[-1] if self.states else None
            if last is not None and last["state"] == state:
                return rospy.get_time(), last
            rospy.sleep(0.02)
        self.fail(f"state {state!r} not reached within {timeout} s; last state {last}")

    def _last_cmd(self):
        with self.lock:
            return self.cmds[-1]

    def test_contract(self):
        # Nothing received yet: held.
        self._wait_state("no_cloud")
        self.assertEqual(self._last_cmd()[1], 0.0)
        # Clear box: hold-off first, then forward at 0.1 m/s.
        self._set_cloud(np.zeros((0, 3)))
        t_holdoff, _ = self._wait_state("holdoff")
        t_drive, _ = self._wait_state("driving")
        self.assertGreaterEqual(t_drive - t_holdoff, 0.8)  # hold-off 1.0 s (ROS delivery jitter)
        rospy.sleep(0.2)
        self.assertAlmostEqual(self._last_cmd()[1], 0.1, places=6)
        # Ground points and points beside the box do not block.
        ground = np.column_stack([np.linspace(0.3, 0.7, 50), np.zeros(50), np.zeros(50)])
        beside = np.tile([[0.5, 0.8, 0.5]], (20, 1))
        self._set_cloud(np.vstack([ground, beside]))
        rospy.sleep(0.6)
        self.assertEqual(self.states[-1]["state"], "driving")
        # A post 0.5 m ahead: zero command, reason with the count and distance.
        post = np.column_stack([np.full(30, 0.5), np.zeros(30), np.linspace(0.15, 0.95, 30)])
        self._set_cloud(post)
        _, state = self._wait_state("obstacle")
        self.assertEqual(state["points_in_box"], 30)
        self.assertIn("nearest 0.50 m", state["reason"])
        rospy.sleep(0.2)
        self.assertEqual(self._last_cmd()[1:], (0.0, 0.0))
        # Post removed: hold-off, then driving again.
        self._set_cloud(np.zeros((0, 3)))
        self._wait_state("driving")
        # Perception dies: clouds stop; held within the timeout (0.5 s) plus a few cycles.
        self._set_cloud(None)
        t_kill = rospy.get_time()
        t_stale, state = self._wait_state("stale_cloud")
        self.assertLess(t_stale - t_kill, 0.5 + 0.1 + 0.3)
        rospy.sleep(0.2)
        self.assertEqual(self._last_cmd()[1], 0.0)
        # Clouds in a frame tf does not know: held with 'no_tf'.
        self._set_cloud(np.zeros((0, 3)), frame="nowhere")
        self._wait_state("no_tf")
        rospy.sleep(0.2)
        self.assertEqual(self._last_cmd()[1], 0.0)


if __name__ == "__main__":
    rostest.rosrun("trav_nav", "safety_controller_contract", SafetyControllerContract, sys.argv)
