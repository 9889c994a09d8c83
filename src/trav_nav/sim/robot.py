"""A differential-drive robot with a rectangular body that collides with non-traversable geometry.

The body is the scene's free-floating robot box (``Scene.robot_geom``, invisible to camera and laser). It
collides only with geoms that are obstacles (stems, fruit trusses, posts, pipes, walls, crates,
hoses, trunks, cars...); leaves, branches, grass and the ground never collide. A step that would
make the body penetrate an obstacle is not taken: the robot stops and a :class:`CollisionEvent`
reports what it hit.
"""

import math
from dataclasses import dataclass
from typing import List, Optional, Tuple

import mujoco
import numpy as np

from ..base.geometry import planar_transform
from ..base.parts import PARTS
from .scene import Scene


@dataclass
class RobotConfig:
    """Body and drive limits.

    Attributes:
        length, width, height: body box [m] (x, y, z in base_link); the paper's robot is about
            0.5 m wide, which fits the 1 m greenhouse paths.
        clearance: height of the body's underside above the floor [m].
        max_v: |linear velocity| limit [m/s]; max_w: |angular velocity| limit [rad/s].
        max_acc: linear acceleration limit [m/s^2]; max_alpha: angular [rad/s^2].
        substep: longest integration/collision step [s].
    """

    length: float = 0.6
    width: float = 0.5
    height: float = 0.5
    clearance: float = 0.04
    max_v: float = 0.8
    max_w: float = 1.5
    max_acc: float = 1.5
    max_alpha: float = 4.0
    substep: float = 0.02

    def __post_init__(self) -> None:
        if min(self.length, self.width, self.height) <= 0:
            raise ValueError(f"robot body sizes must be positive, got {self.length}x{self.width}x{self.height}")
        if self.substep <= 0:
            raise ValueError("substep must be positive")


@dataclass
class CollisionEvent:
    """The robot's body touched an obstacle and stopped.

    Attributes:
        stamp: sim time [s]; part: part name of the obstacle (e.g. "post", "stem");
        position: (3,) float64 contact point in the world frame [m]; geom: MuJoCo geom id.
    """

    stamp: float
    part: str
    position: np.ndarray
    geom: int

    def as_dict(self) -> dict:
        return dict(stamp=self.stamp, part=self.part, position=[float(v) for v in self.position], geom=int(self.geom))


class DiffDriveRobot:
    """Planar pose (x, y, yaw) in the world, integrated from (v, omega) commands with limits."""

    def __init__(self, scene: Scene, config: Optional[RobotConfig] = None, x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> None:
        self.scene = scene
        self.config = config if config is not None else RobotConfig()
        self.x, self.y, self.yaw = float(x), float(y), float(yaw)
        self.v = 0.0
        self.w = 0.0
        self.in_collision = False
        self.distance = 0.0  #: path length driven [m]
        self._resize_body()

    def _resize_body(self) -> None:
        m = self.scene.model
        g = self.scene.robot_geom
        c = self.config
        half = np.array([c.length / 2, c.width / 2, c.height / 2])
        m.geom_size[g] = half
        m.geom_rbound[g] = float(np.linalg.norm(half))
        m.geom_aabb[g] = np.concatenate([np.zeros(3), half])
        m.geom_margin[g] = 0.0

    @property
    def pose(self) -> Tuple[float, float, float]:
        return self.x, self.y, self.yaw

    @property
    def T_world_base(self) -> np.ndarray:
        """(4, 4) base_link (centre of the footprint on the floor, x forward) in the world."""
        return planar_transform(self.x, self.y, self.yaw)

    def set_pose(self, x: float, y: float, yaw: float) -> None:
        self.x, self.y, self.yaw = float(x), float(y), float(yaw)
        self.v = self.w = 0.0

    def contacts(self, x: float, y: float, yaw: float) -> List[Tuple[int, np.ndarray, float]]:
        """Obstacle contacts of the body at pose (x, y, yaw): (geom id, world point, penetration [m])."""
        m, d = self.scene.model, self.scene.data
        adr = m.jnt_qposadr[m.body_jntadr[self.scene.robot_body]]
        c = self.config
        d.qpos[adr : adr + 3] = (x, y, c.clearance + c.height / 2)
        d.qpos[adr + 3 : adr + 7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        g = self.scene.robot_geom
        out = []
        for i in range(d.ncon):
            con = d.contact[i]
            if con.dist >= 0:
                continue
            other = con.geom2 if con.geom1 == g else con.geom1 if con.geom2 == g else -1
            if other >= 0:
                out.append((int(other), np.array(con.pos, dtype=np.float64), float(-con.dist)))
        return out

    def step(self, v_cmd: float, w_cmd: float, dt: float, stamp: float = 0.0) -> Optional[CollisionEvent]:
        """Advance ``dt`` [s] towards the commanded (v [m/s], omega [rad/s]).

        Returns the collision event if the robot was blocked by an obstacle during this step
        (it then stands still, touching it), else None. Non-finite commands count as zero.
        """
        if dt < 0:
            raise ValueError(f"dt must be >= 0, got {dt}")
        c = self.config
        v_cmd = float(np.clip(v_cmd if math.isfinite(v_cmd) else 0.0, -c.max_v, c.max_v))
        w_cmd = float(np.clip(w_cmd if math.isfinite(w_cmd) else 0.0, -c.max_w, c.max_w))
        n = max(1, int(math.ceil(dt / c.substep - 1e-9)))
        h = dt / n
        event = None
        blocked = False
        for k in range(n):
            self.v += float(np.clip(v_cmd - self.v, -c.max_acc * h, c.max_acc * h))
            self.w += float(np.clip(w_cmd - self.w, -c.max_alpha * h, c.max_alpha * h))
            if self.v == 0.0 and self.w == 0.0:
                continue
            x, y, yaw = _integrate(self.x, self.y, self.yaw, self.v, self.w, h)
            hits = self.contacts(x, y, yaw)
            if hits:
                geom, pos, _ = max(hits, key=lambda t: t[2])
                if event is None:
                    part = PARTS[int(self.scene.geom_part[geom])].name
                    event = CollisionEvent(stamp=float(stamp) - dt + (k + 1) * h, part=part, position=pos, geom=geom)
                self.v = self.w = 0.0
                blocked = True
                continue
            self.distance += abs(self.v) * h
            self.x, self.y, self.yaw = x, y, _wrap(yaw)
        self.in_collision = blocked
        return event


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _integrate(x: float, y: float, yaw: float, v: float, w: float, h: float) -> Tuple[float, float, float]:
    """Exact unicycle integration over ``h`` seconds."""
    if abs(w) < 1e-9:
        return x + v * h * math.cos(yaw), y + v * h * math.sin(yaw), yaw
    r = v / w
    yaw2 = yaw + w * h
    return x + r * (math.sin(yaw2) - math.sin(yaw)), y - r * (math.cos(yaw2) - math.cos(yaw)), yaw2
