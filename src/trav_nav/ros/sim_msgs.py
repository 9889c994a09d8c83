"""ROS messages of the simulator's sensors and poses, shared by the greenhouse_sim node and the bag writer.

Frames (an RGB-D driver's and REP-105's): odom -> base_link -> camera_link ->
camera_rgb_optical_frame; base_link -> laser.
"""

import json
import math
from dataclasses import dataclass
from typing import List, Tuple

import numpy as np
import rospy
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CameraInfo, LaserScan
from std_msgs.msg import String

from ..base.camera import PinholeCamera
from ..base.geometry import matrix_to_quaternion, quaternion_to_matrix
from ..sim.render import LaserConfig, SensorRig
from ..sim.robot import CollisionEvent
from ..sim.simulator import Observation
from .conversions import metres_to_depth, rgb_to_image


@dataclass
class FrameIds:
    """tf frame names (defaults: those of the Kinect drivers and REP-105)."""

    odom: str = "odom"
    base: str = "base_link"
    camera_link: str = "camera_link"
    camera_optical: str = "camera_rgb_optical_frame"
    laser: str = "laser"
    world: str = "world"


def ros_time(t: float) -> rospy.Time:
    return rospy.Time.from_sec(max(0.0, float(t)))


def transform_msg(T: np.ndarray, parent: str, child: str, stamp: float) -> TransformStamped:
    msg = TransformStamped()
    msg.header.stamp = ros_time(stamp)
    msg.header.frame_id = parent
    msg.child_frame_id = child
    q = matrix_to_quaternion(T[:3, :3])
    msg.transform.translation.x, msg.transform.translation.y, msg.transform.translation.z = (float(v) for v in T[:3, 3])
    msg.transform.rotation.x, msg.transform.rotation.y, msg.transform.rotation.z, msg.transform.rotation.w = (float(v) for v in q)
    return msg


def static_transforms(rig: SensorRig, frames: FrameIds, stamp: float = 0.0) -> List[TransformStamped]:
    """base_link -> camera_link -> camera_rgb_optical_frame and base_link -> laser."""
    return [
        transform_msg(rig.T_base_camera_link, frames.base, frames.camera_link, stamp),
        transform_msg(rig.T_camera_link_optical, frames.camera_link, frames.camera_optical, stamp),
        transform_msg(rig.T_base_laser, frames.base, frames.laser, stamp),
    ]


def camera_info_msg(camera: PinholeCamera, frame_id: str, stamp: float) -> CameraInfo:
    msg = CameraInfo()
    msg.header.stamp = ros_time(stamp)
    msg.header.frame_id = frame_id
    msg.width, msg.height = int(camera.width), int(camera.height)
    msg.distortion_model = "plumb_bob"
    msg.D = [0.0] * 5
    msg.K = [float(v) for v in camera.K.ravel()]
    msg.R = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    P = np.zeros((3, 4))
    P[:, :3] = camera.K
    msg.P = [float(v) for v in P.ravel()]
    return msg


def image_msgs(obs: Observation, frames: FrameIds, depth_encoding: str = "32FC1"):
    """(rgb Image, registered depth Image, CameraInfo) of an observation with a frame."""
    f = obs.frame
    rgb = rgb_to_image(f.rgb, "rgb8", stamp=ros_time(obs.stamp), frame_id=frames.camera_optical)
    depth = metres_to_depth(f.depth, depth_encoding, stamp=ros_time(obs.stamp), frame_id=frames.camera_optical)
    return rgb, depth, camera_info_msg(f.camera, frames.camera_optical, obs.stamp)


def scan_msg(ranges: np.ndarray, cfg: LaserConfig, frame_id: str, stamp: float, scan_time: float) -> LaserScan:
    msg = LaserScan()
    msg.header.stamp = ros_time(stamp)
    msg.header.frame_id = frame_id
    msg.angle_min = float(cfg.angle_min)
    msg.angle_max = float(cfg.angle_min + cfg.angle_increment * (cfg.num_beams - 1))
    msg.angle_increment = float(cfg.angle_increment)
    msg.scan_time = float(scan_time)
    msg.time_increment = float(scan_time / cfg.num_beams * 0.75)  # 270 of 360 degrees per revolution
    msg.range_min = float(cfg.range_min)
    msg.range_max = float(cfg.range_max)
    msg.ranges = np.asarray(ranges, np.float32).tolist()
    return msg


def odometry_msg(obs: Observation, frames: FrameIds) -> Odometry:
    msg = Odometry()
    msg.header.stamp = ros_time(obs.stamp)
    msg.header.frame_id = frames.odom
    msg.child_frame_id = frames.base
    T = obs.T_odom_base
    q = matrix_to_quaternion(T[:3, :3])
    p = msg.pose.pose
    p.position.x, p.position.y, p.position.z = (float(v) for v in T[:3, 3])
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = (float(v) for v in q)
    cov = np.diag([1e-4, 1e-4, 1e6, 1e6, 1e6, 1e-3]).ravel()
    msg.pose.covariance = [float(v) for v in cov]
    msg.twist.twist.linear.x = float(obs.v)
    msg.twist.twist.angular.z = float(obs.w)
    msg.twist.covariance = [float(v) for v in cov]
    return msg


def ground_truth_msg(obs: Observation, frames: FrameIds) -> Odometry:
    """Ground-truth base_link pose in the world frame (nav_msgs/Odometry)."""
    msg = odometry_msg(obs, frames)
    msg.header.frame_id = frames.world
    T = obs.T_world_base
    q = matrix_to_quaternion(T[:3, :3])
    p = msg.pose.pose
    p.position.x, p.position.y, p.position.z = (float(v) for v in T[:3, 3])
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = (float(v) for v in q)
    return msg


def world_to_odom(obs: Observation, frames: FrameIds, stamp: float) -> TransformStamped:
    """world -> odom (the start pose), for visualising ground truth beside odometry."""
    return transform_msg(obs.T_world_odom, frames.world, frames.odom, stamp)


def planar_pose_in_world(frame_id: str, position, quaternion, frames: FrameIds, T_world_odom: np.ndarray) -> Tuple[float, float, float]:
    """World (x, y, yaw) of a pose given in ``frames.world`` (or an empty frame id) or
    ``frames.odom``: position (x, y, z), quaternion (x, y, z, w); z and roll/pitch are dropped.
    Raises ValueError for another frame, a non-finite value or a zero quaternion."""
    values = np.asarray(list(position) + list(quaternion), dtype=np.float64)
    if values.shape != (7,) or not np.all(np.isfinite(values)):
        raise ValueError(f"pose must be finite (x, y, z) + (qx, qy, qz, qw), got {values.tolist()}")
    if np.linalg.norm(values[3:]) < 1e-9:
        raise ValueError("pose orientation is a zero quaternion")
    T = np.eye(4)
    T[:3, :3] = quaternion_to_matrix(values[3:])
    T[:3, 3] = values[:3]
    frame = frame_id.lstrip("/")
    if frame == frames.odom:
        T = T_world_odom @ T
    elif frame not in ("", frames.world):
        raise ValueError(f"pose frame must be {frames.world!r} or {frames.odom!r}, got {frame_id!r}")
    return float(T[0, 3]), float(T[1, 3]), float(math.atan2(T[1, 0], T[0, 0]))


def collision_msg(event: CollisionEvent) -> String:
    """A collision event as std_msgs/String JSON: {"stamp", "part", "position" [x, y, z] world, "geom"}."""
    return String(data=json.dumps(event.as_dict(), sort_keys=True))


__all__ = [
    "FrameIds",
    "camera_info_msg",
    "collision_msg",
    "ground_truth_msg",
    "image_msgs",
    "odometry_msg",
    "planar_pose_in_world",
    "scan_msg",
    "static_transforms",
    "transform_msg",
    "world_to_odom",
]
