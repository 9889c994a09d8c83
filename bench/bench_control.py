"""Benchmark of the control side: the safety controller's box test and closed-loop trial speed.

Prints (not asserted):
  * SafetyController.update time for obstacle clouds of 1k / 10k / 100k points;
  * one closed-loop forward-motion trial (Greenhouse A, 7.5 m path, ground-truth perception, so
    without the network): sim seconds, frames, wall seconds, and the per-frame cost of
    rendering + mapping + control; the network's cost per frame adds to this with a bundle
    (see bench/bench_inference.py).
Run: MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa python bench/bench_control.py
"""

import time

import numpy as np

from trav_nav.control.safety import SafetyConfig, SafetyController
from trav_nav.experiments.closed_loop import GroundTruthPerception, TrialConfig, run_trial


def bench_update(n: int, repeats: int = 200) -> float:
    rng = np.random.default_rng(0)
    pts = rng.uniform([-2, -3, -0.2], [5, 3, 2.5], size=(n, 3)).astype(np.float32)
    ctrl = SafetyController(SafetyConfig())
    t0 = time.perf_counter()
    for k in range(repeats):
        ctrl.update(k * 0.05, pts, k * 0.05, True)
    return (time.perf_counter() - t0) / repeats


def main() -> None:
    for n in (1_000, 10_000, 100_000):
        print(f"safety update, {n:>7d} points: {bench_update(n) * 1e6:8.1f} us")
    cfg = TrialConfig(scenario="leaves", mode="traversability")
    t0 = time.perf_counter()
    res = run_trial(cfg, GroundTruthPerception())
    wall = time.perf_counter() - t0
    print(f"closed-loop trial (ground-truth perception): {res.sim_time:.1f} s sim, {res.frames} frames, {wall:.1f} s wall, "
          f"{wall / max(res.frames, 1) * 1e3:.1f} ms per frame (render + map + control), traversed {res.traversed}")


if __name__ == "__main__":
    main()
