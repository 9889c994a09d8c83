#!/usr/bin/env python3
"""rostest check of subgoal navigation with move_base (the paper's second navigation experiment).

greenhouse_sim + perception_node + move_base (config/ costmaps: obstacle cloud, clearing cloud,
1.0 m laser). A subgoal is sent on /move_base_simple/goal, as rviz's 2D Nav Goal does, through a
leaf-covered stretch of the path; a post stands further along the path. Checks:
  * the subgoal is reached (ground-truth base_link within ``goal_tolerance``);
  * no lethal cell, in either costmap, at the traversable leaves over the path: voxel columns that
    the map_cloud has shown for SETTLE seconds with traversable plant and no obstacle voxel in the
    costmaps' height windows, compared with every costmap update during the drive (and there must
    be some);
  * lethal cells at the post.
Skips with a clear reason where move_base is not installed (no ros-noetic-navigation, and no navigation
source for make setup to build), and leaves <results xml>.skipped for test/run_rostests.sh to count.

Parameters (``~``, world frame = the simulator's; odom = the start pose):
  goal_x [m] world x of the subgoal on the path centre line (y = ``path_y``);
  post_x, post_radius [m]; path_y [m]; corridor_half_width [m] (checked |y - path_y| band);
  goal_tolerance [m]; timeout [s] sim time; min_leaf_voxels: leaf columns that must have been checked.
"""

import copy
import os
import sys
import threading
import unittest

import numpy as np
import rospkg
import rospy
import rostest
import tf2_ros
from geometry_msgs.msg import PoseStamped
from map_msgs.msg import OccupancyGridUpdate
from nav_msgs.msg import OccupancyGrid, Odometry
from sensor_msgs.msg import PointCloud2

from trav_nav.base.classes import TRAVERSABLE_PLANT_COLOUR
from trav_nav.ros.conversions import apply_grid_update, cloud_to_points, occupancy_grid_to_array
from trav_nav.ros.tf_utils import lookup_matrix

LETHAL = 100  # costmap_2d publishes LETHAL_OBSTACLE (254) as 100 in nav_msgs/OccupancyGrid
BAND = (0.1, 0.6)  # [m] the costmap obstacle cloud's min/max_obstacle_height (config/costmap_common_params.yaml)
LOW_BAND_MIN = 0.07  # [m] low_obstacle_layer marks obstacle voxels from here up
SETTLE = 2.0  # [s] a column counts once the map has called it free this long (the costmaps update at 2-5 Hz)
VOXEL = 0.1  # [m] voxel size of the perception node
SKIP_REASON = "move_base not installed (no ros-noetic-navigation, and no navigation source for make setup to build)"


def report_skip(reason: str) -> None:
    """rosunit records a unittest skip as a pass in its XML: leave ``<results xml>.skipped`` (the
    reason) beside it, which test/run_rostests.sh counts and prints as a skip."""
    for arg in sys.argv:
        if arg.startswith(rostest.XML_OUTPUT_FLAG):
            path = arg[len(rostest.XML_OUTPUT_FLAG):]
            os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
            with open(path + ".skipped", "w") as f:
                f.write(reason + "\n")
    print(f"SKIPPED: {reason}")


def move_base_installed() -> bool:
    try:
        rospkg.RosPack().get_path("move_base")
        return True
    except rospkg.ResourceNotFound:
        return False


class Grid:
    """A costmap as costmap_2d publishes it: the whole grid now and then, updates in between."""

    def __init__(self, msg: OccupancyGrid):
        self.header, self.info = msg.header, msg.info
        self.data = occupancy_grid_to_array(msg)

    def apply(self, msg: OccupancyGridUpdate) -> bool:
        if not apply_grid_update(self.data, msg):
            return False
        self.header = msg.header
        return True


def grid_cells_world(grid: Grid, T_world_grid: np.ndarray):
    """(N, 2) world x, y of every cell centre and the (N,) int8 values (grid frame -> world)."""
    info = grid.info
    w, h, res = info.width, info.height, info.resolution
    j, i = np.meshgrid(np.arange(w), np.arange(h))
    x = info.origin.position.x + (j.ravel() + 0.5) * res
    y = info.origin.position.y + (i.ravel() + 0.5) * res
    pts = np.column_stack([x, y, np.zeros_like(x), np.ones_like(x)]) @ T_world_grid.T
    return pts[:, :2], grid.data.ravel()


class MoveBaseSubgoal(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("move_base_check")
        cls.installed = move_base_installed()
        if not cls.installed:
            return
        g = lambda name, default: float(rospy.get_param("~" + name, default))  # noqa: E731
        cls.p = {
            "goal_x": g("goal_x", 2.5),
            "post_x": g("post_x", 3.6),
            "post_radius": g("post_radius", 0.05),
            "path_y": g("path_y", 0.0),
            "corridor_half_width": g("corridor_half_width", 0.3),
            "goal_tolerance": g("goal_tolerance", 0.3),
            "timeout": g("timeout", 240.0),
            "min_leaf_voxels": int(rospy.get_param("~min_leaf_voxels", 5)),
        }
        cls.lock = threading.Lock()
        cls.gt = None  # (x, y) world
        cls.odom = None  # (x, y) odom
        cls.grids = {}
        cls.free_since = {}  # traversable-leaf column (i, j) -> sim time since which the map calls it free
        cls.checked_columns = 0  # traversable-leaf columns compared with a costmap
        cls.violations = []  # (costmap, x, y) lethal cells at traversable-leaf columns
        cls.tf_buffer = tf2_ros.Buffer()
        cls.tf_listener = tf2_ros.TransformListener(cls.tf_buffer)
        rospy.Subscriber("ground_truth/odom", Odometry, cls._on_gt, queue_size=5)
        rospy.Subscriber("odom", Odometry, cls._on_odom, queue_size=5)
        for name in ("global", "local"):
            rospy.Subscriber(f"move_base/{name}_costmap/costmap", OccupancyGrid, cls._on_grid, callback_args=name, queue_size=1)
            rospy.Subscriber(f"move_base/{name}_costmap/costmap_updates", OccupancyGridUpdate, cls._on_grid_update,
                             callback_args=name, queue_size=10)
        rospy.Subscriber("map_cloud", PointCloud2, cls._on_map_cloud, queue_size=1, buff_size=2**24)
        cls.goal_pub = rospy.Publisher("move_base_simple/goal", PoseStamped, queue_size=1, latch=True)

    @classmethod
    def _on_gt(cls, msg):
        with cls.lock:
            cls.gt = (msg.pose.pose.position.x, msg.pose.pose.position.y)

    @classmethod
    def _on_odom(cls, msg):
        with cls.lock:
            cls.odom = (msg.pose.pose.position.x, msg.pose.pose.position.y)

    @classmethod
    def _on_grid(cls, msg, name):
        with cls.lock:
            cls.grids[name] = Grid(msg)
        cls._check_grid(name)

    @classmethod
    def _on_grid_update(cls, msg, name):
        with cls.lock:
            grid = cls.grids.get(name)
            ok = grid is not None and grid.apply(msg)
        if ok:
            cls._check_grid(name)

    @classmethod
    def _check_grid(cls, name):
        now = rospy.get_time()
        with cls.lock:
            msg = copy.copy(cls.grids[name])
            msg.data = msg.data.copy()  # updates arrive on another thread
            col_set = {c for c, t in cls.free_since.items() if now - t >= SETTLE}
        T = cls.T_world_frame(msg.header.frame_id, rospy.Time(0))
        if T is None or not col_set:
            return
        xy, values = grid_cells_world(msg, T)
        cell_cols = np.floor(xy / VOXEL).astype(np.int64)
        lethal = values == LETHAL
        bad = [i for i in np.flatnonzero(lethal) if tuple(cell_cols[i]) in col_set]
        with cls.lock:
            cls.checked_columns += len(col_set)
            cls.violations.extend((name, round(float(xy[i, 0]), 2), round(float(xy[i, 1]), 2)) for i in bad)

    @classmethod
    def _on_map_cloud(cls, msg):
        """Traversable-leaf columns of the latest map: free plant in BAND and no obstacle voxel
        from LOW_BAND_MIN to the top of BAND, over the path corridor and away from the post."""
        points, extras = cloud_to_points(msg)
        T = cls.T_world_frame(msg.header.frame_id, msg.header.stamp)
        if "rgb" not in extras or T is None or not hasattr(cls, "p"):
            return
        p = cls.p
        world = np.column_stack([points, np.ones(len(points))]) @ T.T
        z = world[:, 2]
        free = np.all(extras["rgb"] == np.array(TRAVERSABLE_PLANT_COLOUR, np.uint8), axis=1)  # the map's colour of free voxels
        cols = {tuple(c) for c in np.floor(world[free & (z >= BAND[0]) & (z <= BAND[1]), :2] / VOXEL).astype(np.int64)}
        cols -= {tuple(c) for c in np.floor(world[~free & (z >= LOW_BAND_MIN) & (z <= BAND[1]), :2] / VOXEL).astype(np.int64)}
        keep = set()
        for c in cols:
            x, y = (c[0] + 0.5) * VOXEL, (c[1] + 0.5) * VOXEL
            if abs(y - p["path_y"]) < p["corridor_half_width"] and np.hypot(x - p["post_x"], y - p["path_y"]) > p["post_radius"] + 0.3:
                keep.add(c)
        now = msg.header.stamp.to_sec()
        with cls.lock:
            cls.free_since = {c: cls.free_since.get(c, now) for c in keep}

    @classmethod
    def T_world_frame(cls, frame, stamp):
        """(4, 4) world <- frame from tf (the simulator publishes world -> odom), or None."""
        return lookup_matrix(cls.tf_buffer, "world", frame, stamp, 0.5, "move_base_check")

    def _wait(self, predicate, timeout, what):
        deadline = rospy.get_time() + timeout
        while not rospy.is_shutdown() and not predicate():
            if rospy.get_time() > deadline:
                self.fail(f"{what} not within {timeout:.0f} s sim time (ground truth {self.gt})")
            rospy.sleep(0.1)

    def test_subgoal_through_leaves(self):
        if not self.installed:
            report_skip(SKIP_REASON)
            self.skipTest(SKIP_REASON)
        p = self.p
        self._wait(lambda: self.gt is not None and self.odom is not None and "global" in self.grids, 60.0, "simulator and move_base up")
        # The subgoal in odom, as rviz's 2D Nav Goal would send it (fixed frame odom).
        self._wait(lambda: self.T_world_frame("odom", rospy.Time(0)) is not None, 20.0, "tf world -> odom")
        T_world_odom = self.T_world_frame("odom", rospy.Time(0))
        goal_odom = np.linalg.inv(T_world_odom) @ np.array([p["goal_x"], p["path_y"], 0.0, 1.0])
        goal = PoseStamped()
        goal.header.frame_id = "odom"
        goal.header.stamp = rospy.Time.now()
        goal.pose.position.x, goal.pose.position.y = float(goal_odom[0]), float(goal_odom[1])
        goal.pose.orientation.w = 1.0
        self.goal_pub.publish(goal)

        def reached():
            with self.lock:
                return np.hypot(self.gt[0] - p["goal_x"], self.gt[1] - p["path_y"]) <= p["goal_tolerance"]

        self._wait(reached, p["timeout"], f"reaching the subgoal x = {p['goal_x']:.2f} m")
        rospy.sleep(2.0)  # one more costmap publication with the post in view

        with self.lock:
            grids = dict(self.grids)
            checked, violations = self.checked_columns, list(self.violations)
        rospy.loginfo("move_base_check: %d traversable-leaf columns checked against the costmaps, %d lethal cells there",
                      checked, len(violations))
        self.assertGreaterEqual(checked, p["min_leaf_voxels"], "no traversable leaves mapped over the path: the check would be vacuous")
        self.assertEqual(violations, [], "lethal costmap cells at traversable leaves (costmap, x, y)")
        for name, grid in grids.items():
            T = self.T_world_frame(grid.header.frame_id, rospy.Time(0))
            self.assertIsNotNone(T, f"no tf world -> {grid.header.frame_id}")
            xy, values = grid_cells_world(grid, T)
            near_post = np.hypot(xy[:, 0] - p["post_x"], xy[:, 1] - p["path_y"]) <= p["post_radius"] + 2 * grid.info.resolution
            self.assertGreater(int(np.count_nonzero(near_post & (values == LETHAL))), 0, f"{name} costmap: no lethal cell at the post")


if __name__ == "__main__":
    rostest.rosrun("trav_nav", "move_base_subgoal", MoveBaseSubgoal, sys.argv)
