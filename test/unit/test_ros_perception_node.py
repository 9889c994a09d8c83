"""The perception node's ROS-free parts: the frame mailbox and the map configuration."""

import dataclasses
import threading

import pytest

pytest.importorskip("rospy")

from trav_nav.mapping.voxel_map import VoxelMapConfig  # noqa: E402
from trav_nav.ros.perception_node import LatestOnly, PerceptionParams  # noqa: E402


def test_mailbox_keeps_the_newest_item_and_counts_the_replaced_ones():
    box = LatestOnly()
    assert box.put(1) is False
    assert box.put(2) is True and box.put(3) is True  # 1 and 2 were never taken
    assert box.take(0.0) == 3
    assert box.take(0.0) is None  # nothing new: no item twice
    assert box.put(4) is False
    assert box.counts() == (4, 2)
    assert box.counts() == (0, 0)  # restarted
    assert box.take(0.0) == 4


def test_mailbox_wakes_a_waiting_worker():
    box = LatestOnly()
    got = []
    worker = threading.Thread(target=lambda: got.append(box.take(5.0)))
    worker.start()
    box.put("pair")
    worker.join(5.0)
    assert got == ["pair"]


def test_every_map_field_the_node_declares_reaches_the_voxel_map():
    params = PerceptionParams(standing_net=False, standing_min_height=0.05, standing_max_height=0.45, ground_max_height=0.3)
    cfg = params.map_config(0.75, 3, 20)
    assert (cfg.standing_net, cfg.standing_min_height, cfg.standing_max_height, cfg.ground_max_height) == (False, 0.05, 0.45, 0.3)
    shared = {f.name for f in dataclasses.fields(PerceptionParams)} & {f.name for f in dataclasses.fields(VoxelMapConfig)}
    default = PerceptionParams().map_config(0.75, 3, 20)
    for name in shared - {"threshold"}:
        assert getattr(default, name) == getattr(PerceptionParams(), name), name
    assert PerceptionParams().standing_net is True  # the safety net is on unless switched off
