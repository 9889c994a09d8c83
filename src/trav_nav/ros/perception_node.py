"""ROS node ``perception_node``: RGB-D -> network -> semantic voxel map -> costmap clouds.

Thin adapter around :class:`trav_nav.mapping.pipeline.PerceptionPipeline` (ROS-free).

Subscribes (relative names; remap them in the launch file)
  ``rgb/image_raw`` (sensor_msgs/Image): rgb8, bgr8, rgba8, bgra8 or mono8.
  ``depth_registered/image_raw`` (sensor_msgs/Image): depth registered to the RGB image,
  16UC1 [mm] or 32FC1 [m] (REP-118); 0 / NaN / out of range is dropped.
  ``rgb/camera_info`` (sensor_msgs/CameraInfo): cached separately (latest wins).
  RGB and depth are paired by a message_filters ApproximateTimeSynchronizer (queue
  ``~sync_queue_size``, ``~sync_slop``), both with ``buff_size`` 2**24 so that stale images are
  dropped rather than queued. A worker thread always processes the newest pair.
Publishes (every processed frame, also when empty; stamp = image stamp)
  ``obstacle_cloud`` (PointCloud2 x, y, z): voxels that are not traversable plant.
  ``clearing_cloud`` (PointCloud2 x, y, z): traversable plant and ground voxels (ray-tracing only).
  ``map_cloud`` (PointCloud2 x, y, z, rgb, traversability, label): every voxel, paper colours.
  All three are in the camera optical frame of the image (``~clouds_in_camera_frame``: true), so
  costmap_2d ray-traces from the camera without ``sensor_frame``; with false they are in
  ``~map_frame`` and the costmap source needs ``sensor_frame`` = the camera frame.
  ``segmentation`` (Image rgb8) and ``traversability`` (Image 32FC1 in [0, 1]) at the network
  size, only while someone subscribes.
  ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) every ``~diagnostics_period``: rate of
  processed and of received (synchronized) pairs, pairs dropped because a newer one replaced them
  before the worker was free (``dropped_replaced``; over a run, processed + dropped + skipped =
  received, but for the pair in flight),
  stage times, image-stamp -> publish latency, voxel count, skipped frames by reason, map resets,
  the network runtime (``runtime``: eager or aoti; ``~runtime`` auto picks one at start), the
  date alignment's latest shift of the traversability (``trav_shift`` [logit], ``off`` without it).
Parameters: :class:`PerceptionParams` (YAML with units: ``config/perception.yaml``).
Bad input: no camera_info yet -> frames wait (warned once); tf missing / extrapolation -> frame
skipped (throttled warning with the reason); stamp jumping back by more than
``~time_jump_tolerance`` -> map reset; unknown encodings, broken messages -> frame skipped
(throttled warning); RGB / depth / camera_info of different sizes -> intrinsics scaled and depth
resized (said once); a bundle that fails to load -> one fatal message, exit code 1.
"""

import dataclasses
import sys
import threading
import time
from collections import Counter, defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Set, Tuple

import message_filters
import numpy as np
import rospy
import tf2_ros
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from sensor_msgs.msg import CameraInfo, Image, PointCloud2

from trav_nav.base.camera import PinholeCamera
from trav_nav.base.constants import BUNDLE_RUNTIMES, DEFAULT_BUNDLE, DEFAULT_BUNDLE_NAME
from trav_nav.base.priority import MAX_NICE, MIN_NICE, set_priority
from trav_nav.mapping.pipeline import STAGES, FrameOutput, PerceptionPipeline, StaleFrame, alignment_note, depth_camera, size_note
from trav_nav.mapping.voxel_map import VoxelMap, VoxelMapConfig
from trav_nav.ros.conversions import (
    ConversionError,
    camera_info_to_camera,
    depth_to_metres,
    image_to_rgb,
    numpy_to_image,
    points_to_cloud,
    rgb_to_image,
)
from trav_nav.ros.params import embedded, load_params
from trav_nav.ros.tf_utils import lookup_matrix

NODE = "perception_node"


@dataclass
class PerceptionParams:
    """``~`` parameters of the node; YAML keys equal field names, ``voxel_map`` a nested mapping
    (units in config/perception.yaml)."""

    bundle: str = ""  # model bundle file; "" = <trav_nav package>/models/trav_nav_default.bundle
    device: str = "cpu"  # torch device of the network ("cpu", "cuda")
    threads: int = 2  # torch CPU threads (0 = torch's default)
    # Network runtime: auto = the AOTInductor package compiled for this machine where the cache
    # has one (`trav_nav bundle-compile`), else eager PyTorch; eager; aoti = compiled, built at
    # start when missing (about a minute on 2 cores, once).
    runtime: str = "auto"
    # CPU priority of the node (-20 highest .. 19 lowest; 0 = as started): its autogroup's nice,
    # which is what weighs against the other nodes (trav_nav.base.priority); < 0 needs CAP_SYS_NICE
    # or a nice limit in /etc/security/limits.conf, else a warning and the node runs at 0.
    nice: int = 0
    map_frame: str = "odom"  # fixed frame the voxel map lives in (REP-105 odom)
    clouds_in_camera_frame: bool = True  # clouds in the camera optical frame (else map_frame)
    tf_timeout: float = 0.1  # wait for camera -> map_frame at the image stamp at most [s]
    sync_slop: float = 0.05  # max stamp difference of a paired RGB and depth image [s]
    sync_queue_size: int = 1  # messages per topic held by the synchronizer
    time_jump_tolerance: float = 1.0  # stamp back by more than this -> map reset [s]
    # The voxel map's threshold, which the node also takes from the bundle: P(traversable) above
    # which a plant voxel is free; < 0 = the bundle's pixel threshold (paper: 0.75) [-].
    threshold: float = VoxelMapConfig.threshold
    diagnostics_period: float = 1.0  # /diagnostics period [s]
    # The voxel map (and back-projection) config; the node sets its threshold (above) and the
    # class and traversability-bin counts (the bundle's).
    voxel_map: VoxelMapConfig = embedded(VoxelMapConfig, exclude={
        "threshold": "the node's ~threshold sets it (negative: the bundle's pixel threshold)",
        "num_classes": "the model bundle sets it",
        "trav_bins": "the model bundle sets it",
    })

    @classmethod
    def from_ros(cls, namespace: str = "~") -> "PerceptionParams":
        """Fill from the parameter server; unknown keys are reported, bad values raise ValueError."""
        return load_params(cls, NODE, namespace)

    def __post_init__(self) -> None:
        if self.runtime not in BUNDLE_RUNTIMES:
            raise ValueError(f"~runtime must be one of {list(BUNDLE_RUNTIMES)}, got {self.runtime!r}")
        if not MIN_NICE <= self.nice <= MAX_NICE:
            raise ValueError(f"~nice must be in {MIN_NICE}..{MAX_NICE}, got {self.nice}")

    def map_config(self, bundle_threshold: float, num_classes: int, trav_bins: int) -> VoxelMapConfig:
        """``voxel_map`` with the threshold (a negative ``threshold`` takes the bundle's pixel
        threshold) and the bundle's class and traversability-bin counts."""
        threshold = bundle_threshold if self.threshold < 0 else self.threshold
        return dataclasses.replace(self.voxel_map, threshold=threshold, num_classes=num_classes, trav_bins=trav_bins)


class BundleLoadFailed(RuntimeError):
    """The model bundle could not be loaded; the message says which file and why."""


def default_bundle_path() -> Path:
    """The shipped bundle: in the package rospkg finds (an installed or sourced workspace), else
    :data:`trav_nav.base.constants.DEFAULT_BUNDLE` (this source tree's)."""
    try:
        import rospkg

        return Path(rospkg.RosPack().get_path("trav_nav")) / DEFAULT_BUNDLE_NAME
    except Exception:  # rospkg missing or package not on ROS_PACKAGE_PATH
        return DEFAULT_BUNDLE


def load_model(params: PerceptionParams):
    """Load the bundle, or raise :class:`BundleLoadFailed` with one clear sentence."""
    path = Path(params.bundle) if params.bundle else default_bundle_path()
    try:
        from trav_nav.model.bundle import load_bundle

        return load_bundle(path, device=params.device, threads=params.threads if params.threads > 0 else None,
                           runtime=params.runtime)
    except Exception as exc:  # BundleError, torch errors, a missing torch install: all fatal here
        hint = " (build it with `make model`, or set ~bundle)" if not path.exists() else ""
        raise BundleLoadFailed(f"cannot load the model bundle {path}: {exc}{hint}") from exc


class LatestOnly:
    """A one-slot mailbox between a subscriber callback and a worker: the newest item wins.

    ``put`` replaces an item that the worker has not taken yet; the replaced one is counted as
    dropped, so that a rate below the camera's explains itself. Thread-safe.
    """

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item = None
        self._received = 0
        self._dropped = 0

    def put(self, item) -> bool:
        """Offer ``item``; returns True if it replaced an untaken one."""
        with self._cond:
            replaced = self._item is not None
            self._item = item
            self._received += 1
            self._dropped += int(replaced)
            self._cond.notify()
        return replaced

    def take(self, timeout: float):
        """The newest item (removing it), waiting up to ``timeout`` [s]; None if there was none."""
        with self._cond:
            if self._item is None:
                self._cond.wait(timeout)
            item, self._item = self._item, None
        return item

    def counts(self) -> Tuple[int, int]:
        """(received, dropped) since the last call, and restart both."""
        with self._cond:
            out = (self._received, self._dropped)
            self._received = self._dropped = 0
        return out


class _Stats:
    """Counters and timings between two diagnostics messages."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.frames = 0
        self.skipped: Counter = Counter()
        self.timings: Dict[str, List[float]] = defaultdict(list)
        self.latency: List[float] = []
        self.last_skip = ""
        self.voxels = 0
        self.obstacles = 0
        self.clearing = 0
        self.trav_shift: Optional[float] = None

    def skip(self, reason: str, detail: str) -> None:
        with self.lock:
            self.skipped[reason] += 1
            self.last_skip = f"{reason}: {detail}"

    def take(self):
        with self.lock:
            out = (self.frames, dict(self.skipped), dict(self.timings), list(self.latency), self.last_skip)
            self.frames = 0
            self.skipped = Counter()
            self.timings = defaultdict(list)
            self.latency = []
            return out


class PerceptionNode:
    """Wires subscribers, tf, the pipeline worker, publishers and diagnostics."""

    def __init__(self, params: Optional[PerceptionParams] = None):
        self.params = params or PerceptionParams.from_ros()
        p = self.params
        if p.nice != 0:  # before the worker and torch's threads start: they inherit it
            try:
                rospy.loginfo("%s: %s", NODE, set_priority(p.nice))
            except PermissionError as exc:
                rospy.logwarn("%s: ~nice %d not applied, running at the priority it was started with: %s", NODE, p.nice, exc)
        bundle = load_model(p)
        meta = bundle.meta
        cfg = p.map_config(float(meta.threshold), int(meta.num_classes), int(np.asarray(meta.trav_likelihood).shape[1]))
        voxel_map = VoxelMap(cfg, meta.class_likelihood, meta.trav_likelihood)
        self.pipeline = PerceptionPipeline(bundle, voxel_map, p.clouds_in_camera_frame, p.time_jump_tolerance)
        rospy.loginfo("%s: %s", NODE, alignment_note(bundle.trav_level, cfg))
        self.input_size: Tuple[int, int] = tuple(bundle.input_size)
        self.runtime = str(bundle.runtime)  # the network runtime that runs (``~runtime`` auto picks one)
        self.stats = _Stats()
        self._notes: Set[str] = set()
        self._camera_lock = threading.Lock()
        self._camera: Optional[PinholeCamera] = None
        self._camera_frame = ""
        self._camera_key = None
        self._warned_no_camera = False
        self._pending = LatestOnly()  # (rgb, depth) pairs from the synchronizer to the worker
        self._last_now: Optional[float] = None

        self.tf_buffer = tf2_ros.Buffer()
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.obstacle_pub = rospy.Publisher("obstacle_cloud", PointCloud2, queue_size=1)
        self.clearing_pub = rospy.Publisher("clearing_cloud", PointCloud2, queue_size=1)
        self.map_pub = rospy.Publisher("map_cloud", PointCloud2, queue_size=1)
        self.seg_pub = rospy.Publisher("segmentation", Image, queue_size=1)
        self.trav_pub = rospy.Publisher("traversability", Image, queue_size=1)
        self.diag_pub = rospy.Publisher("/diagnostics", DiagnosticArray, queue_size=5)

        self.info_sub = rospy.Subscriber("rgb/camera_info", CameraInfo, self._on_camera_info, queue_size=1)
        self.rgb_sub = message_filters.Subscriber("rgb/image_raw", Image, queue_size=1, buff_size=2**24)
        self.depth_sub = message_filters.Subscriber("depth_registered/image_raw", Image, queue_size=1, buff_size=2**24)
        self.sync = message_filters.ApproximateTimeSynchronizer([self.rgb_sub, self.depth_sub], p.sync_queue_size, p.sync_slop, reset=True)
        self.sync.registerCallback(self._on_images)

        self.worker = threading.Thread(target=self._run, name="perception_worker", daemon=True)
        self.worker.start()
        self.diag_timer = rospy.Timer(rospy.Duration(p.diagnostics_period), self._on_diagnostics)
        rospy.loginfo(
            "%s: bundle %s (%dx%d input, threshold %.2f, %s runtime), map in %s, clouds in %s, %s mode, "
            "standing-column safety net %s",
            NODE, bundle.path, self.input_size[0], self.input_size[1], cfg.threshold, bundle.runtime, p.map_frame,
            "the camera frame" if p.clouds_in_camera_frame else p.map_frame, "geometry-only" if cfg.geometry_only else "semantic",
            f"on ({cfg.standing_min_height:g}-{cfg.standing_max_height:g} m)" if cfg.standing_net else "OFF",
        )
        for warning in meta.training_warnings:
            rospy.logwarn("%s: the bundle's training warned: %s", NODE, warning)

    # ------------------------------------------------------------------ inputs
    def _on_camera_info(self, msg: CameraInfo) -> None:
        key = (msg.width, msg.height, tuple(msg.K))
        if key == self._camera_key:
            return
        try:
            camera = camera_info_to_camera(msg)
        except ConversionError as exc:
            rospy.logwarn_throttle(10.0, "%s: ignoring camera_info: %s", NODE, exc)
            return
        with self._camera_lock:
            self._camera, self._camera_frame, self._camera_key = camera, msg.header.frame_id, key

    def _on_images(self, rgb_msg: Image, depth_msg: Image) -> None:
        self._pending.put((rgb_msg, depth_msg))

    def _note_once(self, note: Optional[str]) -> None:
        if note and note not in self._notes:
            self._notes.add(note)
            rospy.loginfo("%s: %s", NODE, note)

    # ------------------------------------------------------------------ worker
    def _run(self) -> None:
        while not rospy.is_shutdown():
            pair = self._pending.take(0.5)
            if pair is None:
                continue
            try:
                self.process(*pair)
            except Exception as exc:  # a node must never die of one bad frame
                self.stats.skip("error", repr(exc))
                rospy.logerr_throttle(5.0, "%s: frame failed: %r", NODE, exc)

    def _check_clock(self) -> None:
        """Reset when ROS time itself jumps back (rosbag --loop with use_sim_time)."""
        now = rospy.Time.now().to_sec()
        if self._last_now is not None and now + self.params.time_jump_tolerance < self._last_now:
            # (tf2_ros.TransformListener clears its buffer on the same jump by itself.)
            rospy.logwarn("%s: ROS time jumped back from %.3f to %.3f s: voxel map reset", NODE, self._last_now, now)
            self.pipeline.reset()
            self.pipeline.num_resets += 1
        self._last_now = now

    def process(self, rgb_msg: Image, depth_msg: Image) -> Optional[FrameOutput]:
        """Process one synchronized pair; returns the output, or None if the frame was skipped."""
        self._check_clock()
        with self._camera_lock:
            camera, info_frame = self._camera, self._camera_frame
        if camera is None:
            if not self._warned_no_camera:
                rospy.logwarn("%s: waiting for camera_info on %s; frames are skipped until it arrives", NODE, self.info_sub.resolved_name)
                self._warned_no_camera = True
            self.stats.skip("no_camera_info", "waiting for camera_info")
            return None
        t_start = time.perf_counter()
        try:
            rgb = image_to_rgb(rgb_msg)
            depth = depth_to_metres(depth_msg)
        except ConversionError as exc:
            self.stats.skip("bad_image", str(exc))
            rospy.logwarn_throttle(5.0, "%s: skipping frame: %s", NODE, exc)
            return None
        t_convert = time.perf_counter() - t_start
        cam_depth, note = depth_camera(camera, depth.shape)
        self._note_once(note)
        self._note_once(size_note(rgb.shape[:2], depth.shape, self.input_size))
        frame = rgb_msg.header.frame_id or depth_msg.header.frame_id or info_frame
        if not frame:
            self.stats.skip("no_frame_id", "images and camera_info have no frame_id")
            rospy.logwarn_throttle(5.0, "%s: skipping frame: the images and camera_info have no frame_id", NODE)
            return None
        stamp = rgb_msg.header.stamp
        t0 = time.perf_counter()
        T_map_camera = lookup_matrix(self.tf_buffer, self.params.map_frame, frame, stamp, self.params.tf_timeout, NODE,
                                     on_failure=lambda reason: self.stats.skip("tf", reason), consequence="frame skipped")
        if T_map_camera is None:
            return None
        t_tf = time.perf_counter() - t0
        try:
            out = self.pipeline.process(rgb, depth, cam_depth, T_map_camera, stamp.to_sec())
        except StaleFrame as exc:
            self.stats.skip("out_of_order", str(exc))
            rospy.logwarn_throttle(5.0, "%s: skipping frame: %s", NODE, exc)
            return None
        except ValueError as exc:
            self.stats.skip("bad_input", str(exc))
            rospy.logwarn_throttle(5.0, "%s: skipping frame: %s", NODE, exc)
            return None
        if out.was_reset:
            rospy.logwarn("%s: image stamps jumped back to %.3f s: voxel map reset", NODE, stamp.to_sec())
        t0 = time.perf_counter()
        cloud_frame = frame if out.frame == "camera" else self.params.map_frame
        self.obstacle_pub.publish(points_to_cloud(out.obstacle_points, cloud_frame, stamp))
        self.clearing_pub.publish(points_to_cloud(out.clearing_points, cloud_frame, stamp))
        if self.map_pub.get_num_connections() > 0:
            cloud = points_to_cloud(
                out.map_points, cloud_frame, stamp, rgb=out.map_colours, label=out.map_labels, traversability=out.map_traversability
            )
            self.map_pub.publish(cloud)
        if self.seg_pub.get_num_connections() > 0:
            self.seg_pub.publish(rgb_to_image(out.segmentation_rgb(), stamp=stamp, frame_id=frame))
        if self.trav_pub.get_num_connections() > 0:
            trav = np.ascontiguousarray(out.traversability, dtype=np.float32)
            self.trav_pub.publish(numpy_to_image(trav, "32FC1", stamp=stamp, frame_id=frame))
        t_publish = time.perf_counter() - t0
        latency = (rospy.Time.now() - stamp).to_sec()
        with self.stats.lock:
            self.stats.frames += 1
            for name, value in out.timings.items():
                self.stats.timings[name].append(value)
            self.stats.timings["convert"].append(t_convert)
            self.stats.timings["tf_lookup"].append(t_tf)
            self.stats.timings["publish"].append(t_publish)
            self.stats.timings["cycle"].append(time.perf_counter() - t_start)
            self.stats.latency.append(latency)
            self.stats.voxels = out.integration.num_voxels
            self.stats.obstacles = int(out.obstacle_points.shape[0])
            self.stats.clearing = int(out.clearing_points.shape[0])
            self.stats.trav_shift = out.trav_shift
        return out

    # ------------------------------------------------------------- diagnostics
    def _on_diagnostics(self, event=None) -> None:
        frames, skipped, timings, latency, last_skip = self.stats.take()
        received, dropped = self._pending.counts()
        period = self.params.diagnostics_period
        status = DiagnosticStatus()
        status.name = f"{rospy.get_name()}: perception pipeline"
        status.hardware_id = rospy.get_name()
        if frames:
            status.level = DiagnosticStatus.OK
            status.message = f"{frames / period:.1f} Hz of {received / period:.1f} Hz received, {self.stats.voxels} voxels"
            if dropped:
                status.message += f", {dropped} frames dropped (a newer pair arrived before the network was free)"
        else:
            status.level = DiagnosticStatus.WARN
            status.message = f"no frame processed in the last {period:g} s" + (f" (last skip: {last_skip})" if last_skip else "")
        values = [
            ("rate_hz", f"{frames / period:.2f}"),
            ("received_hz", f"{received / period:.2f}"),
            ("dropped_replaced", str(dropped)),
            ("latency_ms", f"{1e3 * np.mean(latency):.1f}" if latency else "nan"),
            ("latency_max_ms", f"{1e3 * np.max(latency):.1f}" if latency else "nan"),
            ("voxels", str(self.stats.voxels)),
            ("obstacle_points", str(self.stats.obstacles)),
            ("clearing_points", str(self.stats.clearing)),
            ("map_resets", str(self.pipeline.num_resets)),
            ("runtime", self.runtime),
            ("trav_shift", "off" if self.stats.trav_shift is None else f"{self.stats.trav_shift:.2f}"),
        ]
        for name in ("convert", "tf_lookup") + STAGES + ("publish", "cycle"):
            if name in timings:
                values.append((f"time_{name}_ms", f"{1e3 * np.mean(timings[name]):.2f}"))
        for reason, count in sorted(skipped.items()):
            values.append((f"skipped_{reason}", str(count)))
        status.values = [KeyValue(key=k, value=v) for k, v in values]
        msg = DiagnosticArray()
        msg.header.stamp = rospy.Time.now()
        msg.status = [status]
        self.diag_pub.publish(msg)


def main() -> None:
    rospy.init_node(NODE)
    try:
        PerceptionNode()
    except BundleLoadFailed as exc:
        rospy.logfatal("%s: %s", NODE, exc)
        sys.exit(1)
    except ValueError as exc:
        rospy.logfatal("%s: bad parameters: %s", NODE, exc)
        sys.exit(2)
    rospy.spin()
