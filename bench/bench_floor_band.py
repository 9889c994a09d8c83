"""Heights of the voxel map's centroids per simulated part: the numbers behind the costmap's height
windows (config/costmap_common_params.yaml: obstacle_cloud 0.1-0.6 m, low_obstacle_cloud 0.07-0.2 m).

Drives the centre line of one path (open loop, 0.1 m/s, a frame every 0.3 s), fuses the
simulator's part ids into a voxel map with the perception node's grid, and prints, for the
voxels 0.3-2.0 m ahead of the robot and within 1 m of the path centre line (voxel-frames), the
quantiles of their centroid z per part, the share inside the floor band and how many of them lie
in the path (|y| < 0.45 m) inside the band. Then, for the safety net's foot
(:mod:`trav_nav.base.standing`), the heights of the single points (not voxels) below the
standing band in the path, 0.3-2.0 m ahead, per part: how low the leaves reach. Prints numbers,
asserts nothing.

    .venv/bin/python bench/bench_floor_band.py [--variant A] [--house-seed 1] [--path 0] [--frames 120]
"""

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from trav_nav.base.geometry import invert, transform_points  # noqa: E402
from trav_nav.base.parts import PARTS  # noqa: E402
from trav_nav.experiments.closed_loop import TrialConfig, TrialWorld  # noqa: E402
from trav_nav.experiments.map_threshold import _PartPrediction, part_map  # noqa: E402
from trav_nav.mapping.pipeline import PerceptionPipeline  # noqa: E402
from trav_nav.mapping.voxel_map import VoxelMapConfig  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", default="A", choices=("A", "B"))
    ap.add_argument("--house-seed", type=int, default=1, help="not the training house (0)")
    ap.add_argument("--path", type=int, default=0)
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--band", type=float, nargs=2, default=(0.07, 0.2), help="floor band [m]")
    args = ap.parse_args()
    period, speed, steps = 0.3, 0.1, 15
    world = TrialWorld(TrialConfig(scenario="leaves", variant=args.variant, house_seed=args.house_seed, path_index=args.path,
                                   start_offset=-0.6, start_jitter=0.0))
    parts = _PartPrediction()
    pipeline = PerceptionPipeline(parts, part_map(VoxelMapConfig()))
    samples, low_points = {}, {}
    band_bottom, foot = pipeline.map.config.standing_min_height, pipeline.map.config.foot_band()
    try:
        for k in range(args.frames):
            frame = world.render()
            parts.frame = frame
            pipeline.process(frame.rgb, frame.depth, frame.camera, frame.T_world_camera, k * period)
            snap = pipeline.map.snapshot()
            T_base_world = invert(frame.T_world_camera @ invert(world.sim.rig.T_base_camera))
            local = transform_points(T_base_world, snap.centroids)
            obs = pipeline.map.observe(frame.depth, frame.part, frame.trav.astype(np.float32), frame.camera, frame.T_world_camera)
            p_local = transform_points(T_base_world, obs.points_map)
            low = ((obs.points_map[:, 2] < band_bottom) & (p_local[:, 0] > 0.3) & (p_local[:, 0] < 2.0)
                   & (np.abs(p_local[:, 1]) < 0.45))
            for label in np.unique(obs.labels[low]):
                low_points.setdefault(int(label), []).append(obs.points_map[low & (obs.labels == label), 2])
            ahead = (local[:, 0] > 0.3) & (local[:, 0] < 2.0) & (np.abs(local[:, 1]) < 1.0)
            for label in np.unique(snap.labels[ahead]):
                m = ahead & (snap.labels == label)
                samples.setdefault(int(label), []).append(np.column_stack([snap.centroids[m, 2], np.abs(local[m, 1])]))
            for _ in range(steps):
                world.step(speed, 0.0, period / steps)
    finally:
        world.close()
    lo, hi = args.band
    print(f"greenhouse {args.variant}, house {args.house_seed}, path {args.path}, {args.frames} frames; band [{lo}, {hi}] m")
    print(f"{'part':12s} {'voxel-frames':>12s}  z quantiles 0 / 1 / 5 / 50 / 95 / 99 / 100 %        in band   in path & band")
    for label, chunks in sorted(samples.items()):
        a = np.concatenate(chunks)
        z, in_path = a[:, 0], a[:, 1] < 0.45
        band = (z >= lo) & (z <= hi)
        q = " ".join(f"{v:6.3f}" for v in np.quantile(z, [0, 0.01, 0.05, 0.5, 0.95, 0.99, 1]))
        name = getattr(PARTS[label], "name", str(PARTS[label]))
        print(f"{name:12s} {len(z):12d}  {q}   {band.mean():6.3f}   {int(np.sum(band & in_path))} of {int(in_path.sum())}")
    print(f"\npoints below the standing band ({band_bottom} m) in the path, 0.3-2.0 m ahead; the net's foot: "
          f"[{foot[0]}, {foot[1]}) m")
    print(f"{'part':12s} {'points':>9s}  z quantiles 0 / 1 / 5 / 50 / 95 %        share < 0.02 / < 0.04 / in the foot")
    for label, chunks in sorted(low_points.items()):
        z = np.concatenate(chunks)
        q = " ".join(f"{v:6.3f}" for v in np.quantile(z, [0, 0.01, 0.05, 0.5, 0.95]))
        name = getattr(PARTS[label], "name", str(PARTS[label]))
        in_foot = (z >= foot[0]) & (z < foot[1])
        print(f"{name:12s} {len(z):9d}  {q}   {np.mean(z < 0.02):6.3f} / {np.mean(z < 0.04):6.3f} / {in_foot.mean():6.3f}")


if __name__ == "__main__":
    main()
