#!/usr/bin/env python3
"""rostest check of the perception node's plumbing with synthetic RGB-D (no simulator).

The check writes a freshly initialised model bundle (plumbing only: its predictions are
meaningless, so every voxel is an obstacle), starts ``perception_node`` on it through roslaunch,
and publishes a static tf odom -> camera, camera_info and RGB-D frames of a wall ahead. Expected:
  * no clouds while camera_info is missing; clouds once it arrives;
  * depth at half the RGB size still gives the wall in the right place (intrinsics scaled);
  * an unreadable encoding and a camera frame without tf are skipped (the diagnostics count
    them), the node survives;
  * both clouds arrive every cycle, in the camera frame, at the image stamps;
  * when the image stamps jump back by 30 s (a rosbag loop), the map is reset: the first cloud
    after the jump holds only the new wall (3 m), none of the old one (2 m), and the diagnostics
    report one map reset.
"""

import sys
import tempfile
import threading
import time
import unittest
from pathlib import Path

import numpy as np
import roslaunch
import roslaunch.core
import roslaunch.scriptapi
import rospy
import rostest
import tf2_ros
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TransformStamped
from sensor_msgs.msg import CameraInfo, Image, PointCloud2

from trav_nav.base.camera import PinholeCamera
from trav_nav.base.geometry import R_BODY_OPTICAL, matrix_to_quaternion
from trav_nav.ros.conversions import cloud_to_points, metres_to_depth, rgb_to_image

NODE = "perception_under_test"
CAMERA_FRAME = "camera_optical"
TIMEOUT_S = 60.0
RATE_HZ = 10.0


class PerceptionPlumbing(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("perception_time_jump_check")
        from trav_nav.model.bundle import init_bundle

        cls.tmp = tempfile.TemporaryDirectory()
        bundle = Path(cls.tmp.name) / "init.bundle"
        init_bundle(bundle, scale=0.5, input_size=(120, 64))
        for key, value in {"bundle": str(bundle), "map_frame": "odom", "threads": 1, "diagnostics_period": 0.5, "tf_timeout": 0.05}.items():
            rospy.set_param(f"/{NODE}/{key}", value)
        cls.lock = threading.Lock()
        cls.clouds = {"obstacle_cloud": [], "clearing_cloud": []}
        cls.diagnostics = []
        cls.subs = [rospy.Subscriber(t, PointCloud2, cls._on_cloud, callback_args=t, queue_size=50) for t in cls.clouds]
        cls.subs.append(rospy.Subscriber("/diagnostics", DiagnosticArray, cls._on_diag, queue_size=50))
        cls.info_pub = rospy.Publisher("rgb/camera_info", CameraInfo, queue_size=1)
        cls.rgb_pub = rospy.Publisher("rgb/image_raw", Image, queue_size=1)
        cls.depth_pub = rospy.Publisher("depth_registered/image_raw", Image, queue_size=1)
        cls.tf_pub = tf2_ros.StaticTransformBroadcaster()
        tf = TransformStamped()
        tf.header.stamp = rospy.Time.now()
        tf.header.frame_id = "odom"
        tf.child_frame_id = CAMERA_FRAME
        tf.transform.translation.z = 0.5
        q = matrix_to_quaternion(R_BODY_OPTICAL)
        tf.transform.rotation.x, tf.transform.rotation.y, tf.transform.rotation.z, tf.transform.rotation.w = q
        cls.tf_pub.sendTransform(tf)
        cls.camera = PinholeCamera.from_fov(160, 120, 80.0)
        cls.launch = roslaunch.scriptapi.ROSLaunch()
        cls.launch.start()
        cls.process = cls.launch.launch(roslaunch.core.Node("trav_nav", "perception_node", name=NODE, output="screen"))

    @classmethod
    def tearDownClass(cls):
        cls.process.stop()
        cls.launch.stop()
        cls.tmp.cleanup()

    @classmethod
    def _on_cloud(cls, msg, topic):
        points, _ = cloud_to_points(msg)
        with cls.lock:
            cls.clouds[topic].append((msg.header.stamp.to_sec(), msg.header.frame_id, points))

    @classmethod
    def _on_diag(cls, msg):
        for status in msg.status:
            if status.hardware_id.endswith(NODE):
                with cls.lock:
                    cls.diagnostics.append({kv.key: kv.value for kv in status.values})

    def publish_frames(self, seconds, wall_m, stamp_offset=0.0, frame_id=CAMERA_FRAME, camera_info=True, depth_size=(160, 120),
                       rgb_encoding="rgb8"):
        """Publish RGB-D frames of a wall ``wall_m`` ahead for ``seconds``; stamps = now + offset."""
        rgb = np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8)
        depth = np.full(depth_size[::-1], wall_m, np.float32)
        cam = self.camera
        rate = rospy.Rate(RATE_HZ)
        end = time.monotonic() + seconds
        while time.monotonic() < end and not rospy.is_shutdown():
            stamp = rospy.Time.from_sec(rospy.Time.now().to_sec() + stamp_offset)
            if camera_info:
                info = CameraInfo(width=cam.width, height=cam.height, K=cam.K.ravel().tolist(), distortion_model="plumb_bob", D=[0.0] * 5)
                info.header.stamp, info.header.frame_id = stamp, frame_id
                self.info_pub.publish(info)
            rgb_msg = rgb_to_image(rgb, stamp=stamp, frame_id=frame_id)
            rgb_msg.encoding = rgb_encoding  # a wrong label on rgb8 bytes, e.g. yuv422
            self.rgb_pub.publish(rgb_msg)
            self.depth_pub.publish(metres_to_depth(depth, "16UC1", stamp=stamp, frame_id=frame_id))
            rate.sleep()

    def wait_for(self, predicate, what, timeout=TIMEOUT_S):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not rospy.is_shutdown():
            with self.lock:
                if predicate():
                    return
            rospy.sleep(0.05)
        self.fail(f"timed out waiting for {what}")

    def test_plumbing(self):
        self.wait_for(lambda: self.rgb_pub.get_num_connections() > 0 and self.depth_pub.get_num_connections() > 0, "the node to subscribe")
        # 1. No camera_info yet: frames wait, nothing is published.
        self.publish_frames(1.5, 2.0, camera_info=False)
        with self.lock:
            self.assertEqual(self.clouds["obstacle_cloud"], [], "clouds published without camera_info")
        # 2. camera_info arrives: clouds in the camera frame at the image stamps, every cycle.
        t_a = rospy.Time.now().to_sec()
        self.publish_frames(3.0, 2.0)
        self.wait_for(lambda: len(self.clouds["obstacle_cloud"]) >= 5 and len(self.clouds["clearing_cloud"]) >= 5, "clouds")
        with self.lock:
            obstacle = list(self.clouds["obstacle_cloud"])
            clearing_stamps = {c[0] for c in self.clouds["clearing_cloud"]}
        self.assertTrue(all(frame == CAMERA_FRAME for _, frame, _ in obstacle))
        self.assertTrue(all(stamp >= t_a - 0.01 for stamp, _, _ in obstacle))
        self.assertTrue({c[0] for c in obstacle} & clearing_stamps, "both clouds come from the same cycles")
        last_points = obstacle[-1][2]
        self.assertGreater(last_points.shape[0], 50)
        np.testing.assert_allclose(np.median(last_points[:, 2]), 2.0, atol=0.1)  # the wall, 2 m along the optical axis
        # 2b. Depth at half the RGB / camera_info size: intrinsics scaled, the wall stays at 2 m.
        with self.lock:
            n_before = len(self.clouds["obstacle_cloud"])
        self.publish_frames(1.5, 2.0, depth_size=(80, 60))
        self.wait_for(lambda: len(self.clouds["obstacle_cloud"]) > n_before + 2, "clouds from half-size depth")
        with self.lock:
            half = self.clouds["obstacle_cloud"][-1][2]
        np.testing.assert_allclose(np.median(half[:, 2]), 2.0, atol=0.1)
        np.testing.assert_allclose(np.percentile(half[:, 0], [2, 98]), np.percentile(last_points[:, 0], [2, 98]), atol=0.15)
        # 2c. An encoding the node cannot read: skipped with a reason.
        self.publish_frames(1.0, 2.0, rgb_encoding="yuv422")
        self.wait_for(lambda: any(int(d.get("skipped_bad_image", 0)) > 0 for d in self.diagnostics), "a bad-image skip in the diagnostics")
        # 3. A camera frame without tf: skipped with a reason, the node carries on.
        self.publish_frames(1.5, 2.0, frame_id="frame_without_tf")
        self.wait_for(lambda: any(int(d.get("skipped_tf", 0)) > 0 for d in self.diagnostics), "a tf skip in the diagnostics")
        # 4. Time jumps back by 30 s: the map is reset.
        with self.lock:
            n_before = len(self.clouds["obstacle_cloud"])
        self.publish_frames(2.0, 3.0, stamp_offset=-30.0)
        self.wait_for(lambda: any(c[0] < t_a - 10 for c in self.clouds["obstacle_cloud"][n_before:]), "a cloud after the time jump")
        with self.lock:
            after = [c for c in self.clouds["obstacle_cloud"][n_before:] if c[0] < t_a - 10]
        first = after[0][2]
        self.assertGreater(first.shape[0], 50)
        self.assertLess(np.count_nonzero(first[:, 2] < 2.5), 1, "voxels of the old 2 m wall survived the time jump")
        self.wait_for(lambda: any(int(d.get("map_resets", 0)) >= 1 for d in self.diagnostics), "map_resets >= 1 in the diagnostics")
        # 5. The rate explains itself: pairs received and pairs replaced before processing are counted.
        with self.lock:
            diags = [d for d in self.diagnostics if "received_hz" in d]
        self.assertTrue(diags and all("dropped_replaced" in d for d in diags), "no received / dropped counts in the diagnostics")
        self.assertTrue(any(float(d["received_hz"]) > 0 for d in diags))
        # Processed <= received, but for one pair in flight across a 0.5 s diagnostics period (2 Hz).
        self.assertTrue(all(float(d["received_hz"]) + 2.0 + 1e-9 >= float(d["rate_hz"]) for d in diags))
        self.assertTrue(self.process.is_alive(), "perception_node died")


if __name__ == "__main__":
    rostest.rosrun("trav_nav", "perception_time_jump_check", PerceptionPlumbing, sys.argv)
