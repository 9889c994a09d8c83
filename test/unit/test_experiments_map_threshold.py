"""Voxel-level traversability vs the map's threshold (trav_nav map-threshold)."""

import json

import numpy as np
import pytest

from trav_nav.base.classes import NUM_SSM_CLASSES
from trav_nav.base.parts import PART_IDS
from trav_nav.experiments import map_threshold as mt
from trav_nav.experiments.closed_loop import GroundTruthPerception, GroundTruthPrediction
from trav_nav.mapping.voxel_map import VoxelMapConfig

LEAF, BRANCH, STEM, FRUIT, POST, VOID = (PART_IDS[n] for n in ("leaf", "branch", "stem", "fruit", "post", "void"))
SHORT = dict(paths=(0,), max_frames=25)
#: The paper's map: every traversable plant voxel may be freed.
NO_NET = dict(SHORT, voxel_map=VoxelMapConfig(standing_net=False))


def samples(rows):
    """rows: (freeable, p_traversable, part)."""
    freeable, p, part = zip(*rows)
    return mt.VoxelSamples(np.array(freeable, bool), np.array(p, np.float32), np.array(part, np.uint8), frames=1)


def test_curve_counts_free_voxels_per_threshold():
    s = samples([
        (True, 0.9, LEAF), (True, 0.6, BRANCH), (True, 0.3, LEAF),  # traversable: freed above 0.9 / 0.6 / 0.3
        (True, 0.7, STEM), (False, 0.99, POST), (True, 0.2, FRUIT),  # not traversable; the post is not plant
        (True, 0.99, VOID),  # no ground truth: left out
    ])
    c = mt.threshold_curve(s, np.array([0.25, 0.5, 0.8]))
    assert c["positives"] == 3 and c["negatives"] == 3
    assert c["tp"] == [3, 2, 1]
    assert c["fp"] == [1, 1, 0]  # the stem (0.7) until 0.8; the post never (class artificial); fruit 0.2 never
    assert c["fn"] == [0, 1, 2]
    assert c["iou"] == pytest.approx([3 / 4, 2 / 4, 1 / 3])
    assert c["recall"] == pytest.approx([1.0, 2 / 3, 1 / 3])
    assert c["groups"]["stem"]["freed"] == [1.0, 1.0, 0.0]
    assert c["groups"]["artificial"]["freed"] == [0.0, 0.0, 0.0] and c["groups"]["artificial"]["voxel_frames"] == 1
    assert c["groups"]["leaf"]["freed"] == [1.0, 0.5, 0.5] and c["groups"]["stalk"]["freed"] == [1.0, 1.0, 0.0]
    assert mt.best_threshold(c) == 0.25
    table = mt.markdown(c, {0.5: "configured"})
    assert "| 0.50 (configured) | 50.0 | 66.7 | 66.7 | 50.0 | 100.0 | 100.0 | 0.0 | 0.0 |" in table
    assert "traversable (leaves 2, stalks 1)" in table


def test_best_threshold_takes_the_highest_of_equal_ious():
    s = samples([(True, 0.9, LEAF), (True, 0.1, STEM)])
    c = mt.threshold_curve(s, np.array([0.2, 0.5, 0.8]))
    assert c["iou"] == [1.0, 1.0, 1.0]
    assert mt.best_threshold(c) == 0.8


def test_empty_samples_give_an_empty_curve():
    c = mt.threshold_curve(mt.VoxelSamples.concatenate([]))
    assert c["positives"] == 0 and c["negatives"] == 0 and all(v == 0 for v in c["tp"])


class EverythingTraversable(GroundTruthPerception):
    """Ground-truth classes, traversability 1 everywhere: 'every plant part is free'."""

    name = "plant_is_free"

    def predict(self, rgb):
        p = super().predict(rgb)
        return GroundTruthPrediction(p.labels, np.ones_like(p.traversability))


@pytest.fixture(scope="module")
def ground_truth_curve():
    s = mt.collect_samples(mt.MapThresholdConfig(**NO_NET), GroundTruthPerception(), 0)
    return s, mt.threshold_curve(s)


def test_ground_truth_perception_frees_leaves_and_keeps_stems(ground_truth_curve):
    s, c = ground_truth_curve
    assert s.frames == 25 and c["positives"] > 1000 and c["groups"]["stem"]["voxel_frames"] > 50
    assert min(c["recall"]) > 0.9
    at = {round(t, 2): i for i, t in enumerate(c["thresholds"])}
    # A voxel with no traversability evidence stays at the prior 0.5 and is free only below 0.5:
    # some stem voxels hold as many leaf as stem points. From 0.5 up, no stem is freed.
    assert max(c["groups"]["stem"]["freed"][at[0.5]:]) == 0.0
    assert max(c["groups"]["stem"]["freed"]) < 0.1
    assert max(c["groups"]["artificial"]["freed"]) < 0.01  # voxels on a part boundary (a leaf on a pipe) only


def test_a_map_that_frees_every_plant_voxel_is_caught():
    s = mt.collect_samples(mt.MapThresholdConfig(**NO_NET), EverythingTraversable(), 0)
    c = mt.threshold_curve(s)
    assert min(c["groups"]["stem"]["freed"]) > 0.9  # stems freed at every threshold
    assert max(c["groups"]["artificial"]["freed"]) < 0.01  # artificial parts are not plant (boundary voxels aside)


def test_the_safety_net_keeps_stems_of_a_map_that_frees_every_plant_voxel(ground_truth_curve):
    s = mt.collect_samples(mt.MapThresholdConfig(**SHORT), EverythingTraversable(), 0)
    c = mt.threshold_curve(s)
    # Stems whose foot the camera saw (20 foot points) stand, about half of the stem voxel-frames
    # on this short drive; those seen only above pipes and leaves do not (without the net: > 90 %).
    assert max(c["groups"]["stem"]["freed"]) < 0.6
    # Its cost with perfect perception: leaves that hang down to the band over a whole column.
    s = mt.collect_samples(mt.MapThresholdConfig(**SHORT), GroundTruthPerception(), 0)
    with_net = mt.threshold_curve(s)
    _, without = ground_truth_curve
    assert 0.7 < min(with_net["recall"]) < min(without["recall"])


def test_evaluate_writes_table_json_and_figure(tmp_path):
    cfg = mt.MapThresholdConfig(paths=(0,), max_frames=4)
    report = mt.evaluate(cfg, GroundTruthPerception(), tmp_path, progress=False)
    assert report["frames"] == 4 and report["configured_threshold"] == cfg.voxel_map.threshold
    data = json.loads((tmp_path / "map_threshold.json").read_text())
    assert data["curve"]["thresholds"][0] == pytest.approx(0.05)
    md = (tmp_path / "map_threshold.md").read_text()
    assert "(paper)" in md and "configured" in md and "best IoU" in md
    assert (tmp_path / "map_threshold.png").stat().st_size > 1000


def test_command_line(tmp_path, capsys):
    from trav_nav.cli import main

    assert main(["map-threshold", "--model", "ground_truth", "--paths", "0", "--max-frames", "3", "--out", str(tmp_path)]) == 0
    assert "| threshold |" in capsys.readouterr().out
    assert main(["map-threshold", "--model", "ground_truth", "--paths", "0,x", "--out", str(tmp_path)]) == 2
    assert "invalid literal" in capsys.readouterr().err
    assert main(["map-threshold", "--model", str(tmp_path / "missing.bundle"), "--out", str(tmp_path)]) == 2


def test_command_line_takes_other_map_settings(tmp_path, capsys):
    from trav_nav.cli import main

    out = tmp_path / "foot"
    assert main(["map-threshold", "--model", "ground_truth", "--paths", "0", "--max-frames", "2", "--map", "standing_foot_top=0.07",
                 "--out", str(out)]) == 0
    (report,) = out.glob("*.json")
    assert json.loads(report.read_text())["config"]["voxel_map"]["standing_foot_top"] == 0.07
    capsys.readouterr()
    assert main(["map-threshold", "--model", "ground_truth", "--map", "threshold=0.3", "--out", str(tmp_path)]) == 2
    assert "use --threshold" in capsys.readouterr().err
    assert main(["map-threshold", "--model", "ground_truth", "--map", "no_such_thing=1", "--out", str(tmp_path)]) == 2
    assert "unknown voxel map setting" in capsys.readouterr().err


@pytest.mark.parametrize("kw, match", [
    (dict(x_min=1.0, x_max=0.5), "region"),
    (dict(speed=0.0), "speed"),
    (dict(paths=()), "path"),
])
def test_bad_configs_raise(kw, match):
    with pytest.raises(ValueError, match=match):
        mt.MapThresholdConfig(**kw)


def test_part_map_has_one_class_per_part():
    m = mt.part_map(mt.MapThresholdConfig().voxel_map)
    assert m.config.num_classes > NUM_SSM_CLASSES and m.config.ground_max_height == float("inf")


def test_at_threshold_reads_the_curve_and_checks_the_goal():
    # 10 leaf voxel-frames (9 at p 0.9, 1 at 0.2), 10 stem ones (2 at 0.9), 1 post kept
    rows = [(True, 0.9, LEAF)] * 9 + [(True, 0.2, LEAF)] + [(True, 0.9, STEM)] * 2 + [(True, 0.1, STEM)] * 8 + [(False, 0.9, POST)]
    curve = mt.threshold_curve(samples(rows), mt.curve_thresholds(0.5))
    row = mt.at_threshold(curve, 0.5)
    assert row["leaf"] == pytest.approx(90.0) and row["stem"] == pytest.approx(20.0) and row["artificial"] == 0.0
    assert row["iou"] == pytest.approx(100 * 9 / (9 + 2 + 1)) and row["goal_met"]  # stems 20 <= 20, leaves 90 >= 80
    curve = mt.threshold_curve(samples(rows + [(True, 0.9, STEM)]), mt.curve_thresholds(0.5))
    assert not mt.at_threshold(curve, 0.5)["goal_met"]  # 3 of 11 stems freed
    with pytest.raises(ValueError, match="not one of the curve's"):
        mt.at_threshold(curve, 0.42)


def test_curve_thresholds_hold_the_configured_one():
    assert 0.42 in mt.curve_thresholds(0.42).tolist() and len(mt.curve_thresholds(0.42)) == 20
    assert len(mt.curve_thresholds(0.5)) == 19


def test_several_houses_and_dates_get_a_summary(tmp_path, capsys):
    from trav_nav.cli import main

    assert main(["map-threshold", "--model", "ground_truth", "--houses", "2", "--variants", "A,B", "--paths", "0",
                 "--max-frames", "3", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "map_threshold_summary.json").read_text())
    assert [(r["house_seed"], r["variant"], r["frames"]) for r in summary["rows"]] == [(2, "A", 3), (2, "B", 3)]
    for r in summary["rows"]:  # each row is its house's own curve at the map's threshold
        own = json.loads((tmp_path / f"house2_{r['variant']}" / "map_threshold.json").read_text())
        assert r["stem"] == pytest.approx(mt.at_threshold(own["curve"], 0.5)["stem"])
    assert (tmp_path / "map_threshold_summary.png").stat().st_size > 1000
    out = capsys.readouterr().out
    assert "| 2 | A | default | 3 |" in out and "| 2 | B | default | 3 |" in out
    assert main(["map-threshold", "--model", "ground_truth", "--variants", "A,C", "--out", str(tmp_path)]) == 2
    assert "unknown variant 'C'" in capsys.readouterr().err


def test_looks_get_their_own_rows_and_folders(tmp_path, capsys):
    from trav_nav.cli import main

    assert main(["map-threshold", "--model", "ground_truth", "--houses", "2", "--looks", "default,1003", "--paths", "0",
                 "--max-frames", "2", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "map_threshold_summary.json").read_text())
    assert [(r["house_seed"], r["variant"], r["look_seed"]) for r in summary["rows"]] == [(2, "A", None), (2, "A", 1003)]
    own = json.loads((tmp_path / "house2_A_look1003" / "map_threshold.json").read_text())
    assert own["config"]["look_seed"] == 1003 and "look 1003" in own["title"]
    assert (tmp_path / "house2_A" / "map_threshold.json").is_file()
    assert "| 2 | A | 1003 | 2 |" in capsys.readouterr().out
    assert main(["map-threshold", "--model", "ground_truth", "--looks", "default,grey", "--out", str(tmp_path)]) == 2
    assert "unknown look 'grey'" in capsys.readouterr().err


def _snapshot(centroids, labels, obstacle=None):
    from trav_nav.mapping.voxel_map import VoxelSnapshot

    n = len(labels)
    keys = np.arange(n, dtype=np.int64)
    flags = np.zeros(n, bool)
    return VoxelSnapshot(keys, np.array(centroids, np.float32), np.zeros((n, NUM_SSM_CLASSES), np.float32),
                         np.array(labels, np.uint8), np.full(n, 0.5, np.float32), flags.copy(), flags.copy(),
                         np.array(obstacle if obstacle is not None else flags, bool), flags.copy(), np.ones(n, np.int64))


def test_score_counts_the_safety_box_obstacles_and_the_truths_blocking_voxels():
    # Safety box: x 0.2-0.8, |y| <= 0.3, z 0.1-1.0 (base_link = map here). The region scored for
    # the curve reaches 2 m ahead; the holds count the safety box only.
    cfg = mt.MapThresholdConfig()
    inside, ahead, low = [0.5, 0.0, 0.5], [1.5, 0.0, 0.5], [0.5, 0.0, 0.05]
    deployed = _snapshot([inside, inside, ahead, inside, low], [1, 1, 1, 1, 1], obstacle=[True, True, True, False, True])
    truth = _snapshot([inside, inside, inside, ahead, inside, inside],
                      [STEM, LEAF, POST, POST, PART_IDS["path"], PART_IDS["unseen"]])
    s = mt._score(cfg, deployed, truth, np.eye(4))
    assert s.box_obstacles.tolist() == [2]  # the one ahead and the one under the box do not count
    assert s.box_blocking.tolist() == [3]  # stem, post, unseen object; not the leaf, the walkway or the post ahead
    assert s.frames == 1 and len(s.part) == 4  # the curve's region still holds the voxel ahead


def test_score_says_why_the_box_obstacles_are_not_free_and_what_they_are():
    from trav_nav.base.classes import ARTIFICIAL, PLANT
    from trav_nav.mapping.voxel_map import VoxelSnapshot

    cfg = mt.MapThresholdConfig()  # threshold 0.5
    inside = [0.5, 0.0, 0.5]
    # obstacles in the box: artificial-labelled (class), plant at 0.2 (traversability), plant at
    # 0.9 in a standing column (net), plant at 0.5 = the threshold (traversability); one free voxel
    labels = np.array([ARTIFICIAL, PLANT, PLANT, PLANT, PLANT], np.uint8)
    p = np.array([0.9, 0.2, 0.9, 0.5, 0.9], np.float32)
    standing = np.array([False, False, True, False, False])
    free = (labels == PLANT) & (p > 0.5) & ~standing
    n = len(labels)
    deployed = VoxelSnapshot(np.arange(n, dtype=np.int64), np.array([inside] * n, np.float32), np.zeros((n, NUM_SSM_CLASSES), np.float32),
                             labels, p, free, standing, ~free, free.copy(), np.ones(n, np.int64))
    truth = _snapshot([inside] * 3, [LEAF, STEM, PART_IDS["path"]])  # keys 0-2; keys 3 and 4 have no truth
    s = mt._score(cfg, deployed, truth, np.eye(4))
    assert s.box_obstacles.tolist() == [4]
    assert s.box_causes.tolist() == [[1, 2, 1]]  # HOLD_CAUSES: class, traversability, net
    truth_counts = dict(zip(mt.HOLD_TRUTH, s.box_truth[0].tolist()))
    assert truth_counts == {"leaf": 1, "stalk": 0, "stem": 1, "fruit": 0, "artificial": 0, "floor": 1, "other": 1}


def test_false_holds_are_split_by_cause_and_truth():
    def frame(causes, blocking=0, leaves=0):
        truth = np.zeros((1, len(mt.HOLD_TRUTH)), np.int32)
        truth[0, mt.HOLD_TRUTH.index("leaf")] = leaves
        return mt.VoxelSamples(np.zeros(0, bool), np.zeros(0, np.float32), np.zeros(0, np.uint8), 1,
                               np.array([sum(causes)], np.int32), np.array([blocking], np.int32), np.array([causes], np.int32), truth)

    # false holds (3+ obstacles, nothing blocking): the net's voxels make it; the TEM's; either's
    s = mt.VoxelSamples.concatenate([frame([0, 0, 4], leaves=4), frame([0, 5, 1], leaves=6), frame([0, 2, 2], leaves=2),
                                     frame([0, 1, 0]), frame([3, 0, 0], blocking=3)])
    h = mt.hold_summary(s, 3)
    assert h["false_hold"] == pytest.approx(3 / 4)
    c = h["false_hold_causes"]
    assert c["net"]["share_needing_it"] == pytest.approx(2 / 3)  # without its voxels: 4 -> 0, 6 -> 5, 4 -> 2
    assert c["traversability"]["share_needing_it"] == pytest.approx(2 / 3)  # 4 -> 4, 6 -> 1, 4 -> 2
    assert c["class"]["share_needing_it"] == 0.0
    assert c["traversability"]["mean_voxels"] == pytest.approx(7 / 3)
    assert h["false_hold_truth_mean_voxels"]["leaf"] == pytest.approx(4.0)
    assert "traversability" in mt.holds_markdown(h, 0.5) and "leaf 4.0" in mt.holds_markdown(h, 0.5)


def test_blocking_parts_are_what_the_robot_must_stop_for():
    blocks = {name for name, i in PART_IDS.items() if mt.PART_BLOCKS[i]}
    assert {"stem", "post", "pipe", "wall", "fruit", "person", "unseen", "trunk"} <= blocks
    assert not blocks & {"leaf", "branch", "foliage", "grass", "path", "soil", "void", "sky", "roof_glass"}


def test_holds_compare_the_maps_holds_with_the_frames_that_need_one():
    s = mt.VoxelSamples.concatenate([
        mt.VoxelSamples(np.zeros(0, bool), np.zeros(0, np.float32), np.zeros(0, np.uint8), 1,
                        np.array([obstacles], np.int32), np.array([blocking], np.int32))
        for obstacles, blocking in ((0, 0), (3, 0), (5, 4), (2, 4), (1, 2))])
    h = mt.hold_summary(s, 3)
    assert h["frames"] == 5 and h["held_frames"] == 2 and h["needed_frames"] == 2
    assert h["false_hold"] == pytest.approx(1 / 3)  # (3, 0) of the three frames that need none
    assert h["missed_hold"] == pytest.approx(1 / 2)  # (2, 4): 2 points do not stop the robot
    assert mt.hold_summary(s, 1)["false_hold"] == pytest.approx(1 / 2)  # min_points 1: (3, 0) of (0, 0) and (3, 0)
    empty = mt.hold_summary(mt.VoxelSamples.concatenate([]), 3)
    assert empty["frames"] == 0 and empty["false_hold"] is None and empty["missed_hold"] is None


def test_a_map_that_keeps_every_leaf_holds_the_robot_in_every_frame(ground_truth_curve):
    class NothingTraversable(GroundTruthPerception):
        name = "plant_is_an_obstacle"

        def predict(self, rgb):
            p = super().predict(rgb)
            return GroundTruthPrediction(p.labels, np.zeros_like(p.traversability))

    s, _ = ground_truth_curve  # ground truth, the paper's map: it frees the entrance's leaves
    assert len(s.box_obstacles) == s.frames == 25
    assert mt.hold_summary(s, 3)["false_hold"] == 0.0
    kept = mt.collect_samples(mt.MapThresholdConfig(**NO_NET), NothingTraversable(), 0)
    h = mt.hold_summary(kept, 3)
    assert h["needed_frames"] == 0 and h["false_hold"] == 1.0  # nothing blocks the entrance; the leaves hold it
