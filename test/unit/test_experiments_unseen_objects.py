"""Objects no training saw (trav_nav unseen-objects): scoring with the safety net on and off."""

import json

import numpy as np
import pytest

from trav_nav.experiments import unseen_objects as uo

#: One house, objects close to the path entrance so that each drive is short.
SMALL = dict(houses=(("A", 2),), objects_per_house=2, x_range=(1.0, 1.6), approach=1.2)


@pytest.fixture(scope="module")
def frames():
    cfg = uo.UnseenConfig(**SMALL)
    objects = uo.house_objects(cfg, "A", 2)
    out = []
    for i in range(len(objects)):
        out += uo.drive_to_object(cfg, uo.PlantEverywhere(), "A", 2, objects, i)
    return cfg, objects, out


def test_objects_are_drawn_per_house_and_reproducibly():
    cfg = uo.UnseenConfig(**SMALL)
    a, b = uo.house_objects(cfg, "A", 2), uo.house_objects(cfg, "A", 2)
    assert a == b and len(a) == 2
    assert uo.house_objects(cfg, "A", 3) != a
    assert all(1.0 <= o["x"] <= 1.6 for o in a)


def test_a_network_that_frees_everything_is_stopped_by_the_net_alone(frames):
    cfg, objects, fs = frames
    s = uo.score(fs, cfg)
    on, off = s["net_on"]["all"], s["net_off"]["all"]
    assert on["objects"] == 2 and on["box_frames"] > 5 and on["box_frames"] == off["box_frames"]
    # Every frame with the object in the box, as the reference map sees it, holds min_points of it.
    assert on["box_detected"] == on["box_frames"] and on["worst_object_box_share"] == 1.0
    assert on["costmap_near_marked"] == on["near_frames"] > 0
    # Without the net, the map frees the object in every frame (it is "traversable plant").
    assert off["box_detected"] == 0 and off["costmap_near_marked"] == 0 and off["costmap_far_marked"] == 0


def test_frames_follow_the_drive_until_contact_or_the_object_is_behind_the_box(frames):
    _, objects, fs = frames
    for i in range(len(objects)):
        gaps = [f.gap for f in fs if f.object_index == i and f.net]
        assert gaps[0] > 0.6 and min(gaps) < 0.3
        assert all(np.diff(gaps) <= 1e-9)  # the robot only approaches


def test_report_files_and_table(tmp_path):
    cfg = uo.UnseenConfig(houses=(("B", 3),), objects_per_house=1, x_range=(1.2, 1.2), approach=0.9)
    report = uo.evaluate(cfg, {"plant_everywhere": uo.PlantEverywhere()}, tmp_path, progress=False)
    row = report["results"]["plant_everywhere"]["scores"]["net_on"]["all"]
    assert row["objects"] == 1
    md = (tmp_path / "unseen_objects.md").read_text()
    assert "| plant_everywhere | on |" in md and "| plant_everywhere | off (paper) |" in md
    assert json.loads((tmp_path / "unseen_objects_frames.json").read_text())["plant_everywhere"]
    assert (tmp_path / "unseen_objects.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_command_line_rejects_bad_houses(capsys):
    from trav_nav.cli import main

    assert main(["unseen-objects", "--houses", "C2", "--model", "plant_everywhere"]) == 2
    assert "houses are <variant><seed>" in capsys.readouterr().err


def test_command_line_map_settings(tmp_path, capsys):
    import json

    from trav_nav.cli import main

    assert main(["unseen-objects", "--model", "plant_everywhere", "--map", "standing_net=false"]) == 2
    assert "measures the map with the safety net on and off" in capsys.readouterr().err
    assert main(["unseen-objects", "--model", "plant_everywhere", "--map", "foot_top=0.07"]) == 2
    assert "unknown voxel map setting 'foot_top'" in capsys.readouterr().err
    out = tmp_path / "run"
    assert main(["unseen-objects", "--model", "plant_everywhere", "--houses", "B3", "--objects", "1",
                 "--closed-loop-houses", "", "--map", "standing_foot_top=0.07", "--out", str(out)]) == 0
    config = json.loads((out / "unseen_objects.json").read_text())["config"]
    assert config["voxel_map"]["standing_foot_top"] == 0.07
