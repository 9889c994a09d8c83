"""Offscreen rendering of RGB, registered depth and per-pixel part ids, and a 2D laser scanner.

The camera is a pinhole camera like a Kinect v2 scaled to the chosen resolution: square pixels
and the 70.6 deg horizontal field of view of the Kinect v2 depth camera (its registered depth
output, which the RGB-D drivers publish at 512x424), so 56 deg vertical at 4:3 (640x480,
320x240). The Kinect v2 colour camera's 84 deg at 16:9 is not used: trav_nav works on 4:3 images.

Rendering (see DESIGN.md): no multisampling (depth at edges stays exact), coarse tessellation,
one pass for RGB + depth and one pass with segmentation colours for part ids. OpenGL needs
``MUJOCO_GL=osmesa`` (or egl) and ``PYOPENGL_PLATFORM`` set to the same before mujoco is
imported. Call :meth:`Renderer.close` when done (or use ``with``).
"""

import math
from dataclasses import dataclass, field
from typing import Optional, Tuple

import cv2
import mujoco
import numpy as np

from ..base.camera import PinholeCamera
from ..base.geometry import R_BODY_OPTICAL, make_transform
from ..base.parts import PART_IDS, PART_TO_CLASS, PART_TO_TRAVERSABLE
from .mjcf import PROXY_GROUP, ROBOT_GROUP
from .scene import Scene

KINECT_V2_HFOV_DEG = 70.6
CULL_GROUP = 5  #: geoms outside the view frustum are moved here for the duration of one scene update


def kinect_v2_camera(width: int = 320, height: int = 240) -> PinholeCamera:
    """Kinect-v2-like intrinsics at ``width`` x ``height``: square pixels, 70.6 deg horizontal fov."""
    return PinholeCamera.from_fov(width, height, KINECT_V2_HFOV_DEG)


@dataclass
class DepthNoise:
    """Depth sensor model (Kinect-v2-like time of flight).

    Attributes:
        sigma0: noise std at ``z0`` [m]; sigma(z) = sigma0 + k * (z - z0)^2 [m].
        k: quadratic growth [1/m]; z0: [m].
        min_range, max_range: depth outside [min, max] is missing (0) [m].
        edge_jump: relative depth jump between neighbouring pixels that marks a depth edge;
            pixels at edges are missing (flying pixels are removed by real drivers too).
        dropout: fraction of randomly missing pixels.
    """

    sigma0: float = 0.0015
    k: float = 0.0019
    z0: float = 0.4
    min_range: float = 0.5
    max_range: float = 8.0
    edge_jump: float = 0.06
    dropout: float = 0.003


@dataclass
class ImageNoise:
    """Colour camera model: exposure gain (log-normal), white-balance jitter, additive + shot noise.

    Attributes:
        exposure_sigma: std of log(gain).
        white_balance_sigma: std of per-channel log gain.
        read_sigma: additive noise std [8-bit levels]; shot: shot-noise factor (std = sqrt(shot * I)).
    """

    exposure_sigma: float = 0.15
    white_balance_sigma: float = 0.03
    read_sigma: float = 1.5
    shot: float = 0.25


@dataclass
class SensorRig:
    """Sensors on the robot and their mounts in base_link (x forward, y left, z up, on the floor).

    Attributes:
        width, height: image size [px]; camera intrinsics follow :func:`kinect_v2_camera`.
        camera_xyz: camera_link position in base_link [m]; camera_pitch: downward tilt [rad].
        laser_xyz: laser position in base_link [m] (Hokuyo UTM-30LX at 0.3 m).
        depth_noise / image_noise: sensor noise models.
    """

    width: int = 320
    height: int = 240
    camera_xyz: Tuple[float, float, float] = (0.25, 0.0, 0.7)
    camera_pitch: float = math.radians(10.0)
    laser_xyz: Tuple[float, float, float] = (0.28, 0.0, 0.3)
    depth_noise: DepthNoise = field(default_factory=DepthNoise)
    image_noise: ImageNoise = field(default_factory=ImageNoise)

    @property
    def camera(self) -> PinholeCamera:
        return kinect_v2_camera(self.width, self.height)

    @property
    def T_base_camera_link(self) -> np.ndarray:
        """(4, 4) camera_link (x forward, z up, pitched down) in base_link."""
        c, s = math.cos(self.camera_pitch), math.sin(self.camera_pitch)
        T = np.eye(4)
        T[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
        T[:3, 3] = self.camera_xyz
        return T

    @property
    def T_camera_link_optical(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = R_BODY_OPTICAL
        return T

    @property
    def T_base_camera(self) -> np.ndarray:
        """(4, 4) camera optical frame (z forward, x right, y down) in base_link."""
        return self.T_base_camera_link @ self.T_camera_link_optical

    @property
    def T_base_laser(self) -> np.ndarray:
        """(4, 4) laser frame (x forward, z up) in base_link."""
        return make_transform(self.laser_xyz)


@dataclass
class SimFrame:
    """One rendered camera frame.

    Attributes:
        rgb: (H, W, 3) uint8 RGB with image noise and exposure variation.
        depth: (H, W) float32 depth along the optical axis [m], registered to rgb, with sensor
            noise; 0 = missing (edges, out of range, dropout).
        depth_gt: (H, W) float32 exact depth [m]; +inf where no geometry is hit (sky).
        part: (H, W) uint8 part ids (trav_nav.base.parts).
        cls: (H, W) uint8 trav_nav classes (PLANT, ARTIFICIAL, GROUND, OTHER).
        trav: (H, W) bool ground-truth traversability.
        camera: intrinsics of the images.
        T_world_camera: (4, 4) pose of the optical frame in the world.
        stamp: sim time [s] (0 when rendered outside a simulator).
    """

    rgb: np.ndarray
    depth: np.ndarray
    depth_gt: np.ndarray
    part: np.ndarray
    cls: np.ndarray
    trav: np.ndarray
    camera: PinholeCamera
    T_world_camera: np.ndarray
    stamp: float = 0.0


class Renderer:
    """Offscreen MuJoCo renderer of a :class:`Scene` with a pinhole camera.

    Args:
        scene: the scene (its model's offscreen buffer is 1280x960 at most).
        width, height: image size [px].
        camera: intrinsics; default Kinect-v2-like at this size.
        depth_noise, image_noise: sensor models (defaults above).
    """

    def __init__(
        self,
        scene: Scene,
        width: int = 320,
        height: int = 240,
        camera: Optional[PinholeCamera] = None,
        depth_noise: Optional[DepthNoise] = None,
        image_noise: Optional[ImageNoise] = None,
    ) -> None:
        model = scene.model
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise ValueError(
                f"image {width}x{height} exceeds the offscreen buffer {model.vis.global_.offwidth}x{model.vis.global_.offheight}"
            )
        self.scene = scene
        self.camera = camera if camera is not None else kinect_v2_camera(width, height)
        if self.camera.size != (width, height):
            raise ValueError(f"camera is {self.camera.width}x{self.camera.height}, renderer is {width}x{height}")
        self.width, self.height = int(width), int(height)
        self.depth_noise = depth_noise if depth_noise is not None else DepthNoise()
        self.image_noise = image_noise if image_noise is not None else ImageNoise()
        self._gl = mujoco.GLContext(self.width, self.height)
        self._gl.make_current()
        self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._scn = mujoco.MjvScene(model, maxgeom=max(2000, model.ngeom + 100))
        self._opt = mujoco.MjvOption()
        self._opt.geomgroup[ROBOT_GROUP] = 0
        self._opt.geomgroup[PROXY_GROUP] = 0
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._pert = mujoco.MjvPerturb()
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.empty((self.height, self.width, 3), np.uint8)
        self._seg = np.empty((self.height, self.width, 3), np.uint8)
        self._zbuf = np.empty((self.height, self.width), np.float32)
        self._segid_part: Optional[np.ndarray] = None
        # geoms that may be culled: finite bounding spheres (planes have rbound 0), visible group 0
        self._cullable = np.flatnonzero((model.geom_rbound > 0) & (model.geom_group == 0))
        self._opt.geomgroup[CULL_GROUP] = 0
        self._near = 0.05
        self._far = 80.0
        self._closed = False
        self._reverse_z = self._detect_reverse_z()

    @staticmethod
    def default_camera(width: int, height: int) -> PinholeCamera:
        return kinect_v2_camera(width, height)

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Free the OpenGL context (explicitly, before interpreter shutdown)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._gl.make_current()
            self._con.free()
        finally:
            self._gl.free()
            self._gl = None  # collected now, not at interpreter shutdown

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ camera
    def _set_camera(self, T_world_camera: np.ndarray) -> None:
        c = self.camera
        n = self._near
        left = -(c.cx + 0.5) / c.fx * n
        right = (c.width - c.cx - 0.5) / c.fx * n
        top = (c.cy + 0.5) / c.fy * n
        bottom = -(c.height - c.cy - 0.5) / c.fy * n
        R = T_world_camera[:3, :3]
        for gl_cam in self._scn.camera:
            gl_cam.pos[:] = T_world_camera[:3, 3]
            gl_cam.forward[:] = R[:, 2]
            gl_cam.up[:] = -R[:, 1]
            gl_cam.frustum_center = 0.5 * (left + right)
            gl_cam.frustum_width = 0.5 * (right - left)
            gl_cam.frustum_bottom = bottom
            gl_cam.frustum_top = top
            gl_cam.frustum_near = n
            gl_cam.frustum_far = self._far
            gl_cam.orthographic = 0

    def _outside_view(self, T_world_camera: np.ndarray) -> np.ndarray:
        """(K,) geom ids in group 0 whose bounding spheres are entirely outside the view frustum."""
        model, data = self.scene.model, self.scene.data
        cand = self._cullable
        if cand.size == 0:
            return cand
        R = T_world_camera[:3, :3]
        p = (data.geom_xpos[cand] - T_world_camera[:3, 3]) @ R  # centres in the optical frame
        r = model.geom_rbound[cand]
        c = self.camera
        out = p[:, 2] < -r
        for lo, hi, f, axis in ((-(c.cx + 0.5), c.width - c.cx - 0.5, c.fx, 0), (-(c.cy + 0.5), c.height - c.cy - 0.5, c.fy, 1)):
            for edge, sign in ((hi / f, 1.0), (lo / f, -1.0)):
                # plane through the optical centre: sign * (x - edge * z) > r * |n| means outside
                n = np.hypot(1.0, edge)
                out |= sign * (p[:, axis] - edge * p[:, 2]) > r * n
        out |= p[:, 2] > self._far + r
        return cand[out]

    def _segid_table(self) -> np.ndarray:
        scn = self._scn
        n = scn.ngeom
        if self._segid_part is not None and len(self._segid_part) == n + 1:
            return self._segid_part
        table = np.full(n + 1, self.scene.background_part, np.uint8)
        geom_part = self.scene.geom_part
        for i in range(n):
            g = scn.geoms[i]
            if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.segid >= 0:
                table[g.segid + 1] = geom_part[g.objid]
            elif g.segid >= 0:
                table[g.segid + 1] = PART_IDS["void"]
        self._segid_part = table
        return table

    def _detect_reverse_z(self) -> bool:
        """Whether the GL backend uses MuJoCo's reverse-z depth (EGL/GLX) or standard z (OSMesa).

        Renders empty space far below the scene: the cleared depth buffer reads 0 with reverse z.
        """
        sky = self._scn.flags[mujoco.mjtRndFlag.mjRND_SKYBOX]
        self._scn.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
        try:
            self._render_passes(_looking_down_from(np.array([0.0, 0.0, -1.0e4])))
        finally:
            self._scn.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = sky
        return bool(self._zbuf.max() < 0.5)

    def _render_passes(self, T_world_camera: np.ndarray) -> None:
        self._gl.make_current()
        model, data = self.scene.model, self.scene.data
        # frustum culling: geoms whose bounding sphere lies outside the view are moved to a hidden
        # group while the scene is updated (MuJoCo draws every geom otherwise), then restored
        hidden = self._outside_view(T_world_camera)
        saved = model.geom_group[hidden].copy()
        model.geom_group[hidden] = CULL_GROUP
        try:
            mujoco.mjv_updateScene(model, data, self._opt, self._pert, self._cam, mujoco.mjtCatBit.mjCAT_ALL, self._scn)
        finally:
            model.geom_group[hidden] = saved
        self._segid_part = None
        self._set_camera(T_world_camera)
        flags = self._scn.flags
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 0
        flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 0
        mujoco.mjr_render(self._rect, self._scn, self._con)
        mujoco.mjr_readPixels(self._rgb, self._zbuf, self._rect, self._con)
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 1
        flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 1
        mujoco.mjr_render(self._rect, self._scn, self._con)
        mujoco.mjr_readPixels(self._seg, None, self._rect, self._con)
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 0
        flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 0

    # ------------------------------------------------------------------ render
    def render_exact(self, T_world_camera: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Noise-free render.

        Returns:
            rgb (H, W, 3) uint8, depth_gt (H, W) float32 [m] (+inf: nothing hit), part (H, W) uint8.
        """
        if self._closed:
            raise RuntimeError("Renderer is closed")
        T_world_camera = np.asarray(T_world_camera, dtype=np.float64)
        if T_world_camera.shape != (4, 4) or not np.all(np.isfinite(T_world_camera)):
            raise ValueError("T_world_camera must be a finite (4, 4) transform")
        self._render_passes(T_world_camera)
        rgb = self._rgb[::-1].copy()
        seg = self._seg[::-1]
        segid = seg[..., 0].astype(np.int32) | (seg[..., 1].astype(np.int32) << 8) | (seg[..., 2].astype(np.int32) << 16)
        table = self._segid_table()
        np.clip(segid, 0, len(table) - 1, out=segid)
        part = table[segid]
        zf = np.float64(self._far)
        zn = np.float64(self._near)
        zb = self._zbuf[::-1].astype(np.float64)
        with np.errstate(divide="ignore"):
            if self._reverse_z:  # 1 at the near plane, 0 at the far plane
                depth = (zn * zf / (zn + zb * (zf - zn))).astype(np.float32)
                background = zb <= 1e-7
            else:  # standard OpenGL depth: 0 at near, 1 at far
                depth = (zn * zf / (zf - zb * (zf - zn))).astype(np.float32)
                background = zb >= 1.0 - 1e-7
        depth[background | (segid == 0)] = np.inf  # the skybox writes depth; segment id 0 = no geom
        return rgb, depth, part

    def render(self, T_world_camera: np.ndarray, rng: Optional[np.random.Generator] = None, stamp: float = 0.0) -> SimFrame:
        """Render one frame with sensor noise from ``rng`` (no noise if ``rng`` is None).

        Args:
            T_world_camera: (4, 4) optical-frame pose (z forward, x right, y down) in the world.
        """
        rgb_exact, depth_gt, part = self.render_exact(T_world_camera)
        if rng is None:
            rgb = rgb_exact
            depth = np.where(np.isfinite(depth_gt) & (depth_gt <= self.depth_noise.max_range), depth_gt, 0.0).astype(np.float32)
        else:
            rgb = apply_image_noise(rgb_exact, rng, self.image_noise)
            depth = apply_depth_noise(depth_gt, rng, self.depth_noise)
        return SimFrame(
            rgb=rgb,
            depth=depth,
            depth_gt=depth_gt,
            part=part,
            cls=PART_TO_CLASS[part],
            trav=PART_TO_TRAVERSABLE[part].astype(bool),
            camera=self.camera,
            T_world_camera=np.array(T_world_camera, dtype=np.float64),
            stamp=float(stamp),
        )


def _looking_down_from(position: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]  # optical z = world -z
    T[:3, 3] = position
    return T


class NoiseBank:
    """A fixed bank of standard-normal float32 samples; each frame reads a window at a random offset.

    Drawing millions of fresh normal samples per frame costs more than rendering; a window of
    a 4x larger bank, at an offset drawn from the frame's generator, stays deterministic per
    seed and looks the same to a network.
    """

    def __init__(self, size: int, seed: int = 20220101) -> None:
        self.values = np.random.default_rng(seed).standard_normal(int(size), dtype=np.float32)

    def take(self, rng: np.random.Generator, n: int) -> np.ndarray:
        if n > self.values.size:
            return rng.standard_normal(n, dtype=np.float32)
        start = int(rng.integers(0, self.values.size - n + 1))
        return self.values[start : start + n]


_BANKS = {}


def _bank(n: int) -> NoiseBank:
    size = 1 << max(16, int(np.ceil(np.log2(4 * n))))
    if size not in _BANKS:
        _BANKS[size] = NoiseBank(size)
    return _BANKS[size]


def apply_image_noise(rgb: np.ndarray, rng: np.random.Generator, noise: ImageNoise) -> np.ndarray:
    """(H, W, 3) uint8 image with exposure gain, white balance, shot and read noise."""
    gain = np.exp(rng.normal(0.0, noise.exposure_sigma) + rng.normal(0.0, noise.white_balance_sigma, 3)).astype(np.float32)
    levels = np.arange(256, dtype=np.float32)
    # per-channel lookup tables: the value after gain and the noise std at that value
    mean_lut = (levels[:, None] * gain[None, :]).reshape(1, 256, 3)
    std_lut = np.sqrt(np.float32(noise.read_sigma**2) + np.float32(noise.shot) * mean_lut)
    src = np.ascontiguousarray(rgb)
    img = cv2.LUT(src, mean_lut)
    img += cv2.LUT(src, std_lut) * _bank(img.size).take(rng, img.size).reshape(img.shape)
    np.maximum(img, 0.0, out=img)
    return cv2.convertScaleAbs(img)  # rounds and saturates to 0..255


def apply_depth_noise(depth_gt: np.ndarray, rng: np.random.Generator, noise: DepthNoise) -> np.ndarray:
    """(H, W) float32 noisy depth [m] with 0 where missing (range, edges, dropout)."""
    z = depth_gt
    finite = np.isfinite(z)
    zf = np.where(finite, z, np.float32(1e4)).astype(np.float32)
    sigma = np.float32(noise.sigma0) + np.float32(noise.k) * (zf - np.float32(noise.z0)) ** 2
    bank = _bank(z.size)
    out = zf + sigma * bank.take(rng, z.size).reshape(z.shape)
    valid = (zf >= noise.min_range) & (zf <= noise.max_range)
    # depth edges: a relative jump to any 4-neighbour (the far side of a jump is a flying pixel)
    thr = np.float32(noise.edge_jump)
    dx = np.abs(np.diff(zf, axis=1)) > thr * np.minimum(zf[:, 1:], zf[:, :-1])
    dy = np.abs(np.diff(zf, axis=0)) > thr * np.minimum(zf[1:, :], zf[:-1, :])
    valid[:, 1:] &= ~dx
    valid[:, :-1] &= ~dx
    valid[1:, :] &= ~dy
    valid[:-1, :] &= ~dy
    if noise.dropout > 0:
        # a normal sample beyond the (1 - dropout) quantile drops the pixel
        from statistics import NormalDist

        cut = np.float32(NormalDist().inv_cdf(1.0 - noise.dropout))
        valid &= bank.take(rng, z.size).reshape(z.shape) < cut
    out[~valid] = 0.0
    return out


@dataclass
class LaserConfig:
    """A 2D laser scanner, by default a Hokuyo UTM-30LX.

    Attributes:
        angle_min, angle_max: first/last beam angle about +z of the laser frame [rad].
        angle_increment: [rad]; range_min, range_max: [m]; noise_sigma: range noise std [m].
    """

    angle_min: float = math.radians(-135.0)
    angle_max: float = math.radians(135.0)
    angle_increment: float = math.radians(0.25)
    range_min: float = 0.1
    range_max: float = 30.0
    noise_sigma: float = 0.01

    @property
    def num_beams(self) -> int:
        return int(round((self.angle_max - self.angle_min) / self.angle_increment)) + 1

    @property
    def angles(self) -> np.ndarray:
        """(N,) float64 beam angles [rad]."""
        return self.angle_min + self.angle_increment * np.arange(self.num_beams)


class Laser:
    """Planar laser scanner by ``mujoco.mj_multiRay``; it sees every visible geom, leaves included.

    The robot's own body is excluded. ``scan(T_world_laser, rng)`` returns (N,) float32 ranges
    [m], +inf where nothing is hit within ``range_max`` (REP-117).
    """

    def __init__(self, scene: Scene, config: Optional[LaserConfig] = None) -> None:
        self.scene = scene
        self.config = config if config is not None else LaserConfig()
        n = self.config.num_beams
        a = self.config.angles
        self._dirs_laser = np.stack([np.cos(a), np.sin(a), np.zeros(n)], axis=1)
        self._geomid = np.zeros(n, np.int32)
        self._dist = np.zeros(n, np.float64)
        self._groups = np.ones(6, np.uint8)
        self._groups[ROBOT_GROUP] = 0
        self._groups[PROXY_GROUP] = 0

    def scan(self, T_world_laser: np.ndarray, rng: Optional[np.random.Generator] = None) -> np.ndarray:
        cfg = self.config
        T = np.asarray(T_world_laser, dtype=np.float64)
        dirs = np.ascontiguousarray(self._dirs_laser @ T[:3, :3].T).ravel()
        pnt = np.ascontiguousarray(T[:3, 3])
        n = cfg.num_beams
        mujoco.mj_multiRay(
            self.scene.model,
            self.scene.data,
            pnt,
            dirs,
            self._groups,
            1,
            self.scene.robot_body,
            self._geomid,
            self._dist,
            None,
            n,
            cfg.range_max,
        )
        ranges = self._dist.astype(np.float32)
        hit = (self._geomid >= 0) & (ranges >= 0)
        if rng is not None and cfg.noise_sigma > 0:
            ranges = ranges + np.float32(cfg.noise_sigma) * rng.standard_normal(n, dtype=np.float32)
        ranges[~hit | (ranges > cfg.range_max)] = np.inf
        ranges[hit & (ranges < cfg.range_min)] = np.inf
        return ranges

    def hit_parts(self, T_world_laser: np.ndarray) -> np.ndarray:
        """(N,) uint8 part ids hit by each beam (void for no hit) — for tests and evaluation."""
        self.scan(T_world_laser)
        out = np.zeros(self.config.num_beams, np.uint8)
        hit = self._geomid >= 0
        out[hit] = self.scene.geom_part[self._geomid[hit]]
        return out
