"""ROS node ``greenhouse_sim``: the simulated greenhouse, robot, RGB-D camera and laser with sim time.

Thin adapter around :class:`trav_nav.sim.simulator.Simulator`. The node owns the clock: it
advances sim time in steps of ``1 / ~control_rate`` and publishes ``/clock``, so every other
node must run with ``/use_sim_time`` true (``launch/sim.launch`` sets it). With
``~real_time_factor`` 1 it paces itself to wall time; 0 runs as fast as it can.

Publishes (relative names, as an RGB-D driver and a laser driver would)
  ``/clock`` (rosgraph_msgs/Clock) every control step.
  ``camera/rgb/image_raw`` (rgb8), ``camera/depth_registered/image_raw`` (32FC1 m or 16UC1 mm,
  registered to RGB), ``camera/rgb/camera_info`` at ``~camera_rate``.
  ``scan`` (sensor_msgs/LaserScan, Hokuyo UTM-30LX-like, +inf = no return) at ``~scan_rate``.
  ``odom`` (nav_msgs/Odometry) and tf odom -> base_link every control step; tf_static
  base_link -> camera_link -> camera_rgb_optical_frame, base_link -> laser.
  ``ground_truth/odom`` (nav_msgs/Odometry in ``world``) and tf world -> odom.
  ``collisions`` (std_msgs/String JSON ``{"stamp", "part", "position", "geom"}``) per event.
Subscribes
  ``cmd_vel`` (geometry_msgs/Twist); older than ``~cmd_timeout`` (sim time) counts as zero.
  ``~teleport`` (geometry_msgs/PoseStamped in ``world`` or ``odom``): carries the robot there at
  the next control step, as a person lifting it would; odom keeps its frame (the next odom pose
  jumps there), a pose where the body would touch an obstacle is refused with a warning.
Parameters (``~``; defaults in :class:`GreenhouseSimParams`).
"""

import threading
import time
from dataclasses import dataclass, field
from typing import List, Optional

import rospy
import tf2_ros
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, LaserScan
from std_msgs.msg import String

from trav_nav.base.constants import GREENHOUSE_DATES
from trav_nav.sim.render import SensorRig
from trav_nav.sim.scene import Obstacle
from trav_nav.sim.simulator import Simulator, SimulatorConfig
from trav_nav.sim.unseen import UnseenObject

from .params import load_params
from .sim_msgs import (
    FrameIds,
    collision_msg,
    ground_truth_msg,
    image_msgs,
    odometry_msg,
    planar_pose_in_world,
    ros_time,
    scan_msg,
    static_transforms,
    transform_msg,
    world_to_odom,
)


@dataclass
class GreenhouseSimParams:
    """``~`` parameters of the node; keys equal field names."""

    seed: int = 0  # house layout and sensor-noise seed
    greenhouse: str = "A"  # "A" or "B" (two dates of the same house)
    num_paths: int = 3  # paths in the house
    path_length: float = 7.5  # length of each path [m], 1-50 (the paper's house: 7.5)
    path_coverage: float = -1.0  # 0..1 leaves over the path; < 0: the variant's default
    obstacles: List[dict] = field(default_factory=list)  # e.g. [{kind: post, x: 3.0, y: 0.0, size: 0.05, height: 1.5}]
    unseen_objects: List[dict] = field(default_factory=list)  # objects no training saw (trav_nav.sim.unseen.UnseenObject fields),
    # e.g. [{kind: pole, x: 2.5, y: 0.0, radius: 0.04, height: 1.2, rgba: [0.3, 0.8, 0.2, 1.0], texture: stripes}]
    look_seed: int = -1  # another look of the house (materials, light) drawn from this seed; < 0: the default look
    start_path: int = 0  # path the robot starts on
    start_offset: float = -0.8  # start position along that path [m] (negative: on the headland)
    width: int = 320  # image size [px]
    height: int = 240
    camera_rate: float = 5.0  # RGB-D frame rate [Hz]
    scan_rate: float = 10.0  # laser rate [Hz]
    control_rate: float = 50.0  # sim step, odom and tf rate [Hz]
    real_time_factor: float = 1.0  # sim seconds per wall second; 0 = as fast as possible
    cmd_timeout: float = 0.5  # cmd_vel older than this is treated as zero [s, sim time]
    depth_encoding: str = "32FC1"  # 32FC1 (metres) or 16UC1 (millimetres)
    noise: bool = True  # sensor noise on images, depth and ranges

    @classmethod
    def from_ros(cls) -> "GreenhouseSimParams":
        return load_params(cls, "greenhouse_sim")

    def simulator_config(self) -> SimulatorConfig:
        if self.greenhouse not in GREENHOUSE_DATES:
            raise ValueError(f"~greenhouse must be one of {', '.join(GREENHOUSE_DATES)}, got {self.greenhouse!r}")
        if self.depth_encoding not in ("32FC1", "16UC1"):
            raise ValueError(f"~depth_encoding must be 32FC1 or 16UC1, got {self.depth_encoding!r}")
        for name in ("camera_rate", "scan_rate", "control_rate"):
            if getattr(self, name) <= 0:
                raise ValueError(f"~{name} must be positive")
        obstacles = []
        for o in self.obstacles:
            if not isinstance(o, dict):
                raise ValueError(f"~obstacles entries must be dicts like {{kind: post, x: 3.0, y: 0.0}}, got {o!r}")
            obstacles.append(Obstacle(**o))
        unseen = []
        for o in self.unseen_objects:
            if not isinstance(o, dict):
                raise ValueError(f"~unseen_objects entries must be dicts like {{kind: pole, x: 2.5, y: 0.0}}, got {o!r}")
            try:
                unseen.append(UnseenObject(**o))
            except TypeError as exc:
                raise ValueError(f"~unseen_objects entry {o!r}: {exc}") from exc
        return SimulatorConfig(
            seed=self.seed,
            greenhouse=self.greenhouse,
            num_paths=self.num_paths,
            path_length=self.path_length,
            path_coverage=None if self.path_coverage < 0 else self.path_coverage,
            obstacles=obstacles,
            unseen_objects=unseen,
            look_seed=None if self.look_seed < 0 else self.look_seed,
            start_path=self.start_path,
            start_offset=self.start_offset,
            rig=SensorRig(width=self.width, height=self.height),
            noise=self.noise,
        )


class GreenhouseSimNode:
    def __init__(self, params: Optional[GreenhouseSimParams] = None) -> None:
        self.params = params if params is not None else GreenhouseSimParams.from_ros()
        p = self.params
        self.frames = FrameIds()
        rospy.loginfo("greenhouse_sim: building greenhouse %s (seed %d)", p.greenhouse, p.seed)
        self.sim = Simulator(p.simulator_config())
        self._lock = threading.Lock()
        self._cmd = (0.0, 0.0)
        self._cmd_stamp = -1e9
        self._teleport = None  # (x, y, yaw) world, applied by the sim loop
        self.pub_clock = rospy.Publisher("/clock", Clock, queue_size=10)
        self.pub_rgb = rospy.Publisher("camera/rgb/image_raw", Image, queue_size=2)
        self.pub_depth = rospy.Publisher("camera/depth_registered/image_raw", Image, queue_size=2)
        self.pub_info = rospy.Publisher("camera/rgb/camera_info", CameraInfo, queue_size=2)
        self.pub_scan = rospy.Publisher("scan", LaserScan, queue_size=2)
        self.pub_odom = rospy.Publisher("odom", Odometry, queue_size=10)
        self.pub_gt = rospy.Publisher("ground_truth/odom", Odometry, queue_size=10)
        self.pub_collision = rospy.Publisher("collisions", String, queue_size=10)
        self.tf = tf2_ros.TransformBroadcaster()
        self.tf_static = tf2_ros.StaticTransformBroadcaster()
        self.tf_static.sendTransform(static_transforms(self.sim.rig, self.frames, self.sim.time))
        rospy.Subscriber("cmd_vel", Twist, self._on_cmd, queue_size=1)
        rospy.Subscriber("~teleport", PoseStamped, self._on_teleport, queue_size=1)

    def _on_cmd(self, msg: Twist) -> None:
        with self._lock:
            self._cmd = (float(msg.linear.x), float(msg.angular.z))
            self._cmd_stamp = self.sim.time

    def _on_teleport(self, msg: PoseStamped) -> None:
        p, q = msg.pose.position, msg.pose.orientation
        try:
            target = planar_pose_in_world(msg.header.frame_id, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w), self.frames, self.sim.T_world_odom)
        except ValueError as exc:
            rospy.logwarn("greenhouse_sim: teleport ignored: %s", exc)
            return
        with self._lock:
            self._teleport = target

    def _apply_teleport(self) -> None:
        with self._lock:
            target, self._teleport = self._teleport, None
        if target is None:
            return
        try:
            self.sim.teleport(*target)
        except ValueError as exc:
            rospy.logwarn("greenhouse_sim: teleport refused: %s", exc)
            return
        rospy.loginfo("greenhouse_sim: robot carried to (%.2f, %.2f), yaw %.2f (world)", *target)

    def _command(self):
        with self._lock:
            if self.sim.time - self._cmd_stamp > self.params.cmd_timeout:
                return 0.0, 0.0
            return self._cmd

    def spin(self) -> None:
        p = self.params
        dt = 1.0 / p.control_rate
        cam_every = max(1, int(round(p.control_rate / p.camera_rate)))
        scan_every = max(1, int(round(p.control_rate / p.scan_rate)))
        wall0 = time.monotonic()
        sim0 = self.sim.time
        k = 0
        while not rospy.is_shutdown():
            stamp = self.sim.time
            self.pub_clock.publish(Clock(clock=ros_time(stamp)))
            obs = self.sim.observe(camera=False, laser=False)
            self.pub_odom.publish(odometry_msg(obs, self.frames))
            self.pub_gt.publish(ground_truth_msg(obs, self.frames))
            self.tf.sendTransform(
                [transform_msg(obs.T_odom_base, self.frames.odom, self.frames.base, stamp), world_to_odom(obs, self.frames, stamp)]
            )
            if k % scan_every == 0:
                self.pub_scan.publish(scan_msg(self.sim.scan(), self.sim.laser.config, self.frames.laser, stamp, 1.0 / p.scan_rate))
            if k % cam_every == 0:
                rgb, depth, info = image_msgs(self.sim.observe(camera=True, laser=False), self.frames, p.depth_encoding)
                self.pub_rgb.publish(rgb)
                self.pub_depth.publish(depth)
                self.pub_info.publish(info)
            self._apply_teleport()
            v, w = self._command()
            event = self.sim.step(v, w, dt)
            if event is not None:
                rospy.logwarn_throttle(
                    1.0, f"greenhouse_sim: collision with {event.part} at ({event.position[0]:.2f}, {event.position[1]:.2f})"
                )
                self.pub_collision.publish(collision_msg(event))
            k += 1
            if p.real_time_factor > 0:
                ahead = (self.sim.time - sim0) / p.real_time_factor - (time.monotonic() - wall0)
                if ahead > 0:
                    time.sleep(ahead)
                elif ahead < -1.0:
                    rospy.logwarn_throttle(10.0, "greenhouse_sim: %.1f s behind real time" % -ahead)

    def close(self) -> None:
        self.sim.close()


def main() -> None:
    rospy.init_node("greenhouse_sim")
    try:
        node = GreenhouseSimNode()
    except (ValueError, TypeError) as exc:
        rospy.logfatal("greenhouse_sim: bad parameters: %s", exc)
        raise SystemExit(2) from None
    try:
        node.spin()
    finally:
        node.close()


__all__ = ["GreenhouseSimNode", "GreenhouseSimParams", "main"]
