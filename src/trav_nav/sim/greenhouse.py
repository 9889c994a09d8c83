"""A seeded, procedural tomato greenhouse: straight paths between rows of high-wire tomato plants.

World frame: x along the paths (path i runs from x = 0 to x = path_length at y = i * pitch),
y to the left, z up, floor at z = 0. Between two paths stands one plant row; the house has
``num_paths + 1`` rows, a concrete headland corridor at x < 0, walls, a roof frame and glass.

Per row: stems (collide) every ``plant_spacing`` metres with compound leaves (leaf stalks =
part branch, leaflets = part leaf, no collision) that hang over the paths at 0.2-1.5 m,
fruit trusses, two heating pipes (the pipe-rail heating system) and a drip hose on the soil,
a crop wire above the plants and structural posts at the row ends and in the middle.

Variant "A" and "B" are the same house (the layout, posts, pipes and planting positions follow
from ``seed`` alone) on two dates: B is older — taller plants, denser and longer leaves that
cover more of the path, lower leaves removed, darker and partly yellowing foliage, more ripe
fruit — and is lit by a lower, warmer sun.

``look_seed`` gives the house another look (materials and light, not layout or growth): a
floor of white plastic sheet, black ground cloth, gravel, grey or red-brown concrete; other
soil or a plastic cover on the rows; other pipe, structure and wall paint; plant colours shifted
in hue within plausible greens and yellow-greens; another sun direction, colour and ambient
light. The same seed gives the same look on both dates; None keeps the default look.
"""

import math
from dataclasses import dataclass, field
from typing import List, Optional, Tuple

import cv2
import numpy as np

from .mjcf import (
    PROXY_GROUP,
    MeshAccumulator,
    MjcfBuilder,
    cross3,
    lens_leaflet,
    low_poly_sphere,
    noise_texture,
    quat_from_z_to,
    quat_yaw,
    shift_hsv,
    tube,
)
from .scene import Obstacle, PathSegment, Scene, compile_scene, look_pose
from .unseen import UnseenObject, add_unseen_object

#: Variant defaults for the fields left as None in GreenhouseConfig.
_VARIANTS = {
    "A": dict(plant_height=1.8, leaf_density=1.0, path_coverage=0.5, lowest_leaf=0.25),
    "B": dict(plant_height=2.4, leaf_density=1.35, path_coverage=0.8, lowest_leaf=0.45),
}


@dataclass
class GreenhouseConfig:
    """Parameters of the procedural greenhouse.

    Attributes:
        seed: layout and plant seed (the same seed gives the same house for A and B).
        variant: "A" or "B" (two dates of the same house).
        num_paths: number of parallel paths (>= 1; the paper's house has several).
        path_length: length of each straight path [m].
        path_width: free floor (concrete) width of a path [m].
        row_width: width of the soil strip under a plant row [m]; stems stand at its centre.
        plant_spacing: distance between plants along a row [m].
        plant_height: stem height [m] (None: 1.8 for A, 2.4 for B).
        leaf_density: leaves per plant relative to the default (None: 1.0 A, 1.35 B).
        path_coverage: 0..1, how far leaves reach into the path (None: 0.5 A, 0.8 B).
        lowest_leaf: height of the lowest leaf [m] (older plants are deleafed higher).
        obstacles: extra obstacles, e.g. ``Obstacle("post", x=3.0, y=0.0)`` in path 0.
        clutter: crates and hoses on the headland and at the path ends.
        unseen_objects: objects that no training data shows (:mod:`trav_nav.sim.unseen`,
            part ``unseen``, colliding), e.g. from :func:`~trav_nav.sim.unseen.sample_unseen_objects`.
        look_seed: None: the default materials and light; an int: another look drawn from it
            (floor, soil, pipe, structure and wall colours, plant hue, light), same layout.
    """

    seed: int = 0
    variant: str = "A"
    num_paths: int = 3
    path_length: float = 7.5
    path_width: float = 1.0
    row_width: float = 0.5
    plant_spacing: float = 0.4
    plant_height: Optional[float] = None
    leaf_density: Optional[float] = None
    path_coverage: Optional[float] = None
    lowest_leaf: Optional[float] = None
    obstacles: List[Obstacle] = field(default_factory=list)
    clutter: bool = True
    unseen_objects: List[UnseenObject] = field(default_factory=list)
    look_seed: Optional[int] = None

    def __post_init__(self) -> None:
        if self.variant not in _VARIANTS:
            raise ValueError(f"greenhouse variant must be 'A' or 'B', got {self.variant!r}")
        for key, value in _VARIANTS[self.variant].items():
            if getattr(self, key) is None:
                setattr(self, key, value)
        if self.num_paths < 1:
            raise ValueError(f"num_paths must be >= 1, got {self.num_paths}")
        if not (1.0 <= self.path_length <= 50.0):
            raise ValueError(f"path_length must be in [1, 50] m, got {self.path_length}")
        if not (0.4 <= self.path_width <= 4.0):
            raise ValueError(f"path_width must be in [0.4, 4] m, got {self.path_width}")
        if not (0.0 <= self.path_coverage <= 1.0):
            raise ValueError(f"path_coverage must be in [0, 1], got {self.path_coverage}")
        if not (0.5 <= self.plant_height <= 4.0):
            raise ValueError(f"plant_height must be in [0.5, 4] m, got {self.plant_height}")
        if self.leaf_density < 0:
            raise ValueError(f"leaf_density must be >= 0, got {self.leaf_density}")
        self.obstacles = [o if isinstance(o, Obstacle) else Obstacle(**o) for o in self.obstacles]
        self.unseen_objects = [o if isinstance(o, UnseenObject) else UnseenObject(**o) for o in self.unseen_objects]
        if self.look_seed is not None:
            self.look_seed = int(self.look_seed)

    @property
    def pitch(self) -> float:
        """Distance between neighbouring path centre lines (= between rows) [m]."""
        return self.path_width + self.row_width

    def path_y(self, i: int) -> float:
        return i * self.pitch

    def row_y(self, j: int) -> float:
        """y of the stem line of row j (0..num_paths); path i lies between rows i and i + 1."""
        return (j - 0.5) * self.pitch


def _palette(variant: str):
    if variant == "A":
        return dict(
            leaf=[(0.20, 0.46, 0.12), (0.26, 0.52, 0.15), (0.17, 0.40, 0.11)],
            yellow=(0.45, 0.48, 0.16),
            yellow_frac=0.03,
            branch=(0.36, 0.55, 0.22),
            stem=(0.33, 0.45, 0.20),
            ripe_frac=0.25,
            light_dir=(-0.25, 0.2, -1.0),
            light_diffuse=(0.62, 0.63, 0.62),
            ambient=(0.36, 0.38, 0.38),
            headlight=(0.22, 0.22, 0.22),
            haze=(0.85, 0.88, 0.9, 1.0),
        )
    return dict(
        leaf=[(0.15, 0.33, 0.10), (0.19, 0.38, 0.11), (0.13, 0.29, 0.09)],
        yellow=(0.48, 0.47, 0.2),
        yellow_frac=0.08,
        branch=(0.33, 0.45, 0.18),
        stem=(0.36, 0.40, 0.19),
        ripe_frac=0.6,
        light_dir=(0.6, -0.3, -0.6),
        light_diffuse=(0.78, 0.64, 0.46),
        ambient=(0.30, 0.28, 0.24),
        headlight=(0.2, 0.18, 0.15),
        haze=(0.9, 0.85, 0.75, 1.0),
    )


def _default_surfaces() -> dict:
    """Floor (material "concrete", paths and headland), soil, pipe, structure and wall of the default look."""
    return dict(
        floor=dict(rgb=(0.66, 0.65, 0.62), contrast=0.07, blur=1.0, texrepeat=(1.0, 1.0), specular=0.05, shininess=0.2),
        soil=dict(rgb=(0.34, 0.26, 0.18), contrast=0.22, blur=0.8, texrepeat=(1.5, 1.5), specular=0.02, shininess=0.2),
        steel=(0.68, 0.7, 0.72, 1),
        pipe=(0.86, 0.86, 0.84, 1),
        wall=(0.72, 0.71, 0.68, 1),
    )


#: Floors of other looks: (base RGB, jitter of the base, noise contrast, blur [px], texrepeat [1/m], specular, shininess).
_FLOORS = {
    "concrete": ((0.62, 0.61, 0.59), 0.08, 0.07, 1.0, 1.0, 0.05, 0.2),
    "red_concrete": ((0.55, 0.33, 0.26), 0.05, 0.09, 1.0, 1.0, 0.05, 0.2),
    "gravel": ((0.58, 0.55, 0.5), 0.08, 0.18, 0.0, 2.5, 0.02, 0.1),
    "plastic_sheet": ((0.9, 0.91, 0.89), 0.03, 0.035, 2.0, 2.0, 0.35, 0.5),
    "ground_cloth": ((0.13, 0.14, 0.13), 0.03, 0.12, 0.6, 3.0, 0.1, 0.2),
}
#: Row covers of other looks: (base RGB, jitter, contrast, blur, texrepeat, specular).
_SOILS = {
    "soil": ((0.34, 0.26, 0.18), 0.06, 0.22, 0.8, 1.5, 0.02),
    "peat": ((0.2, 0.15, 0.11), 0.03, 0.25, 0.8, 1.5, 0.02),
    "sand": ((0.6, 0.52, 0.4), 0.05, 0.18, 0.6, 2.0, 0.02),
    "white_cover": ((0.88, 0.88, 0.86), 0.03, 0.04, 2.0, 2.0, 0.3),
    "black_cover": ((0.1, 0.1, 0.1), 0.02, 0.1, 1.0, 2.0, 0.3),
}
#: Paints of the heating pipes, the structure (posts, frame) and the wall plinth.
_PIPE_PAINTS = ((0.86, 0.86, 0.84), (0.75, 0.77, 0.78), (0.55, 0.57, 0.58), (0.16, 0.16, 0.17), (0.5, 0.22, 0.16))
_STEEL_PAINTS = ((0.68, 0.7, 0.72), (0.88, 0.88, 0.86), (0.35, 0.36, 0.38), (0.2, 0.32, 0.24), (0.12, 0.12, 0.13))
_WALL_PAINTS = ((0.72, 0.71, 0.68), (0.88, 0.87, 0.84), (0.78, 0.7, 0.56), (0.56, 0.3, 0.22), (0.5, 0.52, 0.55))


def _shift_plant_colours(pal: dict, hue_deg: float, sat: float, val: float) -> None:
    """Shift the plant colours of ``pal`` in place: hue by ``hue_deg``, saturation and value scaled."""
    keys = ["yellow", "branch", "stem"]
    shifted = shift_hsv(list(pal["leaf"]) + [pal[k] for k in keys], hue_deg, sat, val, hue_range=(55.0, 150.0))
    out = [tuple(round(float(v), 4) for v in c) for c in shifted]
    n = len(pal["leaf"])
    pal["leaf"] = out[:n]
    for k, c in zip(keys, out[n:]):
        pal[k] = c


def _look(variant: str, look_seed: Optional[int]) -> Tuple[dict, dict]:
    """(palette, surfaces) of the house: the variant's defaults, or another look drawn from ``look_seed``."""
    pal = _palette(variant)
    if look_seed is None:
        return pal, _default_surfaces()
    rng = np.random.default_rng([int(look_seed), 19])

    def pick(options):
        return options[int(rng.integers(len(options)))]

    def jitter(rgb, amount):
        return tuple(float(v) for v in np.clip(np.asarray(rgb) + rng.uniform(-amount, amount, 3), 0.0, 1.0))

    floor_kind = pick(sorted(_FLOORS))
    fbase, fjit, fcon, fblur, frep, fspec, fshin = _FLOORS[floor_kind]
    sbase, sjit, scon, sblur, srep, sspec = _SOILS[pick(sorted(_SOILS))]
    surfaces = dict(
        floor=dict(
            rgb=jitter(fbase, fjit),
            contrast=fcon,
            blur=fblur,
            texrepeat=(frep, frep),
            specular=fspec,
            shininess=fshin,
            gravel=floor_kind == "gravel",
        ),
        soil=dict(rgb=jitter(sbase, sjit), contrast=scon, blur=sblur, texrepeat=(srep, srep), specular=sspec, shininess=0.2),
        steel=(*jitter(pick(_STEEL_PAINTS), 0.03), 1),
        pipe=(*jitter(pick(_PIPE_PAINTS), 0.03), 1),
        wall=(*jitter(pick(_WALL_PAINTS), 0.03), 1),
    )
    # plants: hue within plausible greens (about 75-125 degrees) and yellow-greens
    _shift_plant_colours(pal, rng.uniform(-22.0, 14.0), rng.uniform(0.8, 1.2), rng.uniform(0.8, 1.2))
    # sun: any azimuth, 25-80 degrees high; warm to cool, dim to bright
    az, el = rng.uniform(-math.pi, math.pi), math.radians(rng.uniform(25.0, 80.0))
    pal["light_dir"] = (-math.cos(el) * math.cos(az), -math.cos(el) * math.sin(az), -math.sin(el))
    warmth = rng.uniform(-1.0, 1.0)  # -1 cool (overcast, lamps), +1 warm (low sun)
    tint = np.array([1.0 + 0.12 * warmth, 1.0, 1.0 - 0.25 * warmth])
    strength = rng.uniform(0.5, 0.85)
    pal["light_diffuse"] = tuple(float(v) for v in np.clip(strength * tint / tint.max(), 0.0, 1.0))
    amb = rng.uniform(0.26, 0.42)
    pal["ambient"] = tuple(float(v) for v in np.clip(amb * (1.0 + 0.08 * warmth * np.array([1.0, 0.0, -1.0])), 0.0, 1.0))
    pal["headlight"] = (float(rng.uniform(0.15, 0.25)),) * 3
    pal["haze"] = (*jitter((0.87, 0.87, 0.85), 0.05), 1.0)
    return pal, surfaces


def _gravel_texture(rng: np.random.Generator, size: int, base_rgb, contrast: float) -> np.ndarray:
    """(size, size, 3) uint8 gravel: irregular stones about 4 px across, each with its own shade and tint."""
    cells = size // 4
    shade = rng.normal(0.0, contrast, (cells, cells, 1)) + rng.normal(0.0, 0.04, (cells, cells, 3))
    # stone outlines: a regular cell grid looked up through a smooth random warp
    warp = np.stack([cv2.GaussianBlur(rng.standard_normal((size, size)).astype(np.float32), (0, 0), 2.0) for _ in range(2)])
    warp *= 1.5 / max(float(warp.std()), 1e-6)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    iy = (np.floor((yy + warp[0]) / 4.0).astype(np.int64)) % cells
    ix = (np.floor((xx + warp[1]) / 4.0).astype(np.int64)) % cells
    grain = 0.04 * rng.standard_normal((size, size, 1))
    img = np.asarray(base_rgb, np.float64)[None, None, :] * (1.0 + shade[iy, ix] + grain)
    return np.clip(img * 255.0, 0, 255).astype(np.uint8)


def _add_materials(b: MjcfBuilder, rng: np.random.Generator, surfaces: dict) -> None:
    floor, soil = surfaces["floor"], surfaces["soil"]
    if floor.get("gravel", False):
        b.texture_png("concrete", _gravel_texture(rng, 128, floor["rgb"], floor["contrast"]))
    else:
        b.texture_png("concrete", noise_texture(rng, 128, floor["rgb"], floor["contrast"], blur=floor["blur"]))
    b.material(
        "concrete",
        texture="concrete",
        texrepeat=floor["texrepeat"],
        texuniform=True,
        specular=floor["specular"],
        shininess=floor["shininess"],
    )
    b.texture_png("soil", noise_texture(rng, 128, soil["rgb"], soil["contrast"], blur=soil["blur"]))
    b.material("soil", texture="soil", texrepeat=soil["texrepeat"], texuniform=True, specular=soil["specular"], shininess=soil["shininess"])
    b.texture_png("plastic", noise_texture(rng, 64, (0.86, 0.87, 0.85), 0.03, blur=2.0))
    b.material("plastic", texture="plastic", texrepeat=(2, 2), texuniform=True, specular=0.3, shininess=0.4)
    b.texture_builtin("glass", "gradient", (0.93, 0.96, 1.0), (0.78, 0.84, 0.9), 64, 64)
    b.material("glass", texture="glass", texrepeat=(1, 1), emission=0.6, specular=0.5, shininess=0.8)
    b.material("steel", rgba=surfaces["steel"], specular=0.6, shininess=0.6)
    b.material("pipe", rgba=surfaces["pipe"], specular=0.7, shininess=0.7)
    b.material("wall", rgba=surfaces["wall"], specular=0.05)
    b.texture_builtin("crate", "checker", (0.1, 0.3, 0.7), (0.08, 0.25, 0.6), 32, 32)
    b.material("crate_blue", texture="crate", texrepeat=(3, 3), specular=0.2)
    b.material("crate_black", rgba=(0.12, 0.12, 0.12, 1), specular=0.3)
    b.material("crate_red", rgba=(0.65, 0.12, 0.1, 1), specular=0.3)
    b.material("hose_green", rgba=(0.1, 0.45, 0.15, 1), specular=0.4)
    b.material("hose_black", rgba=(0.05, 0.05, 0.05, 1), specular=0.2)


def _plant(
    b: MjcfBuilder,
    rng: np.random.Generator,
    x: float,
    y: float,
    cfg: GreenhouseConfig,
    pal: dict,
    leaf_accs: List[MeshAccumulator],
    yellow_acc: MeshAccumulator,
    branch_acc: MeshAccumulator,
    fruit_accs: List[MeshAccumulator],
) -> None:
    """One high-wire tomato plant at (x, y): stem cylinders (collide), leaves into the mesh accumulators, fruit."""
    H = cfg.plant_height * rng.uniform(0.9, 1.08)
    # stem: a slightly swaying polyline of 3 cylinders, thinner towards the top
    n_seg = 3
    zs = np.linspace(0.0, H, n_seg + 1)
    sway = np.cumsum(rng.normal(0.0, 0.03, (n_seg + 1, 2)), axis=0)
    sway[0] = 0
    pts = np.column_stack([x + sway[:, 0], y + sway[:, 1], zs])
    for k in range(n_seg):
        r = 0.013 - 0.003 * k
        b.solid("stem", "stem", "cylinder", (r,), fromto=np.concatenate([pts[k], pts[k + 1]]), sides=6)

    def stem_at(z: float) -> np.ndarray:
        return np.array([np.interp(z, zs, pts[:, 0]), np.interp(z, zs, pts[:, 1]), z])

    # compound leaves, alternating towards the two paths beside the row
    n_leaves = int(round(cfg.leaf_density * (H - cfg.lowest_leaf) / 0.1))
    heights = np.sort(rng.uniform(cfg.lowest_leaf, H - 0.05, max(n_leaves, 0)))
    side = 1.0 if rng.random() < 0.5 else -1.0
    reach = 0.35 + 0.45 * cfg.path_coverage  # leaf length scale [m]
    for h in heights:
        side = -side
        az = side * math.pi / 2 + rng.normal(0.0, 0.45)
        if rng.random() < 0.2:
            az = rng.uniform(-math.pi, math.pi)
        length = reach * rng.uniform(0.75, 1.25) * (0.7 + 0.3 * min(1.0, h / 1.0))
        elev = rng.uniform(0.15, 0.75)
        droop = length * rng.uniform(0.5, 1.1)
        s = np.linspace(0.0, 1.0, 6)
        direction = np.array([math.cos(az), math.sin(az), 0.0])
        base = stem_at(h)
        curve = base + np.outer(s * length * math.cos(elev), direction)
        curve[:, 2] = h + s * length * math.sin(elev) - droop * s**2
        curve[:, 2] = np.maximum(curve[:, 2], 0.08)
        v, f = tube(curve, 0.004, sides=3)
        branch_acc.add(v, f)
        yellow = rng.random() < pal["yellow_frac"] * (2.0 if h < 0.9 else 0.5)
        acc = yellow_acc if yellow else leaf_accs[int(rng.integers(len(leaf_accs)))]
        perp = np.array([-direction[1], direction[0], 0.0])
        size = rng.uniform(0.85, 1.2) * (0.8 + 0.4 * cfg.path_coverage)
        for k, sk in enumerate((0.22, 0.38, 0.54, 0.7, 0.86)):
            p = _lerp_curve(curve, sk)
            tang = _lerp_curve(curve, min(sk + 0.1, 1.0)) - p
            tang /= np.linalg.norm(tang) + 1e-9
            ll = 0.13 * size * (1.0 - 0.08 * k)
            for sgn in (-1.0, 1.0):
                axis = 0.6 * sgn * perp + 0.8 * direction
                axis[2] = -0.35 + rng.normal(0.0, 0.15)
                axis /= np.linalg.norm(axis)
                sideax = cross3(np.array([0.0, 0.0, 1.0]), axis)
                sideax /= np.linalg.norm(sideax) + 1e-9
                roll = rng.normal(0.0, 0.35)
                sideax = math.cos(roll) * sideax + math.sin(roll) * cross3(axis, sideax)
                c = p + axis * 0.5 * ll
                v, f = lens_leaflet(c, axis, sideax, ll, ll * rng.uniform(0.45, 0.6), droop=0.015, rim=5)
                acc.add(v, f)
        tip_axis = tang + np.array([0.0, 0.0, -0.2])
        tip_axis /= np.linalg.norm(tip_axis)
        side_tip = cross3(np.array([0.0, 0.0, 1.0]), tip_axis)
        side_tip /= np.linalg.norm(side_tip) + 1e-9
        v, f = lens_leaflet(curve[-1] + tip_axis * 0.05 * size, tip_axis, side_tip, 0.12 * size, 0.065 * size, droop=0.01)
        acc.add(v, f)

    # fruit trusses on the lower half, ripening from the bottom
    top_truss = min(1.4, H - 0.4)
    for zt in np.arange(0.35 + rng.uniform(0, 0.15), top_truss, 0.3):
        ang = rng.uniform(-math.pi, math.pi)
        centre = stem_at(zt) + np.array([0.09 * math.cos(ang), 0.09 * math.sin(ang), -0.06])
        ripe = rng.random() < pal["ripe_frac"] * (1.6 - zt)
        acc = fruit_accs[0 if ripe else 1]
        for _ in range(int(rng.integers(3, 6))):
            v, f = low_poly_sphere(centre + rng.normal(0.0, 0.035, 3), rng.uniform(0.022, 0.032))
            acc.add(v, f)
        # the fruit is drawn as a merged mesh; an invisible sphere makes the truss an obstacle
        b.geom("fruit", "sphere", (0.08,), pos=centre, collide=True, group=PROXY_GROUP)


def _lerp_curve(curve: np.ndarray, s: float) -> np.ndarray:
    """Point at parameter s in [0, 1] of a polyline with uniformly spaced parameters."""
    f = s * (len(curve) - 1)
    i = min(int(f), len(curve) - 2)
    t = f - i
    return curve[i] * (1.0 - t) + curve[i + 1] * t


def _box(b: MjcfBuilder, part: str, lo, hi, material: str, collide: bool = True, quat=None, textured: bool = False) -> None:
    """An axis-aligned box from corner ``lo`` to ``hi``: a geom if ``textured`` (meshes carry no
    texture coordinates), else batched into the part's mesh with an invisible collision box."""
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    if textured:
        b.geom(part, "box", 0.5 * (hi - lo), pos=0.5 * (hi + lo), material=material, collide=collide, quat=quat)
    else:
        b.solid(part, material, "box", 0.5 * (hi - lo), pos=0.5 * (hi + lo), quat=quat, collide=collide)


def _obstacle(b: MjcfBuilder, o: Obstacle) -> None:
    if o.kind == "post":
        b.solid("post", "steel", "cylinder", (o.size, 0.5 * o.height), pos=(o.x, o.y, 0.5 * o.height), sides=12)
    elif o.kind == "crate":
        b.geom(
            "crate",
            "box",
            (o.size, o.size, 0.5 * o.height),
            pos=(o.x, o.y, 0.5 * o.height),
            quat=quat_yaw(o.yaw),
            material="crate_red",
            collide=True,
        )
    else:
        d = np.array([math.cos(o.yaw), math.sin(o.yaw), 0.0]) * 0.5 * o.height
        c = np.array([o.x, o.y, o.size])
        b.solid("pipe", "pipe", "cylinder", (o.size,), fromto=np.concatenate([c - d, c + d]), sides=12)


def build_greenhouse(config: Optional[GreenhouseConfig] = None) -> Scene:
    """Build and compile the greenhouse of ``config`` (default: greenhouse A, seed 0)."""
    cfg = config if config is not None else GreenhouseConfig()
    layout_rng = np.random.default_rng([cfg.seed, 7])
    growth_rng = np.random.default_rng([cfg.seed, 11, ord(cfg.variant)])
    pal, surfaces = _look(cfg.variant, cfg.look_seed)
    L = cfg.path_length
    y_min = cfg.row_y(0) - 0.5 * cfg.row_width - 0.8
    y_max = cfg.row_y(cfg.num_paths) + 0.5 * cfg.row_width + 0.8
    x_min, x_max = -2.6, L + 1.2
    H_house = max(3.6, cfg.plant_height + 1.4)

    b = MjcfBuilder(f"greenhouse_{cfg.variant}")
    b.extent = 20.0
    b.visual.update(ambient=pal["ambient"], diffuse=pal["headlight"], haze=pal["haze"])
    _add_materials(b, np.random.default_rng([cfg.seed, 3]), surfaces)
    b.light(pal["light_dir"], pal["light_diffuse"], pos=(L / 2, (y_min + y_max) / 2, 8))
    b.light((0.3, 0.5, -1.0), tuple(0.25 * c for c in pal["light_diffuse"]), pos=(L / 2, (y_min + y_max) / 2, 8))

    # ground: soil everywhere, concrete paths and headland on top
    b.geom(
        "soil",
        "plane",
        (0.5 * (x_max - x_min), 0.5 * (y_max - y_min), 0.1),
        pos=(0.5 * (x_min + x_max), 0.5 * (y_min + y_max), 0),
        material="soil",
    )
    for i in range(cfg.num_paths):
        yc = cfg.path_y(i)
        _box(
            b,
            "path",
            (0.0, yc - 0.5 * cfg.path_width, 0.0),
            (L, yc + 0.5 * cfg.path_width, 0.005),
            material="concrete",
            collide=False,
            textured=True,
        )
    _box(b, "path", (x_min + 0.15, y_min + 0.15, 0.0), (0.0, y_max - 0.15, 0.005), material="concrete", collide=False, textured=True)

    # walls: a low concrete plinth with glazing above, on all four sides
    plinth = 0.5
    for lo, hi in (
        ((x_min, y_min, 0), (x_min + 0.15, y_max, plinth)),
        ((x_max - 0.15, y_min, 0), (x_max, y_max, plinth)),
        ((x_min, y_min, 0), (x_max, y_min + 0.15, plinth)),
        ((x_min, y_max - 0.15, 0), (x_max, y_max, plinth)),
    ):
        _box(b, "wall", lo, hi, material="wall")
    for lo, hi in (
        ((x_min + 0.05, y_min, plinth), (x_min + 0.1, y_max, H_house)),
        ((x_max - 0.1, y_min, plinth), (x_max - 0.05, y_max, H_house)),
        ((x_min, y_min + 0.05, plinth), (x_max, y_min + 0.1, H_house)),
        ((x_min, y_max - 0.1, plinth), (x_max, y_max - 0.05, H_house)),
    ):
        _box(b, "roof_glass", lo, hi, material="glass", collide=False, textured=True)

    # structure: columns on a grid, gutters and trusses at eave height, a Venlo glass roof
    col_x = np.arange(x_min + 0.3, x_max, 3.0)
    col_y = np.array(sorted({y_min + 0.2, y_max - 0.2} | {cfg.row_y(j) for j in range(0, cfg.num_paths + 1, 2)}))
    for cx in col_x:
        for cy in col_y:
            b.solid("post", "steel", "box", (0.04, 0.04, 0.5 * H_house), pos=(cx, cy, 0.5 * H_house))
        _box(b, "roof_frame", (cx - 0.03, y_min, H_house - 0.12), (cx + 0.03, y_max, H_house), material="steel", collide=False)
        truss = MeshAccumulator()
        for cy, cy_next in zip(col_y[:-1], col_y[1:]):
            span = cy_next - cy
            for t in np.linspace(0.1, 0.9, 5):  # diagonals of the truss
                yy = cy + t * span
                zz = H_house - 0.12 - 0.35 * math.sin(math.pi * t)
                v, f = tube(np.array([[cx, yy, H_house - 0.06], [cx, yy + 0.3, zz]]), 0.012, sides=4)
                truss.add(v, f)
        b.mesh_geom("roof_frame", truss, material="steel")
    for cy in col_y:
        _box(b, "roof_frame", (x_min, cy - 0.08, H_house - 0.1), (x_max, cy + 0.08, H_house), material="steel", collide=False)
    ridge = 0.8
    for cy, cy_next in zip(col_y[:-1], col_y[1:]):
        span = cy_next - cy
        half = 0.5 * span
        slope = math.atan2(ridge, half)
        plen = math.hypot(ridge, half)
        for sgn in (1.0, -1.0):
            yc = cy + half - sgn * half / 2
            q = (math.cos(sgn * slope / 2), math.sin(sgn * slope / 2), 0.0, 0.0)
            b.geom(
                "roof_glass",
                "box",
                (0.5 * (x_max - x_min), 0.5 * plen, 0.01),
                pos=(0.5 * (x_min + x_max), yc, H_house + ridge / 2),
                quat=q,
                material="glass",
            )
        for rx in np.arange(x_min, x_max, 1.0):  # glazing bars
            b.solid(
                "roof_frame",
                "steel",
                "box",
                (0.015, 0.5 * plen, 0.02),
                pos=(rx, cy + half / 2, H_house + ridge / 2 - 0.02),
                quat=(math.cos(slope / 2), math.sin(slope / 2), 0, 0),
                collide=False,
            )
            b.solid(
                "roof_frame",
                "steel",
                "box",
                (0.015, 0.5 * plen, 0.02),
                pos=(rx, cy + 1.5 * half, H_house + ridge / 2 - 0.02),
                quat=(math.cos(-slope / 2), math.sin(-slope / 2), 0, 0),
                collide=False,
            )

    # rows: heating pipes, drip hose, crop wire, posts at both ends and in the middle, plants
    for j in range(cfg.num_paths + 1):
        ry = cfg.row_y(j)
        for dy in (-0.18, 0.18):
            b.solid("pipe", "pipe", "cylinder", (0.026,), fromto=(-0.1, ry + dy, 0.12, L + 0.4, ry + dy, 0.12))
            for sx in np.arange(0.3, L, 1.5):  # pipe supports
                _box(b, "pipe", (sx - 0.02, ry + dy - 0.02, 0.0), (sx + 0.02, ry + dy + 0.02, 0.095), material="steel")
        b.solid("pipe", "pipe", "cylinder", (0.026,), fromto=(L + 0.4, ry - 0.18, 0.12, L + 0.4, ry + 0.18, 0.12))
        b.solid("hose", "hose_black", "cylinder", (0.008,), fromto=(0.0, ry + 0.05, 0.01, L, ry + 0.05, 0.01), sides=4)
        wire_z = cfg.plant_height + 0.35
        b.solid("post", "steel", "cylinder", (0.004,), fromto=(-0.3, ry, wire_z, L + 0.3, ry, wire_z), sides=4)
        for px in (-0.3, 0.5 * L, L + 0.3):
            b.solid("post", "steel", "box", (0.03, 0.03, 0.5 * (wire_z + 0.1)), pos=(px, ry, 0.5 * (wire_z + 0.1)))

    b.material("stem", rgba=(*pal["stem"], 1), specular=0.1)
    leaf_mats = [b.material(f"leaf{k}", rgba=(*c, 1), specular=0.15, shininess=0.3) for k, c in enumerate(pal["leaf"])]
    b.material("leaf_yellow", rgba=(*pal["yellow"], 1), specular=0.1)
    b.material("branch", rgba=(*pal["branch"], 1), specular=0.1)
    b.material("fruit_red", rgba=(0.78, 0.12, 0.07, 1), specular=0.6, shininess=0.7)
    b.material("fruit_green", rgba=(0.45, 0.62, 0.22, 1), specular=0.5, shininess=0.6)
    plant_x = np.arange(0.25, L - 0.1, cfg.plant_spacing)
    for j in range(cfg.num_paths + 1):
        ry = cfg.row_y(j)
        for px in plant_x:
            if abs(px - 0.5 * L) < 0.12 or np.min(np.abs(col_x - px)) < 0.12:
                continue  # a post or column stands here
            jitter = layout_rng.normal(0.0, 0.02, 2)  # planting position: the same on both dates
            leaf_accs = [MeshAccumulator() for _ in leaf_mats]
            yellow_acc = MeshAccumulator()
            branch_acc = MeshAccumulator()
            fruit_accs = [MeshAccumulator(), MeshAccumulator()]
            _plant(b, growth_rng, px + jitter[0], ry + jitter[1], cfg, pal, leaf_accs, yellow_acc, branch_acc, fruit_accs)
            b.mesh_geom("fruit", fruit_accs[0], material="fruit_red")
            b.mesh_geom("fruit", fruit_accs[1], material="fruit_green")
            for acc, mat in zip(leaf_accs, leaf_mats):
                b.mesh_geom("leaf", acc, material=mat)
            b.mesh_geom("leaf", yellow_acc, material="leaf_yellow")
            b.mesh_geom("branch", branch_acc, material="branch")

    if cfg.clutter:
        _clutter(b, layout_rng, cfg, x_min, y_min, y_max)
    for o in cfg.obstacles:
        _obstacle(b, o)
    for k, o in enumerate(cfg.unseen_objects):
        add_unseen_object(b, o, f"unseen{k}")

    paths = [
        PathSegment(np.array([0.0, cfg.path_y(i), 0.0]), np.array([L, cfg.path_y(i), 0.0]), cfg.path_width) for i in range(cfg.num_paths)
    ]
    bounds = (x_min, y_min, x_max, y_max)

    def sampler(rng: np.random.Generator) -> np.ndarray:
        path = paths[int(rng.integers(len(paths)))]
        s = rng.uniform(-1.2, L - 0.8)
        lateral = rng.normal(0.0, 0.1)
        yaw = path.heading + rng.normal(0.0, 0.12)
        if rng.random() < 0.15:
            yaw += math.pi
            s = rng.uniform(1.0, L + 0.3)
        pos = path.point(s) + np.array([0.0, lateral, rng.uniform(0.55, 0.85)])
        return look_pose(pos, yaw, rng.uniform(0.05, 0.3), rng.normal(0.0, 0.02))

    return compile_scene(
        f"greenhouse_{cfg.variant}",
        b.xml(),
        b.assets,
        "void",
        paths,
        cfg.obstacles,
        bounds,
        (0.55, 0.85),
        sampler,
        unseen_objects=cfg.unseen_objects,
    )


def _clutter(b: MjcfBuilder, rng: np.random.Generator, cfg: GreenhouseConfig, x_min: float, y_min: float, y_max: float) -> None:
    """Crates stacked on the headland and at path ends (in the rows, off the paths), hoses on reels."""
    mats = ["crate_blue", "crate_black", "crate_red"]
    # stacks along the front wall
    for y0 in np.arange(y_min + 0.5, y_max - 0.5, 1.3):
        if rng.random() < 0.45:
            continue
        mat = mats[int(rng.integers(3))]
        for level in range(int(rng.integers(1, 5))):
            _box(
                b,
                "crate",
                (x_min + 0.25, y0, 0.3 * level),
                (x_min + 0.85, y0 + 0.4, 0.3 * level + 0.28),
                material=mat,
                textured=mat == "crate_blue",
            )
    # a crate or two at row ends (on the soil strip, not on a path)
    for j in range(cfg.num_paths + 1):
        if rng.random() < 0.5:
            ry = cfg.row_y(j)
            x0 = cfg.path_length + rng.uniform(0.5, 0.7)
            mat = mats[int(rng.integers(3))]
            _box(
                b,
                "crate",
                (x0 - 0.2, ry - 0.2, 0.0),
                (x0 + 0.2, ry + 0.2, 0.28),
                material=mat,
                quat=quat_yaw(rng.normal(0, 0.2)),
                textured=mat == "crate_blue",
            )
    # a hose reel on the headland beside the first row and a hose lying along the front wall
    ry = cfg.row_y(0)
    reel = np.array([-0.9, ry - 0.1, 0.3])
    b.solid("hose", "hose_green", "cylinder", (0.28, 0.12), pos=reel, quat=quat_from_z_to((0.0, 1.0, 0.0)), sides=16)
    t = np.linspace(0.0, 1.0, 12)
    pts = np.column_stack([x_min + 0.95 + 0.15 * np.sin(6 * t), y_min + 0.4 + t * (y_max - y_min - 0.8), np.full_like(t, 0.015)])
    acc = MeshAccumulator()
    v, f = tube(pts, 0.014, sides=6)
    acc.add(v, f)
    b.mesh_geom("hose", acc, material="hose_green")


def greenhouse_scene(variant: str = "A", seed: int = 0, **kwargs) -> Scene:
    """Shorthand: ``build_greenhouse(GreenhouseConfig(seed=seed, variant=variant, **kwargs))``."""
    return build_greenhouse(GreenhouseConfig(seed=seed, variant=variant, **kwargs))


def path_start_pose(scene: Scene, index: int = 0, offset: float = -0.8) -> Tuple[float, float, float]:
    """(x, y, yaw) on the centre line of path ``index``, ``offset`` metres along it from its start."""
    path = scene.paths[index]
    p = path.point(offset)
    return float(p[0]), float(p[1]), path.heading
