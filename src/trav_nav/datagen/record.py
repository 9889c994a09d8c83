"""`trav_nav record`: drive the simulated robot through the middle of every path once and record it.

The operator's traversal of the paper: from the headland into each path along its centre line
to the end, back out, over to the next path. Output: a recording folder
(:mod:`trav_nav.data.recording`, with the simulator's ground truth in gt_class/gt_trav for
evaluation only) and/or a rosbag with the topics of an RGB-D driver (see
:mod:`trav_nav.ros.sim_bag`), which ``trav_nav bag-to-recording`` reads like a real robot's bag.

    trav_nav record --greenhouse B --out data/greenhouse_B [--bag run.bag] [--width 320 --height 240 --rate 5 --seed 0]
                    [--look-seed 7]
"""

import logging
from dataclasses import dataclass
from typing import Callable, Optional, Protocol

from tqdm import tqdm

from ..data.recording import RecordedFrame, RecordingWriter
from ..sim.simulator import Observation, Simulator, SimulatorConfig, traversal_waypoints, waypoint_command

log = logging.getLogger(__name__)


@dataclass
class TraversalConfig:
    """Timing of a recorded traversal.

    Attributes:
        camera_rate: RGB-D frames per second [Hz]; scan_rate: laser scans [Hz];
        control_rate: odometry/tf and cmd_vel integration [Hz].
        speed: driving speed [m/s]; max_time: stop after this much sim time [s] (0 = no limit).
        headland_x: x of the turning lane in front of the paths [m].
    """

    camera_rate: float = 5.0
    scan_rate: float = 10.0
    control_rate: float = 20.0
    speed: float = 0.4
    max_time: float = 0.0
    headland_x: float = -1.0

    def __post_init__(self) -> None:
        for name in ("camera_rate", "scan_rate", "control_rate"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive")


def run_traversal(
    sim: Simulator,
    cfg: TraversalConfig,
    on_camera: Optional[Callable[[Observation], None]] = None,
    on_scan: Optional[Callable[[float, object], None]] = None,
    on_control: Optional[Callable[[Observation], None]] = None,
    progress: bool = False,
) -> int:
    """Drive the traversal; call the callbacks at their rates. Returns the number of camera frames.

    ``on_camera`` gets an observation with a frame and no scan; ``on_scan(stamp, ranges)``;
    ``on_control`` gets an observation without sensors (poses, velocities) every control step.
    """
    waypoints = traversal_waypoints(sim.scene, headland_x=cfg.headland_x)
    dt = 1.0 / cfg.control_rate
    cam_every = max(1, int(round(cfg.control_rate / cfg.camera_rate)))
    scan_every = max(1, int(round(cfg.control_rate / cfg.scan_rate)))
    target = 0
    frames = 0
    k = 0
    bar = tqdm(total=len(waypoints), desc="traversal", unit="waypoint", disable=not progress)
    # start exactly on the first waypoint, facing the path
    sim.reset(waypoints[0][0], waypoints[0][1], sim.scene.paths[0].heading)
    while True:
        x, y, _ = sim.robot.pose
        while target < len(waypoints) and (x - waypoints[target][0]) ** 2 + (y - waypoints[target][1]) ** 2 < 0.03**2:
            target += 1
            bar.update(1)
        if target >= len(waypoints) or (cfg.max_time > 0 and sim.time - sim.config.start_time >= cfg.max_time - 1e-9):
            break
        if on_control is not None:
            on_control(sim.observe(camera=False, laser=False))
        if k % scan_every == 0 and on_scan is not None:
            on_scan(sim.time, sim.scan())
        if k % cam_every == 0 and on_camera is not None:
            on_camera(sim.observe(camera=True, laser=False))
            frames += 1
        v, w = waypoint_command(sim.robot.pose, waypoints[target], speed=cfg.speed)
        event = sim.step(v, w, dt)
        if event is not None:
            log.warning("collision with %s at %.2f s during the traversal", event.part, event.stamp)
        k += 1
    bar.close()
    return frames


class TraversalSink(Protocol):
    """Where a traversal's sensor streams go besides the recording folder (e.g. a rosbag:
    :class:`trav_nav.ros.sim_bag.SimBagWriter`)."""

    def write_camera(self, obs: Observation) -> None: ...

    def write_scan(self, stamp: float, ranges) -> None: ...

    def write_odometry(self, obs: Observation) -> None: ...

    def close(self) -> None: ...


def record(
    sim_config: SimulatorConfig,
    traversal: TraversalConfig,
    out_dir: Optional[str] = None,
    sink: Optional[Callable[[Simulator], TraversalSink]] = None,
    progress: bool = True,
) -> int:
    """Record one traversal into a folder and/or a sink made from the simulator (a bag writer);
    returns the number of camera frames."""
    if out_dir is None and sink is None:
        raise ValueError("give an output folder, a sink (bag writer) or both")
    sim = Simulator(sim_config)
    writer = None
    bag = None
    try:
        if out_dir is not None:
            look = {} if sim_config.look_seed is None else dict(look_seed=sim_config.look_seed)
            source = f"trav_nav simulator, greenhouse {sim_config.greenhouse}, seed {sim_config.seed}"
            if sim_config.look_seed is not None:
                source += f", look {sim_config.look_seed}"
            writer = RecordingWriter(
                out_dir,
                sim.renderer.camera,
                sim.rig.T_base_camera,
                source=source,
                frame_ids=dict(map="odom", base="base_link", camera="camera_rgb_optical_frame"),
                greenhouse=sim_config.greenhouse,
                seed=sim_config.seed,
                **look,
            )
        if sink is not None:
            bag = sink(sim)

        def on_camera(obs: Observation) -> None:
            f = obs.frame
            if writer is not None:
                writer.add(RecordedFrame(obs.stamp, f.rgb, f.depth, obs.T_odom_base @ obs.T_base_camera, obs.T_odom_base), f.cls, f.trav)
            if bag is not None:
                bag.write_camera(obs)

        def on_scan(stamp: float, ranges) -> None:
            if bag is not None:
                bag.write_scan(stamp, ranges)

        def on_control(obs: Observation) -> None:
            if bag is not None:
                bag.write_odometry(obs)

        n = run_traversal(
            sim, traversal, on_camera, on_scan if bag is not None else None, on_control if bag is not None else None, progress
        )
        if writer is not None:
            writer.close()
        return n
    finally:
        if bag is not None:
            bag.close()
        sim.close()
