"""The XWD decoder of ``trav_nav rviz-screenshot`` on dumps built here (no X server needed)."""

import numpy as np
import pytest

from trav_nav.ros.rviz_screenshot import xwd_to_rgb


def make_xwd(rgb: np.ndarray, byte_order: int = 0, pad: int = 8, ncolors: int = 2) -> bytes:
    h, w, _ = rgb.shape
    bytes_per_line = w * 4 + pad
    name = b"shot\x00"
    header_size = 100 + len(name)
    fields = [header_size, 7, 2, 24, w, h, 0, byte_order, 32, byte_order, 32, 32, bytes_per_line, 4,
              0xFF0000, 0x00FF00, 0x0000FF, 8, 256, ncolors, w, h, 0, 0, 0]
    header = np.array(fields, dtype=">u4").tobytes() + name
    value = (rgb[..., 0].astype(np.uint32) << 16) | (rgb[..., 1].astype(np.uint32) << 8) | rgb[..., 2]
    px = value.astype("<u4" if byte_order == 0 else ">u4").view(np.uint8).reshape(h, w * 4)
    rows = np.concatenate([px, np.zeros((h, pad), np.uint8)], axis=1)
    return header + b"\x00" * (12 * ncolors) + rows.tobytes()


@pytest.mark.parametrize("byte_order", [0, 1])
def test_decodes_both_byte_orders_with_padding_and_colormap(byte_order):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, size=(5, 7, 3), dtype=np.uint8)
    assert np.array_equal(xwd_to_rgb(make_xwd(rgb, byte_order)), rgb)


def test_refuses_truncated_and_unsupported_dumps():
    rgb = np.zeros((4, 4, 3), np.uint8)
    data = make_xwd(rgb)
    with pytest.raises(ValueError, match="truncated"):
        xwd_to_rgb(data[:-10])
    bad = bytearray(data)
    bad[8:12] = (1).to_bytes(4, "big")  # XYPixmap
    with pytest.raises(ValueError, match="unsupported"):
        xwd_to_rgb(bytes(bad))
