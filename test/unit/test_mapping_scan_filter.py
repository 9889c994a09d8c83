"""Traversability-aware laser filter: which returns are dropped."""

import numpy as np
import pytest

from trav_nav.mapping.scan_filter import ScanFilterConfig, TraversableScanFilter

CFG = ScanFilterConfig(cell_size=0.1, band_min=0.1, band_max=0.6, memory=10.0)


def _pts(xy, z=0.3):
    xy = np.asarray(xy, float).reshape(-1, 2)
    return np.column_stack([xy, np.full(len(xy), z)])


def test_returns_on_traversable_cells_are_dropped_obstacles_and_unseen_kept():
    f = TraversableScanFilter(CFG)
    f.update(0.0, free_points=_pts([[1.05, 0.05], [1.15, 0.05]]), obstacle_points=_pts([[2.05, 0.05]]))
    ends = np.array([[1.02, 0.08], [1.18, 0.01], [2.04, 0.02], [5.0, 5.0]])
    assert f.traversable(1.0, ends).tolist() == [True, True, False, False]


def test_unseen_cell_takes_a_free_neighbourhood_but_not_one_with_an_obstacle():
    f = TraversableScanFilter(CFG)
    f.update(0.0, _pts([[1.05, 0.05], [1.05, 0.15]]), np.zeros((0, 3)))
    assert f.traversable(0.0, np.array([[1.15, 0.15]])).tolist() == [True]  # unseen, neighbours free
    f.update(0.5, np.zeros((0, 3)), _pts([[1.25, 0.25]]))  # an obstacle next to that cell
    assert f.traversable(0.5, np.array([[1.15, 0.15]])).tolist() == [False]
    assert f.traversable(0.5, np.array([[1.05, 0.05]])).tolist() == [True]  # its own cell decides


def test_latest_observation_of_a_cell_wins():
    f = TraversableScanFilter(CFG)
    f.update(0.0, _pts([[1.05, 0.05]]), np.zeros((0, 3)))
    f.update(1.0, np.zeros((0, 3)), _pts([[1.05, 0.05]]))  # now seen as an obstacle
    assert not f.traversable(1.0, np.array([[1.05, 0.05]]))[0]
    f.update(2.0, _pts([[1.05, 0.05]]), np.zeros((0, 3)))  # and free again
    assert f.traversable(2.0, np.array([[1.05, 0.05]]))[0]


def test_points_outside_the_height_band_are_ignored():
    f = TraversableScanFilter(CFG)
    f.update(0.0, _pts([[1.05, 0.05]], z=0.0), _pts([[2.05, 0.05]], z=1.5))  # ground, something high
    assert len(f) == 0
    assert not f.traversable(0.0, np.array([[1.05, 0.05]]))[0]


def test_memory_expires_and_clock_jump_resets():
    f = TraversableScanFilter(CFG)
    f.update(0.0, _pts([[1.05, 0.05]]), np.zeros((0, 3)))
    assert f.traversable(10.0, np.array([[1.05, 0.05]]))[0]
    assert not f.traversable(10.5, np.array([[1.05, 0.05]]))[0]
    f.update(20.0, np.zeros((0, 3)), np.zeros((0, 3)))
    assert len(f) == 0  # forgotten
    f.update(21.0, _pts([[1.05, 0.05]]), np.zeros((0, 3)))
    f.update(3.0, np.zeros((0, 3)), np.zeros((0, 3)))  # time jumped back: memory reset
    assert len(f) == 0


def test_filter_ranges_sets_nan_only_on_finite_returns():
    f = TraversableScanFilter(CFG)
    f.update(0.0, _pts([[1.05, 0.05]]), np.zeros((0, 3)))
    ranges = np.array([1.0, np.inf, np.nan, 2.0], np.float32)
    ends = np.array([[1.05, 0.05], [1.05, 0.05], [1.05, 0.05], [2.0, 0.0]])
    out = f.filter_ranges(0.0, ranges, ends)
    assert np.isnan(out[0]) and np.isposinf(out[1]) and np.isnan(out[2]) and out[3] == 2.0
    assert ranges[0] == 1.0  # input untouched


def test_invalid_config_raises():
    with pytest.raises(ValueError, match="band_min"):
        TraversableScanFilter(ScanFilterConfig(band_min=0.5, band_max=0.2))


def test_in_the_simulator_leaf_returns_are_dropped_and_post_returns_kept():
    """Drive 1.5 m into a Greenhouse A path (ground-truth perception) towards a post."""
    from trav_nav.base.geometry import transform_points
    from trav_nav.base.parts import PART_IDS
    from trav_nav.experiments.closed_loop import GroundTruthPerception
    from trav_nav.mapping.pipeline import PerceptionPipeline
    from trav_nav.mapping.voxel_map import VoxelMap, VoxelMapConfig
    from trav_nav.sim.scene import Obstacle
    from trav_nav.sim.simulator import Simulator, SimulatorConfig

    sim = Simulator(SimulatorConfig(greenhouse="A", obstacles=[Obstacle("post", x=1.4, y=0.0)]))
    try:
        gt = GroundTruthPerception()
        pipe = PerceptionPipeline(gt, VoxelMap(VoxelMapConfig(), gt.class_likelihood, gt.trav_likelihood), clouds_in_camera_frame=False)
        filt = TraversableScanFilter()
        counts = {"leaf": [0, 0], "post": [0, 0]}  # [kept, dropped] returns within 1 m in the path corridor
        t = 0.0
        for _ in range(int(15.0 / 0.2)):
            frame = sim.render_camera()
            gt.set_frame(frame)
            out = pipe.process(frame.rgb, frame.depth, frame.camera, frame.T_world_camera, t)
            filt.update(t, out.clearing_points, out.obstacle_points)
            T = sim.robot.T_world_base @ sim.rig.T_base_laser
            parts = sim.laser.hit_parts(T)
            r = sim.laser.scan(T)
            a = sim.laser.config.angles
            rr = np.where(np.isfinite(r), r, 0.0)
            ends = transform_points(T, np.column_stack([rr * np.cos(a), rr * np.sin(a), np.zeros_like(a)]))
            dropped = np.isnan(filt.filter_ranges(t, r, ends))
            near = np.isfinite(r) & (r < 1.0) & (np.abs(ends[:, 1]) < 0.35)
            for name in counts:
                m = near & (parts == PART_IDS[name])
                counts[name][0] += int(np.count_nonzero(m & ~dropped))
                counts[name][1] += int(np.count_nonzero(m & dropped))
            sim.step(0.1, 0.0, 0.2)
            t += 0.2
    finally:
        sim.close()
    leaf_kept, leaf_dropped = counts["leaf"]
    post_kept, post_dropped = counts["post"]
    assert leaf_kept + leaf_dropped > 100 and post_kept > 20
    assert leaf_dropped > 0.7 * (leaf_kept + leaf_dropped)  # 79 % here; 93 % over a 4 m drive
    assert post_dropped == 0
