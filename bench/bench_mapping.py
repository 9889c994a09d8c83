"""Benchmark of the semantic voxel map and the perception pipeline (prints numbers, asserts nothing).

1. Map update for a 640x480 depth frame: back-projection + transform, binning, Bayes update,
   pruning (with the standing-column safety net's update), both clouds; with predictions at the
   depth size (every pixel) and at the network size 480x256 (what the perception node does),
   there with the safety net on and off. Target: <= 15 ms.
2. The whole pipeline with the model bundle (``models/trav_nav_default.bundle`` if present,
   else a freshly initialised bundle in a temp file): predict, the date alignment of its
   traversability, project, integrate, clouds and PointCloud2 packing; the image -> cloud latency.
3. Memory (VmRSS) and voxel count over a long drive (default 10 simulated minutes at 10 Hz):
   the simulator core driving the greenhouse traversal, with ground-truth classes and
   traversability as the predictions (``--drive-source synthetic`` for the analytic corridor).

Timing frames come from an analytic greenhouse corridor (floor, two plant rows, posts every
3 m), ray-cast per pixel at 640x480, with a moving camera.

    .venv/bin/python bench/bench_mapping.py [--frames 60] [--drive-minutes 10] [--no-network] [--drive-source sim]
"""

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Dict, List, Tuple

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from trav_nav.base import geometry  # noqa: E402
from trav_nav.base.camera import PinholeCamera  # noqa: E402
from trav_nav.base.classes import ARTIFICIAL, GROUND, PLANT  # noqa: E402
from trav_nav.base.constants import DEFAULT_BUNDLE  # noqa: E402
from trav_nav.base.geometry import R_BODY_OPTICAL, planar_transform  # noqa: E402
from trav_nav.mapping import VoxelMap, VoxelMapConfig  # noqa: E402
from trav_nav.mapping.alignment import TraversabilityAligner  # noqa: E402


class Corridor:
    """An analytic greenhouse corridor along +x: floor z=0, plant rows at y=+-0.8 m,
    artificial posts (radius 0.05 m) at y=+-0.7 m every 3 m. Ray-cast per pixel."""

    def __init__(self, camera: PinholeCamera, seed: int = 0):
        self.camera = camera
        xr, yr = camera.ray_grid()
        self.rays_camera = np.stack([xr.ravel(), yr.ravel(), np.ones(xr.size, np.float32)], 1).astype(np.float64)
        self.rng = np.random.default_rng(seed)

    @staticmethod
    def pose(t: float, speed: float = 0.5) -> np.ndarray:
        """T_map_camera at time t [s]: driving along +x, weaving slightly, camera 0.6 m up, pitched 10 deg down."""
        T = planar_transform(speed * t, 0.15 * np.sin(0.3 * t), 0.15 * np.cos(0.3 * t), z=0.6)
        pitch = np.deg2rad(10.0)
        R_pitch = np.array([[np.cos(pitch), 0, np.sin(pitch)], [0, 1, 0], [-np.sin(pitch), 0, np.cos(pitch)]])
        T[:3, :3] = T[:3, :3] @ R_pitch @ R_BODY_OPTICAL
        return T

    def render(self, T_map_camera: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """depth (H, W) float32 [m] (0 = no return), labels (H, W) uint8, traversability (H, W) float32."""
        d = self.rays_camera @ T_map_camera[:3, :3].T  # ray directions in the map frame (z-depth scaled)
        o = T_map_camera[:3, 3]
        n = d.shape[0]
        t = np.full(n, np.inf)
        lab = np.zeros(n, np.uint8)
        with np.errstate(divide="ignore", invalid="ignore"):
            tf = -o[2] / d[:, 2]
            m = (tf > 0) & (tf < t)
            t[m], lab[m] = tf[m], GROUND
            for y0 in (-0.8, 0.8):
                tw = (y0 - o[1]) / d[:, 1]
                m = (tw > 0) & (tw < t)
                t[m], lab[m] = tw[m], PLANT
            for y0 in (-0.7, 0.7):
                x0 = 3.0 * np.round(o[0] / 3.0)
                for k in range(-1, 3):
                    cx = x0 + 3.0 * k
                    px, py = o[0] - cx, o[1] - y0
                    a = d[:, 0] ** 2 + d[:, 1] ** 2
                    b = 2 * (px * d[:, 0] + py * d[:, 1])
                    c = px * px + py * py - 0.05**2
                    disc = b * b - 4 * a * c
                    tc = (-b - np.sqrt(disc)) / (2 * a)
                    m = (disc > 0) & (tc > 0) & (tc < t)
                    t[m], lab[m] = tc[m], ARTIFICIAL
        t[~np.isfinite(t)] = 0.0
        t *= 1.0 + 0.01 * self.rng.standard_normal(n)  # 1% depth noise
        trav = np.where(lab == PLANT, self.rng.uniform(0.3, 1.0, n), np.where(lab == GROUND, 0.9, 0.05)).astype(np.float32)
        H, W = self.camera.height, self.camera.width
        return t.reshape(H, W).astype(np.float32), lab.reshape(H, W), trav.reshape(H, W)


def demo_likelihoods() -> Tuple[np.ndarray, np.ndarray]:
    """Plausible calibrated tables (80 % correct classes; traversability histograms skewed up / down)."""
    class_lik = np.full((3, 3), 0.1) + 0.7 * np.eye(3)
    bins = (np.arange(20) + 0.5) / 20
    trav_lik = np.stack([np.exp(-3 * bins), np.exp(3 * bins)])
    return class_lik, trav_lik / trav_lik.sum(1, keepdims=True)


def downsample(a: np.ndarray, w: int, h: int) -> np.ndarray:
    H, W = a.shape
    rows = ((np.arange(h) + 0.5) * H / h).astype(int)
    cols = ((np.arange(w) + 0.5) * W / w).astype(int)
    return a[rows[:, None], cols[None, :]]


def stats(values: List[float]) -> str:
    v = np.asarray(values) * 1e3
    return f"min {v.min():6.2f}  p50 {np.median(v):6.2f}  mean {v.mean():6.2f}  p95 {np.percentile(v, 95):6.2f} ms"


def bench_map_update(frames: int, pred_size: Tuple[int, int], ground_max_height: float, standing_net: bool = True) -> None:
    cam = PinholeCamera.from_fov(640, 480, 70.0)
    scene = Corridor(cam)
    renders = [scene.render(scene.pose(0.1 * i)) for i in range(frames)]
    m = VoxelMap(VoxelMapConfig(ground_max_height=ground_max_height, standing_net=standing_net), *demo_likelihoods())
    times: Dict[str, List[float]] = {k: [] for k in ("project+transform", "binning", "bayes update", "pruning", "both clouds", "total")}
    npts, nvox = [], []
    for i, (depth, lab, trav) in enumerate(renders):
        if pred_size != (640, 480):
            lab, trav = downsample(lab, *pred_size), downsample(trav, *pred_size)
        T = scene.pose(0.1 * i)
        t0 = time.perf_counter()
        obs = m.observe(depth, lab, trav, cam, T)
        t1 = time.perf_counter()
        r = m.integrate(obs)
        t2 = time.perf_counter()
        snap = m.snapshot()
        _ = (snap.obstacle_points, snap.clearing_points, snap.colours())
        t3 = time.perf_counter()
        if i < 5:  # warm-up: first-touch of the map arrays
            continue
        times["project+transform"].append(t1 - t0)
        times["binning"].append(r.time_binning_s)
        times["bayes update"].append(r.time_update_s)
        times["pruning"].append(r.time_prune_s)
        times["both clouds"].append(t3 - t2)
        times["total"].append(t3 - t0)
        npts.append(r.num_points)
        nvox.append(r.num_voxels)
    w, h = pred_size
    print(f"\n== map update, 640x480 depth, predictions at {w}x{h}, ground_max_height {ground_max_height}, "
          f"safety net {'on' if standing_net else 'off'} (pruning includes its update): "
          f"{np.mean(npts):.0f} points/frame, {np.mean(nvox):.0f} voxels in map")
    for k, v in times.items():
        print(f"  {k:18s} {stats(v)}")


def bench_pipeline(frames: int, runtime: str = "eager") -> None:
    import torch

    from trav_nav.model.bundle import init_bundle, load_bundle

    torch.set_num_threads(2)
    tmp = None
    if DEFAULT_BUNDLE.exists():
        path, what = DEFAULT_BUNDLE, f"the shipped bundle {DEFAULT_BUNDLE.relative_to(ROOT)}"
    else:
        tmp = tempfile.TemporaryDirectory()
        path = Path(tmp.name) / "init.bundle"
        init_bundle(path)
        what = "a FRESHLY INITIALISED bundle (models/trav_nav_default.bundle is missing; timing only)"
    bundle = load_bundle(path, runtime=runtime)
    meta = bundle.meta
    try:
        from trav_nav.ros.conversions import points_to_cloud

        pack = True
    except ImportError as e:  # no ROS messages here
        print(f"  (PointCloud2 packing not timed: {e})")
        pack = False
    cam = PinholeCamera.from_fov(640, 480, 70.0)
    scene = Corridor(cam, seed=1)
    cfg = VoxelMapConfig()  # the node's defaults
    m = VoxelMap(cfg, meta.class_likelihood, meta.trav_likelihood)
    # the date alignment as PerceptionPipeline runs it (timed also for a bundle without a level)
    aligner = TraversabilityAligner((bundle.trav_level or 0.0) + cfg.trav_align_offset, max(1, cfg.trav_align_window))
    rgb_table = np.array([[120, 160, 60], [180, 180, 190], [130, 100, 70]], np.uint8)
    stages = ("network (resize+fwd)", "date alignment", "project+transform", "integrate", "clouds", "PointCloud2 x3", "latency")
    times: Dict[str, List[float]] = {k: [] for k in stages}
    for i in range(frames):
        T = scene.pose(0.1 * i)
        depth, lab, _ = scene.render(T)
        rgb = rgb_table[lab]
        t0 = time.perf_counter()
        pred = bundle.predict(rgb)
        ta = time.perf_counter()
        trav, _ = aligner(pred.labels, pred.traversability)
        t1 = time.perf_counter()
        obs = m.observe(depth, pred.labels, trav, cam, T)
        t2 = time.perf_counter()
        m.integrate(obs)
        t3 = time.perf_counter()
        snap = m.snapshot()
        obst, clear, colours = snap.obstacle_points, snap.clearing_points, snap.colours()
        t4 = time.perf_counter()
        if pack:
            points_to_cloud(obst, "camera", None)
            points_to_cloud(clear, "camera", None)
            points_to_cloud(snap.centroids, "odom", None, rgb=colours, label=snap.labels, traversability=snap.p_traversable)
        t5 = time.perf_counter()
        if i < 3:
            continue
        for k, v in zip(times, (ta - t0, t1 - ta, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t5 - t0)):
            times[k].append(v)
    print(f"\n== whole pipeline at {meta.input_size[0]}x{meta.input_size[1]} network input, 640x480 RGB-D, {what}, "
          f"{bundle.runtime} runtime")
    print(f"  torch threads {torch.get_num_threads()}, {len(m)} voxels at the end")
    for k, v in times.items():
        print(f"  {k:20s} {stats(v)}")
    lat = np.mean(times["latency"])
    print(f"  -> image-to-cloud latency {lat * 1e3:.1f} ms, {1.0 / lat:.1f} Hz if frames arrive back to back")
    if tmp is not None:
        tmp.cleanup()


def rss_mib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def _sim_drive_frames(n: int, rate_hz: float):
    """Frames of the simulator core driving the greenhouse traversal (looped), with ground-truth
    classes and traversability standing in for the network (the map sees the same arrays)."""
    os.environ.setdefault("MUJOCO_GL", "osmesa")
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    from trav_nav.sim.simulator import Simulator, SimulatorConfig, traversal_waypoints, waypoint_command

    sim = Simulator(SimulatorConfig(seed=0))
    waypoints = traversal_waypoints(sim.scene)
    k = 0
    try:
        for _ in range(n):
            for _ in range(5):  # 50 Hz control between 10 Hz frames
                x, y, yaw = sim.robot.pose
                tx, ty = waypoints[k % len(waypoints)]
                if np.hypot(tx - x, ty - y) < 0.15:
                    k += 1
                v, w = waypoint_command((x, y, yaw), waypoints[k % len(waypoints)], speed=0.5)
                sim.step(v, w, 1.0 / (5 * rate_hz))
            f = sim.render_camera()
            T_odom_camera = geometry.invert(sim.T_world_odom) @ f.T_world_camera
            yield f.depth, f.cls, f.trav.astype(np.float32), f.camera, T_odom_camera
    finally:
        sim.close()


def _synthetic_drive_frames(n: int, rate_hz: float):
    cam = PinholeCamera.from_fov(640, 480, 70.0).scaled(480, 256)  # rendered directly at the prediction grid
    scene = Corridor(cam, seed=2)
    for i in range(n):
        T = scene.pose(i / rate_hz)
        depth, lab, trav = scene.render(T)
        yield depth, lab, trav, cam, T


def bench_drive(minutes: float, source: str, rate_hz: float = 10.0) -> None:
    from tqdm import tqdm

    n = int(minutes * 60 * rate_hz)
    if source == "sim":
        try:
            frames = _sim_drive_frames(n, rate_hz)
            what = "simulator core, greenhouse A traversal looped, 320x240 RGB-D, ground-truth labels as predictions"
            first = next(frames)
        except Exception as e:  # no MuJoCo / GL here
            print(f"\n(simulator unavailable: {e!r}; using the synthetic corridor)")
            source = "synthetic"
    if source == "synthetic":
        frames = _synthetic_drive_frames(n, rate_hz)
        what = "synthetic corridor, 0.5 m/s, 480x256 prediction grid"
        first = next(frames)
    m = VoxelMap(VoxelMapConfig(), *demo_likelihoods())
    print(f"\n== long drive: {minutes:g} simulated minutes at {rate_hz:g} Hz ({n} frames; {what})")
    print("  minute  voxels  map MiB  RSS MiB  update ms (mean over the minute)")
    per_minute = int(60 * rate_hz)
    upd: List[float] = []
    voxels: List[int] = []
    rss: List[float] = []

    def all_frames():
        yield first
        yield from frames

    for i, (depth, lab, trav, cam, T) in enumerate(tqdm(all_frames(), total=n, desc="drive", unit="frame", mininterval=5.0, leave=False)):
        t0 = time.perf_counter()
        m.integrate(m.observe(depth, lab, trav, cam, T))
        snap = m.snapshot()
        _ = (snap.obstacle_points, snap.clearing_points)
        upd.append(time.perf_counter() - t0)
        if (i + 1) % per_minute == 0 or i == 0:
            minute = (i + 1) / rate_hz / 60
            voxels.append(len(m))
            rss.append(rss_mib())
            tqdm.write(f"  {minute:6.1f}  {len(m):6d}  {m.nbytes / 2**20:7.2f}  {rss[-1]:7.1f}  {np.mean(upd) * 1e3:6.2f}")
            upd = []
    if len(rss) > 2:
        print(f"  RSS from minute 1 to the end: {rss[1]:.1f} -> {rss[-1]:.1f} MiB; voxels max {max(voxels)}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=60, help="frames per timing run")
    p.add_argument("--drive-minutes", type=float, default=10.0, help="simulated minutes of the long drive (0: skip)")
    p.add_argument("--no-network", action="store_true", help="skip the whole-pipeline run with the bundle")
    p.add_argument("--runtime", choices=("auto", "eager", "aoti"), default="eager",
                   help="network runtime of the whole-pipeline run (default: %(default)s; aoti compiles when missing)")
    p.add_argument("--drive-source", choices=("sim", "synthetic"), default="sim", help="frames of the long drive")
    p.add_argument("--ground-max-height", type=float, default=VoxelMapConfig().ground_max_height,
                   help="map update runs: the ground-height check [m] (inf: off, the paper's fusion; default: %(default)s)")
    args = p.parse_args()
    load = os.getloadavg()[0]
    print(f"numpy {np.__version__}, {os.cpu_count()} CPUs, load average {load:.1f} (other work inflates p50/mean; min: least disturbed)")
    bench_map_update(args.frames, (640, 480), args.ground_max_height)
    for net in (True, False):
        bench_map_update(args.frames, (480, 256), args.ground_max_height, standing_net=net)
    if not args.no_network:
        bench_pipeline(args.frames, args.runtime)
    if args.drive_minutes > 0:
        bench_drive(args.drive_minutes, args.drive_source)
    print(f"\nload average at the end {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
