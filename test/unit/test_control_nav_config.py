"""move_base / costmap_2d configuration: the rules of DESIGN.md, checked on the shipped YAML files.

costmap_2d's defaults (noetic-devel ObstacleLayer: data_type PointCloud, clearing false,
expected_update_rate 0 = no watchdog, inf_is_valid false) would silently break the navigation
stack, so every source must spell them out.
"""

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
CFG = ROOT / "config"
LAUNCH = ROOT / "launch"

#: The paper's mapping rate is 5 Hz; our perception node targets 10 Hz or more.
PERCEPTION_PERIOD = 0.2  # [s]


def _load(name):
    with open(CFG / name) as f:
        return yaml.safe_load(f)


@pytest.fixture(scope="module")
def common():
    return _load("costmap_common_params.yaml")


@pytest.fixture(scope="module")
def sources(common):
    layer = common["obstacle_layer"]
    names = layer["observation_sources"].split()
    return {n: layer[n] for n in names}


def _by_topic(sources, topic):
    found = [s for s in sources.values() if s["topic"] == topic]
    assert len(found) == 1, f"expected one observation source on topic {topic!r}, got {len(found)}"
    return found[0]


def test_three_sources_with_explicit_type_marking_and_clearing(sources):
    assert len(sources) == 3
    for name, src in sources.items():
        for key in ("topic", "data_type", "marking", "clearing", "expected_update_rate", "min_obstacle_height", "max_obstacle_height"):
            assert key in src, f"source {name}: {key} must be written out (costmap_2d default is wrong or silent)"
        assert src["data_type"] in ("PointCloud2", "LaserScan"), f"source {name}: data_type {src['data_type']!r}"
        assert isinstance(src["marking"], bool) and isinstance(src["clearing"], bool)
        assert src["raytrace_range"] >= src["obstacle_range"], f"source {name}: raytrace_range below obstacle_range"


def test_obstacle_cloud_marks_and_clears(sources):
    src = _by_topic(sources, "obstacle_cloud")
    assert src["data_type"] == "PointCloud2" and src["marking"] is True and src["clearing"] is True
    # Ground voxels are in the obstacle cloud: the height window must drop them.
    assert 0.0 < src["min_obstacle_height"] < src["max_obstacle_height"]


def test_clearing_cloud_only_clears_and_keeps_ground_points(sources):
    src = _by_topic(sources, "clearing_cloud")
    assert src["data_type"] == "PointCloud2"
    assert src["marking"] is False and src["clearing"] is True
    assert src["min_obstacle_height"] <= 0.0


def test_laser_marks_within_one_metre_and_treats_inf_as_free(sources):
    src = _by_topic(sources, "scan")
    assert src["data_type"] == "LaserScan"
    assert src["obstacle_range"] == 1.0 < src["raytrace_range"]
    assert src["inf_is_valid"] is True
    assert src["marking"] is True and src["clearing"] is True


def test_expected_update_rate_is_a_period_above_the_perception_period(sources):
    for name in ("obstacle_cloud", "clearing_cloud"):
        period = _by_topic(sources, name)["expected_update_rate"]
        # A period in seconds (not a rate in Hz), > 0 so that a dead perception node stops move_base.
        assert PERCEPTION_PERIOD < period <= 5.0, f"{name}: expected_update_rate {period}"
    assert _by_topic(sources, "scan")["expected_update_rate"] > 0


def test_footprint_is_a_small_closed_polygon_around_base_link(common):
    fp = common["footprint"]
    assert len(fp) >= 3 and all(len(p) == 2 for p in fp)
    xs, ys = [p[0] for p in fp], [p[1] for p in fp]
    assert min(xs) < 0 < max(xs) and min(ys) < 0 < max(ys)
    assert max(xs) - min(xs) <= 1.0 and max(ys) - min(ys) <= 0.8  # a small robot that fits between rows
    # The obstacle window covers the robot's height but not leaves far above it.
    assert common["inflation_layer"]["inflation_radius"] > max(abs(v) for v in ys)


@pytest.mark.parametrize("name, rolling", [("local_costmap_params.yaml", True), ("global_costmap_params.yaml", False)])
def test_costmaps_use_odom_and_inflate_last(name, rolling):
    (ns, params), = _load(name).items()
    assert params["global_frame"] == "odom" and params["robot_base_frame"] == "base_link"
    assert params["rolling_window"] is rolling
    plugins = [p["name"] for p in params["plugins"]]
    assert plugins[-1] == "inflation_layer" and "low_obstacle_layer" in plugins


def _plugins(name):
    (ns, params), = _load(name).items()
    return params, [p["name"] for p in params["plugins"]]


def test_local_costmap_has_every_source_and_does_not_track_unknown():
    params, plugins = _plugins("local_costmap_params.yaml")
    assert plugins == ["obstacle_layer", "low_obstacle_layer", "inflation_layer"]
    # DWA scores NO_INFORMATION under the footprint as a collision; the camera's blind spot is unknown.
    assert params["track_unknown_space"] is False


def test_global_costmap_tracks_unknown_space():
    params, plugins = _plugins("global_costmap_params.yaml")
    assert plugins == ["obstacle_layer", "low_obstacle_layer", "inflation_layer"]
    # Unseen rows must cost more than seen floor, or navfn plans through them.
    assert params["track_unknown_space"] is True
    assert _load("planner_params.yaml")["NavfnROS"]["allow_unknown"] is True  # the path ahead is unseen at first


def test_low_layer_marks_the_floor_band_and_clears_only_along_camera_rays(common):
    layer = common["low_obstacle_layer"]
    srcs = {n: layer[n] for n in layer["observation_sources"].split()}
    marking = [s for s in srcs.values() if s["marking"]]
    clearing = [s for s in srcs.values() if s["clearing"]]
    assert [s["topic"] for s in marking] == ["obstacle_cloud"]
    assert all(s["clearing"] is False for s in marking)
    # The laser's 2D rays pass over the pipes beside the robot: it must not clear this layer.
    assert [s["topic"] for s in clearing] == ["clearing_cloud"] and all(s["data_type"] == "PointCloud2" for s in clearing)
    band = marking[0]["min_obstacle_height"], marking[0]["max_obstacle_height"]
    pipe_top = 0.146  # trav_nav.sim.greenhouse: pipes of radius 0.026 at z 0.12
    assert 0.05 < band[0] < 0.1 and pipe_top < band[1] <= 0.3  # floor voxels' centroids < 0.05 m, laser plane 0.3 m


def test_obstacle_band_covers_the_body_not_the_leaves_above_it(sources):
    body_top = 0.54  # trav_nav.sim.robot: clearance 0.04 + height 0.5
    top = _by_topic(sources, "obstacle_cloud")["max_obstacle_height"]
    assert body_top < top <= body_top + 0.1


def test_inflation_covers_the_padded_footprint(common):
    pad = common["footprint_padding"]
    circumscribed = max(((abs(x) + pad) ** 2 + (abs(y) + pad) ** 2) ** 0.5 for x, y in common["footprint"])
    assert common["inflation_layer"]["inflation_radius"] >= circumscribed


def test_recoveries_clear_layers_that_exist_and_a_stuck_goal_ends():
    mb = _load("move_base_params.yaml")
    _, local = _plugins("local_costmap_params.yaml")
    _, glob = _plugins("global_costmap_params.yaml")
    names = [b["name"] for b in mb["recovery_behaviors"]]
    assert names, "no recovery behaviours"
    for b in mb["recovery_behaviors"]:
        if b["type"] == "clear_costmap_recovery/ClearCostmapRecovery":
            layers = mb[b["name"]]["layer_names"]  # the default, [obstacles], names no layer of ours
            assert layers and set(layers) <= set(local) | set(glob), (b["name"], layers)
            assert "low_obstacle_layer" not in layers  # the only memory of the pipes beside the robot
    assert mb["oscillation_timeout"] > 0  # 0 keeps a pinned robot's goal ACTIVE for ever
    assert 0 < mb["planner_frequency"] <= 0.5


def test_only_the_simulator_launch_sets_use_sim_time():
    for f in sorted(LAUNCH.glob("*.launch")):
        root = ET.parse(f).getroot()
        sets = [p for p in root.iter("param") if p.get("name") in ("/use_sim_time", "use_sim_time")]
        assert bool(sets) == (f.name == "sim.launch"), f.name


def test_sim_navigation_launch_joins_simulator_perception_and_move_base():
    root = ET.parse(LAUNCH / "sim_navigation.launch").getroot()
    included = [Path(i.get("file")).name for i in root.iter("include")]
    assert included == ["sim.launch", "perception.launch", "move_base.launch"]
    assert any(n.get("pkg") == "rviz" and "$(arg rviz)" in (n.get("if") or "") for n in root.iter("node"))


def test_move_base_planners_have_parameters():
    mb = _load("move_base_params.yaml")
    planners = _load("planner_params.yaml")
    for key in ("base_global_planner", "base_local_planner"):
        short = mb[key].split("/")[-1]
        assert short in planners, f"{mb[key]} has no parameters in planner_params.yaml"
    dwa = planners["DWAPlannerROS"]
    assert dwa["min_vel_x"] >= 0.0 and dwa["max_vel_y"] == 0.0  # differential drive, forward only
    # No turning on the spot between the pipes: a trajectory slower than min_vel_trans is only
    # valid with |w| >= min_vel_theta, which exceeds max_vel_theta.
    assert dwa["min_vel_theta"] > dwa["max_vel_theta"] and dwa["min_vel_trans"] > 0


def test_move_base_launch_loads_common_params_into_both_costmaps():
    root = ET.parse(LAUNCH / "move_base.launch").getroot()
    nodes = [n for n in root.iter("node") if n.get("name") == "move_base"]
    assert len(nodes) == 2  # move_base itself, or through run_if_installed (optional:=true)
    for node in nodes:
        loads = [(r.get("file"), r.get("ns")) for r in node.iter("rosparam")]
        common = [ns for f, ns in loads if f.endswith("costmap_common_params.yaml")]
        assert sorted(common) == ["global_costmap", "local_costmap"], node.get("type")


def test_rviz_has_2d_nav_goal_on_move_base_simple_goal():
    with open(CFG / "trav_nav.rviz") as f:
        rviz = yaml.safe_load(f)
    tools = rviz["Visualization Manager"]["Tools"]
    goal = [t for t in tools if t["Class"] == "rviz/SetGoal"]
    assert goal and goal[0]["Topic"] == "/move_base_simple/goal"
    topics = {d.get("Topic") or d.get("Image Topic") for d in rviz["Visualization Manager"]["Displays"]}
    for needed in ("/obstacle_cloud", "/clearing_cloud", "/scan", "/move_base/local_costmap/costmap", "/move_base/global_costmap/costmap"):
        assert needed in topics


def test_safety_controller_yaml_keys_are_the_params_fields():
    from dataclasses import fields

    from trav_nav.control.safety import SafetyConfig

    params = _load("safety_controller.yaml")["safety"]  # the node's SafetyConfig mapping
    names = {f.name for f in fields(SafetyConfig)}
    assert names <= set(params), f"missing in safety_controller.yaml: {sorted(names - set(params))}"
    assert params["speed"] == 0.1 and params["cloud_timeout"] == 0.5
    SafetyConfig(**{k: v for k, v in params.items() if k in names}).validate()


def test_scan_filter_yaml_keys_are_the_params_fields_and_cover_the_laser_plane():
    from dataclasses import fields

    from trav_nav.mapping.scan_filter import ScanFilterConfig

    params = _load("scan_filter.yaml")["filter"]  # the node's ScanFilterConfig mapping
    names = {f.name for f in fields(ScanFilterConfig)}
    assert names <= set(params)
    ScanFilterConfig(**{k: v for k, v in params.items() if k in names}).validate()
    laser_z = 0.3  # trav_nav.sim.render.SensorRig.laser_xyz
    assert params["band_min"] < laser_z < params["band_max"]
    assert params["band_min"] > 0.0  # ground voxels never count as traversable plant


def test_move_base_launch_feeds_the_costmaps_the_filtered_scan_by_default():
    root = ET.parse(LAUNCH / "move_base.launch").getroot()
    args = {a.get("name"): a for a in root.iter("arg")}
    assert args["filter_scan"].get("default") == "true"
    assert "scan_filtered" in args["costmap_scan"].get("value")
    assert any(n.get("type") == "scan_filter" for n in root.iter("node"))
