"""Convert a robot's rosbag (RGB, registered depth, camera_info, tf / tf_static) into a
:mod:`trav_nav.data.recording` folder, from which ``trav_nav make-masks`` builds the
traversability masks (``trav_nav bag-to-recording --bag run.bag --out rec/``).

- RGB and depth are paired by stamp (nearest within ``--max-dt``, streaming, each used once);
  depth must be registered to the RGB camera (same size; 16UC1 mm or 32FC1 m, REP-118).
- Poses come from tf at the RGB stamp: ``T_map_base`` = ``--map-frame`` <- ``--base-frame``
  (e.g. odom or map <- base_link) and ``T_base_camera`` = base <- the RGB header's frame.
  Frames whose transforms cannot be looked up are skipped (counted in the summary).
- A TUM trajectory (e.g. RTAB-Map's optimised poses) can replace the tf trajectory later:
  ``trav_nav make-masks --trajectory poses.txt``.

:func:`step_convert_bag` is the first step of ``trav_nav build-model --bag`` (the config's
``drive`` section): the bag becomes ``<work_dir>/data/drive``, converted once per bag and settings.
"""

import json
import logging
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Dict, Optional

import numpy as np
from tqdm import tqdm

from ..base.io_utils import write_json_atomic
from ..data.recording import RecordedFrame, Recording, RecordingWriter

if TYPE_CHECKING:
    from ..training.config import TrainingConfig

log = logging.getLogger(__name__)


@dataclass
class BagTopics:
    rgb: str = "/camera/rgb/image_raw"
    depth: str = "/camera/depth_registered/image_raw"
    camera_info: str = "/camera/rgb/camera_info"
    tf: str = "/tf"
    tf_static: str = "/tf_static"


def _as_transform_stamped(t):
    """A geometry_msgs TransformStamped from a bag's deserialised (duck-typed) one: tf2 checks types."""
    from geometry_msgs.msg import Quaternion, TransformStamped, Vector3

    out = TransformStamped()
    out.header.frame_id, out.header.stamp, out.child_frame_id = t.header.frame_id, t.header.stamp, t.child_frame_id
    tr, q = t.transform.translation, t.transform.rotation
    out.transform.translation = Vector3(tr.x, tr.y, tr.z)
    out.transform.rotation = Quaternion(q.x, q.y, q.z, q.w)
    return out


def convert_bag(bag_path, out_dir, topics: Optional[BagTopics] = None, map_frame: str = "odom", base_frame: str = "base_link",
                max_dt: float = 0.03, every: int = 1, show: bool = True) -> Dict:
    """Write the frames of ``bag_path`` into a recording folder ``out_dir``. Returns a summary dict
    (``show``: a progress bar over the bag's RGB and depth messages)."""
    try:
        import rosbag
        import rospy
        import tf2_py
    except ImportError as exc:
        raise ImportError(f"reading a rosbag needs ROS 1's rosbag, rospy and tf2_py ({exc}): install ROS Noetic (or "
                          "Debian's python3-rosbag) and source scripts/env.bash") from exc

    from .conversions import camera_info_to_camera, depth_to_metres, image_to_rgb
    from .tf_utils import TF_ERRORS, transform_to_matrix

    topics = topics or BagTopics()
    try:
        bag = rosbag.Bag(str(bag_path))
    except rosbag.ROSBagException as exc:  # not a bag, truncated, or an unindexed (interrupted) recording
        raise ValueError(f"{bag_path}: not a readable rosbag ({exc}); an interrupted recording needs `rosbag reindex`") from exc
    try:
        info = bag.get_type_and_topic_info().topics
        for name in (topics.rgb, topics.depth, topics.camera_info):
            if name not in info:
                raise ValueError(f"{bag_path}: topic {name} not in the bag (has {sorted(info)})")
        duration = max(1.0, bag.get_end_time() - bag.get_start_time() + 10.0)
        buf = tf2_py.BufferCore(rospy.Duration(duration))
        for topic, msg, _ in bag.read_messages(topics=[topics.tf, topics.tf_static]):
            for t in map(_as_transform_stamped, msg.transforms):
                if topic == topics.tf_static:
                    buf.set_transform_static(t, "bag")
                else:
                    buf.set_transform(t, "bag")
        camera = None
        for _, msg, _ in bag.read_messages(topics=[topics.camera_info]):
            camera = camera_info_to_camera(msg)
            break
        writer = None
        pending = {"rgb": None, "depth": None}
        pairs = skipped_tf = skipped_size = 0
        images = bag.get_message_count(topic_filters=[topics.rgb, topics.depth])
        messages = bag.read_messages(topics=[topics.rgb, topics.depth])
        for topic, msg, _ in tqdm(messages, total=images, desc=f"convert {Path(bag_path).name}", unit="msg", disable=not show,
                                  leave=False, mininterval=2.0):
            pending["rgb" if topic == topics.rgb else "depth"] = msg
            rgb_msg, depth_msg = pending["rgb"], pending["depth"]
            if rgb_msg is None or depth_msg is None:
                continue
            dt = rgb_msg.header.stamp.to_sec() - depth_msg.header.stamp.to_sec()
            if abs(dt) > max_dt:  # drop the older one, wait for its partner
                pending["depth" if dt > 0 else "rgb"] = None
                continue
            pending = {"rgb": None, "depth": None}
            pairs += 1
            if (pairs - 1) % max(1, every):
                continue
            stamp = rgb_msg.header.stamp
            try:
                T_map_base = transform_to_matrix(buf.lookup_transform_core(map_frame, base_frame, stamp))
                T_base_camera = transform_to_matrix(buf.lookup_transform_core(base_frame, rgb_msg.header.frame_id, stamp))
            except TF_ERRORS as exc:
                skipped_tf += 1
                log.debug("frame at %.3f skipped: %s", stamp.to_sec(), exc)
                continue
            rgb = image_to_rgb(rgb_msg)
            depth = depth_to_metres(depth_msg)
            if depth.shape != rgb.shape[:2] or camera is None or camera.size != (rgb.shape[1], rgb.shape[0]):
                skipped_size += 1
                continue
            if writer is None:
                writer = RecordingWriter(out_dir, camera, T_base_camera, source=f"rosbag {Path(bag_path).name}",
                                         frame_ids={"map": map_frame, "base": base_frame, "camera": rgb_msg.header.frame_id})
            depth = np.nan_to_num(depth, nan=0.0, posinf=0.0)
            writer.add(RecordedFrame(stamp.to_sec(), rgb, depth, T_map_base @ T_base_camera, T_map_base))
        if writer is None:
            raise ValueError(f"{bag_path}: no usable frame (pairs {pairs}, no tf {skipped_tf}, size mismatch {skipped_size})")
        writer.close()
        summary = {"frames": len(writer), "pairs": pairs, "skipped_no_tf": skipped_tf, "skipped_size_mismatch": skipped_size}
        log.info("bag %s -> %s: %s", bag_path, out_dir, summary)
        return summary
    finally:
        bag.close()


#: The marker of a finished conversion in ``<work_dir>/data/drive``: the bag and settings it came from.
CONVERTED_MARKER = ".converted.json"


def drive_summary(recording: Recording) -> Dict:
    """What a drive's recording holds, measured without ground truth: frames, duration [s] and the
    length [m] of the base's path (sum of the steps between frames)."""
    stamps = np.asarray(recording.stamps, dtype=np.float64)
    xyz = np.asarray(recording.T_map_base)[:, :3, 3]
    steps = np.linalg.norm(np.diff(xyz, axis=0), axis=1) if len(xyz) > 1 else np.zeros(0)
    return {"frames": len(recording), "duration_s": float(stamps[-1] - stamps[0]) if stamps.size > 1 else 0.0,
            "path_length_m": float(steps.sum()), "camera": [recording.camera.width, recording.camera.height]}


def step_convert_bag(cfg: "TrainingConfig") -> Dict:
    """The pipeline step ``convert-bag``: the drive's bag (``drive.bag``) into the recording
    ``<work_dir>/data/drive`` that the pseudo-labels and the masks read (see
    :func:`trav_nav.training.pipeline.drive_dir`).

    The conversion goes to a sibling folder that replaces ``data/drive`` only once complete, with a
    marker of the bag (path, size, modification time) and the ``drive`` settings: a rerun with the
    same ones keeps it; any change converts again. Distributed: rank 0 converts, the others wait.
    """
    from ..training.config import config_dict
    from ..training.distributed import barrier
    from ..training.pipeline import drive_dir, print_warnings, start_step, update_report

    if not cfg.drive.bag:
        raise ValueError("convert-bag needs drive.bag (trav_nav build-model --bag DRIVE.bag)")
    ctx = start_step(cfg, "convert-bag")
    out = drive_dir(cfg)
    summary: Dict = {}
    if ctx.is_main:
        bag = Path(cfg.drive.bag).resolve()
        stat = bag.stat()
        key = {"bag": str(bag), "bytes": stat.st_size, "mtime_ns": stat.st_mtime_ns, "settings": config_dict(cfg.drive)}
        marker = out / CONVERTED_MARKER
        done = json.loads(marker.read_text()) if marker.is_file() else None
        if done is not None and done.get("key") == key:
            conversion = done["conversion"]
            print(f"convert-bag: {out} already holds {bag.name} ({conversion['frames']} frames)", flush=True)
        else:
            d = cfg.drive
            partial = out.with_name(out.name + ".partial")
            shutil.rmtree(partial, ignore_errors=True)
            conversion = convert_bag(bag, partial, BagTopics(rgb=d.rgb_topic, depth=d.depth_topic, camera_info=d.camera_info_topic),
                                     d.map_frame, d.base_frame, d.max_dt, d.every)
            write_json_atomic(partial / CONVERTED_MARKER, {"key": key, "conversion": conversion})
            shutil.rmtree(out, ignore_errors=True)
            partial.rename(out)
        summary = {"bag": str(bag), "map_frame": cfg.drive.map_frame, "base_frame": cfg.drive.base_frame, **conversion,
                   **drive_summary(Recording(out))}
        print(f"convert-bag: {summary['frames']} frames, {summary['duration_s']:.1f} s, {summary['path_length_m']:.2f} m driven "
              f"(skipped: {conversion['skipped_no_tf']} without tf, {conversion['skipped_size_mismatch']} of another size)",
              flush=True)
        print_warnings(update_report(cfg, "drive", summary), "drive")
    barrier(ctx)
    return summary
