"""tf for the nodes: a transform message as a 4x4 matrix, and a lookup that fails softly.

:func:`transform_to_matrix` turns a geometry_msgs ``Transform`` or ``TransformStamped`` (also a
duck-typed one read from a bag) into the (4, 4) ``T_target_source`` that
:func:`trav_nav.base.geometry.transform_points` applies.

:func:`lookup_matrix` asks a tf2 buffer for ``target <- source`` at a stamp, waiting at most a
timeout. A transform that is not there is an everyday event for a node (a late tf, a frame that
was never published, a bag looping back), so it returns None and logs a warning that names both
frames, the stamp and tf2's reason, at most once per ``warn_period`` for each node, frame pair
and reason. It catches exactly :data:`TF_ERRORS`; anything else is a bug and propagates.
"""

import threading
import time
from typing import Callable, Dict, Optional, Tuple

import numpy as np
import rospy
import tf2_ros

from trav_nav.base.geometry import make_transform

#: The tf2 errors of a lookup that a node survives: the frame is unknown (Lookup), in another tree
#: (Connectivity), not known at that stamp (Extrapolation), the frame id is empty or starts with
#: '/' (InvalidArgument, e.g. a ROS 1 driver's "/camera"), or a tf2_ros.BufferClient's server did
#: not answer (Timeout; a tf2_ros.Buffer returns after the timeout and raises one of the others).
TF_ERRORS = (
    tf2_ros.LookupException,
    tf2_ros.ConnectivityException,
    tf2_ros.ExtrapolationException,
    tf2_ros.InvalidArgumentException,
    tf2_ros.TimeoutException,
)

_warned_lock = threading.Lock()
_warned_at: Dict[Tuple[str, str, str, str], float] = {}  # (node, target, source, reason) -> monotonic time


def transform_to_matrix(transform) -> np.ndarray:
    """(4, 4) float64 matrix of a geometry_msgs ``TransformStamped`` or ``Transform``
    (``T_target_source``: header.frame_id <- child_frame_id)."""
    tf = getattr(transform, "transform", transform)
    t, q = tf.translation, tf.rotation
    return make_transform((t.x, t.y, t.z), (q.x, q.y, q.z, q.w))


def _valid_frame_id(frame: str) -> bool:
    return bool(frame) and not frame.startswith("/")


def warn_throttled(key: Tuple[str, ...], period: float, fmt: str, *args) -> bool:
    """``rospy.logwarn(fmt % args)`` unless the same ``key`` warned less than ``period`` [s, wall
    clock] ago; returns whether it logged."""
    now = time.monotonic()
    with _warned_lock:
        last = _warned_at.get(key)
        if last is not None and now - last < period:
            return False
        _warned_at[key] = now
    rospy.logwarn(fmt, *args)
    return True


def lookup_matrix(
    buffer,
    target_frame: str,
    source_frame: str,
    stamp: rospy.Time,
    timeout: float,
    node: str,
    warn_period: float = 5.0,
    on_failure: Optional[Callable[[str], None]] = None,
    consequence: str = "",
) -> Optional[np.ndarray]:
    """(4, 4) ``T_target_source`` at ``stamp`` from ``buffer`` (a tf2_ros.Buffer or BufferClient),
    waiting at most ``timeout`` [s]; None if tf2 raises one of :data:`TF_ERRORS`.

    On failure, warns (throttled per ``node``, frame pair and reason) with both frames, the stamp,
    tf2's reason and what the node does about it (``consequence``, e.g. ``"frame skipped"``), and
    calls ``on_failure("<ExceptionName>: <tf2 message>")`` every time, for a node's own counters.
    ``stamp`` ``rospy.Time(0)`` asks for the latest transform.
    """
    wait = rospy.Duration(timeout)
    if not (_valid_frame_id(target_frame) and _valid_frame_id(source_frame)):
        wait = rospy.Duration(0)  # fails at once; waiting would only repeat tf2's complaint
    try:
        transform = buffer.lookup_transform(target_frame, source_frame, stamp, wait)
    except TF_ERRORS as exc:
        reason = f"{type(exc).__name__}: {exc}"
        if on_failure is not None:
            on_failure(reason)
        warn_throttled(
            (node, target_frame, source_frame, type(exc).__name__), warn_period,
            "%s: no transform %r -> %r at %.3f s (%s)%s", node, source_frame, target_frame, stamp.to_sec(), reason,
            f"; {consequence}" if consequence else "",
        )
        return None
    return transform_to_matrix(transform)


__all__ = ["TF_ERRORS", "lookup_matrix", "transform_to_matrix", "warn_throttled"]
