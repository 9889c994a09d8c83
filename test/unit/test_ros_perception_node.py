"""The perception node's ROS-free parts: the frame mailbox, the map configuration, the default bundle."""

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


def test_the_voxel_map_config_is_the_embedded_one_with_the_bundle_s_counts_and_the_node_s_threshold():
    vm = VoxelMapConfig(standing_net=False, standing_min_height=0.05, standing_max_height=0.45, ground_max_height=0.3)
    cfg = PerceptionParams(voxel_map=vm, threshold=0.6).map_config(0.75, 4, 10)
    assert cfg == dataclasses.replace(vm, threshold=0.6, num_classes=4, trav_bins=10)
    assert PerceptionParams(threshold=-1.0).map_config(0.75, 3, 20).threshold == 0.75  # negative: the bundle's
    assert PerceptionParams().map_config(0.75, 3, 20) == VoxelMapConfig(num_classes=3, trav_bins=20)  # the map's defaults
    assert PerceptionParams().voxel_map.standing_net is True  # the safety net is on unless switched off
    with pytest.raises(ValueError, match="threshold must be in"):
        PerceptionParams(threshold=1.5).map_config(0.75, 3, 20)


def test_the_bundle_defaults_to_the_shipped_one():
    from trav_nav.base.constants import DEFAULT_BUNDLE, DEFAULT_BUNDLE_NAME
    from trav_nav.ros.perception_node import default_bundle_path

    path = default_bundle_path()
    assert path == DEFAULT_BUNDLE or str(path).endswith(DEFAULT_BUNDLE_NAME)
