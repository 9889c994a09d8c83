"""The closed-loop subcommands' shared map arguments (trav_nav.cli.common): --threshold,
--standing-net and --map KEY=VALUE become one VoxelMapConfig."""

import argparse

import pytest

from trav_nav.cli.common import add_map_arguments, map_overrides
from trav_nav.mapping.voxel_map import VoxelMapConfig


def _overrides(*argv):
    parser = argparse.ArgumentParser()
    add_map_arguments(parser)
    return map_overrides(parser.parse_args(list(argv)))


def test_no_map_argument_keeps_the_defaults():
    assert _overrides() == {}


def test_map_settings_take_the_field_types_and_join_the_other_flags():
    vm = _overrides("--map", "standing_foot_top=0.07", "--map", "standing_foot_points=7", "--map", "depth_resize=min",
                    "--map", "geometry_only=false", "--threshold", "0.75", "--standing-net", "on")["voxel_map"]
    assert vm == VoxelMapConfig(standing_foot_top=0.07, standing_foot_points=7, depth_resize="min", threshold=0.75)
    assert isinstance(vm.standing_foot_points, int) and isinstance(vm.standing_foot_top, float)
    assert _overrides("--map", "standing_net=off")["voxel_map"].standing_net is False
    assert _overrides("--standing-net", "off")["voxel_map"].standing_net is False


@pytest.mark.parametrize("argv, message", [
    (["--map", "standing_foot_top"], "expected KEY=VALUE"),
    (["--map", "=0.1"], "expected KEY=VALUE"),
    (["--map", "foot=0.1"], "unknown voxel map setting 'foot'"),
    (["--map", "standing_foot_points=7.5"], "standing_foot_points takes an integer, got '7.5'"),
    (["--map", "standing_foot_top=low"], "takes a number"),
    (["--map", "standing_net=maybe"], "takes true or false"),
    (["--map", "standing_foot_top=0.03"], "standing_foot_height < standing_foot_top"),  # VoxelMapConfig's own check
    (["--map", "threshold=0.6", "--threshold", "0.75"], "contradicts --threshold"),
    (["--map", "standing_net=on", "--standing-net", "off"], "contradicts --standing-net"),
])
def test_bad_map_settings_are_refused_with_the_item(argv, message):
    with pytest.raises(ValueError, match=message):
        _overrides(*argv)
