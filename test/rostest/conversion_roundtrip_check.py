#!/usr/bin/env python3
"""rostest check: images and clouds echoed by conversion_echo come back with the same data."""

import sys
import threading
import unittest

import numpy as np
import rospy
import rostest
from sensor_msgs.msg import Image, PointCloud2

from trav_nav.ros.conversions import cloud_to_points, image_to_numpy, points_to_cloud

TIMEOUT_S = 20.0


def _padded_image(array, encoding, bigendian=False, pad=5):
    """An Image with ``pad`` bytes of row padding, in the given byte order."""
    arr = np.ascontiguousarray(array, dtype=array.dtype.newbyteorder(">" if bigendian else "<"))
    height, width = arr.shape[:2]
    row = arr.reshape(height, -1).view(np.uint8)
    rows = np.full((height, row.shape[1] + pad), 0xAB, dtype=np.uint8)
    rows[:, : row.shape[1]] = row
    msg = Image(height=height, width=width, encoding=encoding, is_bigendian=int(bigendian), step=rows.shape[1], data=rows.tobytes())
    return msg


class ConversionRoundTrip(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("conversion_roundtrip_check")
        cls.lock = threading.Lock()
        cls.images = {}
        cls.clouds = []
        cls.image_sub = rospy.Subscriber("image_out", Image, cls._on_image, queue_size=10)
        cls.cloud_sub = rospy.Subscriber("cloud_out", PointCloud2, cls._on_cloud, queue_size=10)
        cls.image_pub = rospy.Publisher("image_in", Image, queue_size=10)
        cls.cloud_pub = rospy.Publisher("cloud_in", PointCloud2, queue_size=10)

    @classmethod
    def _on_image(cls, msg):
        with cls.lock:
            cls.images[msg.header.frame_id] = msg

    @classmethod
    def _on_cloud(cls, msg):
        with cls.lock:
            cls.clouds.append(msg)

    def _wait_connected(self, pub):
        deadline = rospy.get_time() + TIMEOUT_S
        while pub.get_num_connections() == 0 and rospy.get_time() < deadline and not rospy.is_shutdown():
            rospy.sleep(0.05)
        self.assertGreater(pub.get_num_connections(), 0, f"nobody subscribes {pub.resolved_name}")

    def _echo_image(self, msg, frame_id):
        msg.header.frame_id = frame_id
        msg.header.stamp = rospy.Time(12, 345)
        self._wait_connected(self.image_pub)
        deadline = rospy.get_time() + TIMEOUT_S
        while rospy.get_time() < deadline and not rospy.is_shutdown():
            self.image_pub.publish(msg)  # resent until echoed: the first may go out before the echo connects
            rospy.sleep(0.2)
            with self.lock:
                if frame_id in self.images:
                    return self.images[frame_id]
        self.fail(f"no echo of image {frame_id} on image_out within {TIMEOUT_S} s")

    def test_padded_bgr8(self):
        rng = np.random.default_rng(1)
        bgr = rng.integers(0, 256, size=(37, 53, 3), dtype=np.uint8)
        sent = _padded_image(bgr, "bgr8", pad=7)
        echo = self._echo_image(sent, "bgr")
        self.assertEqual(echo.encoding, "bgr8")
        self.assertEqual((echo.height, echo.width, echo.step), (37, 53, 53 * 3))
        self.assertEqual(echo.header.stamp, rospy.Time(12, 345))
        np.testing.assert_array_equal(image_to_numpy(echo), bgr)

    def test_bigendian_16uc1_depth(self):
        rng = np.random.default_rng(2)
        depth_mm = rng.integers(0, 10000, size=(24, 31), dtype=np.uint16)
        echo = self._echo_image(_padded_image(depth_mm, "16UC1", bigendian=True, pad=3), "depth16")
        self.assertEqual((echo.encoding, echo.is_bigendian), ("16UC1", 0))
        np.testing.assert_array_equal(image_to_numpy(echo), depth_mm)

    def test_32fc1_depth(self):
        rng = np.random.default_rng(3)
        depth_m = rng.uniform(0.2, 8.0, size=(20, 30)).astype(np.float32)
        depth_m[0, :5] = np.nan
        echo = self._echo_image(_padded_image(depth_m, "32FC1", pad=4), "depth32")
        np.testing.assert_array_equal(image_to_numpy(echo), depth_m)  # NaN == NaN for assert_array_equal

    def test_malformed_image_is_dropped_and_node_survives(self):
        bad = _padded_image(np.zeros((4, 6), np.uint16), "16UC1", pad=2)
        bad.data = bad.data[:-3]  # data length != step * height
        bad.header.frame_id = "malformed"
        self._wait_connected(self.image_pub)
        for _ in range(3):
            self.image_pub.publish(bad)
            rospy.sleep(0.1)
        good = np.arange(24, dtype=np.uint8).reshape(4, 6)
        echo = self._echo_image(_padded_image(good, "mono8", pad=1), "after_malformed")
        np.testing.assert_array_equal(image_to_numpy(echo), good)
        with self.lock:
            self.assertNotIn("malformed", self.images)

    def test_cloud(self):
        rng = np.random.default_rng(4)
        n = 1000
        points = rng.normal(size=(n, 3)).astype(np.float32)
        rgb = rng.integers(0, 256, size=(n, 3), dtype=np.uint8)
        label = rng.integers(0, 4, size=n, dtype=np.uint8)
        trav = rng.uniform(size=n).astype(np.float32)
        sent = points_to_cloud(points, frame_id="cloud", stamp=rospy.Time(7), rgb=rgb, label=label, traversability=trav)
        self._wait_connected(self.cloud_pub)
        deadline = rospy.get_time() + TIMEOUT_S
        echo = None
        while echo is None and rospy.get_time() < deadline and not rospy.is_shutdown():
            self.cloud_pub.publish(sent)
            rospy.sleep(0.2)
            with self.lock:
                echo = self.clouds[-1] if self.clouds else None
        self.assertIsNotNone(echo, "no echo on cloud_out")
        self.assertEqual((echo.header.frame_id, echo.header.stamp), ("cloud", rospy.Time(7)))
        got_points, extras = cloud_to_points(echo)
        np.testing.assert_array_equal(got_points, points)
        np.testing.assert_array_equal(extras["rgb"], rgb)
        np.testing.assert_array_equal(extras["label"], label)
        np.testing.assert_array_equal(extras["traversability"], trav)


if __name__ == "__main__":
    rostest.rosrun("trav_nav", "conversion_roundtrip", ConversionRoundTrip, sys.argv)
