"""The simulator: a scene, a differential-drive robot, its RGB-D camera and laser, and sim time.

Frames (REP-105): ``world`` is the scene frame; ``odom`` is fixed at the robot's start pose
(odometry is exact, so ``T_world_odom`` stays constant); ``base_link`` is the robot's footprint
centre. Everything is deterministic for a given seed: sensor noise comes from one
``np.random.Generator`` seeded by ``SimulatorConfig.seed``.
"""

import math
from dataclasses import dataclass, field
from typing import List, Optional, Tuple

import numpy as np

from ..base.geometry import invert
from .greenhouse import GreenhouseConfig, build_greenhouse
from .render import Laser, LaserConfig, Renderer, SensorRig, SimFrame
from .robot import CollisionEvent, DiffDriveRobot, RobotConfig
from .scene import Obstacle, Scene
from .unseen import UnseenObject


@dataclass
class SimulatorConfig:
    """Everything that defines a simulation run.

    Attributes:
        seed: scene and noise seed.
        greenhouse: "A" or "B".
        num_paths, path_length, path_width, path_coverage: passed to :class:`GreenhouseConfig`
            (None = default).
        obstacles: extra obstacles (e.g. a post in a path).
        unseen_objects: objects no training data shows (:mod:`trav_nav.sim.unseen`).
        look_seed: None: the default look of the house; an int: another look drawn from it
            (see :class:`GreenhouseConfig`).
        start_path: index of the path the robot starts on; start_offset: along-path start
            position [m] (negative: before the path entry, on the headland).
        rig, robot, laser: sensor rig (image size, mounts, noise), body/drive limits, laser.
        noise: add sensor noise (False: exact images and ranges).
        start_time: sim time at the start [s].
    """

    seed: int = 0
    greenhouse: str = "A"
    num_paths: int = 3
    path_length: float = 7.5
    path_width: float = 1.0
    path_coverage: Optional[float] = None
    obstacles: List[Obstacle] = field(default_factory=list)
    unseen_objects: List[UnseenObject] = field(default_factory=list)
    look_seed: Optional[int] = None
    start_path: int = 0
    start_offset: float = -0.8
    rig: SensorRig = field(default_factory=SensorRig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    laser: LaserConfig = field(default_factory=LaserConfig)
    noise: bool = True
    start_time: float = 1.0  #: sim time at the start [s] (stamps of 0 mean "latest" to tf)

    def greenhouse_config(self) -> GreenhouseConfig:
        return GreenhouseConfig(
            seed=self.seed,
            variant=self.greenhouse,
            num_paths=self.num_paths,
            path_length=self.path_length,
            path_width=self.path_width,
            path_coverage=self.path_coverage,
            obstacles=list(self.obstacles),
            unseen_objects=list(self.unseen_objects),
            look_seed=self.look_seed,
        )


@dataclass
class Observation:
    """What the robot's sensors report at one instant.

    Attributes:
        stamp: sim time [s].
        frame: camera frame (None if not requested); ``frame.T_world_camera`` is ground truth.
        scan: (N,) float32 laser ranges [m] (+inf: no return), None if not requested.
        T_odom_base: (4, 4) base_link in odom (exact odometry).
        T_world_base: (4, 4) ground-truth base_link in the world.
        T_world_odom: (4, 4) odom in the world (the start pose).
        T_base_camera: (4, 4) camera optical frame in base_link.
        T_base_laser: (4, 4) laser frame in base_link.
        v, w: the robot's actual linear [m/s] and angular [rad/s] velocity.
    """

    stamp: float
    frame: Optional[SimFrame]
    scan: Optional[np.ndarray]
    T_odom_base: np.ndarray
    T_world_base: np.ndarray
    T_world_odom: np.ndarray
    T_base_camera: np.ndarray
    T_base_laser: np.ndarray
    v: float
    w: float


class Simulator:
    """Greenhouse + robot + RGB-D camera + laser. Call :meth:`close` when done (frees OpenGL).

    Args:
        config: the run's configuration.
        scene: an already built scene to use instead of building one from ``config``.
    """

    def __init__(self, config: Optional[SimulatorConfig] = None, scene: Optional[Scene] = None) -> None:
        self.config = config if config is not None else SimulatorConfig()
        cfg = self.config
        self.scene = scene if scene is not None else build_greenhouse(cfg.greenhouse_config())
        if not 0 <= cfg.start_path < len(self.scene.paths):
            raise ValueError(f"start_path {cfg.start_path} out of range: the scene has {len(self.scene.paths)} paths")
        path = self.scene.paths[cfg.start_path]
        p = path.point(cfg.start_offset)
        self.robot = DiffDriveRobot(self.scene, cfg.robot, float(p[0]), float(p[1]), path.heading)
        self.T_world_odom = self.robot.T_world_base
        self.rig = cfg.rig
        self.renderer = Renderer(
            self.scene, cfg.rig.width, cfg.rig.height, cfg.rig.camera, depth_noise=cfg.rig.depth_noise, image_noise=cfg.rig.image_noise
        )
        self.laser = Laser(self.scene, cfg.laser)
        self.rng = np.random.default_rng([cfg.seed, 1234])
        self.time = float(cfg.start_time)
        self.events: List[CollisionEvent] = []

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self) -> "Simulator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ dynamics
    def reset(self, x: float, y: float, yaw: float) -> None:
        """Place the robot (world frame); odom restarts at this pose."""
        self.robot.set_pose(x, y, yaw)
        self.T_world_odom = self.robot.T_world_base

    def teleport(self, x: float, y: float, yaw: float) -> None:
        """Carry the robot to a world pose, as a person lifting it would; odom keeps its frame, so
        the next odom pose jumps there (a map built in odom stays true to the world). Raises
        ValueError where the body would touch an obstacle at that pose."""
        if self.robot.contacts(float(x), float(y), float(yaw)):
            self.robot.contacts(self.robot.x, self.robot.y, self.robot.yaw)  # the body model back where the robot is
            raise ValueError(f"cannot place the robot at ({x:.2f}, {y:.2f}, yaw {yaw:.2f}): its body would touch an obstacle")
        self.robot.set_pose(x, y, yaw)

    def step(self, cmd_v: float, cmd_w: float, dt: float) -> Optional[CollisionEvent]:
        """Advance sim time by ``dt`` [s] under cmd_vel (v [m/s], omega [rad/s]); returns a collision event or None."""
        self.time += dt
        event = self.robot.step(cmd_v, cmd_w, dt, stamp=self.time)
        if event is not None:
            self.events.append(event)
        return event

    # ------------------------------------------------------------------ sensors
    @property
    def T_world_base(self) -> np.ndarray:
        return self.robot.T_world_base

    @property
    def T_odom_base(self) -> np.ndarray:
        return invert(self.T_world_odom) @ self.robot.T_world_base

    def render_camera(self) -> SimFrame:
        T_world_camera = self.robot.T_world_base @ self.rig.T_base_camera
        return self.renderer.render(T_world_camera, self.rng if self.config.noise else None, stamp=self.time)

    def scan(self) -> np.ndarray:
        """(N,) float32 laser ranges [m] at the current pose (+inf: no return)."""
        return self.laser.scan(self.robot.T_world_base @ self.rig.T_base_laser, self.rng if self.config.noise else None)

    def observe(self, camera: bool = True, laser: bool = True) -> Observation:
        return Observation(
            stamp=self.time,
            frame=self.render_camera() if camera else None,
            scan=self.scan() if laser else None,
            T_odom_base=self.T_odom_base,
            T_world_base=self.robot.T_world_base,
            T_world_odom=self.T_world_odom.copy(),
            T_base_camera=self.rig.T_base_camera,
            T_base_laser=self.rig.T_base_laser,
            v=self.robot.v,
            w=self.robot.w,
        )


def traversal_waypoints(scene: Scene, headland_x: float = -1.0, turn_margin: float = 0.45) -> List[Tuple[float, float]]:
    """World (x, y) waypoints of one traversal: into each path along its centre line to its end,
    back out to the headland, over to the next path (as an operator drives a greenhouse)."""
    points: List[Tuple[float, float]] = []
    for path in scene.paths:
        y = float(path.start[1])
        points.append((headland_x, y))
        end = path.point(path.length - turn_margin)
        points.append((float(end[0]), float(end[1])))
        points.append((headland_x, y))
    return points


def waypoint_command(
    pose: Tuple[float, float, float], target: Tuple[float, float], speed: float = 0.4, turn_in_place: float = 0.25, k_heading: float = 2.0
) -> Tuple[float, float]:
    """(v [m/s], omega [rad/s]) towards ``target``: turn in place first if the heading error is large."""
    rx, ry, ryaw = pose
    err = math.atan2(target[1] - ry, target[0] - rx) - ryaw
    err = (err + math.pi) % (2 * math.pi) - math.pi
    dist = math.hypot(target[0] - rx, target[1] - ry)
    w = float(np.clip(k_heading * err, -1.0, 1.0))
    if abs(err) > turn_in_place:
        return 0.0, w
    return min(speed, 1.5 * dist + 0.05), w
