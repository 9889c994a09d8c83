"""The subgoal experiment's ROS-free side: outcomes, subgoals, tables and figures."""

import argparse
import math
from pathlib import Path

import numpy as np
import pytest

from trav_nav.cli.subgoal_report import add_arguments, plan_from_args
from trav_nav.experiments.subgoal_trials import (
    CostmapHistory,
    SubgoalMonitor,
    SubgoalTrialConfig,
    contact_cost_summary,
    contact_episodes,
    full_plan,
    kill_latency,
    markdown,
    plot_trial,
    summarize,
    table_rows,
)


def drive(monitor, points, dt=1.0, aborted_at=()):
    """Feed (x, y) points one per dt; the events in order."""
    events = []
    for k, xy in enumerate(points):
        e = monitor.update(k * dt, xy, aborted=k in aborted_at)
        if e:
            events.append((k, e))
    return events


def test_monitor_reaches_every_goal_in_order():
    m = SubgoalMonitor([(1.0, 0.0), (2.0, 0.0)], goal_tolerance=0.3, stuck_time=10)
    events = drive(m, [(x, 0.0) for x in np.arange(0.0, 2.01, 0.25)])
    assert [e for _, e in events] == ["next_goal"]
    assert m.outcome == "traversed" and len(m.reached) == 2


def test_monitor_intervenes_once_then_declares_stuck():
    m = SubgoalMonitor([(5.0, 0.0)], stuck_time=10, progress_distance=0.2, max_interventions=1)
    events = drive(m, [(0.0, 0.0)] * 30)
    assert events == [(10, "intervene")]
    assert m.outcome == "stuck" and m.interventions == [10.0] and m.end_time == 20.0


def test_monitor_progress_resets_the_stuck_clock_and_an_intervened_success_counts_apart():
    m = SubgoalMonitor([(3.0, 0.0)], stuck_time=5, progress_distance=0.2)
    # creeping 0.1 m per second: progress of 0.2 m every 2 s, never stuck
    assert drive(m, [(0.1 * k, 0.0) for k in range(40)]) == []
    assert m.outcome == "traversed"
    m = SubgoalMonitor([(1.0, 0.0)], stuck_time=5)
    drive(m, [(0.0, 0.0)] * 6 + [(1.0, 0.0)])
    assert m.outcome == "traversed_intervened"


def test_monitor_treats_an_abort_like_no_progress():
    m = SubgoalMonitor([(5.0, 0.0)], stuck_time=100, max_interventions=1)
    assert drive(m, [(0.0, 0.0)] * 5, aborted_at=(2, 4)) == [(2, "intervene")]
    assert m.outcome == "stuck"


def test_monitor_zero_interventions_and_finish():
    m = SubgoalMonitor([(5.0, 0.0)], stuck_time=3, max_interventions=0)
    assert drive(m, [(0.0, 0.0)] * 5) == []
    assert m.outcome == "stuck"
    m = SubgoalMonitor([(5.0, 0.0)])
    m.finish("killed")
    m.finish("timeout")
    assert m.outcome == "killed" and m.update(1.0, (5.0, 0.0)) is None


def test_monitor_rejects_bad_arguments():
    with pytest.raises(ValueError):
        SubgoalMonitor([])
    with pytest.raises(ValueError):
        SubgoalMonitor([(1, 0)], stuck_time=0)


def test_subgoals_follow_the_path_centre_line_to_its_end():
    cfg = SubgoalTrialConfig(path_index=2, start_offset=-1.5, subgoal_spacing=2.5, end_margin=0.5)
    goals = cfg.subgoals()
    assert goals[0][0] == pytest.approx(1.0) and goals[-1][0] == pytest.approx(7.0)
    assert all(y == pytest.approx(cfg.path_y) for _, y in goals) and cfg.path_y == pytest.approx(3.0)
    assert np.all(np.diff([x for x, _ in goals]) > 0.5)
    post = SubgoalTrialConfig(scenario="post", post_x=3.6)
    assert post.subgoals()[-1][0] == pytest.approx(5.1) and post.obstacles()[0]["x"] == 3.6
    assert SubgoalTrialConfig().obstacles() == []


@pytest.mark.parametrize("kwargs", [dict(scenario="jump"), dict(mode="x"), dict(variant="C"), dict(path_index=3),
                                    dict(subgoal_spacing=0.0)])
def test_trial_config_refuses_bad_values(kwargs):
    with pytest.raises(ValueError):
        SubgoalTrialConfig(**kwargs)


def test_launch_args_carry_the_trial():
    cfg = SubgoalTrialConfig(mode="geometry", variant="B", house_seed=4, path_index=1, scenario="kill")
    args = dict(a.split(":=", 1) for a in cfg.launch_args("/tmp/r.json"))
    assert args["geometry_only"] == "true" and args["greenhouse"] == "B" and args["seed"] == "4"
    assert args["start_path"] == "1" and float(args["kill_time"]) == cfg.kill_time and args["result"] == "/tmp/r.json"
    assert "bundle" not in args
    assert float(dict(a.split(":=", 1) for a in SubgoalTrialConfig().launch_args("r"))["kill_time"]) < 0
    # a bundle named relative to where the report runs reaches the nodes (which run in ROS_HOME) absolute
    relative = dict(a.split(":=", 1) for a in SubgoalTrialConfig(bundle="models/x.bundle").launch_args("r"))["bundle"]
    assert relative == str(Path("models/x.bundle").resolve()) and Path(relative).is_absolute()


def test_contact_episodes_merge_events_close_in_time():
    events = [{"stamp": t, "part": p, "position": [t, 0, 0]} for t, p in [(1.0, "pipe"), (1.5, "pipe"), (1.9, "stem"), (5.0, "post")]]
    eps = contact_episodes(events)
    assert [(e["events"], e["parts"]) for e in eps] == [(3, ["pipe", "stem"]), (1, ["post"])]
    assert contact_episodes([]) == []


def test_costmap_history_tells_the_cost_at_a_point_over_the_last_seconds():
    h = CostmapHistory(window=2.0)
    grid = np.zeros((10, 10), np.int8)
    grid[4, 6] = 100  # the cell x 0.6-0.7, y 0.4-0.5 of a grid at origin (0, 0), 0.1 m cells
    h.add(0.0, (0.0, 0.0), 0.1, grid)
    cleared = grid.copy()
    cleared[4, 6] = 0  # the footprint cleared it
    h.add(1.0, (0.0, 0.0), 0.1, cleared)
    assert h.max_cost_near((0.65, 0.45), radius=0.05) == [(0.0, 100), (1.0, 0)]
    # the neighbourhood: a point 0.1 m off sees the lethal cell within 0.1 m, not within 0.05 m
    assert h.max_cost_near((0.75, 0.45), radius=0.1)[0] == (0.0, 100)
    assert h.max_cost_near((0.75, 0.45), radius=0.05)[0] == (0.0, 0)
    # radius 0: the cell that holds the point, wherever in it the point lies
    assert h.max_cost_near((0.61, 0.49), radius=0.0)[0] == (0.0, 100)
    assert h.max_cost_near((0.71, 0.49), radius=0.0)[0] == (0.0, 0)
    # a grid moved with the robot (a rolling window): its own origin counts
    moved = np.zeros((10, 10), np.int8)
    moved[2, 3] = 99
    h.add(1.5, (0.3, 0.2), 0.1, moved)
    assert h.max_cost_near((0.65, 0.45), radius=0.05)[-1] == (1.5, 99)
    # off the grid, or unknown only: -1
    assert h.max_cost_near((5.0, 5.0))[-1] == (1.5, -1)
    unknown = np.full((10, 10), -1, np.int8)
    h.add(2.5, (0.0, 0.0), 0.1, unknown)
    assert [t for t, _ in h.max_cost_near((0.65, 0.45))] == [1.0, 1.5, 2.5]  # 0.0 is more than 2 s before 2.5
    assert h.max_cost_near((0.65, 0.45))[-1] == (2.5, -1) and len(h) == 3
    with pytest.raises(ValueError):
        CostmapHistory(window=0.0)
    with pytest.raises(ValueError):
        h.add(3.0, (0.0, 0.0), 0.1, np.zeros(4, np.int8))


def test_contact_costs_reach_the_summary_and_the_trial_table():
    entry = {"stamp": 14.0, "part": "pipe", "position": [-0.1, 0.54, 0.12], "radius": 0.1, "local_cell": [[-1.0, 99], [0.0, 0]],
             "local": [[-2.1, 0], [-1.0, 100], [-0.5, 99], [0.0, 0]], "global": []}
    assert contact_cost_summary(entry) == {"part": "pipe", "stamp": 14.0, "radius": 0.1, "local_cell_before": 99, "local_cell_at": 0,
                                           "local_before": 100, "local_at": 0, "global_before": None, "global_at": None}
    cfg = SubgoalTrialConfig(variant="B")
    data = _result(cfg, "stuck", collisions=[{"stamp": 14.0, "part": "pipe", "position": [-0.1, 0.54, 0.12]}])
    data["contact_costs"] = [entry]
    data["summary"] = summarize(cfg, data)
    assert data["summary"]["contact_costs"][0]["local_before"] == 100
    assert "pipe at 14.0 s: its cell 99 before, 0 at it, within 0.1 m 100, 0 (local); None, None (global)" in markdown([data], "T")
    assert "contact_costs" not in _result(cfg, "stuck")["summary"]


def test_kill_latency_is_from_the_last_cloud_to_the_lasting_stop():
    kill = {"last_cloud": 10.0, "cmd_vel": [[10.2, 0.1, 0.0], [10.9, 0.1, 0.0], [11.1, 0.0, 0.0], [11.3, 0.0, 0.0]]}
    assert kill_latency(kill) == pytest.approx(1.1)
    assert kill_latency({"last_cloud": 10.0, "cmd_vel": [[10.5, 0.1, 0.0]]}) is None
    assert kill_latency({"last_cloud": None, "cmd_vel": []}) is None


def _result(cfg, outcome, reached=3, interventions=(), collisions=()):
    data = {
        "monitor": {"outcome": outcome, "goals": [list(g) for g in cfg.subgoals()], "goals_reached": reached,
                    "reached_at": [], "interventions": list(interventions), "end_time": 50.0, "end_xy": [3.0, cfg.path_y]},
        "trajectory": [[0.0, -1.5, cfg.path_y, 0.0, 0.0, 0.0], [10.0, 1.0, cfg.path_y, 0.0, 0.2, 0.0]],
        "plan": [[1.0, cfg.path_y], [3.0, cfg.path_y]],
        "collisions": list(collisions),
        "move_base_warnings": {"DWA planner failed to produce path.": 2},
        "costmap": {"x0": -2.0, "y0": -3.0, "resolution": 0.5, "shape": [2, 3], "data": [[0, 100, -1], [50, 0, 0]]},
    }
    from dataclasses import asdict

    data["config"] = asdict(cfg)
    data["summary"] = summarize(cfg, data)
    return data


def test_table_counts_outcomes_per_method_and_markdown_shows_the_paper():
    ours = SubgoalTrialConfig()
    base = SubgoalTrialConfig(mode="geometry")
    results = [_result(ours, "traversed"), _result(ours, "traversed_intervened", interventions=[20.0]),
               _result(ours, "stuck", collisions=[{"stamp": 3.0, "part": "pipe", "position": [0, 0.5, 0]}]),
               _result(base, "stuck"), {"config": __import__("dataclasses").asdict(base), "summary": summarize(base, {"error": "boom"})}]
    rows = {r["mode"]: r for r in table_rows(results)}
    assert rows["traversability"] == {"mode": "traversability", "trials": 3, "traversed": 2, "intervened": 1, "stuck": 1,
                                      "errors": 0, "contacts": 1, "interventions": 1}
    assert rows["geometry"]["stuck"] == 2 and rows["geometry"]["errors"] == 1
    md = markdown(results, "T")
    assert "| Paper (move_base) | 12 | 8 (5) | 4 |" in md and "2 (1)" in md and "DWA planner failed" in md


def test_post_and_kill_summaries():
    post = SubgoalTrialConfig(scenario="post", post_x=3.6)
    s = _result(post, "stuck", collisions=[{"stamp": 1.0, "part": "post", "position": [3.5, 0, 0]}])["summary"]
    assert s["post_contact"] is True and s["gap_to_post_m"] == pytest.approx(0.3)
    kill = SubgoalTrialConfig(scenario="kill")
    data = _result(kill, "killed")
    data["kill"] = {"killed_at": 15.0, "last_cloud": 14.9, "cmd_vel": [[15.1, 0.2, 0.0], [16.0, 0.0, 0.0]]}
    assert summarize(kill, data)["stop_latency_s"] == pytest.approx(1.1)


def test_plot_writes_a_png(tmp_path):
    cfg = SubgoalTrialConfig(scenario="post")
    path = tmp_path / "t.png"
    plot_trial(_result(cfg, "stuck"), path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_full_plan_has_twenty_leaf_trials_on_unseen_houses_and_the_baseline_on_the_same_goals():
    plan = full_plan()
    ours = [c for c in plan if c.scenario == "leaves" and c.mode == "traversability"]
    base = [c for c in plan if c.mode == "geometry"]
    assert len(ours) == 20 and {c.variant for c in ours} == {"A", "B"}
    assert not {0, 1} & {c.house_seed for c in plan}  # 0: training house, 1: tuning house
    assert [(c.house_seed, c.variant, c.path_index) for c in base] == [(c.house_seed, c.variant, c.path_index) for c in ours]
    assert {c.scenario for c in plan} == {"leaves", "post", "kill"}


def test_plan_from_args_parses_cells_and_refuses_bad_ones():
    p = argparse.ArgumentParser()
    add_arguments(p)
    plan = plan_from_args(p.parse_args(["--houses", "2", "--variants", "B", "--paths", "1", "--extra", "7A2",
                                        "--baseline-trials", "-1", "--no-safety"]))
    assert [(c.house_seed, c.variant, c.path_index) for c in plan] == [(2, "B", 1), (7, "A", 2)]
    with pytest.raises(ValueError):
        plan_from_args(p.parse_args(["--extra", "5C0"]))
    assert math.isfinite(plan[0].real_time_factor)
