"""The nodes' tf helper on a standalone tf2_ros.Buffer (no ROS master)."""

import numpy as np
import pytest

rospy = pytest.importorskip("rospy")
tf2_ros = pytest.importorskip("tf2_ros")
from geometry_msgs.msg import TransformStamped  # noqa: E402

from trav_nav.base.geometry import make_transform, matrix_to_quaternion, planar_transform  # noqa: E402
from trav_nav.ros import tf_utils  # noqa: E402
from trav_nav.ros.tf_utils import TF_ERRORS, lookup_matrix, transform_to_matrix  # noqa: E402


def _msg(T, parent, child, stamp):
    msg = TransformStamped()
    msg.header.frame_id, msg.child_frame_id, msg.header.stamp = parent, child, rospy.Time.from_sec(stamp)
    tr, q = msg.transform.translation, msg.transform.rotation
    tr.x, tr.y, tr.z = (float(v) for v in T[:3, 3])
    q.x, q.y, q.z, q.w = (float(v) for v in matrix_to_quaternion(T[:3, :3]))
    return msg


@pytest.fixture
def buffer():
    """odom <- camera at 10 s and 11 s (x 1 m -> 2 m), world <- other (a second tree)."""
    buf = tf2_ros.Buffer(debug=False)  # debug=False: no ~tf2_frames service, no master
    for stamp, x in ((10.0, 1.0), (11.0, 2.0)):
        buf.set_transform(_msg(planar_transform(x, 0.5, 0.3, z=0.7), "odom", "camera", stamp), "test")
    buf.set_transform(_msg(np.eye(4), "world", "other", 10.0), "test")
    return buf


@pytest.fixture
def warnings(monkeypatch):
    logged = []
    monkeypatch.setattr(tf_utils.rospy, "logwarn", lambda fmt, *a: logged.append(fmt % a))
    monkeypatch.setattr(tf_utils, "_warned_at", {})
    return logged


@pytest.fixture
def ros_time():
    """rospy.Time.now() (tf2_ros.Buffer waits with it) on the wall clock, as rostest helpers do."""
    was = rospy.rostime.is_rostime_initialized()
    rospy.rostime.set_rostime_initialized(True)
    yield
    rospy.rostime.set_rostime_initialized(was)


def test_transform_to_matrix_of_stamped_and_plain_transforms():
    T = planar_transform(1.0, -2.0, 0.4, z=0.3)
    msg = _msg(T, "odom", "base_link", 1.0)
    np.testing.assert_allclose(transform_to_matrix(msg), T, atol=1e-12)
    np.testing.assert_allclose(transform_to_matrix(msg.transform), T, atol=1e-12)
    q = msg.transform.rotation
    np.testing.assert_allclose(transform_to_matrix(msg), make_transform((1.0, -2.0, 0.3), (q.x, q.y, q.z, q.w)))


def test_lookup_interpolates_between_stamps(buffer, warnings):
    T = lookup_matrix(buffer, "odom", "camera", rospy.Time.from_sec(10.5), 0.0, "node")
    np.testing.assert_allclose(T, planar_transform(1.5, 0.5, 0.3, z=0.7), atol=1e-9)
    latest = lookup_matrix(buffer, "odom", "camera", rospy.Time(0), 0.0, "node")
    np.testing.assert_allclose(latest, planar_transform(2.0, 0.5, 0.3, z=0.7), atol=1e-9)
    assert warnings == []


@pytest.mark.parametrize(
    "target,source,stamp,error",
    [
        ("odom", "laser", 10.0, "LookupException"),  # a frame nobody publishes
        ("odom", "camera", 12.0, "ExtrapolationException"),  # newer than the newest transform
        ("odom", "camera", 9.0, "ExtrapolationException"),  # older than the oldest
        ("odom", "other", 10.0, "ConnectivityException"),  # in another tree
        ("odom", "", 10.0, "InvalidArgumentException"),  # a message without frame_id
        ("odom", "/camera", 10.0, "InvalidArgumentException"),  # a ROS 1 driver's leading slash
    ],
)
def test_failures_return_none_and_warn_with_both_frames_and_the_reason(buffer, warnings, target, source, stamp, error):
    reasons = []
    T = lookup_matrix(buffer, target, source, rospy.Time.from_sec(stamp), 0.0, "my_node", on_failure=reasons.append,
                      consequence="frame skipped")
    assert T is None
    assert len(reasons) == 1 and reasons[0].startswith(error + ": ")
    assert len(warnings) == 1
    assert warnings[0].startswith(f"my_node: no transform {source!r} -> {target!r} at {stamp:.3f} s ({error}: ")
    assert warnings[0].endswith("; frame skipped")


def test_warnings_are_throttled_per_frame_pair_and_reason(buffer, warnings, monkeypatch):
    clock = [100.0]
    monkeypatch.setattr(tf_utils.time, "monotonic", lambda: clock[0])
    reasons = []
    for _ in range(3):
        lookup_matrix(buffer, "odom", "laser", rospy.Time(10), 0.0, "n", warn_period=5.0, on_failure=reasons.append)
    lookup_matrix(buffer, "odom", "camera", rospy.Time(12), 0.0, "n", warn_period=5.0)  # another reason and pair
    assert len(reasons) == 3  # the node's own counters see every failure
    assert len(warnings) == 2
    clock[0] += 5.0
    lookup_matrix(buffer, "odom", "laser", rospy.Time(10), 0.0, "n", warn_period=5.0)
    assert len(warnings) == 3


def test_lookup_waits_at_most_the_timeout(buffer, warnings, ros_time):
    import time

    t0 = time.monotonic()
    assert lookup_matrix(buffer, "odom", "laser", rospy.Time(10), 0.2, "n") is None
    waited = time.monotonic() - t0
    assert 0.15 < waited < 2.0
    assert "LookupException" in warnings[0]
    t0 = time.monotonic()
    assert lookup_matrix(buffer, "odom", "", rospy.Time(10), 0.2, "n") is None  # invalid: no wait
    assert time.monotonic() - t0 < 0.15


def test_other_errors_propagate():
    class Broken:
        def lookup_transform(self, *args):
            raise RuntimeError("a bug, not a missing transform")

    with pytest.raises(RuntimeError):
        lookup_matrix(Broken(), "odom", "camera", rospy.Time(1), 0.0, "n")
    assert tf2_ros.TimeoutException in TF_ERRORS  # a tf2_ros.BufferClient's server that does not answer
