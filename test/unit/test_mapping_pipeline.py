"""The ROS-free perception cycle: real (freshly initialised) bundle, clouds, time jumps, sizes."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from trav_nav.base.camera import PinholeCamera
from trav_nav.base.geometry import R_BODY_OPTICAL, invert, planar_transform, transform_points
from trav_nav.mapping import VoxelMap, VoxelMapConfig
from trav_nav.mapping.pipeline import PerceptionPipeline, StaleFrame, depth_camera, size_note

ROOT = Path(__file__).resolve().parents[2]
INPUT_SIZE = (120, 64)  # small network input: fast, and different from the camera size


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    from trav_nav.model.bundle import init_bundle, load_bundle

    path = tmp_path_factory.mktemp("bundle") / "init.bundle"
    init_bundle(path, scale=0.5, input_size=INPUT_SIZE)
    return load_bundle(path, warmup=1)


def make_pipeline(bundle, **kwargs) -> PerceptionPipeline:
    meta = bundle.meta
    m = VoxelMap(VoxelMapConfig(), meta.class_likelihood, meta.trav_likelihood)
    return PerceptionPipeline(bundle, m, **kwargs)


def frame(x: float = 0.0):
    """A 160x120 RGB-D frame of a wall 2 m ahead; T_map_camera of a camera 0.5 m up at x."""
    cam = PinholeCamera.from_fov(160, 120, 80.0)
    rgb = np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8)
    depth = np.full((120, 160), 2.0, np.float32)
    depth[:10] = np.nan  # invalid rows
    T = planar_transform(x, 0.0, 0.0, z=0.5)
    T[:3, :3] = T[:3, :3] @ R_BODY_OPTICAL
    return rgb, depth, cam, T


def test_clouds_are_in_the_camera_frame_and_split_the_map(bundle):
    pipe = make_pipeline(bundle)
    rgb, depth, cam, T = frame()
    out = pipe.process(rgb, depth, cam, T, stamp=1.0)
    assert out.frame == "camera" and out.labels.shape == (64, 120) and out.traversability.shape == (64, 120)
    snap = pipe.map.snapshot()
    assert len(snap) > 0 and out.integration.num_points == 59 * 120  # network rows 0-4 sample source rows 0-8 (NaN)
    np.testing.assert_allclose(out.map_points, transform_points(invert(T), snap.centroids), atol=1e-5)
    np.testing.assert_allclose(out.map_points[:, 2].mean(), 2.0, atol=0.06)  # the wall, 2 m along the optical axis
    assert out.obstacle_points.shape[0] + np.count_nonzero(snap.free) == len(snap)
    assert out.map_colours.shape == (len(snap), 3) and out.segmentation_rgb().shape == (64, 120, 3)
    assert set(out.timings) == {"network", "projection", "binning", "bayes_update", "pruning", "clouds"}


def test_clouds_in_the_map_frame(bundle):
    pipe = make_pipeline(bundle, clouds_in_camera_frame=False)
    rgb, depth, cam, T = frame(x=3.0)
    out = pipe.process(rgb, depth, cam, T, stamp=1.0)
    assert out.frame == "map"
    np.testing.assert_allclose(out.map_points[:, 0].mean(), 5.0, atol=0.06)  # wall 2 m ahead of x = 3


def test_time_jump_back_resets_the_map_and_small_steps_back_are_skipped(bundle):
    pipe = make_pipeline(bundle, time_jump_tolerance=1.0)
    rgb, depth, cam, T = frame()
    pipe.process(rgb, depth, cam, T, stamp=10.0)
    pipe.process(rgb, depth, cam, T, stamp=10.1)
    assert pipe.map.frame == 2
    with pytest.raises(StaleFrame):
        pipe.process(rgb, depth, cam, T, stamp=10.05)  # out of order, within the tolerance
    assert pipe.map.frame == 2 and not pipe.num_resets
    out = pipe.process(rgb, depth, cam, T, stamp=2.0)  # rosbag loop: back by 8 s
    assert out.was_reset and pipe.num_resets == 1
    assert pipe.map.frame == 1 and out.integration.frame == 0
    assert not pipe.process(rgb, depth, cam, T, stamp=2.1).was_reset


def test_depth_of_another_size_scales_the_intrinsics():
    cam = PinholeCamera.from_fov(640, 480, 70.0)
    same, note = depth_camera(cam, (480, 640))
    assert same is cam and note is None
    scaled, note = depth_camera(cam, (240, 320))
    assert scaled == cam.scaled(320, 240) and "scaling the intrinsics" in note
    assert size_note((480, 640), (480, 640), (480, 256)) is None
    assert "depth image is resized to 480x256" in size_note((240, 320), (480, 640), (480, 256))
    assert "sampled at the 160x120 depth pixels" in size_note((480, 640), (120, 160), (480, 256))


def test_perception_yaml_documents_every_parameter_with_its_default():
    pytest.importorskip("rospy")
    yaml = pytest.importorskip("yaml")
    from trav_nav.ros.params import params_from_dict
    from trav_nav.ros.perception_node import PerceptionParams

    text = (ROOT / "config" / "perception.yaml").read_text()
    values = yaml.safe_load(text)
    assert sorted(values) == sorted(f.name for f in dataclasses.fields(PerceptionParams))
    assert params_from_dict(PerceptionParams, values) == (PerceptionParams(), [])  # every key known, every value the default
    for line in text.splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            assert "#" in line, f"undocumented parameter line: {line}"


def test_params_coerce_launch_strings():
    pytest.importorskip("rospy")
    from trav_nav.ros.params import coerce

    assert coerce("geometry_only", "true", False) is True
    assert coerce("threshold", "0.5", -1.0) == 0.5
    with pytest.raises(ValueError, match="boolean"):
        coerce("geometry_only", "maybe", False)
