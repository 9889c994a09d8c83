"""ROS node ``scan_filter``: the laser scan without returns on traversable plants.

Thin adapter around :class:`trav_nav.mapping.scan_filter.TraversableScanFilter`.

Subscribes
  ``scan`` (sensor_msgs/LaserScan); ``clearing_cloud`` and ``obstacle_cloud`` (PointCloud2) of
  the perception node, in any frame tf can transform into ``~fixed_frame``.
Publishes
  ``scan_filtered`` (sensor_msgs/LaserScan): the scan with every return that falls on a cell last
  seen as traversable plant set to NaN (no measurement; costmap_2d neither marks nor clears
  along it). Every scan is republished, also when nothing is dropped or tf is missing (then
  unfiltered, with a throttled warning), so the costmap's expected_update_rate keeps holding.
Parameters (``~``; :class:`ScanFilterParams`, YAML ``config/scan_filter.yaml``): ``fixed_frame``,
``tf_timeout``, and under ``filter/`` the :class:`~trav_nav.mapping.scan_filter.ScanFilterConfig`
fields ``cell_size``, ``band_min``, ``band_max``, ``memory`` (e.g. ``~filter/memory``).
"""

import threading
from dataclasses import dataclass

import numpy as np
import rospy
import tf2_ros
from sensor_msgs.msg import LaserScan, PointCloud2

from trav_nav.base.geometry import transform_points
from trav_nav.mapping.scan_filter import ScanFilterConfig, TraversableScanFilter
from trav_nav.ros.conversions import ConversionError, cloud_to_points
from trav_nav.ros.params import embedded, load_params
from trav_nav.ros.tf_utils import lookup_matrix

NODE = "scan_filter"


@dataclass
class ScanFilterParams:
    """``~`` parameters; keys equal field names, ``filter`` a nested mapping."""

    fixed_frame: str = "odom"  # frame of the grid memory (REP-105 odom)
    tf_timeout: float = 0.1  # wait for transforms at most [s]
    filter: ScanFilterConfig = embedded(ScanFilterConfig)  # grid cell, height band, memory

    @classmethod
    def from_ros(cls) -> "ScanFilterParams":
        return load_params(cls, NODE)


class ScanFilterNode:
    def __init__(self):
        self.params = ScanFilterParams.from_ros()
        self.filter = TraversableScanFilter(self.params.filter)
        self._lock = threading.Lock()
        self._obstacle = None  # latest obstacle cloud message
        self.tf_buffer = tf2_ros.Buffer()
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.pub = rospy.Publisher("scan_filtered", LaserScan, queue_size=2)
        rospy.Subscriber("obstacle_cloud", PointCloud2, self._on_obstacle, queue_size=1, buff_size=2**24)
        rospy.Subscriber("clearing_cloud", PointCloud2, self._on_clearing, queue_size=1, buff_size=2**24)
        rospy.Subscriber("scan", LaserScan, self._on_scan, queue_size=1, buff_size=2**22)

    def _T_fixed(self, frame: str, stamp, consequence: str):
        """(4, 4) fixed_frame <- frame at stamp, or None (throttled warning that ends with ``consequence``)."""
        return lookup_matrix(self.tf_buffer, self.params.fixed_frame, frame, stamp, self.params.tf_timeout, NODE,
                             consequence=consequence)

    def _points_fixed(self, msg: PointCloud2):
        try:
            points, _ = cloud_to_points(msg, skip_nans=True)
        except ConversionError as exc:
            rospy.logwarn_throttle(5.0, "%s: unreadable cloud: %s", NODE, exc)
            return None
        T = self._T_fixed(msg.header.frame_id, msg.header.stamp, "cloud not used")
        return None if T is None else transform_points(T, points)

    def _on_obstacle(self, msg: PointCloud2) -> None:
        with self._lock:
            self._obstacle = msg

    def _on_clearing(self, msg: PointCloud2) -> None:
        # The perception node publishes both clouds of a frame together; pair with the obstacle
        # cloud of the same stamp when it is there.
        with self._lock:
            obstacle = self._obstacle
        free = self._points_fixed(msg)
        if free is None:
            return
        obst = np.zeros((0, 3), np.float32)
        if obstacle is not None and obstacle.header.stamp == msg.header.stamp:
            obst = self._points_fixed(obstacle)
            obst = np.zeros((0, 3), np.float32) if obst is None else obst
        with self._lock:
            self.filter.update(msg.header.stamp.to_sec(), free, obst)

    def _on_scan(self, msg: LaserScan) -> None:
        out = msg
        T = self._T_fixed(msg.header.frame_id, msg.header.stamp, "scan passed unfiltered")
        if T is not None:
            try:
                ranges = np.asarray(msg.ranges, dtype=np.float32)
                angles = msg.angle_min + msg.angle_increment * np.arange(ranges.size)
                local = np.column_stack([ranges * np.cos(angles), ranges * np.sin(angles), np.zeros(ranges.size)])
                finite = np.isfinite(ranges)
                local[~finite] = 0.0
                endpoints = transform_points(T, local)
                with self._lock:
                    filtered = self.filter.filter_ranges(msg.header.stamp.to_sec(), ranges, endpoints)
                out = LaserScan()
                out.header = msg.header
                for name in ("angle_min", "angle_max", "angle_increment", "time_increment", "scan_time", "range_min", "range_max"):
                    setattr(out, name, getattr(msg, name))
                out.ranges = filtered.tolist()
                out.intensities = msg.intensities
            except (ValueError, ConversionError) as exc:
                rospy.logwarn_throttle(5.0, "%s: scan passed unfiltered: %s", NODE, exc)
                out = msg
        self.pub.publish(out)


def main() -> None:
    rospy.init_node(NODE)
    try:
        ScanFilterNode()
    except ValueError as exc:
        rospy.logfatal("%s: bad parameters: %s", NODE, exc)
        raise SystemExit(2) from exc
    rospy.spin()


__all__ = ["ScanFilterNode", "ScanFilterParams", "main"]
