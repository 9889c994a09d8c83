"""rosbag -> recording folder (needs Debian's rosbag; skipped without it)."""

import numpy as np
import pytest

rosbag = pytest.importorskip("rosbag")
rospy = pytest.importorskip("rospy")
from geometry_msgs.msg import TransformStamped  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image  # noqa: E402
from tf2_msgs.msg import TFMessage  # noqa: E402

from trav_nav.data.recording import Recording  # noqa: E402
from trav_nav.ros.bag_recording import convert_bag  # noqa: E402


def _tf(parent, child, stamp, x):
    t = TransformStamped()
    t.header.frame_id, t.child_frame_id, t.header.stamp = parent, child, stamp
    t.transform.translation.x = x
    t.transform.rotation.w = 1.0
    return t


def test_bag_to_recording(tmp_path):
    path = tmp_path / "run.bag"
    with rosbag.Bag(str(path), "w") as bag:
        t0 = rospy.Time(100)
        bag.write("/tf_static", TFMessage([_tf("base_link", "camera_optical", t0, 0.2)]), t0)
        for i in range(4):
            st = rospy.Time(100 + 0.1 * i)
            bag.write("/tf", TFMessage([_tf("odom", "base_link", st, 0.5 * i)]), st)
        info = CameraInfo(width=4, height=3, K=[5, 0, 1.5, 0, 5, 1, 0, 0, 1])
        info.header.stamp = t0
        bag.write("/camera/rgb/camera_info", info, t0)
        for i in range(4):
            st = rospy.Time(100 + 0.1 * i + 0.005)
            img = Image(height=3, width=4, encoding="rgb8", step=12, data=bytes(np.full(36, 10 * i, np.uint8)))
            img.header.stamp, img.header.frame_id = st, "camera_optical"
            dep = Image(height=3, width=4, encoding="16UC1", step=8, data=np.full(12, 1500, np.uint16).tobytes())
            dep.header.stamp = rospy.Time(100 + 0.1 * i)
            bag.write("/camera/depth_registered/image_raw", dep, st)
            bag.write("/camera/rgb/image_raw", img, st)
    summary = convert_bag(path, tmp_path / "rec")
    rec = Recording(tmp_path / "rec")
    # the last frame (100.305 s) is after the last odom transform (100.3 s): skipped
    assert summary["frames"] == len(rec) == 3 and summary["skipped_no_tf"] == 1
    np.testing.assert_allclose(rec.T_base_camera[:3, 3], [0.2, 0, 0])
    for i in range(len(rec)):
        frame = rec[i]
        np.testing.assert_allclose(frame.depth, 1.5)
        assert frame.rgb[0, 0, 0] == 10 * i
        assert frame.T_map_base[0, 3] == pytest.approx(5.0 * (rec.stamps[i] - 100.0), abs=1e-6)  # odom x = 5 m/s * t
        np.testing.assert_allclose(frame.T_map_camera[0, 3], frame.T_map_base[0, 3] + 0.2, atol=1e-9)


def test_bag_without_topics_is_a_clear_error(tmp_path):
    path = tmp_path / "empty.bag"
    with rosbag.Bag(str(path), "w") as bag:
        bag.write("/other", CameraInfo(), rospy.Time(1))
    with pytest.raises(ValueError, match="not in the bag"):
        convert_bag(path, tmp_path / "rec")
