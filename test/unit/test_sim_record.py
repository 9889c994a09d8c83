"""Recording a simulated traversal: folder dataset and a rosbag that reads back like a robot's bag."""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from trav_nav.data.recording import Recording  # noqa: E402
from trav_nav.datagen.record import TraversalConfig, record  # noqa: E402
from trav_nav.sim.render import SensorRig  # noqa: E402
from trav_nav.sim.simulator import SimulatorConfig  # noqa: E402

rosbag = pytest.importorskip("rosbag", reason="Debian's python3-rosbag is needed for the bag test")

DURATION = 6.0


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    root = tmp_path_factory.mktemp("rec")
    cfg = SimulatorConfig(seed=2, greenhouse="B", num_paths=1, rig=SensorRig(width=64, height=48))
    from trav_nav.ros.sim_bag import SimBagWriter

    n = record(cfg, TraversalConfig(camera_rate=5.0, max_time=DURATION), str(root / "folder"),
               lambda sim: SimBagWriter(str(root / "run.bag"), sim), progress=False)
    return root, n


def test_folder_recording_reads_back_with_ground_truth(recorded):
    root, n = recorded
    rec = Recording(root / "folder")
    assert len(rec) == n and n >= 20
    f = rec[3]
    assert f.rgb.shape == (48, 64, 3) and f.depth.shape == (48, 64)
    assert rec.has_ground_truth
    cls, trav = rec.ground_truth(3)
    assert cls.shape == (48, 64) and trav.dtype == bool
    # the robot moves forward along the path: camera poses advance in x
    assert rec.T_map_camera[-1][0, 3] > rec.T_map_camera[0][0, 3] + 0.5


def test_bag_has_driver_topics_rates_and_tf(recorded):
    root, n = recorded
    counts, stamps = {}, {}
    tf_pairs, static_pairs = set(), set()
    with rosbag.Bag(str(root / "run.bag")) as bag:
        for topic, msg, t in bag.read_messages():
            counts[topic] = counts.get(topic, 0) + 1
            stamps.setdefault(topic, []).append(t.to_sec())
            if topic == "/tf":
                tf_pairs.update((tr.header.frame_id, tr.child_frame_id) for tr in msg.transforms)
            if topic == "/tf_static":
                static_pairs.update((tr.header.frame_id, tr.child_frame_id) for tr in msg.transforms)
            if topic == "/camera/depth_registered/image_raw":
                assert msg.encoding in ("32FC1", "16UC1") and msg.width == 64 and msg.height == 48
                assert msg.header.frame_id == "camera_rgb_optical_frame"
            if topic == "/scan":
                assert len(msg.ranges) == 1081
    for topic in (
        "/camera/rgb/image_raw",
        "/camera/depth_registered/image_raw",
        "/camera/rgb/camera_info",
        "/scan",
        "/odom",
        "/tf",
        "/tf_static",
    ):
        assert topic in counts, topic
    assert counts["/camera/rgb/image_raw"] == n
    for topic, rate in (("/camera/rgb/image_raw", 5.0), ("/scan", 10.0), ("/odom", 20.0)):
        period = np.diff(stamps[topic])
        assert np.all(period > 0), topic
        assert np.median(period) == pytest.approx(1.0 / rate, rel=0.05), topic
        assert counts[topic] == pytest.approx(DURATION * rate, abs=2), topic
    assert ("odom", "base_link") in tf_pairs
    assert {("base_link", "camera_link"), ("camera_link", "camera_rgb_optical_frame"), ("base_link", "laser")} <= static_pairs
