"""The subgoal_trial node's costmap crop (world-aligned resampling of the odom costmap)."""

import numpy as np
from nav_msgs.msg import MapMetaData

from trav_nav.base.geometry import planar_transform
from trav_nav.ros.subgoal_trial import SubgoalTrialParams, crop_costmap


def grid(width=40, height=20, res=0.5, origin=(-10.0, -5.0)):
    info = MapMetaData()
    info.width, info.height, info.resolution = width, height, res
    info.origin.position.x, info.origin.position.y = origin
    data = np.arange(width * height, dtype=np.int64).reshape(height, width) % 101
    return info, data.astype(np.int8)


def test_crop_with_identity_takes_the_cells_under_the_box():
    info, data = grid()
    out = crop_costmap((info, data), np.eye(4), [0.0, 2.0, 0.0, 1.0])
    assert out["shape"] == [2, 4] and out["resolution"] == 0.5
    # world (0.25, 0.25) -> cell column (0.25 + 10) / 0.5 = 20, row (0.25 + 5) / 0.5 = 10
    assert out["data"][0][0] == data[10, 20] and out["data"][1][3] == data[11, 23]


def test_crop_follows_the_odom_offset_and_marks_outside_as_unknown():
    info, data = grid()
    T_world_odom = planar_transform(-1.5, 3.0, 0.0)  # odom origin at the start pose in world
    out = crop_costmap((info, data), T_world_odom, [-1.5, -1.0, 3.0, 3.5])
    assert out["data"][0][0] == data[10, 20]  # world (-1.25, 3.25) = odom (0.25, 0.25)
    far = crop_costmap((info, data), np.eye(4), [50.0, 51.0, 0.0, 1.0])
    assert np.all(np.asarray(far["data"]) == -1)


def test_params_defaults_keep_one_intervention():
    p = SubgoalTrialParams()
    assert p.max_interventions == 1 and p.kill_time < 0 and p.result == ""
