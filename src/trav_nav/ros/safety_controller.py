"""ROS node ``safety_controller``: constant forward motion that stops for obstacle points.

Thin adapter around :class:`trav_nav.control.safety.SafetyController`.

Subscribes
  ``obstacle_cloud`` (sensor_msgs/PointCloud2): the perception node's obstacle cloud, any frame
  that tf can transform into ``~base_frame``.
Publishes
  ``cmd_vel`` (geometry_msgs/Twist) at ``~rate`` from a timer (also when clouds stop arriving,
  so that the watchdog works); a zero Twist while held.
  ``~state`` (std_msgs/String): JSON ``{"stamp", "state", "reason", "v", "w", "points_in_box",
  "nearest_x", "cloud_age"}`` every cycle, for monitoring and the demo's report.
Parameters (``~``; defaults in :class:`SafetyControllerParams`, YAML in
``config/safety_controller.yaml``): ``base_frame``, ``rate``, ``tf_timeout``, and under
``safety/`` the :class:`~trav_nav.control.safety.SafetyConfig` fields ``speed``, ``x_min`` ..
``z_max``, ``min_points``, ``cloud_timeout``, ``holdoff`` (e.g. ``~safety/speed``).
"""

import json
import threading
from dataclasses import dataclass
from typing import Optional

import numpy as np
import rospy
import tf2_ros
from geometry_msgs.msg import Twist
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from trav_nav.base.geometry import transform_points
from trav_nav.control.safety import SafetyConfig, SafetyController
from trav_nav.ros.conversions import cloud_to_points
from trav_nav.ros.params import embedded, load_params
from trav_nav.ros.tf_utils import lookup_matrix

NODE = "safety_controller"


@dataclass
class SafetyControllerParams:
    """``~`` parameters of the node; keys equal field names, ``safety`` a nested mapping."""

    base_frame: str = "base_link"  # frame of the safety box (REP-105 base_link)
    rate: float = 20.0  # cmd_vel publishing rate [Hz]
    tf_timeout: float = 0.05  # wait for the cloud -> base_frame transform at most this long [s]
    safety: SafetyConfig = embedded(SafetyConfig)  # speed, the box in base_frame, watchdog, hold-off

    @classmethod
    def from_ros(cls) -> "SafetyControllerParams":
        """Fill from the private parameter namespace; unknown keys there are reported."""
        return load_params(cls, NODE)


class SafetyControllerNode:
    """Wires the cloud subscriber, tf buffer, the cmd_vel timer and the state publisher."""

    def __init__(self):
        self.params = SafetyControllerParams.from_ros()
        self.controller = SafetyController(self.params.safety)
        self._lock = threading.Lock()
        self._cloud: Optional[PointCloud2] = None
        self._cloud_seq = 0  # increments with every received cloud
        self._done_seq = -1  # cloud sequence whose base_link points are cached
        self._points_base: Optional[np.ndarray] = None
        self._last_state = None
        self.tf_buffer = tf2_ros.Buffer()
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.cmd_pub = rospy.Publisher("cmd_vel", Twist, queue_size=1)
        self.state_pub = rospy.Publisher("~state", String, queue_size=5)
        self.cloud_sub = rospy.Subscriber("obstacle_cloud", PointCloud2, self._on_cloud, queue_size=1, buff_size=2**24)
        rospy.on_shutdown(self._stop)
        self.timer = rospy.Timer(rospy.Duration(1.0 / self.params.rate), self._on_timer, reset=True)
        box = self.params.safety
        rospy.loginfo("%s: box x [%.2f, %.2f] y [%.2f, %.2f] z [%.2f, %.2f] m in %s, speed %.2f m/s", NODE,
                      box.x_min, box.x_max, box.y_min, box.y_max, box.z_min, box.z_max, self.params.base_frame, box.speed)

    def _on_cloud(self, msg: PointCloud2) -> None:
        with self._lock:
            self._cloud = msg
            self._cloud_seq += 1

    def _points_in_base(self, msg: PointCloud2):
        """(N, 3) float32 points of ``msg`` in base_frame, or None when tf fails or the cloud is bad."""
        try:
            points, _ = cloud_to_points(msg)
        except (ValueError, TypeError) as exc:
            rospy.logwarn_throttle(5.0, "%s: unreadable obstacle cloud: %s", NODE, exc)
            return None
        frame = msg.header.frame_id
        if frame == self.params.base_frame:
            return np.asarray(points, dtype=np.float32)
        T = lookup_matrix(self.tf_buffer, self.params.base_frame, frame, msg.header.stamp, self.params.tf_timeout, NODE,
                          consequence="held")
        return None if T is None else transform_points(T, points)

    def _on_timer(self, event) -> None:
        with self._lock:
            msg, seq = self._cloud, self._cloud_seq
        if msg is not None and seq != self._done_seq:
            self._points_base = self._points_in_base(msg)
            if self._points_base is not None:
                self._done_seq = seq  # retry the transform next tick while it fails
        now = rospy.Time.now().to_sec()
        stamp = None if msg is None else msg.header.stamp.to_sec()
        points = self._points_base if (msg is not None and self._done_seq == seq) else None
        cmd = self.controller.update(now, points, stamp, tf_ok=points is not None)
        twist = Twist()
        twist.linear.x = cmd.v
        twist.angular.z = cmd.w
        self.cmd_pub.publish(twist)
        state = cmd.to_dict()
        state["stamp"] = round(now, 4)
        state["cloud_age"] = None if stamp is None else round(now - stamp, 4)
        self.state_pub.publish(String(data=json.dumps(state)))
        if cmd.state != self._last_state:
            rospy.loginfo("%s: %s (%s)", NODE, cmd.state, cmd.reason)
            self._last_state = cmd.state

    def _stop(self) -> None:
        try:
            self.cmd_pub.publish(Twist())
        except rospy.ROSException:
            pass


def main() -> None:
    rospy.init_node(NODE)
    try:
        SafetyControllerNode()
    except ValueError as exc:
        rospy.logfatal("%s: bad parameters: %s", NODE, exc)
        raise SystemExit(2) from exc
    rospy.spin()
