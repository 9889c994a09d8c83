"""Source-domain stand-ins for the labeled public datasets: CamVid, Cityscapes, Freiburg Forest.

Each is a seeded outdoor scene with its own layout, textures, colour statistics and lighting,
so that a model trained on it meets a domain gap in the greenhouse:

- ``camvid``: a sunny, warm British-looking street: two-lane asphalt road with dashed centre line,
  raised sidewalks (beige paving or concrete slabs, changing from block to block), brick and
  render house fronts, parked cars, lamp posts, street trees, pedestrians, a blue sky; camera on
  a car (~1.2 m).
- ``cityscapes``: an overcast German city street: wide four-lane road, sidewalks of grey
  cobblestones or light concrete slabs, taller grey/white apartment blocks, many parked cars,
  poles and signs, fences, trees in planters, a pale sky; camera on a car (~1.3 m).
- ``freiburg_forest``: a forest trail in summer: a dirt trail through grass, trees (trunks +
  foliage), bushes, tall grass clumps and a bright sky; camera on a small robot (~1 m).
"""

import math
from dataclasses import dataclass
from typing import List, Tuple

import numpy as np

from .mjcf import MjcfBuilder, lens_leaflet, low_poly_sphere, noise_texture, shift_hsv
from .scene import PathSegment, Scene, compile_scene, look_pose

DOMAINS: Tuple[str, ...] = ("camvid", "cityscapes", "freiburg_forest")


@dataclass
class SourceDomainConfig:
    """Parameters of a source-domain scene.

    Attributes:
        domain: one of :data:`DOMAINS`.
        length: length of the street / trail [m].
        density: relative amount of objects (cars, trees, people) along it.
        look: False: the domain's own light and ground colours; True: another light (sun
            direction, colour and strength, ambient) and other ground surfaces (road, sidewalk,
            trail and grass colours and texture contrast) drawn from the scene's seed
            (:func:`source_look`), for source models that have seen more than one street or trail.
    """

    domain: str = "camvid"
    length: float = 60.0
    density: float = 1.0
    look: bool = False

    def __post_init__(self) -> None:
        if self.domain not in DOMAINS:
            raise ValueError(f"source domain must be one of {DOMAINS}, got {self.domain!r}")
        if not (10.0 <= self.length <= 300.0):
            raise ValueError(f"length must be in [10, 300] m, got {self.length}")


#: Ground colours a varied source scene draws from: roads and trails of real datasets span dark and
#: light asphalt, concrete, red pavers, sand, gravel and dark soil.
_GROUND_COLOURS = ((0.3, 0.3, 0.31), (0.45, 0.45, 0.46), (0.62, 0.61, 0.58), (0.78, 0.77, 0.74), (0.55, 0.34, 0.27),
                   (0.6, 0.52, 0.4), (0.52, 0.5, 0.46), (0.2, 0.16, 0.12), (0.14, 0.14, 0.14))


def source_look(seed: int, domain: str) -> dict:
    """The light and ground of a varied source scene (``SourceDomainConfig.look``), drawn from ``seed``:
    ``light_dir``, ``light_rgb``, ``ambient``, ``road``/``walk``/``trail`` base colours (0..1),
    ``contrast`` (texture noise factor), ``grass_hue`` (degrees of shift) and ``grass_value`` (factor)."""
    rng = np.random.default_rng([int(seed), 103, DOMAINS.index(domain)])
    az, el = rng.uniform(-math.pi, math.pi), math.radians(rng.uniform(20.0, 85.0))
    warmth = rng.uniform(-1.0, 1.0)
    tint = np.array([1.0 + 0.15 * warmth, 1.0, 1.0 - 0.3 * warmth])
    strength = rng.uniform(0.35, 1.0)

    def ground():
        base = np.asarray(_GROUND_COLOURS[int(rng.integers(len(_GROUND_COLOURS)))])
        return tuple(float(v) for v in np.clip(base * rng.uniform(0.85, 1.15) + rng.uniform(-0.03, 0.03, 3), 0.02, 0.98))

    return dict(
        light_dir=(-math.cos(el) * math.cos(az), -math.cos(el) * math.sin(az), -math.sin(el)),
        light_rgb=tuple(float(v) for v in np.clip(strength * tint / tint.max(), 0.0, 1.0)),
        ambient=tuple(float(v) for v in np.clip(rng.uniform(0.2, 0.5) * (1.0 + 0.1 * warmth * np.array([1.0, 0.0, -1.0])), 0, 1)),
        road=ground(), walk=[ground(), ground()], trail=ground(),
        contrast=float(rng.uniform(0.5, 2.0)),
        grass_hue=float(rng.uniform(-25.0, 20.0)), grass_value=float(rng.uniform(0.7, 1.3)),
    )


def _shift_greens(colours, look: dict) -> List[Tuple[float, float, float]]:
    """``colours`` in the hue and brightness of a varied scene's vegetation (:func:`source_look`)."""
    shifted = shift_hsv(colours, look["grass_hue"], 1.0, look["grass_value"], hue_range=(40.0, 160.0))
    return [tuple(float(v) for v in c) for c in shifted]


def _tree(
    b: MjcfBuilder,
    rng: np.random.Generator,
    x: float,
    y: float,
    height: float,
    crown: float,
    trunk_r: float,
    foliage_mats: List[str],
    trunk_mat: str,
) -> None:
    """A tree: a trunk (collides) and a crown of foliage blobs and leaf lenses (no collision)."""
    b.solid(
        "trunk",
        trunk_mat,
        "cylinder",
        (trunk_r,),
        fromto=(x, y, 0.0, x + rng.normal(0, 0.05), y + rng.normal(0, 0.05), height * 0.65),
        sides=8,
    )
    acc = b.batch("foliage", foliage_mats[int(rng.integers(len(foliage_mats)))])
    centre = np.array([x, y, height * 0.72])
    for _ in range(int(6 + 4 * crown)):
        off = rng.normal(0.0, 1.0, 3) * np.array([crown * 0.5, crown * 0.5, crown * 0.35])
        v, f = low_poly_sphere(centre + off, crown * rng.uniform(0.35, 0.6), 8, 6)
        acc.add(v, f)
    for _ in range(40):
        d = rng.normal(0.0, 1.0, 3)
        d /= np.linalg.norm(d)
        p = centre + d * crown * rng.uniform(0.6, 1.0) * np.array([1.0, 1.0, 0.7])
        a = np.cross(d, [0.0, 0.0, 1.0])
        a /= np.linalg.norm(a) + 1e-9
        v, f = lens_leaflet(p, a, np.cross(d, a), 0.5, 0.3, thickness=0.02, rim=6)
        acc.add(v, f)


def _person(b: MjcfBuilder, rng: np.random.Generator, x: float, y: float) -> None:
    shirt = tuple(rng.uniform(0.1, 0.9, 3))
    h = rng.uniform(1.6, 1.85)
    b.geom("person", "capsule", (0.09,), fromto=(x - 0.08, y, 0.1, x - 0.08, y, 0.45 * h), rgba=(0.15, 0.15, 0.25, 1))
    b.geom("person", "capsule", (0.09,), fromto=(x + 0.08, y, 0.1, x + 0.08, y, 0.45 * h), rgba=(0.15, 0.15, 0.25, 1))
    b.geom("person", "capsule", (0.17,), fromto=(x, y, 0.55 * h, x, y, 0.78 * h), rgba=(*shirt, 1))
    b.geom("person", "sphere", (0.11,), pos=(x, y, 0.9 * h), rgba=(0.8, 0.62, 0.5, 1))


def _car(b: MjcfBuilder, rng: np.random.Generator, x: float, y: float, yaw: float, palette: List[Tuple[float, float, float]]) -> None:
    colour = palette[int(rng.integers(len(palette)))]
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    L, W = rng.uniform(3.8, 4.8), rng.uniform(1.7, 1.9)
    quat = (math.cos(yaw / 2), 0, 0, math.sin(yaw / 2))
    name = f"car_{len(b._materials)}"
    b.material(name, rgba=(*colour, 1), specular=0.8, shininess=0.8, reflectance=0.0)
    b.solid("car", name, "box", (L / 2, W / 2, 0.38), pos=(x, y, 0.68), quat=quat)
    off = R @ np.array([-0.2, 0.0, 0.0])
    b.solid("car", "car_glass", "box", (L * 0.27, W * 0.45, 0.27), pos=(x + off[0], y + off[1], 1.3), quat=quat)
    for dx in (-0.36 * L, 0.36 * L):
        for dy in (-W / 2, W / 2):
            p = R @ np.array([dx, dy, 0.0])
            a = R @ np.array([0.0, 0.12, 0.0])
            b.solid(
                "car",
                "tyre",
                "cylinder",
                (0.32,),
                fromto=(x + p[0] - a[0], y + p[1] - a[1], 0.32, x + p[0] + a[0], y + p[1] + a[1], 0.32),
                sides=10,
            )


def _facade_texture(rng: np.random.Generator, wall_rgb, window_rgb, frame_rgb, size: int = 128) -> np.ndarray:
    wall = noise_texture(rng, size, wall_rgb, 0.08, blur=0.8)
    img = wall.copy()
    wx = size // 4
    for i in range(4):
        for j in range(4):
            x0, y0 = i * wx + wx // 5, j * wx + wx // 6
            img[y0 : y0 + int(wx * 0.6), x0 : x0 + int(wx * 0.6)] = np.asarray(frame_rgb) * 255
            img[y0 + 2 : y0 + int(wx * 0.6) - 2, x0 + 2 : x0 + int(wx * 0.6) - 2] = np.asarray(window_rgb) * 255 * rng.uniform(0.8, 1.2)
    return np.clip(img, 0, 255).astype(np.uint8)


def _street(cfg: SourceDomainConfig, seed: int) -> Scene:
    rng = np.random.default_rng([seed, 101, DOMAINS.index(cfg.domain)])
    L = cfg.length
    camvid = cfg.domain == "camvid"
    b = MjcfBuilder(cfg.domain)
    b.extent = 40.0
    if camvid:
        road_w, walk_w = 7.0, 2.5
        b.skybox = ((0.35, 0.55, 0.9), (0.8, 0.88, 0.98))
        b.visual.update(ambient=(0.35, 0.33, 0.3), diffuse=(0.2, 0.2, 0.2), haze=(0.75, 0.82, 0.95, 1))
        light = ((0.5, 0.4, -0.7), (0.85, 0.78, 0.62), (0.3, 0.3, 0.3))
        asphalt = noise_texture(rng, 128, (0.3, 0.3, 0.31), 0.15, blur=0.7)
        walk_tex = ("checker", (0.74, 0.68, 0.56), (0.68, 0.62, 0.5))
        walk_concrete = [(0.7, 0.69, 0.66), (0.58, 0.57, 0.55)]
        facades = [
            ((0.62, 0.3, 0.22), (0.25, 0.3, 0.38), (0.9, 0.9, 0.88)),
            ((0.85, 0.78, 0.62), (0.2, 0.25, 0.3), (0.95, 0.95, 0.95)),
            ((0.55, 0.25, 0.2), (0.3, 0.35, 0.4), (0.2, 0.2, 0.2)),
        ]
        heights = (5.0, 10.0)
        car_colours = [(0.7, 0.1, 0.1), (0.1, 0.2, 0.55), (0.85, 0.85, 0.85), (0.1, 0.1, 0.1), (0.55, 0.55, 0.6), (0.2, 0.45, 0.2)]
        foliage = [(0.25, 0.42, 0.15), (0.3, 0.45, 0.18)]
    else:
        road_w, walk_w = 12.0, 3.5
        b.skybox = ((0.72, 0.75, 0.8), (0.88, 0.89, 0.9))
        b.visual.update(ambient=(0.45, 0.46, 0.48), diffuse=(0.25, 0.25, 0.26), haze=(0.85, 0.86, 0.88, 1))
        light = ((-0.2, 0.1, -1.0), (0.45, 0.46, 0.5), (0.05, 0.05, 0.05))
        asphalt = noise_texture(rng, 128, (0.38, 0.38, 0.4), 0.08, blur=1.2)
        walk_tex = ("checker", (0.55, 0.55, 0.56), (0.47, 0.47, 0.49))
        walk_concrete = [(0.66, 0.66, 0.65), (0.74, 0.73, 0.7)]
        facades = [
            ((0.78, 0.78, 0.76), (0.15, 0.18, 0.2), (0.3, 0.3, 0.3)),
            ((0.6, 0.6, 0.62), (0.12, 0.14, 0.16), (0.85, 0.85, 0.85)),
            ((0.82, 0.76, 0.66), (0.18, 0.2, 0.22), (0.4, 0.4, 0.4)),
        ]
        heights = (12.0, 22.0)
        car_colours = [(0.15, 0.15, 0.17), (0.75, 0.75, 0.78), (0.4, 0.42, 0.45), (0.9, 0.9, 0.92), (0.12, 0.16, 0.3)]
        foliage = [(0.2, 0.32, 0.14), (0.24, 0.34, 0.16)]
    if cfg.look:  # another light and other ground surfaces (the layout stays the seed's)
        look = source_look(seed, cfg.domain)
        light = (look["light_dir"], look["light_rgb"], (0.2, 0.2, 0.2))
        b.visual.update(ambient=look["ambient"])
        asphalt = noise_texture(rng, 128, look["road"], 0.12 * look["contrast"], blur=0.9)
        walk_tex = ("checker", look["walk"][0], tuple(0.9 * v for v in look["walk"][0]))
        walk_concrete = [look["walk"][1], tuple(float(min(1.0, 1.1 * v)) for v in look["walk"][1])]
        foliage = _shift_greens(foliage, look)
    b.light(light[0], light[1], specular=light[2])
    b.texture_png("asphalt", asphalt)
    b.material("asphalt", texture="asphalt", texrepeat=(0.3, 0.3), texuniform=True, specular=0.1)
    b.texture_builtin("paving", walk_tex[0], walk_tex[1], walk_tex[2], 64, 64)
    b.material("paving", texture="paving", texrepeat=(1.5, 1.5), texuniform=True, specular=0.05)
    # Sidewalks change their surface from block to block, as the real datasets' do: the paving
    # stones above and plain concrete slabs of a few greys (one look per domain would teach the
    # source models that "ground" is a single colour).
    pavings = ["paving"]
    for k, rgb in enumerate(walk_concrete):
        b.texture_png(f"walk_concrete{k}", noise_texture(rng, 128, rgb, 0.06, blur=1.0))
        pavings.append(b.material(f"walk_concrete{k}", texture=f"walk_concrete{k}", texrepeat=(1.0, 1.0), texuniform=True, specular=0.05))
    b.material("marking", rgba=(0.92, 0.92, 0.88, 1), specular=0.1)
    b.material("car_glass", rgba=(0.1, 0.12, 0.16, 1), specular=0.9, shininess=0.9)
    b.material("tyre", rgba=(0.05, 0.05, 0.05, 1))
    b.material("pole", rgba=(0.3, 0.32, 0.3, 1) if camvid else (0.55, 0.56, 0.58, 1), specular=0.4)
    b.material("fence", rgba=(0.2, 0.25, 0.2, 1) if camvid else (0.6, 0.6, 0.62, 1), specular=0.3)
    b.material("trunk", rgba=(0.3, 0.23, 0.16, 1))
    fol = [b.material(f"foliage{k}", rgba=(*c, 1), specular=0.05) for k, c in enumerate(foliage)]
    for k, (wall, win, frame) in enumerate(facades):
        b.texture_png(f"facade{k}", _facade_texture(rng, wall, win, frame))
        b.material(f"facade{k}", texture=f"facade{k}", texrepeat=(0.25, 0.25), texuniform=True, specular=0.05)

    x0, x1 = -10.0, L + 10.0
    hw = road_w / 2
    b.geom("road", "box", (0.5 * (x1 - x0), hw, 0.01), pos=(0.5 * (x0 + x1), 0, 0.0), material="asphalt")
    lanes = [0.0] if camvid else [-hw / 2, 0.0, hw / 2]
    for ly in lanes:
        for mx in np.arange(x0, x1, 6.0 if camvid else 9.0):
            w = 0.12 if ly == 0.0 or camvid else 0.1
            b.geom("road", "box", (1.5, w, 0.002), pos=(mx, ly, 0.011), material="marking")
    for sgn in (-1.0, 1.0):
        yc = sgn * (hw + walk_w / 2)
        xs = x0
        while xs < x1:
            xe = min(x1, xs + rng.uniform(6.0, 14.0))
            mat = pavings[int(rng.integers(len(pavings)))]
            b.geom("sidewalk", "box", (0.5 * (xe - xs), walk_w / 2, 0.07), pos=(0.5 * (xs + xe), yc, 0.07), material=mat)
            xs = xe
        b.solid("sidewalk", "marking", "box", (0.5 * (x1 - x0), 0.08, 0.08), pos=(0.5 * (x0 + x1), sgn * (hw + 0.08), 0.08), collide=False)
        # building fronts
        x = x0
        while x < x1:
            w = rng.uniform(5.0, 12.0)
            h = rng.uniform(*heights)
            depth = 8.0
            yb = sgn * (hw + walk_w + depth / 2 + rng.uniform(0.0, 0.5 if camvid else 0.1))
            b.geom(
                "building",
                "box",
                (w / 2, depth / 2, h / 2),
                pos=(x + w / 2, yb, h / 2),
                material=f"facade{int(rng.integers(len(facades)))}",
                collide=True,
            )
            x += w + (rng.uniform(0.0, 3.0) if camvid else 0.0)
        # parked cars, poles, trees, fences, people
        xs = np.arange(x0 + 3, x1 - 3, 5.5 / cfg.density)
        for cx in xs:
            r = rng.random()
            if r < (0.45 if camvid else 0.7):
                _car(b, rng, cx + rng.normal(0, 0.4), sgn * (hw - 1.1), 0.0 if sgn > 0 else math.pi, car_colours)
        for px in np.arange(x0 + 2, x1, 14.0 if camvid else 9.0):
            yp = sgn * (hw + 0.45)
            ph = 6.0 if camvid else 8.0
            b.solid("pole", "pole", "cylinder", (0.07 if camvid else 0.1,), fromto=(px, yp, 0.0, px, yp, ph), sides=8)
            b.solid("pole", "pole", "cylinder", (0.05,), fromto=(px, yp, ph, px, yp - sgn * 1.5, ph), sides=6, collide=False)
            if not camvid:
                b.solid("pole", "marking", "box", (0.02, 0.35, 0.35), pos=(px + 3.0, yp, 2.6), collide=False)
                b.solid("pole", "pole", "cylinder", (0.04,), fromto=(px + 3.0, yp, 0.0, px + 3.0, yp, 2.3), sides=6)
        for tx in np.arange(x0 + 6 + rng.uniform(0, 4), x1, (11.0 if camvid else 16.0) / cfg.density):
            ty = sgn * (hw + walk_w * (0.55 if camvid else 0.4))
            _tree(b, rng, tx, ty, rng.uniform(5, 9), rng.uniform(1.6, 2.6), 0.15, fol, "trunk")
            if not camvid:  # planter fence around the tree
                b.solid("fence", "fence", "box", (0.7, 0.03, 0.3), pos=(tx, ty + sgn * 0.7, 0.3))
        for _ in range(int(rng.poisson(3 * cfg.density * L / 60.0))):
            _person(b, rng, rng.uniform(x0, x1), sgn * (hw + rng.uniform(0.6, walk_w - 0.3)))
        if not camvid:
            b.solid(
                "fence", "fence", "box", (0.5 * (x1 - x0), 0.02, 0.5), pos=(0.5 * (x0 + x1), sgn * (hw + walk_w - 0.2), 0.6), collide=True
            )

    # cars on the road
    for _ in range(int(rng.poisson(4 * cfg.density * L / 60.0))):
        lane = rng.choice([-1.0, 1.0])
        _car(b, rng, rng.uniform(5, L), lane * hw / 2, 0.0 if lane < 0 else math.pi, car_colours)

    paths = [PathSegment(np.array([0.0, -hw / 2, 0.0]), np.array([L, -hw / 2, 0.0]), hw)]
    cam_h = (1.1, 1.3) if camvid else (1.2, 1.45)

    def sampler(r: np.random.Generator) -> np.ndarray:
        x = r.uniform(0.0, L - 10.0)
        y = r.uniform(-hw * 0.6, 0.0)
        yaw = r.normal(0.0, 0.12) + (math.pi if r.random() < 0.3 else 0.0)
        return look_pose([x, y, r.uniform(*cam_h)], yaw, r.normal(0.05, 0.04), r.normal(0.0, 0.01))

    bounds = (x0, -(hw + walk_w + 8.0), x1, hw + walk_w + 8.0)
    return compile_scene(cfg.domain, b.xml(), b.assets, "sky", paths, [], bounds, cam_h, sampler)


def _forest(cfg: SourceDomainConfig, seed: int) -> Scene:
    rng = np.random.default_rng([seed, 101, DOMAINS.index(cfg.domain)])
    L = cfg.length
    b = MjcfBuilder(cfg.domain)
    b.extent = 40.0
    b.skybox = ((0.45, 0.65, 0.95), (0.92, 0.95, 1.0))
    b.visual.update(ambient=(0.3, 0.33, 0.28), diffuse=(0.2, 0.22, 0.18), haze=(0.8, 0.88, 0.95, 1))
    grass, dirt, contrast = (0.3, 0.5, 0.14), (0.55, 0.45, 0.32), 1.0
    greens = [(0.18, 0.42, 0.1), (0.28, 0.5, 0.12), (0.14, 0.33, 0.1), (0.35, 0.55, 0.18), (0.38, 0.6, 0.18)]
    if cfg.look:  # another light, trail and grass colours (the layout stays the seed's)
        look = source_look(seed, cfg.domain)
        b.light(look["light_dir"], look["light_rgb"], specular=(0.2, 0.2, 0.2))
        b.visual.update(ambient=look["ambient"])
        dirt, contrast = look["trail"], look["contrast"]
        grass, *greens = _shift_greens([grass] + greens, look)
    else:
        b.light((0.3, -0.5, -0.8), (0.95, 0.92, 0.8), specular=(0.2, 0.2, 0.2))
    b.texture_png("grass", noise_texture(rng, 128, grass, 0.25 * contrast, blur=0.5))
    b.material("grass", texture="grass", texrepeat=(0.5, 0.5), texuniform=True, specular=0.0)
    b.texture_png("dirt", noise_texture(rng, 128, dirt, 0.18 * contrast, blur=0.8))
    b.material("dirt", texture="dirt", texrepeat=(0.6, 0.6), texuniform=True, specular=0.02)
    b.texture_builtin("bark", "checker", (0.28, 0.2, 0.13), (0.24, 0.17, 0.1), 16, 64)
    b.material("bark", texture="bark", texrepeat=(2, 6), specular=0.02)
    fol = [b.material(f"foliage{k}", rgba=(*c, 1), specular=0.05) for k, c in enumerate(greens[:4])]
    b.material("blade", rgba=(*greens[4], 1), specular=0.0)

    x0, x1 = -15.0, L + 15.0
    b.geom("grass", "plane", (0.5 * (x1 - x0), 30.0, 0.1), pos=(0.5 * (x0 + x1), 0, 0), material="grass")
    # a gently winding trail made of straight pieces
    knots_x = np.arange(x0, x1 + 5, 5.0)
    knots_y = np.cumsum(rng.normal(0.0, 0.4, len(knots_x)))
    knots_y -= np.interp(0.0, knots_x, knots_y)
    trail_w = rng.uniform(1.8, 2.6)
    for k in range(len(knots_x) - 1):
        dx, dy = knots_x[k + 1] - knots_x[k], knots_y[k + 1] - knots_y[k]
        yaw = math.atan2(dy, dx)
        length = math.hypot(dx, dy)
        b.geom(
            "trail",
            "box",
            (0.5 * length + 0.3, trail_w / 2, 0.01),
            pos=(knots_x[k] + dx / 2, knots_y[k] + dy / 2, 0.0),
            quat=(math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)),
            material="dirt",
        )

    def trail_y(x):
        return np.interp(x, knots_x, knots_y)

    # trees and bushes beside the trail
    for _ in range(int(cfg.density * (x1 - x0) * 1.6)):
        x = rng.uniform(x0, x1)
        side = rng.choice([-1.0, 1.0])
        y = trail_y(x) + side * (trail_w / 2 + rng.exponential(4.0) + 1.2)
        if rng.random() < 0.55:
            _tree(b, rng, x, y, rng.uniform(6, 14), rng.uniform(1.5, 3.2), rng.uniform(0.12, 0.3), fol, "bark")
        else:
            acc = b.batch("foliage", fol[int(rng.integers(len(fol)))])
            for _ in range(4):
                v, f = low_poly_sphere([x + rng.normal(0, 0.4), y + rng.normal(0, 0.4), rng.uniform(0.3, 0.7)], rng.uniform(0.4, 0.8), 8, 5)
                acc.add(v, f)
    # tall grass clumps, also along the trail edges (traversable plants on the way)
    blades = b.batch("grass", "blade")
    for _ in range(int(cfg.density * (x1 - x0) * 6)):
        x = rng.uniform(x0, x1)
        side = rng.choice([-1.0, 1.0])
        y = trail_y(x) + side * (trail_w / 2 + rng.exponential(1.5) - 0.2)
        for _ in range(6):
            h = rng.uniform(0.25, 0.7)
            ang = rng.uniform(0, 2 * math.pi)
            lean = np.array([math.cos(ang) * 0.3, math.sin(ang) * 0.3, 1.0])
            lean /= np.linalg.norm(lean)
            side_ax = np.array([-math.sin(ang), math.cos(ang), 0.0])
            c = np.array([x + rng.normal(0, 0.1), y + rng.normal(0, 0.1), 0.0]) + lean * h / 2
            v, f = lens_leaflet(c, lean, side_ax, h, 0.04, thickness=0.005, rim=4)
            blades.add(v, f)

    paths = [PathSegment(np.array([0.0, 0.0, 0.0]), np.array([L, trail_y(L), 0.0]), trail_w)]

    def sampler(r: np.random.Generator) -> np.ndarray:
        x = r.uniform(0.0, L - 5.0)
        heading = math.atan2(trail_y(x + 2.0) - trail_y(x), 2.0)
        yaw = heading + r.normal(0.0, 0.15) + (math.pi if r.random() < 0.3 else 0.0)
        return look_pose([x, trail_y(x) + r.normal(0, 0.2), r.uniform(0.8, 1.2)], yaw, r.normal(0.08, 0.05), r.normal(0.0, 0.02))

    return compile_scene(cfg.domain, b.xml(), b.assets, "sky", paths, [], (x0, -30.0, x1, 30.0), (0.8, 1.2), sampler)


def build_source_scene(domain, seed: int = 0) -> Scene:
    """Build a source-domain scene: ``domain`` is a :class:`SourceDomainConfig` or a domain name."""
    cfg = domain if isinstance(domain, SourceDomainConfig) else SourceDomainConfig(domain=str(domain))
    if cfg.domain == "freiburg_forest":
        return _forest(cfg, seed)
    return _street(cfg, seed)
