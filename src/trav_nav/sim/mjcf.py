"""A small MJCF writer for the procedural scenes: geoms tagged with part ids, merged meshes, textures.

Every geom the builder writes carries a part id (:mod:`trav_nav.base.parts`) in its name
(``"<part>:<index>"``), so the geom -> part lookup table is read back from the compiled model and
cannot drift from the geom order. Many small plant parts (leaflets, leaf stalks) are merged into
one mesh per plant and part: rendering cost grows with the number of geoms far more than with
the number of triangles.

Collision groups (``contype``/``conaffinity`` bits):
    obstacles (stems, posts, pipes, walls, crates, hoses, fruit...) have contype=0, conaffinity=2;
    the robot body has contype=2, conaffinity=0; leaves, branches, grass and ground have 0/0.
So only robot-obstacle pairs are ever tested.
Visual groups: 0 = the world, 3 = the robot body, 4 = invisible collision proxies (e.g. around
fruit trusses that are drawn as merged meshes); groups 3 and 4 are hidden from camera and laser.
"""

from typing import Dict, List, Optional, Sequence, Tuple

import cv2
import numpy as np

from ..base.parts import PARTS

ROBOT_GROUP = 3
PROXY_GROUP = 4
OBSTACLE_CONAFFINITY = 2
ROBOT_CONTYPE = 2


def _f(values: Sequence[float]) -> str:
    return " ".join(f"{float(v):.4g}" for v in values)


def _fmt_array(a: np.ndarray, precision: int = 4) -> str:
    flat = np.asarray(a, dtype=np.float64).ravel()
    return " ".join(np.char.mod(f"%.{precision}f", flat).tolist())


def _fmt_int_array(a: np.ndarray) -> str:
    return " ".join(map(str, np.asarray(a, dtype=np.int64).ravel().tolist()))


def cross3(a, b) -> np.ndarray:
    """Cross product of two 3-vectors (np.cross is slow for single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


_RIM_ANGLES = {}


def _rim_trig(rim: int):
    if rim not in _RIM_ANGLES:
        t = np.linspace(0.0, 2.0 * np.pi, rim, endpoint=False)
        i = np.arange(rim)
        j = (i + 1) % rim
        faces = np.vstack([np.stack([np.zeros(rim, int), 2 + i, 2 + j], axis=1), np.stack([np.ones(rim, int), 2 + j, 2 + i], axis=1)])
        _RIM_ANGLES[rim] = (np.cos(t), np.sin(t), faces)
    return _RIM_ANGLES[rim]


def quat_from_z_to(direction: Sequence[float]) -> Tuple[float, float, float, float]:
    """MuJoCo quaternion (w, x, y, z) rotating +z onto ``direction``."""
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    z = np.array([0.0, 0.0, 1.0])
    axis = cross3(z, d)
    s = np.linalg.norm(axis)
    c = float(np.dot(z, d))
    if s < 1e-9:
        return (1.0, 0.0, 0.0, 0.0) if c > 0 else (0.0, 1.0, 0.0, 0.0)
    axis /= s
    angle = np.arctan2(s, c)
    h = np.sin(angle / 2.0)
    return (float(np.cos(angle / 2.0)), float(axis[0] * h), float(axis[1] * h), float(axis[2] * h))


def quat_yaw(yaw: float) -> Tuple[float, float, float, float]:
    return (float(np.cos(yaw / 2.0)), 0.0, 0.0, float(np.sin(yaw / 2.0)))


def shift_hsv(colours: Sequence[Sequence[float]], hue_deg: float, sat: float, val: float,
              hue_range: Tuple[float, float] = (0.0, 360.0)) -> np.ndarray:
    """(N, 3) float32 RGB (0..1) of ``colours`` with the hue shifted by ``hue_deg`` degrees (clipped
    to ``hue_range``) and saturation and value scaled by ``sat`` and ``val`` (clipped to [0, 1])."""
    hsv = cv2.cvtColor(np.asarray(colours, np.float32)[None], cv2.COLOR_RGB2HSV)  # H in degrees
    hsv[..., 0] = np.clip(hsv[..., 0] + np.float32(hue_deg), *hue_range)
    hsv[..., 1] = np.clip(hsv[..., 1] * np.float32(sat), 0.0, 1.0)
    hsv[..., 2] = np.clip(hsv[..., 2] * np.float32(val), 0.0, 1.0)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0]


def noise_texture(
    rng: np.random.Generator,
    size: int,
    base_rgb: Sequence[float],
    contrast: float,
    blur: float = 1.5,
    octaves: int = 3,
) -> np.ndarray:
    """(size, size, 3) uint8 tileable-enough value-noise texture around ``base_rgb`` (0..1)."""
    acc = np.zeros((size, size), np.float32)
    amp = 1.0
    for o in range(octaves):
        n = max(2, size >> (octaves - o + 1))
        coarse = rng.standard_normal((n, n)).astype(np.float32)
        coarse = np.tile(coarse, (2, 2))
        up = cv2.resize(coarse, (2 * size, 2 * size), interpolation=cv2.INTER_CUBIC)[
            size // 2 : size // 2 + size, size // 2 : size // 2 + size
        ]
        acc += amp * up
        amp *= 0.5
    acc += 0.35 * rng.standard_normal((size, size)).astype(np.float32)
    if blur > 0:
        acc = cv2.GaussianBlur(acc, (0, 0), blur)
    acc /= max(float(acc.std()), 1e-6)
    base = np.asarray(base_rgb, np.float32)[None, None, :]
    img = base * (1.0 + contrast * acc[..., None])
    return np.clip(img * 255.0, 0, 255).astype(np.uint8)


def png_bytes(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("could not encode a texture as PNG")
    return buf.tobytes()


class MeshAccumulator:
    """Collects triangles (world coordinates) to be written as one mesh geom."""

    def __init__(self) -> None:
        self.vertices: List[np.ndarray] = []
        self.faces: List[np.ndarray] = []
        self._n = 0

    def add(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
        self.vertices.append(vertices)
        self.faces.append(np.asarray(faces, dtype=np.int64).reshape(-1, 3) + self._n)
        self._n += len(vertices)

    def __len__(self) -> int:
        return self._n

    def arrays(self) -> Tuple[np.ndarray, np.ndarray]:
        return np.concatenate(self.vertices), np.concatenate(self.faces)


def lens_leaflet(centre, axis_long, axis_side, length: float, width: float, thickness: float = 0.004, droop: float = 0.0, rim: int = 8):
    """A closed, thin lens-shaped leaflet: (rim + 2, 3) vertices and (2 * rim, 3) faces.

    ``axis_long``/``axis_side`` are unit vectors of the leaflet plane; the leaflet tip bends
    down by ``droop`` [m] (quadratic along the long axis).
    """
    centre = np.asarray(centre, np.float64)
    a = np.asarray(axis_long, np.float64)
    b = np.asarray(axis_side, np.float64)
    n = cross3(a, b)
    n /= np.linalg.norm(n) + 1e-12
    cos_t, sin_t, faces = _rim_trig(rim)
    x = 0.5 * length * cos_t
    y = 0.5 * width * sin_t
    bend = -droop * ((x / (0.5 * length) + 1.0) * 0.5) ** 2
    verts = np.empty((rim + 2, 3))
    verts[0] = centre + 0.5 * thickness * n
    verts[1] = centre - 0.5 * thickness * n
    verts[:2, 2] -= 0.25 * droop
    verts[2:] = centre + x[:, None] * a + y[:, None] * b
    verts[2:, 2] += bend
    return verts, faces


def tube(points: np.ndarray, radius: float, sides: int = 4):
    """A thin tube (open ends) along an (N, 3) polyline: vertices and faces."""
    points = np.asarray(points, np.float64)
    n = len(points)
    tang = np.gradient(points, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True) + 1e-12
    ref = np.where(np.abs(tang[:, 2:3]) < 0.9, np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0]]))
    u = np.cross(tang, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True) + 1e-12
    v = np.cross(tang, u)
    ang = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    ring = np.cos(ang)[None, :, None] * u[:, None, :] + np.sin(ang)[None, :, None] * v[:, None, :]
    verts = (points[:, None, :] + radius * ring).reshape(-1, 3)
    faces = []
    for k in range(n - 1):
        for s in range(sides):
            a0 = k * sides + s
            a1 = k * sides + (s + 1) % sides
            b0 = a0 + sides
            b1 = a1 + sides
            faces.append((a0, a1, b1))
            faces.append((a0, b1, b0))
    return verts, np.asarray(faces, np.int64)


def low_poly_sphere(centre, radius: float, n_lon: int = 6, n_lat: int = 4):
    """A closed low-polygon UV sphere: vertices and faces (for fruit merged into one mesh)."""
    centre = np.asarray(centre, np.float64)
    lat = np.linspace(0.0, np.pi, n_lat + 1)[1:-1]
    lon = np.linspace(0.0, 2.0 * np.pi, n_lon, endpoint=False)
    ring = np.stack(
        [np.outer(np.sin(lat), np.cos(lon)), np.outer(np.sin(lat), np.sin(lon)), np.outer(np.cos(lat), np.ones_like(lon))], axis=-1
    ).reshape(-1, 3)
    verts = np.vstack([[0.0, 0.0, 1.0], ring, [0.0, 0.0, -1.0]]) * radius + centre
    faces = []
    nr = len(lat)
    for i in range(n_lon):
        j = (i + 1) % n_lon
        faces.append((0, 1 + i, 1 + j))
        for k in range(nr - 1):
            a, b2 = 1 + k * n_lon + i, 1 + k * n_lon + j
            c, d = a + n_lon, b2 + n_lon
            faces.append((a, c, d))
            faces.append((a, d, b2))
        last = 1 + (nr - 1) * n_lon
        faces.append((len(verts) - 1, last + j, last + i))
    return verts, np.asarray(faces, np.int64)


def box_mesh(centre, half, R: Optional[np.ndarray] = None):
    """A closed box (8 vertices, 12 outward faces) with half sizes ``half`` rotated by ``R``."""
    c = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], np.float64)
    v = c * np.asarray(half, np.float64)
    if R is not None:
        v = v @ np.asarray(R).T
    faces = np.array(
        [
            [0, 2, 1],
            [0, 3, 2],
            [4, 5, 6],
            [4, 6, 7],
            [0, 1, 5],
            [0, 5, 4],
            [1, 2, 6],
            [1, 6, 5],
            [2, 3, 7],
            [2, 7, 6],
            [3, 0, 4],
            [3, 4, 7],
        ],
        np.int64,
    )
    return v + np.asarray(centre, np.float64), faces


def cylinder_mesh(p0, p1, radius: float, sides: int = 8):
    """A closed cylinder between points ``p0`` and ``p1``: vertices and outward faces."""
    v, f = tube(np.array([p0, p1], np.float64), radius, sides)
    n = len(v)
    v = np.vstack([v, p0, p1])
    caps = []
    for s in range(sides):
        t = (s + 1) % sides
        caps.append((n, t, s))
        caps.append((n + 1, sides + s, sides + t))
    return v, np.vstack([f, np.asarray(caps, np.int64)])


class MjcfBuilder:
    """Accumulates assets and worldbody geoms; :meth:`xml` writes the model."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.assets: Dict[str, bytes] = {}
        self._asset_lines: List[str] = []
        self._geom_lines: List[str] = []
        self._light_lines: List[str] = []
        self._materials: Dict[str, str] = {}
        self._n = 0
        self._mesh_n = 0
        self.visual = dict(haze=(0.6, 0.65, 0.7, 1.0), ambient=(0.3, 0.3, 0.3), diffuse=(0.5, 0.5, 0.5), specular=(0.05, 0.05, 0.05))
        self.extent = 20.0
        self.skybox: Optional[Tuple[Sequence[float], Sequence[float]]] = None
        self._batches: Dict[Tuple[str, str], MeshAccumulator] = {}

    # ----------------------------------------------------------------------------- assets
    def texture_png(self, name: str, rgb: np.ndarray) -> str:
        fname = f"{name}.png"
        self.assets[fname] = png_bytes(rgb)
        self._asset_lines.append(f'<texture name="{name}" type="2d" file="{fname}"/>')
        return name

    def texture_builtin(
        self, name: str, builtin: str, rgb1, rgb2, width: int = 64, height: int = 64, mark: str = "none", random: float = 0.0
    ) -> str:
        extra = f' mark="{mark}" markrgb="1 1 1" random="{random}"' if mark != "none" else ""
        self._asset_lines.append(
            f'<texture name="{name}" type="2d" builtin="{builtin}" rgb1="{_f(rgb1)}" rgb2="{_f(rgb2)}" '
            f'width="{width}" height="{height}"{extra}/>'
        )
        return name

    def material(
        self,
        name: str,
        rgba=(1, 1, 1, 1),
        texture: Optional[str] = None,
        texrepeat=(1, 1),
        specular: float = 0.1,
        shininess: float = 0.2,
        reflectance: float = 0.0,
        texuniform: bool = False,
        emission: float = 0.0,
    ) -> str:
        tex = f' texture="{texture}" texrepeat="{_f(texrepeat)}" texuniform="{str(texuniform).lower()}"' if texture else ""
        self._asset_lines.append(
            f'<material name="{name}" rgba="{_f(rgba)}" specular="{specular}" shininess="{shininess}" reflectance="{reflectance}" '
            f'emission="{emission}"{tex}/>'
        )
        self._materials[name] = name
        return name

    # ----------------------------------------------------------------------------- geoms
    def geom(
        self,
        part: str,
        gtype: str,
        size: Sequence[float],
        pos=(0, 0, 0),
        quat=None,
        rgba=None,
        material: Optional[str] = None,
        collide: bool = False,
        fromto: Optional[Sequence[float]] = None,
        group: int = 0,
    ) -> int:
        """Add a worldbody geom of part ``part``; returns its index among the builder's geoms."""
        pid = _PART_ID[part]
        attrs = [f'name="{pid}:{self._n}"', f'type="{gtype}"', f'size="{_f(size)}"']
        if fromto is not None:
            attrs.append(f'fromto="{_f(fromto)}"')
        else:
            attrs.append(f'pos="{_f(pos)}"')
            if quat is not None:
                attrs.append(f'quat="{_f(quat)}"')
        if material is not None:
            attrs.append(f'material="{material}"')
        if rgba is not None:
            attrs.append(f'rgba="{_f(rgba)}"')
        if group:
            attrs.append(f'group="{group}"')
        attrs.append(f'contype="0" conaffinity="{OBSTACLE_CONAFFINITY if collide else 0}"')
        self._geom_lines.append("<geom " + " ".join(attrs) + "/>")
        self._n += 1
        return self._n - 1

    def mesh_geom(self, part: str, acc: MeshAccumulator, rgba=None, material: Optional[str] = None, collide: bool = False) -> Optional[int]:
        """Write the triangles of ``acc`` as one mesh asset and geom (nothing if it is empty)."""
        if len(acc) == 0:
            return None
        verts, faces = acc.arrays()
        name = f"mesh{self._mesh_n}"
        self._mesh_n += 1
        self._asset_lines.append(f'<mesh name="{name}" inertia="shell" vertex="{_fmt_array(verts)}" face="{_fmt_int_array(faces)}"/>')
        pid = _PART_ID[part]
        attrs = [f'name="{pid}:{self._n}"', 'type="mesh"', f'mesh="{name}"']
        if material is not None:
            attrs.append(f'material="{material}"')
        if rgba is not None:
            attrs.append(f'rgba="{_f(rgba)}"')
        attrs.append(f'contype="0" conaffinity="{OBSTACLE_CONAFFINITY if collide else 0}"')
        self._geom_lines.append("<geom " + " ".join(attrs) + "/>")
        self._n += 1
        return self._n - 1

    def batch(self, part: str, material: str) -> MeshAccumulator:
        """The accumulator whose triangles are written as one mesh geom of ``part``/``material`` by :meth:`xml`."""
        key = (part, material)
        if key not in self._batches:
            self._batches[key] = MeshAccumulator()
        return self._batches[key]

    def solid(
        self,
        part: str,
        material: str,
        gtype: str,
        size: Sequence[float],
        pos=(0, 0, 0),
        fromto=None,
        quat=None,
        collide: bool = True,
        sides: int = 8,
    ) -> None:
        """A box or cylinder drawn through the batch mesh of ``part``/``material``; if ``collide``, an
        invisible primitive of the same shape (group 4) makes it an obstacle for the robot."""
        if gtype == "box":
            R = None
            if quat is not None:
                R = _quat_to_matrix(quat)
            v, f = box_mesh(pos, size, R)
        elif gtype == "cylinder":
            if fromto is None:
                axis = np.array([0.0, 0.0, size[1]]) if quat is None else _quat_to_matrix(quat)[:, 2] * size[1]
                p = np.asarray(pos, np.float64)
                fromto = np.concatenate([p - axis, p + axis])
            v, f = cylinder_mesh(fromto[:3], fromto[3:], size[0], sides)
        else:
            raise ValueError(f"solid() draws boxes and cylinders, not {gtype!r}")
        self.batch(part, material).add(v, f)
        if collide:
            if gtype == "cylinder":
                self.geom(part, gtype, size[:1], fromto=fromto, collide=True, group=PROXY_GROUP)
            else:
                self.geom(part, gtype, size, pos=pos, quat=quat, collide=True, group=PROXY_GROUP)

    def light(self, direction, diffuse, specular=(0.1, 0.1, 0.1), pos=(0, 0, 10), directional: bool = True) -> None:
        self._light_lines.append(
            f'<light directional="{str(directional).lower()}" castshadow="false" pos="{_f(pos)}" dir="{_f(direction)}" '
            f'diffuse="{_f(diffuse)}" specular="{_f(specular)}"/>'
        )

    # ----------------------------------------------------------------------------- output
    def xml(self, robot_half_size=(0.3, 0.25, 0.25)) -> str:
        for (part, material), acc in sorted(self._batches.items()):
            self.mesh_geom(part, acc, material=material)
        self._batches = {}
        v = self.visual
        sky = ""
        if self.skybox is not None:
            top, bottom = self.skybox
            sky = f'<texture name="sky" type="skybox" builtin="gradient" rgb1="{_f(top)}" rgb2="{_f(bottom)}" width="64" height="256"/>'
        near = 0.05 / self.extent
        return "\n".join(
            [
                f'<mujoco model="{self.name}">',
                '<compiler angle="radian"/>',
                '<option timestep="0.01"><flag filterparent="disable" gravity="disable"/></option>',
                f'<statistic extent="{self.extent}" center="0 0 1"/>',
                "<visual>",
                '<global offwidth="1280" offheight="960"/>',
                '<quality shadowsize="0" offsamples="0" numslices="12" numstacks="8" numquads="1"/>',
                f'<headlight ambient="{_f(v["ambient"])}" diffuse="{_f(v["diffuse"])}" specular="{_f(v["specular"])}"/>',
                f'<map znear="{near:.6g}" zfar="{80.0 / self.extent:.6g}" haze="0.3"/>',
                f'<rgba haze="{_f(v["haze"])}"/>',
                "</visual>",
                "<asset>",
                sky,
                *self._asset_lines,
                "</asset>",
                "<worldbody>",
                *self._light_lines,
                *self._geom_lines,
                '<body name="robot" pos="0 0 -10">',
                '<freejoint name="robot"/>',
                f'<geom name="robot_body" type="box" size="{_f(robot_half_size)}" group="{ROBOT_GROUP}" '
                f'contype="{ROBOT_CONTYPE}" conaffinity="0" rgba="0.2 0.2 0.8 1"/>',
                "</body>",
                "</worldbody>",
                "</mujoco>",
            ]
        )


_PART_ID = {p.name: p.id for p in PARTS}


def _quat_to_matrix(quat) -> np.ndarray:
    """(3, 3) rotation of a MuJoCo quaternion (w, x, y, z)."""
    w, x, y, z = np.asarray(quat, np.float64) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def geom_part_table(model) -> np.ndarray:
    """(ngeom,) uint8 part id of every geom of a model written by :class:`MjcfBuilder` (robot: void)."""
    table = np.zeros(model.ngeom, dtype=np.uint8)
    for i in range(model.ngeom):
        name = model.geom(i).name
        head, sep, _ = name.partition(":")
        if sep and head.isdigit():
            table[i] = int(head)
    return table
