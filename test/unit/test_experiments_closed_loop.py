"""Closed-loop trials in the simulator (ground-truth perception: the control and mapping chain
without the network). Short paths keep every trial a few seconds."""

import json

import numpy as np
import pytest

from trav_nav.experiments.closed_loop import (
    FIGURE_COLOURS,
    GroundTruthPerception,
    SceneOutline,
    TrialConfig,
    TrialResult,
    full_plan,
    markdown_table,
    plot_report,
    run_experiments,
    run_trial,
    summarize,
    topdown_figure,
)

SHORT = dict(variant="B", path_length=2.5, start_offset=-0.3, stuck_time=5.0, settle_time=3.0)  # B: 80 % leaf coverage
#: The paper's map: the standing-column safety net off.
PAPER_MAP = dict(voxel_map={"standing_net": False})


@pytest.fixture(scope="module")
def perception():
    return GroundTruthPerception()


@pytest.fixture(scope="module")
def leaves_ours(perception):
    return run_trial(TrialConfig(scenario="leaves", mode="traversability", **SHORT, **PAPER_MAP), perception)


def test_traversability_aware_robot_drives_through_the_leaves(leaves_ours):
    r = leaves_ours
    assert r.traversed and not r.stuck
    assert r.collisions == 0 and r.interventions == 0
    assert r.distance >= 2.5 - 0.3
    assert r.frames > 10 and r.map_points.shape[0] == r.map_labels.shape[0] > 0
    # Leaves over the path were mapped as traversable plant.
    assert np.count_nonzero(r.map_free) > 0


def test_the_safety_net_costs_a_stop_at_a_leaf_lying_on_the_floor(perception):
    # This path holds a leaf that hangs down to the floor: its column stands, the robot is held
    # until the intervention (a map reset), then drives through.
    r = run_trial(TrialConfig(scenario="leaves", mode="traversability", **SHORT), perception)
    assert r.traversed and r.collisions == 0 and r.interventions == 1
    # The trial says what held it: the net's voxels (ground truth calls every plant part what it is), leaves
    (hold,) = r.holds
    assert hold["event"] == "intervention" and 0.0 < hold["distance"] < 2.5
    assert hold["causes"]["net"] >= 3 and hold["causes"]["traversability"] == 0
    assert sum(hold["parts"].values()) == sum(hold["causes"].values())
    assert hold["parts"]["leaf"] + hold["parts"]["stalk"] >= hold["causes"]["net"] - hold["parts"]["other"]
    row = summarize([r])[0]
    assert row["holds"] == 1 and row["held_by"] == hold["causes"] and row["held_parts"] == hold["parts"]
    assert "What held the robot" in markdown_table([row])


@pytest.mark.parametrize("net", [True, False])
def test_an_unseen_post_that_the_network_calls_traversable_plant(net):
    from trav_nav.experiments.unseen_objects import PlantEverywhere

    post = {"kind": "post", "x": 1.5, "y": 0.0, "radius": 0.04, "height": 1.2, "rgba": (0.3, 0.8, 0.2, 1.0)}  # leaf green
    cfg = TrialConfig(scenario="unseen", unseen_objects=[post], voxel_map={"standing_net": net}, **SHORT)
    r = run_trial(cfg, PlantEverywhere())
    if net:  # the net keeps it: stopped before it, never touched
        assert r.stopped_before_post and r.collisions == 0 and 0.0 < r.stopping_distance < 0.6
        assert r.final_state == "obstacle"
    else:  # the paper's map frees it: the robot drives into it
        assert r.collisions >= 1 and not r.stopped_before_post


def test_geometry_only_baseline_stops_at_the_leaves(perception):
    r = run_trial(TrialConfig(scenario="leaves", mode="geometry", **SHORT), perception)
    assert r.holds == []  # every voxel holds by design: no causes recorded
    assert not r.traversed and r.stuck
    assert r.interventions == 1  # one map reset, then stuck again
    assert r.collisions == 0
    assert r.final_state == "obstacle"


def test_post_in_the_path_stops_before_contact(perception):
    r = run_trial(TrialConfig(scenario="post", mode="traversability", post_distance=1.5, **SHORT), perception)
    assert r.collisions == 0 and not r.traversed
    assert r.stopped_before_post
    assert 0.0 < r.stopping_distance < 0.8
    assert r.final_state == "obstacle"


def test_killed_perception_stops_within_the_watchdog_timeout(perception):
    cfg = TrialConfig(scenario="kill", mode="traversability", kill_time=4.0, **SHORT)
    r = run_trial(cfg, perception)
    assert r.driving_at_kill and r.kill_stop_delay is not None
    assert r.kill_stop_delay <= cfg.safety.cloud_timeout + cfg.control_period + 1e-6
    assert 0.0 <= r.kill_travel <= cfg.safety.speed * (cfg.safety.cloud_timeout + 0.2)
    assert r.final_state == "stale_cloud" and r.collisions == 0


def test_same_config_gives_the_same_trial(perception):
    cfg = TrialConfig(scenario="leaves", mode="traversability", max_time=4.0, **SHORT)
    a, b = run_trial(cfg, perception), run_trial(cfg, perception)
    np.testing.assert_array_equal(a.trajectory, b.trajectory)
    np.testing.assert_array_equal(a.map_points, b.map_points)


def test_table_counts_trials_and_reports_safety_checks():
    rs = [
        TrialResult("leaves", "traversability", 0, traversed=True),
        TrialResult("leaves", "traversability", 1, traversed=True, interventions=1),
        TrialResult("leaves", "geometry", 0, stuck=True, interventions=1),
        TrialResult("post", "traversability", 0, stopped_before_post=True, stopping_distance=0.41),
        TrialResult("kill", "traversability", 0, kill_stop_delay=0.45, kill_travel=0.04),
    ]
    rows = summarize(rs)
    assert [(r["scenario"], r["mode"]) for r in rows] == [("leaves", "traversability"), ("leaves", "geometry"), ("post", "traversability"),
                                                            ("kill", "traversability")]
    assert rows[0]["trials"] == 2 and rows[0]["traversed"] == 2 and rows[0]["traversed_intervened"] == 1
    assert rows[1]["stuck"] == 1 and rows[1]["interventions"] == 1
    md = markdown_table(rows, cloud_timeout=0.5)
    assert "| leaf-covered path | Ours (traversability-aware) | 2 | 2 (1) | 0 | 1 | 0 | 0 |" in md
    assert "min 0.41 m" in md and "at most 0.45 s after the kill (watchdog timeout 0.50 s)" in md


def test_run_experiments_writes_report_and_figure(tmp_path, perception):
    plan = [TrialConfig(scenario="leaves", mode="traversability", max_time=3.0, **SHORT)]
    report = run_experiments(plan, perception, tmp_path, "test", progress=False)
    assert report["rows"][0]["trials"] == 1 and report["rows"][0]["traversed"] == 0  # 3 s: not at the end yet
    data = json.loads((tmp_path / "report.json").read_text())
    assert data["trials"][0]["sim_time"] == pytest.approx(3.0) and data["setup"]["perception"] == "ground_truth"
    assert "| leaf-covered path |" in (tmp_path / "report.md").read_text()
    png = (tmp_path / "topdown.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10000


def _synthetic_panels():
    """Two trials of one method and one of the other over a hand-made map with every class."""
    from trav_nav.base.classes import ARTIFICIAL, GROUND, PLANT

    # (class, height, free): ground only on the floor; floor and overhead voxels of other classes too.
    kinds = [(GROUND, 0.02, False), (PLANT, 0.3, False), (ARTIFICIAL, 0.6, False), (PLANT, 0.6, True), (ARTIFICIAL, 0.02, False),
             (PLANT, 1.5, True), (ARTIFICIAL, 1.5, False)] * 10
    rng = np.random.default_rng(0)
    n = len(kinds)
    pts = np.column_stack([rng.uniform(0, 3, n), rng.uniform(-1, 1, n), [k[1] for k in kinds]]).astype(np.float32)
    labels = np.array([k[0] for k in kinds], np.uint8)
    free = np.array([k[2] for k in kinds])
    t = np.linspace(0, 20, 50)
    traj = np.column_stack([t, -0.5 + 0.1 * t, np.zeros_like(t), np.zeros_like(t)])
    stop = [{"t": 5.0, "x": 0.0, "y": 0.0, "state": "obstacle", "reason": "points in box"}]
    ours = [TrialResult("leaves", "traversability", seed, traversed=True, interventions=seed, distance=1.5, stops=stop * (seed + 1),
                        trajectory=traj + [0, 0, 0.02 * seed, 0], map_points=pts, map_labels=labels, map_free=free) for seed in (0, 1)]
    base = [TrialResult("post", "geometry", 0, stuck=True, distance=-0.1, stops=stop, stopping_distance=0.4, trajectory=traj[:5],
                        map_points=pts, map_labels=labels, map_free=np.zeros(n, bool))]
    outline = SceneOutline(np.array([0.0, 0.0]), np.array([3.0, 0.0]), 1.0, posts=[(1.5, 0.0, 0.05)])
    return [(ours, outline, "leaf-covered path, Ours"), (base, outline, "post in the path, Baseline")]


def test_topdown_figure_names_every_colour_and_draws_every_trial():
    import matplotlib.colors as mcolors
    import matplotlib.pyplot as plt

    from trav_nav.base.classes import CLASS_COLOURS, SSM_CLASSES, TRAVERSABLE_PLANT_COLOUR

    fig = topdown_figure(_synthetic_panels(), "synthetic")
    try:
        colours = " | ".join(t.get_text() for t in fig.legends[0].get_texts())
        for name in ("plant voxel, 0.10-1.00 m high", "traversable plant voxel", "artificial voxel", "voxel below 0.10 m",
                     "voxel above 1.00 m", "path floor", "post", "trajectory", "robot outline", "stop"):
            assert name in colours
        assert "ground voxel" not in colours  # every ground voxel lies below the safety box: drawn as floor
        top, bottom = fig.axes[0], fig.axes[1]
        # Every trial has a legend entry (outside the data area) with correct plurals; the title sums them like the table.
        trials = [t.get_text() for t in top.get_legend().get_texts()]
        assert trials == ["seed 0: traversed, 1.50 m, 1 stop, 0 interventions, 0 collisions",
                          "seed 1: traversed, 1.50 m, 2 stops, 1 intervention, 0 collisions"]
        assert top.get_legend().get_bbox_to_anchor().x0 > top.get_window_extent().x1
        title = top.get_title(loc="left")
        assert "2 trials, 2 traversed (1 after an intervention), 0 stuck, 3 stops, 1 intervention, 0 collisions" in title
        assert "all 2 trials" in title and "1 trial, 0 traversed, 1 stuck, 1 stop," in bottom.get_title(loc="left")
        # Stops: magenta, unlike every class colour; the trajectories of both trials are drawn in different styles.
        stop = mcolors.to_rgb(FIGURE_COLOURS["stop"])
        classes = [tuple(np.array(c) / 255.0) for c in [*CLASS_COLOURS.values(), TRAVERSABLE_PLANT_COLOUR]]
        assert all(np.abs(np.subtract(stop, c)).max() > 0.3 for c in classes)
        markers = [ln for ln in top.get_lines() if ln.get_linestyle() == "None"]
        assert len(markers) == 2 and {mcolors.to_rgb(ln.get_markerfacecolor()) for ln in markers} == {stop}
        assert len({ln.get_linestyle() for ln in top.get_lines() if ln.get_linestyle() != "None"}) == 2
        drawn = [tuple(np.array(CLASS_COLOURS[c]) / 255.0) for c in SSM_CLASSES] + [tuple(np.array(TRAVERSABLE_PLANT_COLOUR) / 255.0)]
        for name in ("floor-level voxel", "overhead voxel", "path floor"):  # what never stops the robot reads as no voxel class
            assert all(np.abs(np.subtract(FIGURE_COLOURS[name], c)).max() > 0.3 for c in drawn)
    finally:
        plt.close(fig)


def test_plot_report_redraws_the_figure_from_the_saved_files(tmp_path):
    from trav_nav.experiments.closed_loop import _write_figure_data

    panels = _synthetic_panels()
    results = [r for group, _, _ in panels for r in group]
    (tmp_path / "report.json").write_text(json.dumps({"title": "synthetic", "trials": [r.summary() for r in results]}))
    _write_figure_data(tmp_path / "topdown.npz", results, panels)
    png = plot_report(tmp_path)
    assert png == tmp_path / "topdown.png" and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_trial_configs_raise():
    with pytest.raises(ValueError, match="scenario"):
        TrialConfig(scenario="jump")
    with pytest.raises(ValueError, match="path_index"):
        TrialConfig(path_index=-1)
    with pytest.raises(ValueError, match="not a path of the house"):
        run_trial(TrialConfig(path_index=3), GroundTruthPerception())
    with pytest.raises(ValueError, match="mode"):
        TrialConfig(mode="magic")


def test_full_plan_runs_the_scenarios_asked_for():
    plan = full_plan(2, seed=5, variant="B", house_seed=2)
    assert [(c.scenario, c.mode, c.seed) for c in plan] == (
        [("leaves", "traversability", 5), ("leaves", "traversability", 6), ("leaves", "geometry", 5), ("leaves", "geometry", 6)]
        + [("post", "traversability", 5), ("post", "traversability", 6), ("kill", "traversability", 5), ("kill", "traversability", 6)])
    assert all(c.variant == "B" and c.house_seed == 2 for c in plan)
    posts = full_plan(3, scenarios=["post"])
    assert [(c.scenario, c.seed) for c in posts] == [("post", 0), ("post", 1), ("post", 2)]
    for bad in (["post", "jump"], []):
        with pytest.raises(ValueError, match="scenarios must be some of leaves, post, kill"):
            full_plan(1, scenarios=bad)


def test_demo_command_line(tmp_path, capsys):
    from trav_nav.cli import main

    args = ["demo", "--model", "ground_truth", "--trials", "1", "--baseline-trials", "0", "--variant", "B", "--standing-net", "off",
            "--path-length", "2.5", "--house-seed", "1", "--path", "2", "--threshold", "0.75", "--out", str(tmp_path)]
    assert main(args) == 0
    assert "| leaf-covered path | Ours (traversability-aware) | 1 | 1 (0) |" in capsys.readouterr().out
    setup = json.loads((tmp_path / "report.json").read_text())["setup"]
    assert (setup["house_seed"], setup["path_index"], setup["voxel_map"]["threshold"]) == (1, 2, 0.75)
    assert setup["voxel_map"]["standing_net"] is False
    assert main(args[:-6] + ["--path", "3", "--out", str(tmp_path)]) == 2
    assert "--path must be 0-2" in capsys.readouterr().err
    assert main(args[:-4] + ["--threshold", "1.5", "--out", str(tmp_path)]) == 2
    assert "threshold must be in [0, 1]" in capsys.readouterr().err


def test_hold_causes_name_one_reason_per_obstacle_voxel():
    from types import SimpleNamespace

    from trav_nav.base.classes import ARTIFICIAL, PLANT
    from trav_nav.experiments.closed_loop import HOLD_CAUSES, hold_causes

    snap = SimpleNamespace(obstacle=np.array([True, True, True, True, False, True]),
                           labels=np.array([ARTIFICIAL, PLANT, PLANT, PLANT, PLANT, PLANT]),
                           p_traversable=np.array([0.9, 0.2, 0.5, 0.8, 0.9, 0.1]))
    selected = np.array([True, True, True, True, True, False])  # the last voxel lies outside the box
    # artificial -> class; plant at or below 0.5 -> traversability; plant above it yet an obstacle -> net; free: none
    assert dict(zip(HOLD_CAUSES, hold_causes(snap, selected, 0.5))) == {"class": 1, "traversability": 2, "net": 1}
