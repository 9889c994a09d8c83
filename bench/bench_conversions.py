"""Benchmark of trav_nav.ros.conversions: depth image -> points and a 300k-point cloud both ways.

Prints the median wall time [ms] over repeats (after warm-up) of:
  (a) a 640x480 depth Image (16UC1 mm, and 32FC1 m) -> depth_to_metres -> PinholeCamera.backproject
      -> (N, 3) float32 points in the optical frame;
  (b) 300k points with rgb, label and traversability -> points_to_cloud, and cloud_to_points back.

Run: .venv/bin/python bench/bench_conversions.py [--repeats 50]
"""

import argparse
import os
import time

import numpy as np

from trav_nav.base.camera import PinholeCamera
from trav_nav.ros.conversions import cloud_to_points, depth_to_metres, metres_to_depth, points_to_cloud


def _median_ms(fn, repeats, warmup=3):
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times)), 1e3 * float(np.percentile(times, 90))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args()
    rng = np.random.default_rng(0)

    camera = PinholeCamera.from_fov(640, 480, 70.0)
    depth_m = rng.uniform(0.3, 6.0, size=(480, 640)).astype(np.float32)
    depth_m[rng.uniform(size=depth_m.shape) < 0.1] = np.nan  # 10 % invalid
    rows = []
    for encoding in ("16UC1", "32FC1"):
        msg = metres_to_depth(depth_m, encoding, frame_id="camera_optical")

        def depth_to_points(msg=msg):
            points, _ = camera.backproject(depth_to_metres(msg))
            return points

        n = depth_to_points().shape[0]
        rows.append((f"640x480 {encoding} Image -> metres -> ({n}, 3) float32 points", *_median_ms(depth_to_points, args.repeats)))
        only_metres = _median_ms(lambda msg=msg: depth_to_metres(msg), args.repeats)
        rows.append((f"  of which {encoding} Image -> (480, 640) float32 metres", *only_metres))

    n = 300_000
    points = rng.normal(scale=5.0, size=(n, 3)).astype(np.float32)
    rgb = rng.integers(0, 256, size=(n, 3), dtype=np.uint8)
    label = rng.integers(0, 4, size=n, dtype=np.uint8)
    trav = rng.uniform(size=n).astype(np.float32)

    def to_cloud():
        return points_to_cloud(points, frame_id="map", rgb=rgb, label=label, traversability=trav)

    cloud = to_cloud()
    rows.append((f"{n // 1000}k points + rgb, label, traversability -> PointCloud2", *_median_ms(to_cloud, args.repeats)))
    rows.append((f"PointCloud2 ({cloud.point_step} B/point) -> points + extras", *_median_ms(lambda: cloud_to_points(cloud), args.repeats)))
    rows.append(("PointCloud2 -> points + extras, skip_nans", *_median_ms(lambda: cloud_to_points(cloud, skip_nans=True), args.repeats)))

    malloc = "set" if os.environ.get("MALLOC_MMAP_THRESHOLD_") else "not set (first-touch page faults count; see DESIGN.md)"
    print(f"numpy {np.__version__}, {os.cpu_count()} CPUs, MALLOC_MMAP_THRESHOLD_ {malloc}")
    width = max(len(r[0]) for r in rows)
    print(f"{'conversion':<{width}}  median ms  p90 ms   (repeats {args.repeats})")
    for name, med, p90 in rows:
        print(f"{name:<{width}}  {med:9.2f}  {p90:6.2f}")


if __name__ == "__main__":
    main()
