"""Conversions between ROS messages and numpy arrays: the one place that does it.

Vectorized with numpy (``np.frombuffer`` and structured dtypes; no per-pixel or per-point Python)
and without cv_bridge. Covered messages:

- ``sensor_msgs/Image``: rgb8, bgr8, rgba8, bgra8, mono8, mono16, 8UC1, 8UC3, 8UC4, 16UC1, 32FC1,
  with row padding (``step``) and ``is_bigendian`` on input; output is always little endian and
  unpadded. Depth follows REP-118: 16UC1 in millimetres with 0 = invalid, 32FC1 in metres with
  NaN = invalid.
- ``sensor_msgs/CameraInfo`` -> :class:`trav_nav.base.camera.PinholeCamera`.
- ``sensor_msgs/PointCloud2`` with FLOAT32 x, y, z and optional ``rgb`` (packed as rviz and
  costmap_2d read it), ``label`` and ``traversability`` fields, both directions; any field layout,
  byte order and organized (height > 1) clouds on input.
- ``sensor_msgs/LaserScan`` -> points in the laser frame, honouring REP-117.

Every malformed message raises :class:`ConversionError` (a ``ValueError``) whose message says what
is wrong; nodes catch it and log instead of crashing.
"""

import logging
from typing import Dict, Optional, Set, Tuple

import numpy as np
from sensor_msgs.msg import CameraInfo, Image, LaserScan, PointCloud2, PointField
from std_msgs.msg import Header

from trav_nav.base.camera import PinholeCamera

__all__ = [
    "ConversionError",
    "IMAGE_ENCODINGS",
    "image_to_numpy",
    "numpy_to_image",
    "image_to_rgb",
    "rgb_to_image",
    "depth_to_metres",
    "metres_to_depth",
    "camera_info_to_camera",
    "points_to_cloud",
    "cloud_to_points",
    "scan_to_points",
    "scan_no_return_endpoints",
    "occupancy_grid_to_array",
    "apply_grid_update",
]

logger = logging.getLogger(__name__)


class ConversionError(ValueError):
    """A message cannot be converted (malformed, or of an unsupported kind).

    The message names the message type and what is wrong, e.g.
    ``"Image: data has 100 bytes, expected step*height = 8*16 = 128"``.
    """


# encoding -> (numpy dtype of one channel, number of channels)
IMAGE_ENCODINGS: Dict[str, Tuple[np.dtype, int]] = {
    "rgb8": (np.dtype(np.uint8), 3),
    "bgr8": (np.dtype(np.uint8), 3),
    "rgba8": (np.dtype(np.uint8), 4),
    "bgra8": (np.dtype(np.uint8), 4),
    "mono8": (np.dtype(np.uint8), 1),
    "mono16": (np.dtype(np.uint16), 1),
    "8UC1": (np.dtype(np.uint8), 1),
    "8UC3": (np.dtype(np.uint8), 3),
    "8UC4": (np.dtype(np.uint8), 4),
    "16UC1": (np.dtype(np.uint16), 1),
    "32FC1": (np.dtype(np.float32), 1),
}

_DEPTH_MM_ENCODINGS = ("16UC1", "mono16")
_MAX_DEPTH_MM = 65535


def _stamp_header(header: Optional[Header], stamp, frame_id: Optional[str]) -> Header:
    out = Header()
    if header is not None:
        out.seq = header.seq
        out.stamp = header.stamp
        out.frame_id = header.frame_id
    if stamp is not None:
        out.stamp = stamp
    if frame_id is not None:
        out.frame_id = frame_id
    return out


def _as_bytes_array(data, what: str) -> np.ndarray:
    """The message's ``uint8[]`` data (bytes, bytearray, list or array) as a 1-D uint8 array (no copy for bytes)."""
    if isinstance(data, (bytes, bytearray, memoryview)):
        return np.frombuffer(data, dtype=np.uint8)
    arr = np.asarray(data)
    if arr.dtype != np.uint8 and arr.size:
        if arr.dtype.kind not in "iu" or arr.min() < 0 or arr.max() > 255:
            raise ConversionError(f"{what}: data must be bytes or values 0..255, got {arr.dtype}")
    return arr.astype(np.uint8, copy=False).ravel()


# ----------------------------------------------------------------------------------------------
# sensor_msgs/Image
# ----------------------------------------------------------------------------------------------


def image_to_numpy(msg: Image, copy: bool = False) -> np.ndarray:
    """The pixels of a ``sensor_msgs/Image`` as a numpy array in native byte order.

    Args:
        msg: an image with one of :data:`IMAGE_ENCODINGS`; ``step`` may include row padding and
            ``is_bigendian`` may be set.
        copy: if False (default) the result may be a read-only view into ``msg.data`` (no copy);
            if True it is always a fresh, writeable, C-contiguous array.
    Returns:
        ``(H, W)`` for one-channel encodings, ``(H, W, C)`` otherwise; dtype uint8 (``*8``,
        ``8UC*``), uint16 (``16UC1``, ``mono16``; millimetres for depth) or float32 (``32FC1``;
        metres for depth). Channel order is the encoding's (bgr8 stays B, G, R).
    Raises:
        ConversionError: unknown encoding, zero size, ``step < width * bytes_per_pixel`` or
            ``len(data) != step * height``.
    """
    dtype, channels = _image_layout(msg.encoding)
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0:
        raise ConversionError(f"Image: zero size ({width}x{height}, encoding {msg.encoding})")
    row_bytes = width * channels * dtype.itemsize
    if step < row_bytes:
        raise ConversionError(
            f"Image: step {step} is less than width*bytes_per_pixel = {width}*{channels * dtype.itemsize} = {row_bytes}"
            f" (encoding {msg.encoding})"
        )
    buf = _as_bytes_array(msg.data, "Image")
    if buf.size != step * height:
        raise ConversionError(f"Image: data has {buf.size} bytes, expected step*height = {step}*{height} = {step * height}")
    rows = buf.reshape(height, step)
    if step != row_bytes:
        rows = rows[:, :row_bytes]
    wire = dtype.newbyteorder(">" if msg.is_bigendian else "<")
    arr = rows.view(wire)
    if not wire.isnative:
        arr = arr.astype(dtype)
    elif copy:
        arr = np.array(arr, dtype=dtype, order="C")
    shape = (height, width) if channels == 1 else (height, width, channels)
    return arr.reshape(shape)


def _image_layout(encoding: str) -> Tuple[np.dtype, int]:
    try:
        return IMAGE_ENCODINGS[encoding]
    except KeyError:
        raise ConversionError(f"Image: unknown encoding {encoding!r}; supported: {', '.join(IMAGE_ENCODINGS)}") from None


def numpy_to_image(
    array: np.ndarray,
    encoding: str,
    header: Optional[Header] = None,
    stamp=None,
    frame_id: Optional[str] = None,
) -> Image:
    """A ``sensor_msgs/Image`` (little endian, unpadded: ``step = width * bytes_per_pixel``) from an array.

    Args:
        array: ``(H, W)`` or ``(H, W, 1)`` for one-channel encodings, ``(H, W, C)`` otherwise, with
            the encoding's dtype (uint8, uint16 or float32; any byte order). Channel order must
            already be the encoding's (see :func:`rgb_to_image` for RGB input).
        encoding: one of :data:`IMAGE_ENCODINGS`.
        header: copied into the message (seq, stamp, frame_id), then overridden by
            ``stamp`` (a ``rospy.Time``) and ``frame_id`` if given.
    Raises:
        ConversionError: unknown encoding, zero size, or a shape/dtype that does not match it.
    """
    dtype, channels = _image_layout(encoding)
    arr = np.asarray(array)
    if arr.ndim == 3 and channels == 1 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    expected = "(H, W)" if channels == 1 else f"(H, W, {channels})"
    if (channels == 1 and arr.ndim != 2) or (channels > 1 and (arr.ndim != 3 or arr.shape[2] != channels)):
        raise ConversionError(f"Image: encoding {encoding} needs an array of shape {expected}, got {arr.shape}")
    if arr.dtype.newbyteorder("=") != dtype.newbyteorder("="):
        raise ConversionError(f"Image: encoding {encoding} needs dtype {dtype}, got {arr.dtype}")
    height, width = arr.shape[:2]
    if height == 0 or width == 0:
        raise ConversionError(f"Image: zero size ({width}x{height})")
    little = dtype.newbyteorder("<")
    msg = Image()
    msg.header = _stamp_header(header, stamp, frame_id)
    msg.height = int(height)
    msg.width = int(width)
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = int(width * channels * dtype.itemsize)
    msg.data = np.ascontiguousarray(arr, dtype=little).tobytes()
    return msg


def image_to_rgb(msg: Image) -> np.ndarray:
    """A colour or grey image as a fresh ``(H, W, 3)`` uint8 array in R, G, B order.

    rgb8/bgr8/rgba8/bgra8 are reordered (alpha dropped); mono8 and 8UC1 are replicated into
    three equal channels.

    Raises:
        ConversionError: malformed message, or an encoding without a known colour order
            (8UC3, 8UC4, depth).
    """
    arr = image_to_numpy(msg)
    enc = msg.encoding
    if enc == "rgb8":
        return np.array(arr, order="C")
    if enc == "bgr8":
        return np.ascontiguousarray(arr[:, :, ::-1])
    if enc == "rgba8":
        return np.ascontiguousarray(arr[:, :, :3])
    if enc == "bgra8":
        return np.ascontiguousarray(arr[:, :, 2::-1])
    if enc in ("mono8", "8UC1"):
        return np.repeat(arr[:, :, None], 3, axis=2)
    raise ConversionError(f"Image: encoding {enc!r} is not a colour image with a known channel order (rgb8, bgr8, rgba8, bgra8, mono8)")


def rgb_to_image(
    rgb: np.ndarray,
    encoding: str = "rgb8",
    header: Optional[Header] = None,
    stamp=None,
    frame_id: Optional[str] = None,
) -> Image:
    """A colour ``sensor_msgs/Image`` from an ``(H, W, 3)`` uint8 R, G, B array.

    Args:
        encoding: rgb8 (default), bgr8, rgba8 or bgra8 (alpha = 255).
    """
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ConversionError(f"Image: rgb_to_image needs an (H, W, 3) uint8 array, got {rgb.shape} {rgb.dtype}")
    if encoding == "rgb8":
        arr = rgb
    elif encoding == "bgr8":
        arr = rgb[:, :, ::-1]
    elif encoding in ("rgba8", "bgra8"):
        arr = np.empty(rgb.shape[:2] + (4,), dtype=np.uint8)
        arr[:, :, :3] = rgb if encoding == "rgba8" else rgb[:, :, ::-1]
        arr[:, :, 3] = 255
    else:
        raise ConversionError(f"Image: rgb_to_image cannot write encoding {encoding!r}; use rgb8, bgr8, rgba8 or bgra8")
    return numpy_to_image(arr, encoding, header=header, stamp=stamp, frame_id=frame_id)


def depth_to_metres(msg: Image) -> np.ndarray:
    """A REP-118 depth image as a fresh ``(H, W)`` float32 array in metres along the optical axis.

    16UC1 (and mono16) are millimetres, 32FC1 metres. **Invalid pixels are 0.0** in the result:
    16UC1 zeros, and 32FC1 NaN, +/-Inf and values <= 0. (``PinholeCamera.backproject`` treats 0 as
    invalid.)

    Raises:
        ConversionError: malformed message or a non-depth encoding.
    """
    arr = image_to_numpy(msg)
    if msg.encoding in _DEPTH_MM_ENCODINGS:
        out = np.empty(arr.shape, dtype=np.float32)
        np.divide(arr, np.float32(1000.0), out=out, dtype=np.float32)  # correctly rounded: 3000 mm -> 3.0 m
        return out
    if msg.encoding == "32FC1":
        out = np.array(arr, dtype=np.float32, order="C")
        with np.errstate(invalid="ignore"):
            out[~(out > 0.0) | (out == np.inf)] = 0.0  # NaN, -Inf, <= 0 and +Inf
        return out
    raise ConversionError(f"Image: encoding {msg.encoding!r} is not a depth encoding (16UC1 mm or 32FC1 m, REP-118)")


def metres_to_depth(
    depth_m: np.ndarray,
    encoding: str = "32FC1",
    header: Optional[Header] = None,
    stamp=None,
    frame_id: Optional[str] = None,
) -> Image:
    """A REP-118 depth image from ``(H, W)`` depth in metres.

    Invalid pixels (0, negative, NaN, Inf; for 16UC1 also beyond 65.535 m) become NaN in 32FC1
    and 0 in 16UC1; 16UC1 rounds to the nearest millimetre.
    """
    depth_m = np.asarray(depth_m, dtype=np.float32)
    if depth_m.ndim != 2:
        raise ConversionError(f"Image: depth must be (H, W), got {depth_m.shape}")
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(depth_m) & (depth_m > 0.0)
        if encoding == "32FC1":
            arr = np.where(valid, depth_m, np.float32(np.nan)).astype(np.float32, copy=False)
        elif encoding in _DEPTH_MM_ENCODINGS:
            mm = np.rint(np.where(valid, depth_m, 0.0) * np.float32(1000.0))
            mm[mm > _MAX_DEPTH_MM] = 0
            arr = mm.astype(np.uint16)
        else:
            raise ConversionError(f"Image: {encoding!r} is not a depth encoding (16UC1 or 32FC1)")
    return numpy_to_image(arr, encoding, header=header, stamp=stamp, frame_id=frame_id)


# ----------------------------------------------------------------------------------------------
# sensor_msgs/CameraInfo
# ----------------------------------------------------------------------------------------------

_warned_camera_frames: Set[str] = set()


def camera_info_to_camera(msg: CameraInfo) -> PinholeCamera:
    """The pinhole model (``K``, ``width``, ``height``) of a ``sensor_msgs/CameraInfo``.

    Distortion is not modelled: a non-zero ``D`` (or binning / ROI) is reported once per camera
    frame id and process with a ``logging`` warning, then ignored (use rectified images).

    Raises:
        ConversionError: zero image size, or a K with non-positive focal lengths (e.g. all zeros,
            an uncalibrated camera).
    """
    width, height = int(msg.width), int(msg.height)
    if width <= 0 or height <= 0:
        raise ConversionError(f"CameraInfo: zero image size {width}x{height} (frame {msg.header.frame_id!r})")
    K = np.asarray(msg.K, dtype=np.float64)
    if K.size != 9:
        raise ConversionError(f"CameraInfo: K has {K.size} values, expected 9")
    K = K.reshape(3, 3)
    if not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ConversionError(
            f"CameraInfo: K has no positive focal lengths (fx={K[0, 0]}, fy={K[1, 1]}); is the camera calibrated?"
            f" (frame {msg.header.frame_id!r})"
        )
    frame = msg.header.frame_id
    D = np.asarray(msg.D, dtype=np.float64)
    problems = []
    if D.size and np.any(D != 0.0):
        problems.append(f"non-zero distortion ({msg.distortion_model} D={D.tolist()}) is ignored; use rectified images")
    if msg.binning_x > 1 or msg.binning_y > 1 or msg.roi.width or msg.roi.height:
        problems.append("binning/ROI are ignored")
    if problems and frame not in _warned_camera_frames:
        _warned_camera_frames.add(frame)
        logger.warning("CameraInfo of frame %r: %s", frame, "; ".join(problems))
    return PinholeCamera.from_K(K, width, height)


# ----------------------------------------------------------------------------------------------
# sensor_msgs/PointCloud2
# ----------------------------------------------------------------------------------------------

# PointField datatype -> numpy dtype (little endian; byte order is applied per message)
_FIELD_DTYPES: Dict[int, np.dtype] = {
    PointField.INT8: np.dtype("i1"),
    PointField.UINT8: np.dtype("u1"),
    PointField.INT16: np.dtype("<i2"),
    PointField.UINT16: np.dtype("<u2"),
    PointField.INT32: np.dtype("<i4"),
    PointField.UINT32: np.dtype("<u4"),
    PointField.FLOAT32: np.dtype("<f4"),
    PointField.FLOAT64: np.dtype("<f8"),
}
_PACKED_COLOUR_FIELDS = ("rgb", "rgba")


def _field(name: str, offset: int, datatype: int) -> PointField:
    return PointField(name=name, offset=offset, datatype=datatype, count=1)


def points_to_cloud(
    points: np.ndarray,
    frame_id: Optional[str] = None,
    stamp=None,
    rgb: Optional[np.ndarray] = None,
    label: Optional[np.ndarray] = None,
    traversability: Optional[np.ndarray] = None,
    header: Optional[Header] = None,
) -> PointCloud2:
    """An unorganized ``sensor_msgs/PointCloud2`` (height 1, width N, little endian).

    ``is_dense`` is True when every coordinate is finite.

    Layout: FLOAT32 ``x, y, z`` at offsets 0, 4, 8, then as given FLOAT32 ``rgb`` (packed
    ``0x00RRGGBB`` bits as rviz and PCL read them), FLOAT32 ``traversability`` and UINT8/UINT16
    ``label``; ``point_step`` is padded to a multiple of 4 (padding bytes are 0). An empty cloud
    (N = 0) is valid and counts as an update for costmap_2d. ``data`` is a ``bytearray`` (it
    serializes as ``uint8[]`` exactly like ``bytes``).

    Args:
        points: ``(N, 3)`` float [m] in ``frame_id`` (cast to float32).
        frame_id, stamp: the header (override ``header``'s if given).
        rgb: ``(N, 3)`` uint8 R, G, B.
        label: ``(N,)`` uint8 or uint16 class ids (``trav_nav.base.classes``).
        traversability: ``(N,)`` float (cast to float32), normalized traversability in [0, 1].
        header: copied into the message.
    Raises:
        ConversionError: shapes or dtypes that do not match.
    """
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ConversionError(f"PointCloud2: points must be (N, 3), got {points.shape}")
    if points.dtype.kind != "f":
        raise ConversionError(f"PointCloud2: points must be floating point, got {points.dtype}")
    n = points.shape[0]
    fields = [_field("x", 0, PointField.FLOAT32), _field("y", 4, PointField.FLOAT32), _field("z", 8, PointField.FLOAT32)]
    offset = 12
    rgb_offset = trav_offset = label_offset = None
    if rgb is not None:
        rgb = np.asarray(rgb)
        if rgb.shape != (n, 3) or rgb.dtype != np.uint8:
            raise ConversionError(f"PointCloud2: rgb must be ({n}, 3) uint8, got {rgb.shape} {rgb.dtype}")
        rgb_offset, offset = offset, offset + 4
        fields.append(_field("rgb", rgb_offset, PointField.FLOAT32))
    if traversability is not None:
        traversability = np.asarray(traversability)
        if traversability.shape != (n,) or traversability.dtype.kind != "f":
            raise ConversionError(f"PointCloud2: traversability must be ({n},) float, got {traversability.shape} {traversability.dtype}")
        trav_offset, offset = offset, offset + 4
        fields.append(_field("traversability", trav_offset, PointField.FLOAT32))
    if label is not None:
        label = np.asarray(label)
        if label.shape != (n,) or label.dtype not in (np.uint8, np.uint16):
            raise ConversionError(f"PointCloud2: label must be ({n},) uint8 or uint16, got {label.shape} {label.dtype}")
        label_offset = offset
        offset += label.dtype.itemsize
        fields.append(_field("label", label_offset, PointField.UINT8 if label.dtype == np.uint8 else PointField.UINT16))
    point_step = (offset + 3) // 4 * 4

    # The message's bytearray, seen as an (N, point_step/4) float32 array and written column by column
    # (no second buffer and no tobytes copy: first-touch page faults dominate on large clouds).
    data = bytearray(n * point_step)
    buf = np.frombuffer(data, dtype="<f4").reshape(n, point_step // 4)
    buf[:, :3] = points
    raw = buf.view(np.uint8)  # (N, point_step)
    words = buf.view("<u4")  # (N, point_step / 4)
    if rgb_offset is not None:
        # little endian 0x00RRGGBB: bytes B, G, R, 0. Whole-word and single-byte column writes are the fast ones.
        words[:, rgb_offset // 4] = rgb[:, 2]
        raw[:, rgb_offset + 1] = rgb[:, 1]
        raw[:, rgb_offset + 2] = rgb[:, 0]
    if trav_offset is not None:
        buf[:, trav_offset // 4] = traversability
    if label_offset is not None:
        words[:, label_offset // 4] = label  # the label in the low bytes, zero padding up to point_step

    msg = PointCloud2()
    msg.header = _stamp_header(header, stamp, frame_id)
    msg.height = 1
    msg.width = n
    msg.fields = fields
    msg.is_bigendian = False
    msg.point_step = point_step
    msg.row_step = point_step * n
    msg.is_dense = bool(np.isfinite(buf[:, :3]).all())  # True unless some point has a NaN/Inf coordinate
    msg.data = data
    return msg


def _cloud_dtype(msg: PointCloud2) -> np.dtype:
    """The numpy structured dtype of one point, built from the message's fields."""
    order = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    point_step = int(msg.point_step)
    for f in msg.fields:
        if f.datatype not in _FIELD_DTYPES:
            raise ConversionError(f"PointCloud2: field {f.name!r} has unknown datatype {f.datatype}")
        if f.name in names:
            raise ConversionError(f"PointCloud2: field {f.name!r} appears twice")
        base = _FIELD_DTYPES[f.datatype]
        if f.name in _PACKED_COLOUR_FIELDS and base.itemsize == 4:
            base = np.dtype("u4")  # packed colour bits, read as an integer whatever the declared type
        base = base.newbyteorder(order)
        count = max(int(f.count), 1)
        if f.offset + base.itemsize * count > point_step:
            raise ConversionError(
                f"PointCloud2: field {f.name!r} (offset {f.offset}, {base.itemsize * count} bytes) exceeds point_step {point_step}"
            )
        names.append(f.name)
        formats.append(base if count == 1 else np.dtype((base, (count,))))
        offsets.append(int(f.offset))
    try:
        return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})
    except ValueError as exc:
        raise ConversionError(f"PointCloud2: fields do not form a valid layout: {exc}") from exc


def cloud_to_points(msg: PointCloud2, skip_nans: bool = False) -> Tuple[np.ndarray, Dict[str, np.ndarray]]:
    """The points of any ``sensor_msgs/PointCloud2`` with FLOAT32 x, y, z.

    Handles any field order and offsets, padding in ``point_step`` and ``row_step``, big-endian
    data and organized clouds (height > 1; flattened in row-major order, index ``v * width + u``).

    Args:
        skip_nans: drop points with a non-finite x, y or z (from ``points`` and every extra).
    Returns:
        points: ``(N, 3)`` float32 [m] in ``msg.header.frame_id``.
        extras: every other field, ``(N,)`` (or ``(N, count)``) in its own dtype, native byte
            order; a packed ``rgb`` field is decoded to ``(N, 3)`` uint8 R, G, B and ``rgba`` to
            ``(N, 4)`` uint8 R, G, B, A.
    Raises:
        ConversionError: missing or non-FLOAT32 x/y/z, unknown datatypes, fields outside
            ``point_step``, ``row_step < width * point_step`` or ``len(data) != row_step * height``.
    """
    byname = {f.name: f for f in msg.fields}
    for axis in "xyz":
        if axis not in byname:
            raise ConversionError(f"PointCloud2: no {axis!r} field (fields: {[f.name for f in msg.fields]})")
        if byname[axis].datatype != PointField.FLOAT32 or byname[axis].count > 1:
            raise ConversionError(f"PointCloud2: field {axis!r} must be one FLOAT32 (datatype 7), got datatype {byname[axis].datatype}")
    height, width, point_step, row_step = int(msg.height), int(msg.width), int(msg.point_step), int(msg.row_step)
    if point_step <= 0:
        raise ConversionError(f"PointCloud2: point_step is {point_step}")
    dtype = _cloud_dtype(msg)
    if row_step < width * point_step:
        raise ConversionError(f"PointCloud2: row_step {row_step} is less than width*point_step = {width}*{point_step}")
    buf = _as_bytes_array(msg.data, "PointCloud2")
    if buf.size != row_step * height:
        raise ConversionError(
            f"PointCloud2: data has {buf.size} bytes, expected row_step*height = {row_step}*{height} = {row_step * height}"
        )
    n = width * height
    if n == 0:
        cloud = np.empty(0, dtype=dtype)
    elif row_step == width * point_step:
        cloud = np.frombuffer(buf, dtype=dtype, count=n)
    else:
        rows = np.ascontiguousarray(buf.reshape(height, row_step)[:, : width * point_step])
        cloud = rows.reshape(-1).view(dtype)

    points = np.empty((n, 3), dtype=np.float32)
    points[:, 0] = cloud["x"]
    points[:, 1] = cloud["y"]
    points[:, 2] = cloud["z"]
    keep = None
    if skip_nans:
        finite = np.isfinite(points[:, 0]) & np.isfinite(points[:, 1]) & np.isfinite(points[:, 2])
        if not finite.all():
            keep = finite
            points = points[keep]

    extras: Dict[str, np.ndarray] = {}
    for name in dtype.names:
        if name in ("x", "y", "z"):
            continue
        col = cloud[name] if keep is None else cloud[name][keep]
        if name in _PACKED_COLOUR_FIELDS and col.dtype.kind == "u" and col.dtype.itemsize == 4 and col.ndim == 1:
            bits = col.astype("<u4").view(np.uint8).reshape(-1, 4)  # bytes B, G, R, A of 0xAARRGGBB
            colour = np.empty((bits.shape[0], 3 if name == "rgb" else 4), dtype=np.uint8)
            colour[:, 0] = bits[:, 2]  # single-byte column copies: much faster than fancy indexing
            colour[:, 1] = bits[:, 1]
            colour[:, 2] = bits[:, 0]
            if name == "rgba":
                colour[:, 3] = bits[:, 3]
            extras[name] = colour
        else:
            extras[name] = np.array(col, dtype=col.dtype.newbyteorder("="))
    return points, extras


# ----------------------------------------------------------------------------------------------
# sensor_msgs/LaserScan
# ----------------------------------------------------------------------------------------------


def _scan_geometry(msg: LaserScan) -> Tuple[np.ndarray, np.ndarray]:
    ranges = np.asarray(msg.ranges, dtype=np.float32).ravel()
    if ranges.size > 1 and not (np.isfinite(msg.angle_increment) and msg.angle_increment != 0.0):
        raise ConversionError(f"LaserScan: angle_increment is {msg.angle_increment} with {ranges.size} ranges")
    if not (np.isfinite(msg.angle_min) and np.isfinite(msg.range_min) and np.isfinite(msg.range_max)):
        raise ConversionError(f"LaserScan: non-finite angle_min/range_min/range_max ({msg.angle_min}, {msg.range_min}, {msg.range_max})")
    angles = np.float64(msg.angle_min) + np.arange(ranges.size, dtype=np.float64) * np.float64(msg.angle_increment)
    return ranges, angles


def _polar_to_points(r: np.ndarray, angles: np.ndarray, ndim: int) -> np.ndarray:
    if ndim not in (2, 3):
        raise ValueError(f"ndim must be 2 or 3, got {ndim}")
    out = np.zeros((r.size, ndim), dtype=np.float32)
    out[:, 0] = r * np.cos(angles)
    out[:, 1] = r * np.sin(angles)
    return out


def scan_to_points(msg: LaserScan, min_range: Optional[float] = None, max_range: Optional[float] = None, ndim: int = 2) -> np.ndarray:
    """The returns of a ``sensor_msgs/LaserScan`` as points in the laser frame (x forward, y left).

    REP-117: NaN (invalid), +Inf (no return) and -Inf (too close) are dropped, as are ranges
    outside ``[range_min, range_max]`` of the message and, if given, outside
    ``[min_range, max_range]`` [m]. For clearing along beams without a return see
    :func:`scan_no_return_endpoints`.

    Returns:
        ``(N, 2)`` (or ``(N, 3)`` with z = 0 if ``ndim == 3``) float32 [m].
    Raises:
        ConversionError: zero or non-finite ``angle_increment`` with several ranges, or
            non-finite limits.
    """
    ranges, angles = _scan_geometry(msg)
    lo = float(msg.range_min) if min_range is None else max(float(msg.range_min), float(min_range))
    hi = float(msg.range_max) if max_range is None else min(float(msg.range_max), float(max_range))
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(ranges) & (ranges >= lo) & (ranges <= hi)
    return _polar_to_points(ranges[valid].astype(np.float64), angles[valid], ndim)


def scan_no_return_endpoints(msg: LaserScan, range_m: Optional[float] = None, ndim: int = 2) -> np.ndarray:
    """Ray endpoints for the beams without a return (+Inf, REP-117), for clearing free space.

    Each +Inf beam becomes a point at ``range_m`` (default: the scan's ``range_max``) along it.
    NaN and -Inf beams give nothing (they say nothing about free space).

    Returns:
        ``(M, 2)`` (or ``(M, 3)`` with z = 0) float32 [m] in the laser frame.
    """
    ranges, angles = _scan_geometry(msg)
    r = float(msg.range_max) if range_m is None else float(range_m)
    no_return = np.isposinf(ranges)
    return _polar_to_points(np.full(int(no_return.sum()), r), angles[no_return], ndim)


def occupancy_grid_to_array(msg) -> np.ndarray:
    """(height, width) int8 copy of a nav_msgs/OccupancyGrid's data (row = y, -1 = unknown)."""
    info = msg.info
    if len(msg.data) != info.width * info.height:
        raise ConversionError(f"OccupancyGrid has {len(msg.data)} cells, its info says {info.width}x{info.height}")
    return np.array(msg.data, dtype=np.int8).reshape(info.height, info.width)


def apply_grid_update(grid: np.ndarray, update) -> bool:
    """Write a map_msgs/OccupancyGridUpdate (costmap_2d sends one for the changed window between its
    whole-grid messages) into ``grid`` in place; False, and nothing written, if it does not fit."""
    if update.y + update.height > grid.shape[0] or update.x + update.width > grid.shape[1]:
        return False
    if len(update.data) != update.width * update.height:
        return False
    grid[update.y:update.y + update.height, update.x:update.x + update.width] = np.asarray(
        update.data, dtype=np.int8).reshape(update.height, update.width)
    return True

