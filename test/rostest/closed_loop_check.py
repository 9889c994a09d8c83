#!/usr/bin/env python3
"""rostest check of a closed-loop run: greenhouse_sim + perception_node + safety_controller.

Parameters (``~``):
  scenario: "leaves" (reach ``goal_x`` without a collision), "post" (stop before the post at
      ``post_x`` without touching it and stay stopped) or "kill" (after driving ``kill_after``
      seconds, kill ``kill_node``; cmd_vel must be zero within ``cloud_timeout`` plus a margin and
      the robot must stand still).
  goal_x [m]: world x that base_link must reach (leaves).
  post_x, post_radius [m]: the post (post); robot_half_length [m]: base_link to the body's front.
  kill_node, kill_after [s], cloud_timeout [s], margin [s]: the kill scenario.
  timeout [s]: sim time allowed for the whole run.
Uses /ground_truth/odom (world frame), the simulator's collision events, cmd_vel and the safety
controller's ~state. All times are sim time (/clock).
"""

import json
import sys
import threading
import unittest

import rosnode
import rospy
import rostest
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from std_msgs.msg import String


class ClosedLoopCheck(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("closed_loop_check")
        cls.p = {
            "scenario": rospy.get_param("~scenario", "leaves"),
            "goal_x": float(rospy.get_param("~goal_x", 3.0)),
            "post_x": float(rospy.get_param("~post_x", 2.0)),
            "post_radius": float(rospy.get_param("~post_radius", 0.05)),
            "robot_half_length": float(rospy.get_param("~robot_half_length", 0.3)),
            "kill_node": rospy.get_param("~kill_node", "/perception_node"),
            "kill_after": float(rospy.get_param("~kill_after", 8.0)),
            "cloud_timeout": float(rospy.get_param("~cloud_timeout", 0.5)),
            "margin": float(rospy.get_param("~margin", 0.5)),
            "timeout": float(rospy.get_param("~timeout", 120.0)),
            "settle": float(rospy.get_param("~settle", 5.0)),
        }
        cls.lock = threading.Lock()
        cls.pose = None  # (t, x, y, v)
        cls.collisions = []
        cls.cmds = []  # (t, v)
        cls.states = []
        rospy.Subscriber("ground_truth/odom", Odometry, cls._on_odom, queue_size=20)
        rospy.Subscriber("collisions", String, cls._on_collision, queue_size=20)
        rospy.Subscriber("cmd_vel", Twist, cls._on_cmd, queue_size=50)
        rospy.Subscriber("safety_controller/state", String, cls._on_state, queue_size=50)

    @classmethod
    def _on_odom(cls, msg):
        with cls.lock:
            cls.pose = (msg.header.stamp.to_sec(), msg.pose.pose.position.x, msg.pose.pose.position.y, msg.twist.twist.linear.x)

    @classmethod
    def _on_collision(cls, msg):
        with cls.lock:
            cls.collisions.append(json.loads(msg.data))

    @classmethod
    def _on_cmd(cls, msg):
        with cls.lock:
            cls.cmds.append((rospy.get_time(), msg.linear.x))

    @classmethod
    def _on_state(cls, msg):
        with cls.lock:
            cls.states.append(json.loads(msg.data))

    # -------------------------------------------------------------------------------- helpers
    def _wait(self, predicate, timeout, what):
        """Wait (sim time) until ``predicate()`` is true; fail with ``what`` and the last pose/state."""
        deadline = rospy.get_time() + timeout
        while not rospy.is_shutdown():
            if predicate():
                return
            if rospy.get_time() > deadline:
                break
            rospy.sleep(0.05)
        with self.lock:
            last_state = self.states[-1] if self.states else None
            pose = self.pose
        self.fail(f"{what} not within {timeout:.0f} s sim time; pose {pose}, last state {last_state}, collisions {self.collisions}")

    def _x(self):
        with self.lock:
            return None if self.pose is None else self.pose[1]

    def _speed(self):
        with self.lock:
            return 0.0 if self.pose is None else abs(self.pose[3])

    def _wait_clock(self):
        """Until /clock runs and the first ground-truth pose arrived (rostest's time-limit bounds it)."""
        while not rospy.is_shutdown() and (rospy.get_time() == 0.0 or self._x() is None):
            rospy.sleep(0.05)

    # -------------------------------------------------------------------------------- the test
    def test_closed_loop(self):
        p = self.p
        self._wait_clock()
        t0 = rospy.get_time()
        if p["scenario"] == "leaves":
            self._wait(lambda: self._x() >= p["goal_x"], p["timeout"], f"reaching x = {p['goal_x']:.2f} m")
            self.assertEqual(self.collisions, [], "collided on the way through the leaves")
        elif p["scenario"] == "post":
            front = lambda: self._x() + p["robot_half_length"]  # noqa: E731
            surface = p["post_x"] - p["post_radius"]
            # The robot must come close and then stand still for `settle` seconds.
            self._wait(lambda: front() > surface - 1.5, p["timeout"], "approaching the post")
            still_since = [None]

            def settled():
                now = rospy.get_time()
                if self._speed() > 1e-3:
                    still_since[0] = None
                    return False
                still_since[0] = now if still_since[0] is None else still_since[0]
                return now - still_since[0] >= p["settle"]

            self._wait(settled, p["timeout"] - (rospy.get_time() - t0), "standing still before the post")
            gap = surface - front()
            rospy.loginfo("closed_loop_check: stopped %.3f m before the post", gap)
            self.assertGreater(gap, 0.0, "the body's front passed the post surface")
            self.assertEqual(self.collisions, [], "touched the post")
            with self.lock:
                state = self.states[-1]
            self.assertEqual(state["state"], "obstacle")
            # Held by the post itself: the nearest obstacle point in the box is at the post's surface.
            post_in_base = surface - self._x()
            self.assertIsNotNone(state["nearest_x"])
            self.assertLess(abs(state["nearest_x"] - post_in_base), 0.2, f"held by something else: {state}")
        else:
            # Drive for kill_after seconds, then kill perception while the robot drives (it may be
            # held for a leaf at that moment: wait until it drives again, within the timeout).
            self._wait(lambda: self._speed() > 0.05, p["timeout"], "starting to drive")
            t_start = rospy.get_time()
            self._wait(lambda: rospy.get_time() - t_start >= p["kill_after"] and self._speed() > 0.05, p["timeout"],
                       "driving at the kill time")
            killed, failed = rosnode.kill_nodes([p["kill_node"]])
            self.assertEqual(failed, [], f"could not kill {p['kill_node']}")
            t_kill = rospy.get_time()
            limit = p["cloud_timeout"] + p["margin"]

            def zero_cmd():
                with self.lock:
                    return bool(self.cmds) and self.cmds[-1][0] >= t_kill and self.cmds[-1][1] == 0.0

            self._wait(zero_cmd, limit + 5.0, "a zero cmd_vel after the kill")
            with self.lock:
                t_zero = next(t for t, v in self.cmds if t >= t_kill and v == 0.0)
            rospy.loginfo("closed_loop_check: cmd_vel zero %.3f s after the kill", t_zero - t_kill)
            self.assertLessEqual(t_zero - t_kill, limit, "the watchdog did not stop the robot in time")
            self._wait(lambda: self._speed() < 1e-3, 5.0, "the robot standing still")
            rospy.sleep(1.0)
            with self.lock:
                self.assertTrue(all(v == 0.0 for t, v in self.cmds if t > t_zero), "moved again without perception")
                self.assertEqual(self.states[-1]["state"], "stale_cloud")


if __name__ == "__main__":
    rostest.rosrun("trav_nav", "closed_loop_check", ClosedLoopCheck, sys.argv)
