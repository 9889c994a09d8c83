#!/usr/bin/env python3
"""rostest check of the scan_filter node: returns on traversable-plant cells become NaN."""

import math
import sys
import threading
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from geometry_msgs.msg import TransformStamped
from sensor_msgs.msg import LaserScan, PointCloud2

from trav_nav.ros.conversions import points_to_cloud

LASER_Z = 0.3  # laser frame origin in odom [m]


class ScanFilterWiring(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("scan_filter_check")
        cls.lock = threading.Lock()
        cls.out = []
        rospy.Subscriber("scan_filtered", LaserScan, cls._on_out, queue_size=10)
        cls.scan_pub = rospy.Publisher("scan", LaserScan, queue_size=2)
        cls.free_pub = rospy.Publisher("clearing_cloud", PointCloud2, queue_size=2, latch=True)
        cls.obst_pub = rospy.Publisher("obstacle_cloud", PointCloud2, queue_size=2, latch=True)
        cls.tf = tf2_ros.StaticTransformBroadcaster()
        t = TransformStamped()
        t.header.stamp = rospy.Time.now()
        t.header.frame_id = "odom"
        t.child_frame_id = "laser"
        t.transform.translation.z = LASER_Z
        t.transform.rotation.w = 1.0
        cls.tf.sendTransform(t)

    @classmethod
    def _on_out(cls, msg):
        with cls.lock:
            cls.out.append(msg)

    def _wait_subscribed(self, pub):
        deadline = rospy.get_time() + 15.0
        while pub.get_num_connections() == 0 and rospy.get_time() < deadline:
            rospy.sleep(0.05)
        self.assertGreater(pub.get_num_connections(), 0)

    def test_leaf_return_dropped_post_return_kept(self):
        for pub in (self.free_pub, self.obst_pub, self.scan_pub):
            self._wait_subscribed(pub)
        stamp = rospy.Time.now()
        # A traversable leaf at (1.05, 0.05) and a post at (1.05, -1.05), at the laser's height.
        leaf = np.array([[1.05, 0.05, LASER_Z]], np.float32)
        post = np.array([[1.05, -1.05, LASER_Z]], np.float32)
        self.obst_pub.publish(points_to_cloud(post, frame_id="odom", stamp=stamp))
        rospy.sleep(0.3)
        self.free_pub.publish(points_to_cloud(leaf, frame_id="odom", stamp=stamp))
        rospy.sleep(0.5)
        scan = LaserScan()
        scan.header.frame_id = "laser"
        scan.header.stamp = rospy.Time.now()
        scan.angle_min, scan.angle_increment = -math.pi / 4, math.pi / 4
        scan.angle_max = math.pi / 4
        scan.range_min, scan.range_max = 0.1, 30.0
        leaf_r = math.hypot(1.05, 0.05)
        post_r = math.hypot(1.05, 1.05)
        # Beams at -45 deg (towards the post), 0 deg (the leaf, about 1.05 m), +45 deg (no return).
        scan.ranges = [post_r, leaf_r, float("inf")]
        deadline = rospy.get_time() + 10.0
        while rospy.get_time() < deadline:
            scan.header.stamp = rospy.Time.now()
            self.scan_pub.publish(scan)
            rospy.sleep(0.2)
            with self.lock:
                if self.out and math.isnan(self.out[-1].ranges[1]):
                    break
        with self.lock:
            self.assertTrue(self.out, "no scan_filtered message")
            r = self.out[-1].ranges
        self.assertTrue(math.isnan(r[1]), f"the leaf return was not dropped: {r}")
        self.assertAlmostEqual(r[0], post_r, places=5)
        self.assertTrue(math.isinf(r[2]))


if __name__ == "__main__":
    rostest.rosrun("trav_nav", "scan_filter_wiring", ScanFilterWiring, sys.argv)
