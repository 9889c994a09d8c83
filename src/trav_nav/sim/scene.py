"""The compiled simulator scene: MuJoCo model, geom -> part table, paths and obstacles."""

from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import mujoco
import numpy as np

from ..base.parts import PART_IDS, PART_TO_CLASS, PART_TO_TRAVERSABLE
from .mjcf import ROBOT_GROUP, geom_part_table
from .unseen import UnseenObject


@dataclass(frozen=True)
class Obstacle:
    """An extra obstacle placed into a scene (e.g. a post in the middle of a path).

    Attributes:
        kind: "post" (vertical cylinder, part post), "crate" (box, part crate) or
            "pipe" (horizontal cylinder along x, part pipe).
        x, y: world position of its centre on the floor [m].
        size: post/pipe radius or crate half side [m].
        height: post/crate height [m]; for a pipe its length [m].
        yaw: rotation about +z [rad].
    """

    kind: str = "post"
    x: float = 0.0
    y: float = 0.0
    size: float = 0.05
    height: float = 1.5
    yaw: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("post", "crate", "pipe"):
            raise ValueError(f"obstacle kind must be 'post', 'crate' or 'pipe', got {self.kind!r}")
        if not (self.size > 0 and self.height > 0):
            raise ValueError(f"obstacle size and height must be positive, got {self.size}, {self.height}")


@dataclass(frozen=True)
class PathSegment:
    """The centre line of a straight path on the floor (z = 0) in the world frame.

    Attributes:
        start, end: (3,) float64 world points [m].
        width: free floor width of the path [m].
    """

    start: np.ndarray
    end: np.ndarray
    width: float

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.end[:2] - self.start[:2]))

    @property
    def heading(self) -> float:
        """Yaw [rad] of the direction start -> end."""
        d = self.end - self.start
        return float(np.arctan2(d[1], d[0]))

    def point(self, s: float) -> np.ndarray:
        """(3,) world point at arc length ``s`` [m] from the start."""
        return self.start + (self.end - self.start) * (s / max(self.length, 1e-9))


@dataclass
class Scene:
    """A compiled procedural scene.

    Attributes:
        name: "greenhouse_A", "greenhouse_B", "camvid", "cityscapes", "freiburg_forest".
        xml: the MJCF text; ``assets`` the texture files it names (file name -> bytes).
        model: compiled ``mujoco.MjModel``; ``data`` a ``mujoco.MjData`` after ``mj_forward``.
        geom_part: (ngeom,) uint8 part id of every geom (robot body: void).
        background_part: part id of pixels where no geom is hit (sky outdoors, void indoors).
        paths: straight paths (greenhouse: one per path between rows; sources: road / trail).
        obstacles: the extra obstacles that were placed.
        unseen_objects: the unseen objects that were placed (part ``unseen``; their world
            footprints: ``[o.footprint() for o in scene.unseen_objects]``).
        bounds: (xmin, ymin, xmax, ymax) of the floor [m].
        robot_body: body id of the robot (a free body, posed kinematically); robot_geom: geom id of its box (visual group 3,
            never rendered, excluded from laser rays).
        camera_height: (min, max) camera height [m] used when sampling random views.
    """

    name: str
    xml: str
    assets: Dict[str, bytes]
    model: mujoco.MjModel
    data: mujoco.MjData
    geom_part: np.ndarray
    background_part: int
    paths: List[PathSegment]
    obstacles: List[Obstacle]
    bounds: Tuple[float, float, float, float]
    robot_body: int
    robot_geom: int
    camera_height: Tuple[float, float] = (0.6, 0.8)
    camera_sampler: Optional[Callable[[np.random.Generator], np.ndarray]] = field(default=None, repr=False)
    unseen_objects: List[UnseenObject] = field(default_factory=list)

    @property
    def geom_class(self) -> np.ndarray:
        """(ngeom,) uint8 trav_nav class of every geom."""
        return PART_TO_CLASS[self.geom_part]

    @property
    def geom_traversable(self) -> np.ndarray:
        """(ngeom,) bool ground-truth traversability of every geom."""
        return PART_TO_TRAVERSABLE[self.geom_part].astype(bool)

    @property
    def colliding_geoms(self) -> np.ndarray:
        """(K,) int geom ids the robot body can collide with."""
        return np.flatnonzero(self.model.geom_conaffinity != 0)

    def sample_camera_pose(self, rng: np.random.Generator) -> np.ndarray:
        """A random, plausible (4, 4) T_world_camera (optical frame) for unlabeled/labeled image sampling."""
        if self.camera_sampler is None:
            raise ValueError(f"scene {self.name} has no camera sampler")
        return self.camera_sampler(rng)


def compile_scene(
    name: str,
    xml: str,
    assets: Dict[str, bytes],
    background_part: str,
    paths: List[PathSegment],
    obstacles: List[Obstacle],
    bounds: Tuple[float, float, float, float],
    camera_height: Tuple[float, float],
    camera_sampler: Optional[Callable[[np.random.Generator], np.ndarray]] = None,
    unseen_objects: Sequence[UnseenObject] = (),
) -> Scene:
    """Compile MJCF text into a :class:`Scene` (raises ``ValueError`` with MuJoCo's message)."""
    try:
        model = mujoco.MjModel.from_xml_string(xml, assets)
    except Exception as exc:  # mujoco raises ValueError; keep the scene name in the message
        raise ValueError(f"scene {name}: MuJoCo could not compile the model: {exc}") from exc
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    robot_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "robot")
    robot_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "robot_body")
    assert model.geom_group[robot_geom] == ROBOT_GROUP
    return Scene(
        name=name,
        xml=xml,
        assets=assets,
        model=model,
        data=data,
        geom_part=geom_part_table(model),
        background_part=PART_IDS[background_part],
        paths=paths,
        obstacles=list(obstacles),
        bounds=bounds,
        robot_body=robot_body,
        robot_geom=robot_geom,
        camera_height=camera_height,
        camera_sampler=camera_sampler,
        unseen_objects=list(unseen_objects),
    )


def look_pose(position, yaw: float, pitch: float = 0.0, roll: float = 0.0) -> np.ndarray:
    """(4, 4) T_world_camera (optical frame) at ``position`` looking along ``yaw``.

    ``pitch`` > 0 looks down [rad]; ``roll`` about the viewing direction [rad].
    """
    from ..base.geometry import R_BODY_OPTICAL

    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1.0]])
    Ry = np.array([[cp, 0, sp], [0, 1.0, 0], [-sp, 0, cp]])  # +pitch about body y tips x down
    Rx = np.array([[1.0, 0, 0], [0, cr, -sr], [0, sr, cr]])
    T = np.eye(4)
    T[:3, :3] = Rz @ Ry @ Rx @ R_BODY_OPTICAL
    T[:3, 3] = position
    return T
