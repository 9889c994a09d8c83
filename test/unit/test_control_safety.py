"""Forward safety controller: box test, watchdog, hold-off."""

import numpy as np
import pytest

from trav_nav.control import safety
from trav_nav.control.safety import SafetyConfig, SafetyController, points_in_box

CFG = SafetyConfig(
    speed=0.1, x_min=0.0, x_max=1.0, y_min=-0.3, y_max=0.3, z_min=0.1, z_max=1.0, min_points=3, cloud_timeout=0.5, holdoff=1.0
)


def _cluster(x, y=0.0, z=0.5, n=5):
    return np.tile(np.array([[x, y, z]], dtype=np.float32), (n, 1))


def _drive_until_clear(ctrl, t0=0.0, dt=0.1):
    """Feed empty fresh clouds until the controller drives; returns the time it started."""
    t = t0
    while True:
        cmd = ctrl.update(t, np.zeros((0, 3), np.float32), t, True)
        if cmd.state == safety.DRIVING:
            return t
        t = round(t + dt, 6)
        assert t < t0 + 10


def test_box_mask_edges_and_invalid_points():
    pts = np.array(
        [
            [0.5, 0.0, 0.5],  # inside
            [1.0, 0.3, 1.0],  # on the upper corner: inside
            [1.01, 0.0, 0.5],  # too far
            [-0.1, 0.0, 0.5],  # behind
            [0.5, 0.31, 0.5],  # left of the box
            [0.5, -0.31, 0.5],  # right of the box
            [0.5, 0.0, 0.05],  # ground, below z_min
            [0.5, 0.0, 1.2],  # above
            [np.nan, 0.0, 0.5],
            [0.5, np.inf, 0.5],
        ]
    )
    assert points_in_box(pts, CFG).tolist() == [True, True] + [False] * 8
    assert points_in_box(np.zeros((0, 3)), CFG).shape == (0,)
    with pytest.raises(ValueError, match="shape"):
        points_in_box(np.zeros((4, 2)), CFG)


def test_ground_points_never_block():
    ctrl = SafetyController(CFG)
    t = _drive_until_clear(ctrl)
    ground = np.column_stack([np.linspace(0, 1, 200), np.zeros(200), np.full(200, 0.02)])
    cmd = ctrl.update(t + 0.1, ground, t + 0.1, True)
    assert cmd.state == safety.DRIVING and cmd.v == pytest.approx(0.1) and cmd.w == 0.0


def test_starts_held_until_clear_for_holdoff():
    ctrl = SafetyController(CFG)
    first = ctrl.update(0.0, None, None, True)
    assert first.state == safety.NO_CLOUD and first.v == 0.0
    cmd = ctrl.update(0.0, np.zeros((0, 3)), 0.0, True)
    assert cmd.state == safety.HOLDOFF and cmd.v == 0.0
    assert ctrl.update(0.5, np.zeros((0, 3)), 0.5, True).state == safety.HOLDOFF
    cmd = ctrl.update(1.0, np.zeros((0, 3)), 1.0, True)
    assert cmd.state == safety.DRIVING and cmd.v == pytest.approx(CFG.speed)


def test_obstacle_blocks_with_count_and_nearest_in_reason():
    ctrl = SafetyController(CFG)
    t = _drive_until_clear(ctrl)
    pts = np.vstack([_cluster(0.42, n=20), _cluster(0.8, n=3)])
    cmd = ctrl.update(t + 0.1, pts, t + 0.1, True)
    assert cmd.state == safety.OBSTACLE and cmd.v == 0.0 and cmd.w == 0.0
    assert cmd.points_in_box == 23 and cmd.nearest_x == pytest.approx(0.42, abs=1e-6)
    assert cmd.reason == "obstacle: 23 points in box, nearest 0.42 m"


def test_fewer_than_min_points_do_not_block():
    ctrl = SafetyController(CFG)
    t = _drive_until_clear(ctrl)
    cmd = ctrl.update(t + 0.1, _cluster(0.5, n=CFG.min_points - 1), t + 0.1, True)
    assert cmd.state == safety.DRIVING and cmd.points_in_box == CFG.min_points - 1
    cmd = ctrl.update(t + 0.2, _cluster(0.5, n=CFG.min_points), t + 0.2, True)
    assert cmd.state == safety.OBSTACLE


def test_holdoff_needs_an_unbroken_clear_interval():
    ctrl = SafetyController(CFG)
    t = _drive_until_clear(ctrl)
    empty = np.zeros((0, 3))
    t += 0.1
    assert ctrl.update(t, _cluster(0.5), t, True).state == safety.OBSTACLE
    # Clear for 0.6 s, then the obstacle flickers back: the hold-off restarts.
    for k in range(1, 7):
        assert ctrl.update(t + 0.1 * k, empty, t + 0.1 * k, True).state == safety.HOLDOFF
    t += 0.7
    assert ctrl.update(t, _cluster(0.5), t, True).state == safety.OBSTACLE
    states = [ctrl.update(t + 0.1 * k, empty, t + 0.1 * k, True) for k in range(1, 12)]
    # Clear from t+0.1 on: held until t+1.1 (holdoff 1.0 s), driving from then on.
    assert [c.state for c in states[:10]] == [safety.HOLDOFF] * 10
    assert all(c.v == 0.0 for c in states[:10])
    assert states[10].state == safety.DRIVING and states[10].v == pytest.approx(0.1)


def test_watchdog_stale_cloud_stops_then_fresh_clouds_resume_after_holdoff():
    ctrl = SafetyController(CFG)
    t = _drive_until_clear(ctrl)
    empty = np.zeros((0, 3))
    stamp = t
    # Perception dies: the same (last) cloud is offered at every later tick.
    assert ctrl.update(stamp + 0.5, empty, stamp, True).state == safety.DRIVING  # exactly at the timeout
    cmd = ctrl.update(stamp + 0.8, empty, stamp, True)
    assert cmd.state == safety.STALE_CLOUD and cmd.v == 0.0
    assert cmd.reason.startswith("stale cloud: 0.80 s old")
    # Fresh clouds again: the hold-off applies before the robot moves.
    t = stamp + 1.0
    assert ctrl.update(t, empty, t, True).state == safety.HOLDOFF
    assert ctrl.update(t + 0.99, empty, t + 0.99, True).state == safety.HOLDOFF
    assert ctrl.update(t + 1.0, empty, t + 1.0, True).state == safety.DRIVING


def test_no_tf_and_future_stamp_and_no_points_are_fail_safe():
    ctrl = SafetyController(CFG)
    t = _drive_until_clear(ctrl)
    cmd = ctrl.update(t + 0.1, None, t + 0.1, False)
    assert cmd.state == safety.NO_TF and cmd.v == 0.0 and cmd.reason.startswith("no tf")
    t = _drive_until_clear(ctrl, t + 0.2)
    cmd = ctrl.update(t + 0.1, np.zeros((0, 3)), t + 5.0, True)
    assert cmd.state == safety.STALE_CLOUD and "future" in cmd.reason


def test_clock_jump_backwards_resets_to_held():
    ctrl = SafetyController(CFG)
    t = _drive_until_clear(ctrl, t0=100.0)
    assert t >= 100.0
    cmd = ctrl.update(0.0, np.zeros((0, 3)), 0.0, True)
    assert cmd.state == safety.HOLDOFF


def test_zero_holdoff_resumes_at_once():
    ctrl = SafetyController(SafetyConfig(holdoff=0.0))
    assert ctrl.update(0.0, np.zeros((0, 3)), 0.0, True).state == safety.DRIVING


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"x_min": 1.0, "x_max": 0.5}, "x_min < x_max"),
        ({"min_points": 0}, "min_points"),
        ({"cloud_timeout": 0.0}, "cloud_timeout"),
        ({"holdoff": -1}, "holdoff"),
    ],
)
def test_invalid_config_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SafetyController(SafetyConfig(**kwargs))


def test_command_dict_is_json_friendly():
    import json

    cmd = SafetyController(CFG).update(0.0, None, None, True)
    d = json.loads(json.dumps(cmd.to_dict()))
    assert d["state"] == safety.NO_CLOUD and d["nearest_x"] is None and d["v"] == 0.0
