"""ROS node ``subgoal_trial``: one trial of the paper's subgoal navigation experiment.

Runs in a graph of ``greenhouse_sim`` + ``perception_node`` + ``move_base``
(``launch/subgoal_trial.launch``). Sends subgoals on ``move_base_simple/goal`` one after the
other, as a person does with rviz's 2D Nav Goal tool (geometry_msgs/PoseStamped in ``odom``),
and watches the robot with the simulator's ground truth. The logic (outcomes, progress,
interventions) is :class:`trav_nav.experiments.subgoal_trials.SubgoalMonitor`, ROS-free; this node
only feeds it and writes its result.

Per subgoal: reached when ground truth is within ``goal_tolerance``; when the distance to it has
not shrunk by ``progress_distance`` for ``stuck_time`` (sim seconds), or move_base aborts the
goal, the operator intervenes once (``/move_base/clear_costmaps``, then the same goal again);
the next time the trial is stuck. ``kill_time`` >= 0: the perception node is killed that many
seconds after the first goal, once the robot moves, and the trial measures how soon move_base
stops the base (``Sensor data is out of date``).

Subscribes ``ground_truth/odom``, ``collisions`` (the simulator's JSON events), ``cmd_vel``,
``obstacle_cloud`` (receive times only), ``move_base/status``, ``move_base/NavfnROS/plan``,
``move_base/global_costmap/costmap``, ``/rosout_agg`` (move_base's warnings, counted).
At the first event of each contact with an object it keeps what both costmaps held at the contact
point over the last ``contact_history`` s (:class:`~trav_nav.experiments.subgoal_trials.CostmapHistory`):
was the object in the costmap when the planner drove into it.
Writes ``~result`` (JSON, atomically) and exits; ``required="true"`` in the launch file ends
the graph with it.
"""

import json
import os
import re
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np
import rospy
import tf2_ros
from actionlib_msgs.msg import GoalStatus, GoalStatusArray
from geometry_msgs.msg import PoseStamped, Twist
from map_msgs.msg import OccupancyGridUpdate
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rosgraph_msgs.msg import Log
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
from std_srvs.srv import Empty

from trav_nav.base.geometry import invert
from trav_nav.base.io_utils import write_json_atomic
from trav_nav.experiments.subgoal_trials import CONTACT_GAP_S, CostmapHistory, SubgoalMonitor
from trav_nav.ros.conversions import apply_grid_update, occupancy_grid_to_array
from trav_nav.ros.tf_utils import lookup_matrix

from .params import load_params

NODE = "subgoal_trial"


@dataclass
class SubgoalTrialParams:
    """``~`` parameters; keys equal field names. Positions in the simulator's world frame [m]."""

    subgoals: List[list] = field(default_factory=list)  # [[x, y], ...] in world
    goal_tolerance: float = 0.3  # [m] ground truth this close = reached
    stuck_time: float = 40.0  # [s] sim time without progress -> intervention, then stuck
    progress_distance: float = 0.2  # [m] the distance to the goal must shrink this much
    max_interventions: int = 1  # calls of /move_base/clear_costmaps (the paper: at most once)
    timeout: float = 400.0  # [s] sim time for the whole trial
    kill_time: float = -1.0  # [s] after the first goal: kill the perception node (< 0: never)
    kill_node: str = "/perception_node"
    kill_observe: float = 6.0  # [s] watch this long after the kill, then end the trial
    startup_timeout: float = 120.0  # [s] wall time for the simulator, tf and move_base to come up
    result: str = ""  # JSON output file (required; absolute: roslaunch starts nodes in ROS_HOME)
    costmap_crop: List[float] = field(default_factory=lambda: [-2.0, 10.0, -3.0, 6.0])  # world x0, x1, y0, y1 kept
    contact_history: float = 3.0  # [s] of costmaps kept to say, at a contact, what they held at its point
    contact_radius: float = 0.1  # [m] around the contact point
    max_contact_records: int = 20  # contacts recorded with their costs (the first of each episode of an object)


class SubgoalTrialNode:
    def __init__(self, params: SubgoalTrialParams) -> None:
        if not params.result or not os.path.isabs(params.result):
            raise ValueError(f"~result must be an absolute path of the JSON output file (nodes run in ROS_HOME), got {params.result!r}")
        if not params.subgoals or any(len(g) != 2 for g in params.subgoals):
            raise ValueError(f"~subgoals must be a non-empty list of [x, y], got {params.subgoals!r}")
        self.p = params
        self.lock = threading.Lock()
        self.monitor = SubgoalMonitor(
            [tuple(map(float, g)) for g in params.subgoals],
            goal_tolerance=params.goal_tolerance,
            stuck_time=params.stuck_time,
            progress_distance=params.progress_distance,
            max_interventions=params.max_interventions,
        )
        self.gt: Optional[tuple] = None
        self.trajectory: List[list] = []
        self.collisions: List[dict] = []
        self.warnings: Counter = Counter()
        self.plan_odom: List[list] = []
        self.costmap: Optional[tuple] = None  # (MapMetaData, (H, W) int8) with the updates applied
        self.local_costmap: Optional[tuple] = None
        self.statuses: List[GoalStatus] = []
        self.local_history = CostmapHistory(params.contact_history)
        self.global_history = CostmapHistory(params.contact_history)
        self.contact_costs: List[dict] = []
        self.last_contact = {}  # geom id -> stamp of its latest event
        self.last_cloud = -1.0
        self.cmd_log: List[list] = []  # [t, v, w] after a kill
        self.last_cmd = (0.0, 0.0)
        self.killed_at = -1.0
        self.cloud_before_kill = -1.0
        self.goal_sent = float("inf")  # ROS time the last goal was sent
        self.tf_buffer = tf2_ros.Buffer()
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.goal_pub = rospy.Publisher("move_base_simple/goal", PoseStamped, queue_size=1, latch=True)
        rospy.Subscriber("ground_truth/odom", Odometry, self._on_gt, queue_size=5)
        rospy.Subscriber("collisions", String, self._on_collision, queue_size=50)
        rospy.Subscriber("cmd_vel", Twist, self._on_cmd, queue_size=10)
        rospy.Subscriber("obstacle_cloud", PointCloud2, self._on_cloud, queue_size=1, buff_size=2**24)
        rospy.Subscriber("move_base/status", GoalStatusArray, self._on_status, queue_size=5)
        rospy.Subscriber("move_base/NavfnROS/plan", Path, self._on_plan, queue_size=1)
        # costmap_2d publishes the whole grid once (and on resize), then only the changed window
        rospy.Subscriber("move_base/global_costmap/costmap", OccupancyGrid, self._on_costmap, queue_size=1)
        rospy.Subscriber("move_base/global_costmap/costmap_updates", OccupancyGridUpdate, self._on_costmap_update, queue_size=10)
        # the rolling local costmap is sent whole whenever its origin moves
        rospy.Subscriber("move_base/local_costmap/costmap", OccupancyGrid, self._on_local_costmap, queue_size=1)
        rospy.Subscriber("/rosout_agg", Log, self._on_log, queue_size=100)

    # --- callbacks (store only) ---
    def _on_gt(self, msg: Odometry) -> None:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        t = msg.header.stamp.to_sec()
        yaw = 2.0 * np.arctan2(q.z, q.w)
        with self.lock:
            self.gt = (p.x, p.y, t, msg.twist.twist.linear.x)
            if not self.trajectory or t - self.trajectory[-1][0] >= 0.25:
                v, w = self.last_cmd
                self.trajectory.append([round(t, 2), round(p.x, 3), round(p.y, 3), round(float(yaw), 3), round(v, 3), round(w, 3)])

    def _on_collision(self, msg: String) -> None:
        try:
            event = json.loads(msg.data)
        except ValueError:
            return
        with self.lock:
            self.collisions.append(event)
            geom, stamp = event.get("geom"), float(event.get("stamp", 0.0))
            new_episode = stamp - self.last_contact.get(geom, -1e9) > CONTACT_GAP_S
            self.last_contact[geom] = stamp
            record = new_episode and len(self.contact_costs) < self.p.max_contact_records and bool(event.get("position"))
        if record:
            self._record_contact_costs(event)

    def _on_cmd(self, msg: Twist) -> None:
        with self.lock:
            self.last_cmd = (msg.linear.x, msg.angular.z)
            if self.killed_at >= 0:
                self.cmd_log.append([rospy.get_time(), msg.linear.x, msg.angular.z])

    def _on_cloud(self, msg: PointCloud2) -> None:
        with self.lock:
            self.last_cloud = rospy.get_time()

    def _on_status(self, msg: GoalStatusArray) -> None:
        with self.lock:
            self.statuses = list(msg.status_list)

    def _on_plan(self, msg: Path) -> None:
        with self.lock:
            self.plan_odom = [[p.pose.position.x, p.pose.position.y] for p in msg.poses]

    def _on_costmap(self, msg: OccupancyGrid) -> None:
        grid = (msg.info, occupancy_grid_to_array(msg))
        with self.lock:
            self.costmap = grid
            self._keep(self.global_history, grid)

    def _on_local_costmap(self, msg: OccupancyGrid) -> None:
        grid = (msg.info, occupancy_grid_to_array(msg))
        with self.lock:
            self.local_costmap = grid
            self._keep(self.local_history, grid)

    def _on_costmap_update(self, msg: OccupancyGridUpdate) -> None:
        with self.lock:
            if self.costmap is not None and apply_grid_update(self.costmap[1], msg):  # False: for a grid not received yet
                self._keep(self.global_history, (self.costmap[0], self.costmap[1].copy()))

    def _on_log(self, msg: Log) -> None:
        if msg.name != "/move_base" or msg.level < Log.WARN:
            return
        text = re.sub(r"-?\d+(\.\d+)?", "#", msg.msg.strip())  # one key per kind of message
        with self.lock:
            self.warnings[text[:160]] += 1

    # --- helpers ---
    @staticmethod
    def _keep(history: CostmapHistory, grid) -> None:
        info, data = grid
        history.add(rospy.get_time(), (info.origin.position.x, info.origin.position.y), info.resolution, data)

    def _record_contact_costs(self, event: dict) -> None:
        """Keep the costs at a contact point in the last ``contact_history`` s of both costmaps
        (which are in odom; the contact is in world)."""
        T = self.T_world_odom()
        if T is None:
            return
        p = invert(T) @ np.array([event["position"][0], event["position"][1], 0.0, 1.0])
        stamp = float(event.get("stamp", 0.0))
        record = {"stamp": stamp, "part": event.get("part", "?"), "position": event["position"], "radius": self.p.contact_radius}
        with self.lock:
            for name, history, radius in (("local_cell", self.local_history, 0.0), ("local", self.local_history, self.p.contact_radius),
                                          ("global", self.global_history, self.p.contact_radius)):
                costs = history.max_cost_near((p[0], p[1]), radius)
                record[name] = [[round(t - stamp, 2), c] for t, c in costs]
            self.contact_costs.append(record)

    def T_world_odom(self) -> Optional[np.ndarray]:
        """(4, 4) world <- odom, the latest; None (throttled warning) while tf has none."""
        return lookup_matrix(self.tf_buffer, "world", "odom", rospy.Time(0), 0.5, NODE)

    def send_goal(self, xy) -> None:
        T = self.T_world_odom()
        goal_odom = invert(T) @ np.array([xy[0], xy[1], 0.0, 1.0])
        yaw = float(np.arctan2(T[1, 0], T[0, 0]))  # heading +x of world, in odom
        msg = PoseStamped()
        msg.header.frame_id = "odom"
        msg.header.stamp = rospy.Time.now()
        msg.pose.position.x, msg.pose.position.y = float(goal_odom[0]), float(goal_odom[1])
        msg.pose.orientation.z, msg.pose.orientation.w = float(np.sin(-yaw / 2)), float(np.cos(-yaw / 2))
        self.goal_sent = rospy.get_time()
        self.goal_pub.publish(msg)
        rospy.loginfo("subgoal_trial: goal (%.2f, %.2f) world", xy[0], xy[1])

    def goal_aborted(self) -> bool:
        """move_base aborted (or rejected) the goal sent last."""
        with self.lock:
            statuses = list(self.statuses)
        sent = self.goal_sent - 0.5
        return any(s.goal_id.stamp.to_sec() >= sent and s.status in (GoalStatus.ABORTED, GoalStatus.REJECTED) for s in statuses)

    def intervene(self) -> None:
        rospy.logwarn("subgoal_trial: no progress: operator intervention, /move_base/clear_costmaps")
        try:
            rospy.wait_for_service("move_base/clear_costmaps", timeout=5.0)
            rospy.ServiceProxy("move_base/clear_costmaps", Empty)()
        except (rospy.ROSException, rospy.ServiceException) as exc:
            rospy.logerr("subgoal_trial: clear_costmaps failed: %s", exc)

    def kill_perception(self) -> None:
        import rosnode

        with self.lock:
            self.cloud_before_kill = self.last_cloud
            self.killed_at = rospy.get_time()
        rospy.logwarn("subgoal_trial: killing %s", self.p.kill_node)
        rosnode.kill_nodes([self.p.kill_node])

    # --- main loop ---
    def wait_up(self) -> None:
        """Until ground truth, a costmap, a cloud and tf world -> odom arrived (wall-clock limit:
        sim time may not run yet)."""
        t_end = time.monotonic() + self.p.startup_timeout
        while not rospy.is_shutdown():
            with self.lock:
                ok = self.gt is not None and self.costmap is not None and self.last_cloud >= 0
            if ok and self.T_world_odom() is not None:
                return
            if time.monotonic() > t_end:
                raise RuntimeError(f"simulator, perception or move_base not up within {self.p.startup_timeout:.0f} s")
            time.sleep(0.2)

    def run(self) -> dict:
        self.wait_up()
        rate = rospy.Rate(10)
        t0 = rospy.get_time()
        mon = self.monitor
        self.send_goal(mon.current_goal)
        kill_done = False
        while not rospy.is_shutdown():
            now = rospy.get_time()
            with self.lock:
                x, y, _, speed = self.gt
            event = mon.update(now - t0, (x, y), aborted=self.goal_aborted())
            if event == "next_goal":
                self.send_goal(mon.current_goal)
            elif event == "intervene":
                self.intervene()
                self.send_goal(mon.current_goal)
            if mon.done:
                break
            if self.p.kill_time >= 0:
                if not kill_done and now - t0 >= self.p.kill_time and abs(speed) > 0.05:
                    self.kill_perception()
                    kill_done = True
                if kill_done and now - self.killed_at >= self.p.kill_observe:
                    mon.finish("killed")
                    break
            if now - t0 > self.p.timeout:
                mon.finish("timeout")
                break
            rate.sleep()
        return self.result(t0)

    def result(self, t0: float) -> dict:
        T = self.T_world_odom()
        with self.lock:
            plan = self.plan_odom
            grid = None if self.costmap is None else (self.costmap[0], self.costmap[1].copy())
            local = self.local_costmap
            out = {
                "monitor": self.monitor.as_dict(),
                "trajectory": [[round(r[0] - t0, 2), *r[1:]] for r in self.trajectory if r[0] >= t0 - 1.0],  # t, x, y, yaw, cmd v, cmd w
                "collisions": list(self.collisions),
                "contact_costs": list(self.contact_costs),  # per contact episode's first event: [t - stamp, cost] per costmap
                "move_base_warnings": dict(self.warnings),
            }
            if self.killed_at >= 0:
                out["kill"] = {
                    "killed_at": self.killed_at - t0,
                    "last_cloud": self.cloud_before_kill - t0 if self.cloud_before_kill >= 0 else None,
                    "cmd_vel": [[t - t0, v, w] for t, v, w in self.cmd_log],
                }
        if T is not None and plan:
            pts = np.column_stack([np.asarray(plan), np.zeros(len(plan)), np.ones(len(plan))]) @ T.T
            out["plan"] = np.round(pts[:, :2], 3).tolist()
        if T is not None and grid is not None:
            out["costmap"] = crop_costmap(grid, T, self.p.costmap_crop)
        if T is not None and local is not None:
            info = local[0]
            o = T @ np.array([info.origin.position.x, info.origin.position.y, 0.0, 1.0])
            size = info.width * info.resolution
            out["local_costmap"] = crop_costmap(local, T, [o[0], o[0] + size, o[1], o[1] + size])
        return out


def crop_costmap(costmap, T_world_odom: np.ndarray, crop) -> dict:
    """The part of an odom-aligned costmap ``(MapMetaData, (H, W) int8 grid)`` inside the world box
    ``crop`` = [x0, x1, y0, y1].

    The simulator's odom differs from world by a planar transform; the crop is resampled on a
    world-aligned grid of the costmap's resolution (nearest cell)."""
    info, data = costmap
    res = info.resolution
    x0, x1, y0, y1 = crop
    xs = np.arange(x0 + res / 2, x1, res)
    ys = np.arange(y0 + res / 2, y1, res)
    X, Y = np.meshgrid(xs, ys)
    world = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size), np.ones(X.size)], axis=1)
    odom = world @ invert(T_world_odom).T
    j = np.floor((odom[:, 0] - info.origin.position.x) / res).astype(int)
    i = np.floor((odom[:, 1] - info.origin.position.y) / res).astype(int)
    inside = (i >= 0) & (i < info.height) & (j >= 0) & (j < info.width)
    values = np.full(X.size, -1, np.int16)
    values[inside] = data[i[inside], j[inside]]
    return {"x0": x0, "y0": y0, "resolution": res, "shape": list(X.shape), "data": values.reshape(X.shape).tolist()}


def main() -> None:
    rospy.init_node(NODE)
    try:
        params = load_params(SubgoalTrialParams, NODE)
        node = SubgoalTrialNode(params)
    except (ValueError, TypeError) as exc:
        rospy.logfatal("subgoal_trial: bad parameters: %s", exc)
        raise SystemExit(2) from None
    try:
        result = node.run()
    except RuntimeError as exc:
        rospy.logfatal("subgoal_trial: %s", exc)
        result = {"error": str(exc)}
    write_json_atomic(params.result, result)
    rospy.loginfo("subgoal_trial: %s -> %s", result.get("monitor", {}).get("outcome", "error"), params.result)
    rospy.signal_shutdown("trial done")
    sys.exit(0)


__all__ = ["SubgoalTrialNode", "SubgoalTrialParams", "crop_costmap", "main"]
