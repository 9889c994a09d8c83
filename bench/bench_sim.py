"""Simulator throughput: RGB + depth + labels per second at 320x240 and 640x480, laser scan time.

    MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa .venv/bin/python bench/bench_sim.py [--frames 60]

Targets: >= 20 fps at 320x240 and >= 10 fps at 640x480 for RGB + depth + labels
(with sensor noise) on the 2-core machine. Prints one line per measurement, with the load
average: on a shared machine wall-clock fps drop with load, CPU time per frame does not much.
"""

import argparse
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))

import numpy as np  # noqa: E402

from trav_nav.sim.render import Laser, Renderer  # noqa: E402
from trav_nav.sim.world import build_scene  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--scenes", nargs="+", default=["greenhouse_A", "greenhouse_B", "camvid", "freiburg_forest"])
    args = ap.parse_args()
    print(f"cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.2f}")
    for name in args.scenes:
        t0 = time.perf_counter()
        scene = build_scene(name, seed=0)
        build_s = time.perf_counter() - t0
        m = scene.model
        print(f"{name}: build {build_s:.2f} s, {m.ngeom} geoms, {m.nmesh} meshes, {int(m.mesh_facenum.sum())} mesh triangles")
        rng = np.random.default_rng(0)
        poses = [scene.sample_camera_pose(rng) for _ in range(args.frames)]
        for w, h in ((320, 240), (640, 480)):
            with Renderer(scene, w, h) as r:
                r.render(poses[0], rng)
                t0 = time.perf_counter()
                for T in poses:
                    r.render_exact(T)
                exact = (time.perf_counter() - t0) / len(poses)
                t0, c0 = time.perf_counter(), time.process_time()
                for T in poses:
                    r.render(T, rng)
                full = (time.perf_counter() - t0) / len(poses)
                cpu = (time.process_time() - c0) / len(poses)
            print(
                f"  {w}x{h}: {1.0 / full:6.1f} fps RGB+depth+labels with noise ({full * 1e3:.1f} ms wall, {cpu * 1e3:.1f} ms CPU "
                f"of this process), {1.0 / exact:6.1f} fps exact"
            )
        laser = Laser(scene)
        T = np.eye(4)
        T[:3, 3] = (0.0, 0.0, 0.3)
        laser.scan(T)
        n = 50
        t0 = time.perf_counter()
        for _ in range(n):
            laser.scan(T, rng)
        print(f"  laser {laser.config.num_beams} beams: {(time.perf_counter() - t0) / n * 1e3:.2f} ms per scan")
    return 0


if __name__ == "__main__":
    sys.exit(main())
