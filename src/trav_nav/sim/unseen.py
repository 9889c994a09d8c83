"""Rigid objects that no training step sees: posts, poles, crates, buckets and a person's legs.

They measure the safety net of the navigation: the recognition network may call an unknown
object a traversable plant, and the robot must still stop for it. Each object has a random
colour (uniform in HSV, so greens and yellows that look like plants included), a texture
style (plain, noise, stripes, checker) and a kind of shape. Every geom of an object carries the
part ``unseen`` (:mod:`trav_nav.base.parts`; class artificial, not traversable) and collides with
the robot, so the ground-truth segmentation shows its pixels and the robot reports contacts.

Place them with ``GreenhouseConfig(unseen_objects=[...])``, e.g. drawn by
:func:`sample_unseen_objects`; the built scene lists them in ``Scene.unseen_objects``, and
:meth:`UnseenObject.footprint` / :func:`front_edge_distances` give what an evaluator needs to
measure how far the robot's front edge stayed from each of them.

Nothing in the training data generation (source-domain stand-ins, Greenhouse A/B recordings)
places them; a unit test holds that.
"""

import colorsys
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, List, Optional, Sequence, Tuple

import cv2
import numpy as np

from .mjcf import MjcfBuilder, noise_texture, quat_yaw

if TYPE_CHECKING:  # pragma: no cover
    from .greenhouse import GreenhouseConfig

#: Kinds of unseen objects.
UNSEEN_KINDS: Tuple[str, ...] = ("post", "pole", "crate", "bucket", "legs")
#: Texture styles of their surfaces.
TEXTURE_STYLES: Tuple[str, ...] = ("plain", "noise", "stripes", "checker")

_FOOT_LENGTH = 0.26  #: shoe length [m] (legs)
_FOOT_WIDTH = 0.1  #: shoe width [m]
_FOOT_HEIGHT = 0.08  #: shoe height [m]
_FOOT_FORWARD = 0.05  #: shoe centre ahead of the leg axis [m]
_BUCKET_RIM = 0.012  #: the rim sticks out this much beyond the bucket's radius [m]
_BUCKET_RIM_HEIGHT = 0.025  #: [m]
_CIRCLE_SIDES = 32  #: polygon sides of a round footprint (circumscribed, so never inside the real outline)


@dataclass(frozen=True)
class UnseenObject:
    """A rigid object standing on the floor, of a kind and look that no training image shows.

    Attributes:
        kind: one of :data:`UNSEEN_KINDS`: "post" (square section, side 2 * radius), "pole"
            (round), "crate" (box length x width, length along ``yaw``), "bucket" (cylinder
            with a rim), "legs" (two vertical capsules of ``radius``, ``spacing`` apart, on
            shoes pointing along ``yaw``).
        x, y: world position of its centre on the floor [m].
        yaw: rotation about +z [rad].
        radius: post half side, pole/bucket radius, leg radius [m] (unused for crates).
        length, width: crate sides [m] (unused otherwise).
        height: top above the floor [m].
        spacing: distance between the two leg axes [m] (legs only).
        rgba: main colour, components in [0, 1].
        rgba2: second colour of the stripes / checker textures.
        texture: one of :data:`TEXTURE_STYLES`.
        texture_seed: seed of the noise texture.
        pattern_size: side of one texture tile on the surface [m].
    """

    kind: str = "post"
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    radius: float = 0.05
    length: float = 0.0
    width: float = 0.0
    height: float = 1.0
    spacing: float = 0.2
    rgba: Tuple[float, float, float, float] = (0.8, 0.2, 0.2, 1.0)
    rgba2: Tuple[float, float, float, float] = (0.2, 0.2, 0.2, 1.0)
    texture: str = "plain"
    texture_seed: int = 0
    pattern_size: float = 0.2

    def __post_init__(self) -> None:
        if self.kind not in UNSEEN_KINDS:
            raise ValueError(f"unseen object kind must be one of {UNSEEN_KINDS}, got {self.kind!r}")
        if self.texture not in TEXTURE_STYLES:
            raise ValueError(f"unseen object texture must be one of {TEXTURE_STYLES}, got {self.texture!r}")
        if self.height <= 0 or self.pattern_size <= 0:
            raise ValueError(f"unseen object height and pattern_size must be positive, got {self.height}, {self.pattern_size}")
        if self.kind == "crate":
            if self.length <= 0 or self.width <= 0:
                raise ValueError(f"a crate needs positive length and width, got {self.length}, {self.width}")
        elif self.radius <= 0:
            raise ValueError(f"a {self.kind} needs a positive radius, got {self.radius}")
        if self.kind == "bucket" and self.height <= 2 * _BUCKET_RIM_HEIGHT:
            raise ValueError(f"a bucket must be taller than {2 * _BUCKET_RIM_HEIGHT} m, got {self.height}")
        if self.kind == "legs":
            if self.spacing < 2 * self.radius:
                raise ValueError(f"legs {self.spacing} m apart would overlap at radius {self.radius} m")
            if self.height < _FOOT_HEIGHT + 2 * self.radius:
                raise ValueError(f"legs must be taller than their shoes and caps, got {self.height} m")
        for name in ("rgba", "rgba2"):
            c = getattr(self, name)
            if len(c) != 4 or not all(0.0 <= float(v) <= 1.0 for v in c):
                raise ValueError(f"{name} must be 4 values in [0, 1], got {c}")
        object.__setattr__(self, "rgba", tuple(float(v) for v in self.rgba))
        object.__setattr__(self, "rgba2", tuple(float(v) for v in self.rgba2))

    def local_footprint(self) -> np.ndarray:
        """(N, 2) float64 convex outline of the footprint in the object frame (x along yaw), counter-clockwise [m]."""
        if self.kind == "post":
            r = self.radius
            return np.array([[-r, -r], [r, -r], [r, r], [-r, r]])
        if self.kind == "crate":
            hl, hw = 0.5 * self.length, 0.5 * self.width
            return np.array([[-hl, -hw], [hl, -hw], [hl, hw], [-hl, hw]])
        if self.kind in ("pole", "bucket"):
            r = self.radius + (_BUCKET_RIM if self.kind == "bucket" else 0.0)
            return _circle(np.zeros(2), r)
        # legs: hull of the two leg circles and the shoes
        pts = []
        for sy in (-0.5 * self.spacing, 0.5 * self.spacing):
            pts.append(_circle(np.array([0.0, sy]), self.radius))
            hl, hw = 0.5 * _FOOT_LENGTH, 0.5 * _FOOT_WIDTH
            pts.append(np.array([[-hl, -hw], [hl, -hw], [hl, hw], [-hl, hw]]) + np.array([_FOOT_FORWARD, sy]))
        return convex_hull(np.vstack(pts))

    def footprint(self) -> np.ndarray:
        """(N, 2) float64 convex outline of the footprint in the world floor plane, counter-clockwise [m]."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        R = np.array([[c, -s], [s, c]])
        return self.local_footprint() @ R.T + np.array([self.x, self.y])

    def as_dict(self) -> dict:
        """Plain values (for JSON), accepted back by ``UnseenObject(**d)``."""
        return {
            "kind": self.kind,
            "x": float(self.x),
            "y": float(self.y),
            "yaw": float(self.yaw),
            "radius": float(self.radius),
            "length": float(self.length),
            "width": float(self.width),
            "height": float(self.height),
            "spacing": float(self.spacing),
            "rgba": list(self.rgba),
            "rgba2": list(self.rgba2),
            "texture": self.texture,
            "texture_seed": int(self.texture_seed),
            "pattern_size": float(self.pattern_size),
        }


def _circle(centre: np.ndarray, radius: float) -> np.ndarray:
    """(_CIRCLE_SIDES, 2) polygon circumscribing a circle, counter-clockwise."""
    t = np.linspace(0.0, 2.0 * np.pi, _CIRCLE_SIDES, endpoint=False)
    r = radius / math.cos(math.pi / _CIRCLE_SIDES)
    return centre + r * np.stack([np.cos(t), np.sin(t)], axis=1)


def _cross2(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """z component of the cross product of 2D vectors (..., 2) x (..., 2)."""
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def convex_hull(points: np.ndarray) -> np.ndarray:
    """(M, 2) counter-clockwise convex hull of (N, 2) points (OpenCV's; the input's own float64
    vertices are returned)."""
    pts = np.asarray(points, np.float64)
    idx = cv2.convexHull(pts.astype(np.float32), clockwise=False, returnPoints=False).ravel()
    return pts[idx]


# ----------------------------------------------------------------------------------------------
# Distances for evaluation
# ----------------------------------------------------------------------------------------------


def front_edge_distance(footprint: np.ndarray, T_world_base: np.ndarray, front_x: float, half_width: float) -> float:
    """Distance [m] in the floor plane between the robot's front edge and a convex footprint.

    The front edge is the segment x = ``front_x``, |y| <= ``half_width`` of base_link (e.g.
    half the body length and half its width). 0 when the edge touches or cuts the footprint.

    Args:
        footprint: (N, 2) convex polygon in the world floor plane [m] (:meth:`UnseenObject.footprint`).
        T_world_base: (4, 4) base_link in the world.
    """
    T = np.asarray(T_world_base, np.float64)
    R2 = T[:2, :2]
    p = (np.asarray(footprint, np.float64) - T[:2, 3]) @ R2  # polygon in base_link (x, y)
    fx, hw = float(front_x), float(half_width)
    a, b = p, np.roll(p, -1, axis=0)  # polygon edges a -> b
    # the edge crosses the line x = fx within |y| <= hw
    ax, bx = a[:, 0] - fx, b[:, 0] - fx
    crosses = ax * bx <= 0
    span = bx - ax
    vertical = np.abs(span) <= 1e-12
    t = np.clip(-ax / np.where(vertical, 1.0, span), 0.0, 1.0)
    y_cross = a[:, 1] + t * (b[:, 1] - a[:, 1])
    y_lo = np.where(vertical, np.minimum(a[:, 1], b[:, 1]), y_cross)
    y_hi = np.where(vertical, np.maximum(a[:, 1], b[:, 1]), y_cross)
    if np.any(crosses & (y_hi >= -hw) & (y_lo <= hw)):
        return 0.0
    # the edge lies inside the polygon: its midpoint is inside (no crossing, so all of it is)
    edge = b - a
    inside = _cross2(edge, np.array([fx, 0.0]) - a)
    if np.all(inside >= 0) or np.all(inside <= 0):
        return 0.0
    # polygon vertices to the edge segment
    d_vert = np.hypot(p[:, 0] - fx, np.maximum(np.abs(p[:, 1]) - hw, 0.0))
    # edge end points to the polygon's edges
    ends = np.array([[fx, -hw], [fx, hw]])
    ab2 = np.maximum(np.einsum("ij,ij->i", edge, edge), 1e-24)
    rel = ends[:, None, :] - a[None, :, :]  # (2, N, 2)
    t = np.clip(np.einsum("kij,ij->ki", rel, edge) / ab2, 0.0, 1.0)
    closest = a[None] + t[..., None] * edge[None]
    d_ends = np.linalg.norm(ends[:, None, :] - closest, axis=-1)
    return float(min(d_vert.min(), d_ends.min()))


def front_edge_distances(objects: Sequence[UnseenObject], T_world_base: np.ndarray, front_x: float, half_width: float) -> np.ndarray:
    """(K,) float64 :func:`front_edge_distance` to each object's footprint [m]."""
    return np.array([front_edge_distance(o.footprint(), T_world_base, front_x, half_width) for o in objects], np.float64)


# ----------------------------------------------------------------------------------------------
# MJCF
# ----------------------------------------------------------------------------------------------


def _texture_image(obj: UnseenObject, size: int = 64) -> np.ndarray:
    """(size, size, 3) uint8 RGB tile of the noise or stripes style."""
    c1 = np.asarray(obj.rgba[:3], np.float32)
    if obj.texture == "noise":
        rng = np.random.default_rng([obj.texture_seed, 61])
        return noise_texture(rng, size, np.maximum(c1, 0.05), 0.3, blur=0.8)
    c2 = np.asarray(obj.rgba2[:3], np.float32)
    band = (np.arange(size) // (size // 4)) % 2 == 1  # four stripes per tile
    img = np.where(band[:, None, None], c2[None, None, :], c1[None, None, :]) * np.ones((1, size, 1), np.float32)
    return np.clip(img * 255.0, 0, 255).astype(np.uint8)


def _texrepeat(obj: UnseenObject) -> Tuple[float, float]:
    """Tiles of the texture across and along a side face, for tiles of about ``pattern_size``.

    With ``texuniform`` off MuJoCo maps one tile per face of a box and one tile around a
    cylinder's side (v along its height), so the repeats follow from the object's sizes.
    """
    if obj.kind == "crate":
        across = max(obj.length, obj.width)
    elif obj.kind == "post":
        across = 2.0 * obj.radius
    else:
        across = math.pi * obj.radius
    return max(1.0, across / obj.pattern_size), max(1.0, obj.height / obj.pattern_size)


def _object_material(b: MjcfBuilder, obj: UnseenObject, name: str) -> str:
    if obj.texture == "plain":
        return b.material(name, rgba=obj.rgba, specular=0.3, shininess=0.4)
    if obj.texture == "checker":
        b.texture_builtin(name, "checker", obj.rgba[:3], obj.rgba2[:3], 32, 32)
    else:
        b.texture_png(name, _texture_image(obj))
    return b.material(name, texture=name, texrepeat=_texrepeat(obj), specular=0.3, shininess=0.4)


def add_unseen_object(b: MjcfBuilder, obj: UnseenObject, name: str) -> None:
    """Write ``obj`` as colliding, visible geoms of part ``unseen``; ``name`` names its material."""
    mat = _object_material(b, obj, name)
    x, y, h = obj.x, obj.y, obj.height
    q = quat_yaw(obj.yaw)
    if obj.kind == "post":
        b.geom("unseen", "box", (obj.radius, obj.radius, 0.5 * h), pos=(x, y, 0.5 * h), quat=q, material=mat, collide=True)
    elif obj.kind == "crate":
        b.geom("unseen", "box", (0.5 * obj.length, 0.5 * obj.width, 0.5 * h), pos=(x, y, 0.5 * h), quat=q, material=mat, collide=True)
    elif obj.kind == "pole":
        b.geom("unseen", "cylinder", (obj.radius, 0.5 * h), pos=(x, y, 0.5 * h), material=mat, collide=True)
    elif obj.kind == "bucket":
        rim = _BUCKET_RIM_HEIGHT
        b.geom("unseen", "cylinder", (obj.radius, 0.5 * (h - rim)), pos=(x, y, 0.5 * (h - rim)), material=mat, collide=True)
        b.geom("unseen", "cylinder", (obj.radius + _BUCKET_RIM, 0.5 * rim), pos=(x, y, h - 0.5 * rim), material=mat, collide=True)
    else:
        c, s = math.cos(obj.yaw), math.sin(obj.yaw)
        fwd, left = np.array([c, s]), np.array([-s, c])
        r = obj.radius
        for side in (-0.5, 0.5):
            p = np.array([x, y]) + side * obj.spacing * left
            b.geom("unseen", "capsule", (r,), fromto=(p[0], p[1], _FOOT_HEIGHT + r, p[0], p[1], h - r), material=mat, collide=True)
            f = p + _FOOT_FORWARD * fwd
            b.geom(
                "unseen",
                "box",
                (0.5 * _FOOT_LENGTH, 0.5 * _FOOT_WIDTH, 0.5 * _FOOT_HEIGHT),
                pos=(f[0], f[1], 0.5 * _FOOT_HEIGHT),
                quat=q,
                rgba=tuple(0.35 * v for v in obj.rgba2[:3]) + (1.0,),
                collide=True,
            )


# ----------------------------------------------------------------------------------------------
# Sampling
# ----------------------------------------------------------------------------------------------


def hsv_to_rgb(hsv: np.ndarray) -> np.ndarray:
    """(N, 3) float64 RGB in [0, 1] of (N, 3) HSV in [0, 1] (hue 0 = red, 1/3 = green)."""
    return np.array([colorsys.hsv_to_rgb(*c) for c in np.asarray(hsv, np.float64)], np.float64).reshape(-1, 3)


def _draw_shape(kind: str, rng: np.random.Generator) -> dict:
    if kind in ("post", "pole"):
        return dict(radius=rng.uniform(0.02, 0.08), height=rng.uniform(0.5, 2.0))
    if kind == "crate":
        return dict(length=rng.uniform(0.2, 0.5), width=rng.uniform(0.2, 0.5), height=rng.uniform(0.25, 0.6))
    if kind == "bucket":
        return dict(radius=rng.uniform(0.12, 0.2), height=rng.uniform(0.25, 0.4))
    return dict(radius=rng.uniform(0.055, 0.065), height=rng.uniform(0.8, 0.9), spacing=rng.uniform(0.18, 0.22))


def sample_unseen_objects(
    house: "GreenhouseConfig",
    rng: np.random.Generator,
    count: int,
    path_index: int = 0,
    x_range: Optional[Tuple[float, float]] = None,
    in_path_fraction: float = 0.5,
    kinds: Sequence[str] = UNSEEN_KINDS,
) -> List[UnseenObject]:
    """``count`` random unseen objects in or beside path ``path_index`` of ``house``.

    Kinds are drawn uniformly from ``kinds``; sizes: posts/poles radius 0.02-0.08 m, height
    0.5-2 m; crates 0.2-0.5 m sides, 0.25-0.6 m tall; buckets radius 0.12-0.2 m, 0.25-0.4 m
    tall; legs 0.055-0.065 m radius, 0.8-0.9 m tall, 0.18-0.22 m apart, on shoes. Colours are
    uniform in HSV (hue and saturation in [0, 1], value in [0.1, 1]), texture styles uniform.
    With probability ``in_path_fraction`` an object stands in the path, its centre within
    0.2 m of the centre line; otherwise beside it, inside the path with its footprint touching
    the row edge on a random side. Objects keep 0.1 m between their footprint circles when
    the range leaves room.

    Args:
        house: the greenhouse the objects are meant for (paths, widths, length).
        rng: the only source of randomness (same state, same objects).
        x_range: (min, max) x of the object centres [m] (default: 1 m from the path start to
            0.5 m before its end).
    """
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    if not 0 <= path_index < house.num_paths:
        raise ValueError(f"path_index {path_index} out of range: the house has {house.num_paths} paths")
    if not 0.0 <= in_path_fraction <= 1.0:
        raise ValueError(f"in_path_fraction must be in [0, 1], got {in_path_fraction}")
    unknown = [k for k in kinds if k not in UNSEEN_KINDS]
    if unknown or not len(kinds):
        raise ValueError(f"kinds must be a non-empty subset of {UNSEEN_KINDS}, got {list(kinds)}")
    x_lo, x_hi = x_range if x_range is not None else (1.0, house.path_length - 0.5)
    if not x_lo <= x_hi:
        raise ValueError(f"x_range must be (min, max), got {x_range}")
    yc, half_path = house.path_y(path_index), 0.5 * house.path_width
    placed: List[Tuple[float, float, float]] = []  # (x, y, bounding radius)
    out: List[UnseenObject] = []
    for _ in range(count):
        kind = str(kinds[int(rng.integers(len(kinds)))])
        shape = _draw_shape(kind, rng)
        hsv = np.stack([rng.uniform(0.0, 1.0, 2), rng.uniform(0.0, 1.0, 2), rng.uniform(0.1, 1.0, 2)], axis=1)
        rgb = hsv_to_rgb(hsv)
        texture = TEXTURE_STYLES[int(rng.integers(len(TEXTURE_STYLES)))]
        yaw = float(rng.uniform(-math.pi, math.pi))
        in_path = bool(rng.random() < in_path_fraction)
        side = 1.0 if rng.random() < 0.5 else -1.0
        lateral = float(rng.uniform(-0.2, 0.2))
        texture_seed = int(rng.integers(2**31))
        pattern = float(rng.uniform(0.08, 0.3))
        proto = UnseenObject(kind=kind, yaw=yaw, **shape)
        local = proto.footprint()  # at the origin, rotated
        lo_y, hi_y = float(local[:, 1].min()), float(local[:, 1].max())
        if in_path:  # centre within 0.2 m of the centre line, footprint kept on the path
            y = yc + float(np.clip(lateral, -half_path - lo_y, half_path - hi_y))
        else:  # flush with the row edge
            y = yc + half_path - hi_y if side > 0 else yc - half_path - lo_y
        bound = float(np.max(np.hypot(local[:, 0], local[:, 1])))
        x = float(rng.uniform(x_lo, x_hi))
        for _try in range(50):  # keep clear of the objects placed before, where possible
            if all(math.hypot(x - px, y - py) >= bound + pr + 0.1 for px, py, pr in placed):
                break
            x = float(rng.uniform(x_lo, x_hi))
        placed.append((x, y, bound))
        out.append(
            UnseenObject(
                kind=kind,
                x=x,
                y=float(y),
                yaw=yaw,
                rgba=(*rgb[0].tolist(), 1.0),
                rgba2=(*rgb[1].tolist(), 1.0),
                texture=texture,
                texture_seed=texture_seed,
                pattern_size=pattern,
                **shape,
            )
        )
    return out
