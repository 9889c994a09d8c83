"""Write a simulated traversal to a rosbag with the topics of a Kinect-style RGB-D driver.

Topics: /camera/rgb/image_raw (rgb8), /camera/depth_registered/image_raw (32FC1 metres, NaN
invalid, or 16UC1 millimetres), /camera/rgb/camera_info, /scan (sensor_msgs/LaserScan), /odom
(nav_msgs/Odometry), /tf (odom -> base_link), /tf_static (base_link -> camera_link ->
camera_rgb_optical_frame, base_link -> laser), /ground_truth/odom (world frame, evaluation).
"""

import rosbag
from tf2_msgs.msg import TFMessage

from ..sim.simulator import Observation, Simulator
from .sim_msgs import FrameIds, ground_truth_msg, image_msgs, odometry_msg, scan_msg, static_transforms, transform_msg

TOPICS = dict(
    rgb="/camera/rgb/image_raw",
    depth="/camera/depth_registered/image_raw",
    camera_info="/camera/rgb/camera_info",
    scan="/scan",
    odom="/odom",
    tf="/tf",
    tf_static="/tf_static",
    ground_truth="/ground_truth/odom",
)


class SimBagWriter:
    """Bag writer for :func:`trav_nav.datagen.record.record`; ``close()`` finishes the bag."""

    def __init__(self, path: str, sim: Simulator, depth_encoding: str = "32FC1", frames: FrameIds = None) -> None:
        self.sim = sim
        self.frames = frames if frames is not None else FrameIds()
        self.depth_encoding = depth_encoding
        self.bag = rosbag.Bag(str(path), "w")
        self._static_written = False
        self._scan_period = 0.1

    def _write_static(self, stamp: float) -> None:
        if not self._static_written:
            msg = TFMessage(transforms=static_transforms(self.sim.rig, self.frames, stamp))
            self.bag.write(TOPICS["tf_static"], msg, msg.transforms[0].header.stamp)
            self._static_written = True

    def write_camera(self, obs: Observation) -> None:
        self._write_static(obs.stamp)
        rgb, depth, info = image_msgs(obs, self.frames, self.depth_encoding)
        t = rgb.header.stamp
        self.bag.write(TOPICS["rgb"], rgb, t)
        self.bag.write(TOPICS["depth"], depth, t)
        self.bag.write(TOPICS["camera_info"], info, t)

    def write_scan(self, stamp: float, ranges) -> None:
        self._write_static(stamp)
        msg = scan_msg(ranges, self.sim.laser.config, self.frames.laser, stamp, self._scan_period)
        self.bag.write(TOPICS["scan"], msg, msg.header.stamp)

    def write_odometry(self, obs: Observation) -> None:
        self._write_static(obs.stamp)
        odom = odometry_msg(obs, self.frames)
        t = odom.header.stamp
        self.bag.write(TOPICS["odom"], odom, t)
        self.bag.write(
            TOPICS["tf"], TFMessage(transforms=[transform_msg(obs.T_odom_base, self.frames.odom, self.frames.base, obs.stamp)]), t
        )
        self.bag.write(TOPICS["ground_truth"], ground_truth_msg(obs, self.frames), t)

    def close(self) -> None:
        self.bag.close()
