"""One perception cycle without ROS: RGB-D frame -> prediction -> voxel map -> clouds.

The perception node (``trav_nav.ros.perception_node``) converts messages, looks up
``T_map_camera`` in tf and hands arrays to :meth:`PerceptionPipeline.process`; everything that
can be decided on arrays (image sizes, time jumps, stage timing, the cloud frame) lives here so
that it is testable with plain pytest.

Clouds are expressed in the camera optical frame of the frame being processed (default), so that
costmap_2d, which ray-traces from the cloud's frame origin unless ``sensor_frame`` is set, clears
along the camera's rays; with ``clouds_in_camera_frame=False`` they stay in the map frame and the
costmap needs ``sensor_frame`` set to the camera frame.
"""

import time
from dataclasses import dataclass, field
from typing import Dict, Optional, Tuple

import numpy as np

from trav_nav.base.camera import PinholeCamera
from trav_nav.base.classes import colourize
from trav_nav.base.geometry import invert, transform_points
from trav_nav.mapping.alignment import TraversabilityAligner
from trav_nav.mapping.voxel_map import IntegrationResult, VoxelMap, VoxelMapConfig

#: Stages timed by :meth:`PerceptionPipeline.process`, in order.
STAGES = ("network", "projection", "binning", "bayes_update", "pruning", "clouds")


class StaleFrame(ValueError):
    """A frame whose stamp is not newer than the last processed one (and not a time jump)."""


def depth_camera(camera: PinholeCamera, depth_shape: Tuple[int, int]) -> Tuple[PinholeCamera, Optional[str]]:
    """The intrinsics of the depth image, and a note if they had to be scaled.

    Args:
        camera: intrinsics from camera_info (of the RGB image that the depth is registered to).
        depth_shape: (H, W) of the depth image.
    Returns:
        (camera of the depth image, None or a sentence saying what was scaled).
    """
    H, W = depth_shape
    if (camera.width, camera.height) == (W, H):
        return camera, None
    note = (
        f"depth image is {W}x{H} but camera_info is {camera.width}x{camera.height}: "
        f"scaling the intrinsics to {W}x{H} (same field of view assumed)"
    )
    return camera.scaled(W, H), note


def size_note(rgb_shape: Tuple[int, int], depth_shape: Tuple[int, int], input_size: Tuple[int, int]) -> Optional[str]:
    """A sentence on how differing RGB / depth sizes are reconciled, or None if they agree."""
    if tuple(rgb_shape) == tuple(depth_shape):
        return None
    w, h = input_size
    H, W = depth_shape
    if W * H >= w * h:
        grid = f"the depth image is resized to {w}x{h} (nearest/min) and the intrinsics scaled to it"
    else:
        grid = f"the predictions are sampled at the {W}x{H} depth pixels (nearest)"
    return f"RGB is {rgb_shape[1]}x{rgb_shape[0]} and depth {W}x{H}: the RGB image is resized to the network input {w}x{h}, {grid}"


@dataclass
class FrameOutput:
    """The result of one cycle. Points are float32 (N, 3) [m] in ``frame`` ("camera" or "map").

    Attributes:
        stamp: the frame's stamp [s].
        frame: "camera" (optical frame of this image) or "map".
        obstacle_points, clearing_points: the two costmap clouds.
        map_points, map_colours (M, 3) uint8, map_labels (M,) uint8, map_traversability (M,)
            float32: every voxel, for rviz.
        labels: (h, w) uint8 prediction; traversability: (h, w) float32, at the network size, as
            the map received it (after the date alignment, when on).
        integration: what the map did.
        timings: stage -> seconds (see :data:`STAGES`).
        was_reset: the map was reset before this frame (time jumped backwards).
        trav_shift: the date alignment's shift of this frame's traversability [logit]; None: alignment off.
    """

    stamp: float
    frame: str
    obstacle_points: np.ndarray
    clearing_points: np.ndarray
    map_points: np.ndarray
    map_colours: np.ndarray
    map_labels: np.ndarray
    map_traversability: np.ndarray
    labels: np.ndarray
    traversability: np.ndarray
    integration: IntegrationResult
    timings: Dict[str, float] = field(default_factory=dict)
    was_reset: bool = False
    trav_shift: Optional[float] = None

    def segmentation_rgb(self) -> np.ndarray:
        """(h, w, 3) uint8 colourised prediction (paper colours)."""
        return colourize(self.labels)


def alignment_off_reason(trav_level: Optional[float], config: VoxelMapConfig) -> Optional[str]:
    """Why the date alignment does not run for a predictor whose calibration drive had plant level
    ``trav_level`` under ``config`` (None: it runs)."""
    if config.geometry_only:
        return "geometry-only map"
    if config.trav_align_window <= 0:
        return "voxel_map/trav_align_window 0"
    if trav_level is None:
        return "the bundle has no trav_level (written before 2026-12-25; `trav_nav bundle-level` adds it)"
    return None


def make_aligner(trav_level: Optional[float], config: VoxelMapConfig) -> Optional[TraversabilityAligner]:
    """The date alignment for a predictor whose calibration drive had plant level ``trav_level``
    (None: no alignment), with ``config``'s window and offset; None where it does not run
    (:func:`alignment_off_reason`)."""
    if alignment_off_reason(trav_level, config) is not None:
        return None
    return TraversabilityAligner(float(trav_level) + config.trav_align_offset, config.trav_align_window)


def alignment_note(trav_level: Optional[float], config: VoxelMapConfig) -> str:
    """One sentence on whether and how the date alignment runs (for a node's start-up log)."""
    reason = alignment_off_reason(trav_level, config)
    if reason is not None:
        return f"date alignment off ({reason})"
    return (f"date alignment on: the plant level brought to {trav_level + config.trav_align_offset:.2f} (the calibration "
            f"drive's {trav_level:.2f} + offset {config.trav_align_offset:g}), running median of {config.trav_align_window} frames")


class PerceptionPipeline:
    """Prediction, back-projection, fusion and cloud extraction of one RGB-D frame.

    Args:
        predictor: anything with ``predict(rgb (H, W, 3) uint8) -> obj`` where ``obj.labels`` is
            (h, w) uint8 and ``obj.traversability`` (h, w) float32 (a
            :class:`trav_nav.model.bundle.ModelBundle`); its ``trav_level`` (the calibration
            drive's plant level, :attr:`trav_nav.model.bundle.BundleMeta.trav_level`; absent or None:
            no alignment) turns on the date alignment (:mod:`trav_nav.mapping.alignment`).
        voxel_map: the map to fuse into (its config sets ranges, voxel size, threshold, mode and
            the alignment's ``trav_align_window`` and ``trav_align_offset``).
        clouds_in_camera_frame: express the clouds in the camera optical frame (else the map frame).
        time_jump_tolerance: a stamp older than the last processed one by more than this [s]
            is a time jump (rosbag loop, simulator restart): the map is reset. A smaller step
            back is an out-of-order frame: :class:`StaleFrame` is raised.
    """

    def __init__(self, predictor, voxel_map: VoxelMap, clouds_in_camera_frame: bool = True, time_jump_tolerance: float = 1.0):
        self.predictor = predictor
        self.map = voxel_map
        self.clouds_in_camera_frame = bool(clouds_in_camera_frame)
        self.time_jump_tolerance = float(time_jump_tolerance)
        self.last_stamp: Optional[float] = None
        self.num_resets = 0
        self.aligner = make_aligner(getattr(predictor, "trav_level", None), voxel_map.config)

    def reset(self) -> None:
        """Forget the map, the last stamp and the alignment's levels."""
        self.map.reset()
        self.last_stamp = None
        if self.aligner is not None:
            self.aligner.reset()

    def check_stamp(self, stamp: float) -> bool:
        """Return True (and reset the map) if ``stamp`` jumped back; raise :class:`StaleFrame` if merely old."""
        if self.last_stamp is None or stamp > self.last_stamp:
            return False
        if self.last_stamp - stamp > self.time_jump_tolerance:
            self.reset()
            self.num_resets += 1
            return True
        raise StaleFrame(f"frame stamp {stamp:.3f} s is not newer than the last processed {self.last_stamp:.3f} s")

    def process(self, rgb: np.ndarray, depth: np.ndarray, camera: PinholeCamera, T_map_camera: np.ndarray, stamp: float) -> FrameOutput:
        """Run one cycle.

        Args:
            rgb: (H, W, 3) uint8 RGB image.
            depth: (H', W') float32 depth [m] registered to the RGB image (0 / NaN invalid).
            camera: intrinsics of the depth image (see :func:`depth_camera`).
            T_map_camera: (4, 4) camera optical frame -> map frame at ``stamp``.
            stamp: the frame's time [s].
        Raises:
            StaleFrame: out-of-order frame (nothing was changed).
            ValueError: inconsistent arrays (nothing was integrated).
        """
        was_reset = self.check_stamp(stamp)
        t0 = time.perf_counter()
        pred = self.predictor.predict(rgb)
        traversability, shift = pred.traversability, None
        if self.aligner is not None:
            traversability, shift = self.aligner(pred.labels, traversability)
        t1 = time.perf_counter()
        obs = self.map.observe(depth, pred.labels, traversability, camera, T_map_camera)
        t2 = time.perf_counter()
        result = self.map.integrate(obs)
        self.last_stamp = stamp
        t3 = time.perf_counter()
        snap = self.map.snapshot()
        points = snap.centroids
        if self.clouds_in_camera_frame:
            points = transform_points(invert(np.asarray(T_map_camera, dtype=np.float64)), points)
        out = FrameOutput(
            stamp=stamp,
            frame="camera" if self.clouds_in_camera_frame else "map",
            obstacle_points=points[snap.obstacle],
            clearing_points=points[snap.clearing],
            map_points=points,
            map_colours=snap.colours(),
            map_labels=snap.labels,
            map_traversability=snap.p_traversable,
            labels=pred.labels,
            traversability=traversability,
            integration=result,
            was_reset=was_reset,
            trav_shift=shift,
        )
        t4 = time.perf_counter()
        out.timings = {
            "network": t1 - t0,
            "projection": t2 - t1,
            "binning": result.time_binning_s,
            "bayes_update": result.time_update_s,
            "pruning": result.time_prune_s,
            "clouds": t4 - t3,
        }
        return out
