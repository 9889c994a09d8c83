"""trav_nav.ros.conversions: round trips for every image encoding and cloud layout, REP-117/118, bad input."""

import logging
import math
import struct

import numpy as np
import pytest
import sensor_msgs.point_cloud2 as pc2
from hypothesis import given, settings
from hypothesis import strategies as st
from sensor_msgs.msg import CameraInfo, Image, LaserScan, PointCloud2, PointField
from std_msgs.msg import Header

from trav_nav.ros import conversions as conv
from trav_nav.ros.conversions import (
    IMAGE_ENCODINGS,
    ConversionError,
    camera_info_to_camera,
    cloud_to_points,
    depth_to_metres,
    image_to_numpy,
    image_to_rgb,
    metres_to_depth,
    numpy_to_image,
    points_to_cloud,
    rgb_to_image,
    scan_no_return_endpoints,
    scan_to_points,
)

SETTINGS = settings(max_examples=40, deadline=None)


# ---------------------------------------------------------------------------------------------- helpers


def _random_pixels(encoding, height, width, seed):
    dtype, channels = IMAGE_ENCODINGS[encoding]
    rng = np.random.default_rng(seed)
    shape = (height, width) if channels == 1 else (height, width, channels)
    if dtype.kind == "f":
        arr = rng.uniform(-100.0, 100.0, size=shape).astype(np.float32)
        arr.ravel()[rng.integers(0, arr.size)] = np.nan
        return arr
    return rng.integers(0, np.iinfo(dtype).max, size=shape, dtype=dtype, endpoint=True)


def _raw_image(array, encoding, pad=0, bigendian=False, pad_byte=0xEE):
    """An Image written by hand (not by numpy_to_image): rows of the given byte order, then ``pad`` bytes."""
    wire = array.dtype.newbyteorder(">" if bigendian else "<")
    height, width = array.shape[:2]
    row = np.ascontiguousarray(array, dtype=wire).reshape(height, -1).view(np.uint8)
    rows = np.full((height, row.shape[1] + pad), pad_byte, dtype=np.uint8)
    rows[:, : row.shape[1]] = row
    msg = Image(header=Header(frame_id="cam"), height=height, width=width, encoding=encoding, is_bigendian=int(bigendian))
    msg.step = rows.shape[1]
    msg.data = rows.tobytes()
    return msg


def _assert_same_pixels(got, want):
    assert got.shape == want.shape and got.dtype == want.dtype.newbyteorder("=")
    np.testing.assert_array_equal(got, want)  # NaN matches NaN


# ---------------------------------------------------------------------------------------------- images


@SETTINGS
@given(
    encoding=st.sampled_from(sorted(IMAGE_ENCODINGS)),
    height=st.integers(1, 9),
    width=st.integers(1, 11),
    pad=st.integers(0, 9),
    bigendian=st.booleans(),
    seed=st.integers(0, 2**31),
)
def test_image_round_trip_every_encoding(encoding, height, width, pad, bigendian, seed):
    pixels = _random_pixels(encoding, height, width, seed)
    msg = _raw_image(pixels, encoding, pad=pad, bigendian=bigendian)
    got = image_to_numpy(msg)
    _assert_same_pixels(got, pixels)
    assert got.dtype.isnative

    out = numpy_to_image(got, encoding, header=msg.header)
    dtype, channels = IMAGE_ENCODINGS[encoding]
    assert (out.height, out.width, out.encoding, out.is_bigendian) == (height, width, encoding, 0)
    assert out.step == width * channels * dtype.itemsize
    assert out.header.frame_id == "cam"
    assert out.data == _raw_image(pixels, encoding).data  # little endian, unpadded
    _assert_same_pixels(image_to_numpy(out), pixels)


def test_image_copy_flag_gives_writeable_array_and_default_is_a_view():
    pixels = _random_pixels("16UC1", 4, 5, 0)
    msg = _raw_image(pixels, "16UC1", pad=2)
    view = image_to_numpy(msg)
    assert not view.flags.writeable  # a view into msg.data (bytes)
    fresh = image_to_numpy(msg, copy=True)
    assert fresh.flags.writeable and fresh.flags.c_contiguous
    fresh[0, 0] += 1
    _assert_same_pixels(image_to_numpy(msg), pixels)


def test_image_data_as_list_of_ints():
    pixels = _random_pixels("rgb8", 2, 3, 1)
    msg = _raw_image(pixels, "rgb8", pad=1)
    msg.data = list(msg.data)
    _assert_same_pixels(image_to_numpy(msg), pixels)


def test_numpy_to_image_stamp_and_frame_override_header():
    header = Header(seq=3, frame_id="a")
    header.stamp.secs = 5
    msg = numpy_to_image(np.zeros((2, 2), np.uint8), "mono8", header=header, frame_id="b")
    assert (msg.header.seq, msg.header.stamp.secs, msg.header.frame_id) == (3, 5, "b")
    assert header.frame_id == "a"  # the caller's header is not modified
    msg = numpy_to_image(np.zeros((2, 2, 1), np.float32), "32FC1")
    assert (msg.height, msg.width, msg.step) == (2, 2, 8)


@SETTINGS
@given(
    encoding=st.sampled_from(["rgb8", "bgr8", "rgba8", "bgra8"]),
    height=st.integers(1, 6),
    width=st.integers(1, 6),
    seed=st.integers(0, 2**31),
)
def test_rgb_round_trip_through_colour_encodings(encoding, height, width, seed):
    rgb = np.random.default_rng(seed).integers(0, 256, size=(height, width, 3), dtype=np.uint8)
    msg = rgb_to_image(rgb, encoding)
    np.testing.assert_array_equal(image_to_rgb(msg), rgb)
    raw = image_to_numpy(msg)
    if encoding.startswith("bgr"):
        np.testing.assert_array_equal(raw[..., 0], rgb[..., 2])  # B first on the wire
    if encoding.endswith("a8"):
        assert np.all(raw[..., 3] == 255)


def test_image_to_rgb_from_mono_and_padded_bgr():
    grey = np.arange(12, dtype=np.uint8).reshape(3, 4)
    rgb = image_to_rgb(_raw_image(grey, "mono8", pad=3))
    assert rgb.shape == (3, 4, 3) and rgb.dtype == np.uint8
    assert np.all(rgb == grey[..., None])
    bgr = np.random.default_rng(0).integers(0, 256, size=(5, 7, 3), dtype=np.uint8)
    np.testing.assert_array_equal(image_to_rgb(_raw_image(bgr, "bgr8", pad=5)), bgr[..., ::-1])
    with pytest.raises(ConversionError, match="colour"):
        image_to_rgb(_raw_image(np.zeros((2, 2), np.uint16), "16UC1"))
    with pytest.raises(ConversionError, match="must be|needs"):
        rgb_to_image(np.zeros((2, 2, 4), np.uint8))


# ---------------------------------------------------------------------------------------------- depth (REP-118)


@SETTINGS
@given(height=st.integers(1, 8), width=st.integers(1, 8), pad=st.integers(0, 5), bigendian=st.booleans(), seed=st.integers(0, 2**31))
def test_depth_16uc1_is_millimetres_with_zero_invalid(height, width, pad, bigendian, seed):
    mm = np.random.default_rng(seed).integers(0, 65536, size=(height, width), dtype=np.uint16)
    mm.ravel()[0] = 0
    metres = depth_to_metres(_raw_image(mm, "16UC1", pad=pad, bigendian=bigendian))
    assert metres.dtype == np.float32 and metres.shape == (height, width) and metres.flags.writeable
    np.testing.assert_allclose(metres, mm.astype(np.float64) / 1000.0, rtol=1e-6)
    assert np.all((metres == 0.0) == (mm == 0))
    np.testing.assert_array_equal(image_to_numpy(metres_to_depth(metres, "16UC1")), mm)  # back to the same mm


def test_depth_16uc1_exact_metres():
    metres = depth_to_metres(_raw_image(np.array([[0, 1, 1000, 3000, 65535]], np.uint16), "16UC1"))
    np.testing.assert_array_equal(metres, np.array([[0.0, 0.001, 1.0, 3.0, 65.535]], np.float32))


def test_depth_32fc1_invalid_becomes_zero():
    depth = np.array([[1.5, np.nan, np.inf, -np.inf, -1.0, 0.0, 7.25]], np.float32)
    metres = depth_to_metres(_raw_image(depth, "32FC1", pad=4, bigendian=True))
    np.testing.assert_array_equal(metres, np.array([[1.5, 0, 0, 0, 0, 0, 7.25]], np.float32))


def test_metres_to_depth_marks_invalid_per_encoding():
    depth = np.array([[1.2344, np.nan, 0.0, -2.0, 70.0, np.inf]], np.float32)
    f32 = image_to_numpy(metres_to_depth(depth, "32FC1", frame_id="cam"))
    assert f32[0, 0] == np.float32(1.2344) and np.all(np.isnan(f32[0, 1:4])) and f32[0, 4] == 70.0 and np.isnan(f32[0, 5])
    np.testing.assert_array_equal(image_to_numpy(metres_to_depth(depth, "16UC1")), [[1234, 0, 0, 0, 0, 0]])
    with pytest.raises(ConversionError, match="depth"):
        metres_to_depth(depth, "rgb8")


def test_depth_to_metres_rejects_colour():
    with pytest.raises(ConversionError, match="not a depth encoding"):
        depth_to_metres(_raw_image(np.zeros((2, 2, 3), np.uint8), "rgb8"))


# ---------------------------------------------------------------------------------------------- malformed images


def _good_image():
    return _raw_image(np.zeros((4, 5), np.uint16), "16UC1", pad=2)  # step 12


@pytest.mark.parametrize(
    "change, pattern",
    [
        (dict(encoding="yuv422"), r"unknown encoding 'yuv422'"),
        (dict(encoding=""), r"unknown encoding ''"),
        (dict(height=0, data=b""), r"zero size"),
        (dict(width=0), r"zero size"),
        (dict(step=9), r"step 9 is less than width\*bytes_per_pixel = 5\*2 = 10"),
        (dict(data=bytes(47)), r"data has 47 bytes, expected step\*height = 12\*4 = 48"),
        (dict(data=bytes(49)), r"data has 49 bytes, expected step\*height = 12\*4 = 48"),
        (dict(height=5), r"data has 48 bytes, expected step\*height = 12\*5 = 60"),
    ],
)
def test_malformed_image_raises_conversion_error(change, pattern):
    msg = _good_image()
    for key, value in change.items():
        setattr(msg, key, value)
    with pytest.raises(ConversionError, match=pattern):
        image_to_numpy(msg)
    with pytest.raises(ValueError):  # ConversionError is a ValueError
        depth_to_metres(msg)


@pytest.mark.parametrize(
    "array, encoding, pattern",
    [
        (np.zeros((2, 2, 3), np.uint16), "rgb8", "needs dtype uint8, got uint16"),
        (np.zeros((2, 2), np.uint8), "rgb8", r"shape \(H, W, 3\), got \(2, 2\)"),
        (np.zeros((2, 2, 3), np.uint8), "mono8", r"shape \(H, W\), got \(2, 2, 3\)"),
        (np.zeros((2, 2), np.float64), "32FC1", "needs dtype float32"),
        (np.zeros((0, 2), np.uint16), "16UC1", "zero size"),
        (np.zeros((2, 2), np.uint8), "bayer_rggb8", "unknown encoding"),
    ],
)
def test_numpy_to_image_rejects_mismatch(array, encoding, pattern):
    with pytest.raises(ConversionError, match=pattern):
        numpy_to_image(array, encoding)


# ---------------------------------------------------------------------------------------------- CameraInfo


def _camera_info(frame="cam_optical", D=(0.0, 0.0, 0.0, 0.0, 0.0), width=640, height=480):
    msg = CameraInfo(width=width, height=height, distortion_model="plumb_bob", D=list(D))
    msg.header.frame_id = frame
    msg.K = [525.0, 0.0, 319.5, 0.0, 524.0, 239.5, 0.0, 0.0, 1.0]
    return msg


def test_camera_info_to_camera_reads_K_and_size(caplog):
    with caplog.at_level(logging.WARNING, logger=conv.__name__):
        cam = camera_info_to_camera(_camera_info())
    assert (cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height) == (525.0, 524.0, 319.5, 239.5, 640, 480)
    assert not caplog.records  # zero distortion: nothing to report


def test_camera_info_distortion_reported_once_per_frame(caplog):
    conv._warned_camera_frames.discard("distorted_cam")
    conv._warned_camera_frames.discard("other_cam")
    with caplog.at_level(logging.WARNING, logger=conv.__name__):
        for _ in range(3):
            camera_info_to_camera(_camera_info("distorted_cam", D=(0.1, -0.02, 0.0, 0.0, 0.0)))
        camera_info_to_camera(_camera_info("other_cam", D=(0.1, 0.0, 0.0, 0.0, 0.0)))
    messages = [r.getMessage() for r in caplog.records]
    assert len(messages) == 2
    assert "distorted_cam" in messages[0] and "distortion" in messages[0]
    assert "other_cam" in messages[1]


@pytest.mark.parametrize(
    "change, pattern",
    [
        (dict(width=0), "zero image size 0x480"),
        (dict(height=0), "zero image size 640x0"),
        (dict(K=[0.0] * 9), "no positive focal lengths"),
        (dict(K=[1.0] * 4), "K has 4 values"),
    ],
)
def test_camera_info_malformed(change, pattern):
    msg = _camera_info()
    for key, value in change.items():
        setattr(msg, key, value)
    with pytest.raises(ConversionError, match=pattern):
        camera_info_to_camera(msg)


# ---------------------------------------------------------------------------------------------- PointCloud2


@SETTINGS
@given(
    n=st.integers(0, 60),
    with_rgb=st.booleans(),
    with_label=st.sampled_from([None, np.uint8, np.uint16]),
    with_trav=st.booleans(),
    seed=st.integers(0, 2**31),
)
def test_cloud_round_trip_with_optional_fields(n, with_rgb, with_label, with_trav, seed):
    rng = np.random.default_rng(seed)
    points = rng.normal(scale=10.0, size=(n, 3)).astype(np.float32)
    rgb = rng.integers(0, 256, size=(n, 3), dtype=np.uint8) if with_rgb else None
    label = rng.integers(0, np.iinfo(with_label).max, size=n, dtype=with_label, endpoint=True) if with_label else None
    trav = rng.uniform(size=n).astype(np.float32) if with_trav else None
    msg = points_to_cloud(points, frame_id="map", rgb=rgb, label=label, traversability=trav)

    assert (msg.height, msg.width, msg.is_dense, msg.is_bigendian) == (1, n, True, False)
    assert [(f.name, f.offset, f.datatype) for f in msg.fields[:3]] == [("x", 0, 7), ("y", 4, 7), ("z", 8, 7)]
    assert msg.point_step % 4 == 0 and msg.row_step == msg.point_step * n and len(msg.data) == msg.row_step
    assert msg.header.frame_id == "map"

    got, extras = cloud_to_points(msg)
    assert got.dtype == np.float32 and got.shape == (n, 3)
    np.testing.assert_array_equal(got, points)
    assert set(extras) == {k for k, v in (("rgb", rgb), ("label", label), ("traversability", trav)) if v is not None}
    if rgb is not None:
        assert extras["rgb"].dtype == np.uint8
        np.testing.assert_array_equal(extras["rgb"], rgb)
    if label is not None:
        assert extras["label"].dtype == label.dtype
        np.testing.assert_array_equal(extras["label"], label)
    if trav is not None:
        np.testing.assert_array_equal(extras["traversability"], trav)

    # The reference reader of sensor_msgs (struct based) sees the same values.
    names = [f.name for f in msg.fields]
    for row, want in zip(pc2.read_points(msg, field_names=names), range(n)):
        assert row[:3] == tuple(float(v) for v in points[want])
        if label is not None:
            assert row[names.index("label")] == int(label[want])


def test_cloud_rgb_packed_as_rviz_reads_it():
    """rviz's RGB8 transformer reads the float32 'rgb' field's bits as 0x00RRGGBB."""
    rgb = np.array([[255, 0, 0], [0, 128, 0], [1, 2, 3]], np.uint8)
    msg = points_to_cloud(np.zeros((3, 3), np.float32), frame_id="f", rgb=rgb)
    rgb_field = [f for f in msg.fields if f.name == "rgb"][0]
    assert rgb_field.datatype == PointField.FLOAT32 and rgb_field.count == 1
    bits = [struct.unpack_from("<I", msg.data, i * msg.point_step + rgb_field.offset)[0] for i in range(3)]
    assert bits == [0xFF0000, 0x008000, 0x010203]


def _struct_cloud(values, fields, bigendian, point_step, height, width, row_pad):
    """A cloud written by hand from {name: (N,) values}, fields [(name, offset, numpy type)]."""
    order = ">" if bigendian else "<"
    dtype = np.dtype({"names": [f[0] for f in fields], "formats": [np.dtype(f[2]).newbyteorder(order) for f in fields],
                      "offsets": [f[1] for f in fields], "itemsize": point_step})  # fmt: skip
    arr = np.zeros(height * width, dtype=dtype)
    for name, _, _ in fields:
        arr[name] = values[name]
    rows = np.full((height, width * point_step + row_pad), 0x5A, dtype=np.uint8)
    rows[:, : width * point_step] = arr.view(np.uint8).reshape(height, width * point_step)
    datatypes = {np.dtype(k): v for k, v in {"f4": 7, "f8": 8, "u1": 2, "u2": 4, "i2": 3, "u4": 6, "i4": 5, "i1": 1}.items()}
    msg = PointCloud2(height=height, width=width, is_bigendian=bigendian, point_step=point_step, row_step=rows.shape[1], is_dense=False)
    msg.fields = [PointField(name=n, offset=o, datatype=datatypes[np.dtype(t)], count=1) for n, o, t in fields]
    msg.data = rows.tobytes()
    return msg


@SETTINGS
@given(
    height=st.integers(1, 4),
    width=st.integers(0, 7),
    bigendian=st.booleans(),
    row_pad=st.integers(0, 6),
    order=st.permutations(["x", "y", "z", "intensity", "rgb", "ring"]),
    gap=st.integers(0, 3),
    seed=st.integers(0, 2**31),
)
def test_cloud_to_points_any_layout(height, width, bigendian, row_pad, order, gap, seed):
    """Any field order and offsets, padding, byte order, organized clouds."""
    types = {"x": "f4", "y": "f4", "z": "f4", "intensity": "f8", "rgb": "u4", "ring": "u2"}
    fields, offset = [], 0
    for name in order:
        size = np.dtype(types[name]).itemsize
        offset = (offset + gap + size - 1) // size * size  # aligned, with a gap
        fields.append((name, offset, types[name]))
        offset += size
    point_step = offset + gap
    n = height * width
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, size=(n, 3), dtype=np.uint8)
    values = {
        "x": rng.normal(size=n).astype(np.float32),
        "y": rng.normal(size=n).astype(np.float32),
        "z": rng.normal(size=n).astype(np.float32),
        "intensity": rng.normal(size=n),
        "rgb": (rgb[:, 0].astype(np.uint32) << 16) | (rgb[:, 1].astype(np.uint32) << 8) | rgb[:, 2],
        "ring": rng.integers(0, 64, size=n).astype(np.uint16),
    }
    msg = _struct_cloud(values, fields, bigendian, point_step, height, width, row_pad)
    points, extras = cloud_to_points(msg)
    np.testing.assert_array_equal(points, np.stack([values["x"], values["y"], values["z"]], axis=1))
    np.testing.assert_array_equal(extras["rgb"], rgb)
    np.testing.assert_array_equal(extras["intensity"], values["intensity"])
    np.testing.assert_array_equal(extras["ring"], values["ring"])
    assert all(v.dtype.isnative for v in extras.values())


def test_cloud_rgb_declared_float32_and_big_endian():
    values = {"x": np.array([1.0], np.float32), "y": np.array([2.0], np.float32), "z": np.array([3.0], np.float32)}
    values["rgb"] = np.array([0x0A0B0C], np.uint32)
    msg = _struct_cloud(values, [("x", 0, "f4"), ("y", 4, "f4"), ("z", 8, "f4"), ("rgb", 12, "u4")], True, 16, 1, 1, 0)
    msg.fields[3].datatype = PointField.FLOAT32  # how PCL and rviz declare it
    _, extras = cloud_to_points(msg)
    np.testing.assert_array_equal(extras["rgb"], [[10, 11, 12]])


def test_cloud_skip_nans_drops_points_and_extras():
    points = np.array([[0, 0, 1], [np.nan, 0, 0], [1, np.inf, 0], [2, 2, 2]], np.float32)
    msg = points_to_cloud(points, frame_id="f", label=np.array([0, 1, 2, 3], np.uint8))
    assert not msg.is_dense
    got, extras = cloud_to_points(msg, skip_nans=True)
    np.testing.assert_array_equal(got, points[[0, 3]])
    np.testing.assert_array_equal(extras["label"], [0, 3])
    got, extras = cloud_to_points(msg)
    assert got.shape == (4, 3) and extras["label"].shape == (4,)


def test_points_to_cloud_casts_float64_and_checks_inputs():
    msg = points_to_cloud(np.ones((2, 3)), frame_id="f", traversability=np.array([0.5, 1.0]))
    got, extras = cloud_to_points(msg)
    assert got.dtype == np.float32 and extras["traversability"].dtype == np.float32
    for kwargs, pattern in [
        (dict(points=np.ones((2, 2), np.float32)), r"points must be \(N, 3\)"),
        (dict(points=np.ones((2, 3), np.int32)), "floating point"),
        (dict(rgb=np.ones((2, 3), np.float32)), r"rgb must be \(2, 3\) uint8"),
        (dict(label=np.ones(2, np.int64)), "uint8 or uint16"),
        (dict(label=np.ones(3, np.uint8)), r"label must be \(2,\)"),
        (dict(traversability=np.ones(2, np.uint8)), "traversability must be"),
    ]:
        args = dict(points=np.ones((2, 3), np.float32))
        args.update(kwargs)
        with pytest.raises(ConversionError, match=pattern):
            points_to_cloud(args.pop("points"), frame_id="f", **args)


def _good_cloud():
    return points_to_cloud(np.ones((4, 3), np.float32), frame_id="f", label=np.ones(4, np.uint8))  # point_step 16


def _set_field(msg, name, **kw):
    for f in msg.fields:
        if f.name == name:
            for k, v in kw.items():
                setattr(f, k, v)


@pytest.mark.parametrize(
    "mutate, pattern",
    [
        (lambda m: setattr(m, "fields", [f for f in m.fields if f.name != "y"]), "no 'y' field"),
        (lambda m: setattr(m, "fields", []), "no 'x' field"),
        (lambda m: _set_field(m, "z", datatype=PointField.FLOAT64), "field 'z' must be one FLOAT32"),
        (lambda m: _set_field(m, "x", datatype=PointField.INT32), "field 'x' must be one FLOAT32"),
        (lambda m: _set_field(m, "label", datatype=42), "unknown datatype 42"),
        (lambda m: _set_field(m, "label", offset=16), "exceeds point_step 16"),
        (lambda m: setattr(m, "data", m.data[:-1]), r"data has 63 bytes, expected row_step\*height = 64\*1 = 64"),
        (lambda m: setattr(m, "height", 2), r"expected row_step\*height = 64\*2 = 128"),
        (lambda m: setattr(m, "row_step", 60), r"row_step 60 is less than width\*point_step = 4\*16"),
        (lambda m: setattr(m, "point_step", 0), "exceeds point_step 0|point_step is 0"),
    ],
)
def test_malformed_cloud_raises_conversion_error(mutate, pattern):
    msg = _good_cloud()
    mutate(msg)
    with pytest.raises(ConversionError, match=pattern):
        cloud_to_points(msg)


def test_empty_cloud_round_trips():
    msg = points_to_cloud(np.zeros((0, 3), np.float32), frame_id="f", label=np.zeros(0, np.uint8), rgb=np.zeros((0, 3), np.uint8))
    points, extras = cloud_to_points(msg)
    assert points.shape == (0, 3) and extras["label"].shape == (0,) and extras["rgb"].shape == (0, 3)


# ---------------------------------------------------------------------------------------------- LaserScan (REP-117)


def _scan(ranges, angle_min=-math.pi / 2, inc=math.pi / 2, range_min=0.1, range_max=10.0):
    return LaserScan(angle_min=angle_min, angle_increment=inc, range_min=range_min, range_max=range_max, ranges=list(ranges))


def test_scan_to_points_geometry_and_rep117():
    # beams at -90, 0, +90, 180 deg, then NaN, +Inf, -Inf, below range_min, above range_max
    scan = _scan([1.0, 2.0, 3.0, 4.0, np.nan, np.inf, -np.inf, 0.05, 11.0], angle_min=-math.pi / 2, inc=math.pi / 2)
    pts = scan_to_points(scan)
    assert pts.dtype == np.float32 and pts.shape == (4, 2)
    np.testing.assert_allclose(pts, [[0, -1], [2, 0], [0, 3], [-4, 0]], atol=1e-6)
    pts3 = scan_to_points(scan, ndim=3)
    assert pts3.shape == (4, 3) and np.all(pts3[:, 2] == 0)
    np.testing.assert_allclose(scan_to_points(scan, min_range=1.5, max_range=3.5), [[2, 0], [0, 3]], atol=1e-6)
    np.testing.assert_allclose(scan_to_points(scan, min_range=0.0, max_range=100.0), pts, atol=1e-6)  # message limits still hold


def test_scan_no_return_endpoints_for_clearing():
    scan = _scan([np.inf, 2.0, np.nan, np.inf, -np.inf], angle_min=0.0, inc=math.pi / 2, range_max=5.0)
    np.testing.assert_allclose(scan_no_return_endpoints(scan), [[5, 0], [0, -5]], atol=1e-5)
    np.testing.assert_allclose(scan_no_return_endpoints(scan, range_m=1.0, ndim=3), [[1, 0, 0], [0, -1, 0]], atol=1e-6)


def test_scan_empty_and_malformed():
    assert scan_to_points(_scan([])).shape == (0, 2)
    with pytest.raises(ConversionError, match="angle_increment is 0.0"):
        scan_to_points(_scan([1.0, 2.0], inc=0.0))
    with pytest.raises(ConversionError, match="non-finite"):
        scan_to_points(_scan([1.0], range_max=float("nan")))


def test_occupancy_grid_and_its_updates():
    from map_msgs.msg import OccupancyGridUpdate
    from nav_msgs.msg import OccupancyGrid

    from trav_nav.ros.conversions import apply_grid_update, occupancy_grid_to_array

    msg = OccupancyGrid()
    msg.info.width, msg.info.height = 4, 3
    msg.data = list(range(12))
    grid = occupancy_grid_to_array(msg)
    assert grid.shape == (3, 4) and grid.dtype == np.int8 and grid[2, 1] == 9  # row-major, row = y
    up = OccupancyGridUpdate(x=1, y=1, width=2, height=2, data=[100, 100, -1, -1])
    assert apply_grid_update(grid, up)
    assert grid[1, 1] == 100 and grid[2, 2] == -1 and grid[0, 1] == 1
    before = grid.copy()
    assert not apply_grid_update(grid, OccupancyGridUpdate(x=3, y=0, width=2, height=1, data=[5, 5]))  # past the edge
    assert not apply_grid_update(grid, OccupancyGridUpdate(x=0, y=0, width=2, height=1, data=[5]))  # short data
    assert np.array_equal(grid, before)
    msg.data = [0] * 5
    with pytest.raises(ConversionError, match="4x3"):
        occupancy_grid_to_array(msg)


def test_planar_pose_in_world_from_world_or_odom():
    from trav_nav.base.geometry import planar_transform
    from trav_nav.ros.sim_msgs import FrameIds, planar_pose_in_world

    frames = FrameIds()
    T_world_odom = planar_transform(1.0, 2.0, math.pi / 2)
    q = (0.0, 0.0, math.sin(0.25), math.cos(0.25))  # yaw 0.5
    for frame in ("world", "/world", ""):
        assert planar_pose_in_world(frame, (3.0, 4.0, 0.7), q, frames, T_world_odom) == pytest.approx((3.0, 4.0, 0.5))
    # odom: rotated by 90 deg and shifted by (1, 2)
    assert planar_pose_in_world("odom", (3.0, 4.0, 0.0), q, frames, T_world_odom) == pytest.approx((-3.0, 5.0, 0.5 + math.pi / 2))
    with pytest.raises(ValueError, match="frame must be"):
        planar_pose_in_world("map", (0, 0, 0), q, frames, T_world_odom)
    with pytest.raises(ValueError, match="finite"):
        planar_pose_in_world("world", (float("nan"), 0, 0), q, frames, T_world_odom)
    with pytest.raises(ValueError, match="zero quaternion"):
        planar_pose_in_world("world", (0, 0, 0), (0, 0, 0, 0), frames, T_world_odom)
