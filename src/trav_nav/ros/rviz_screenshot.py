"""``trav_nav rviz-screenshot``: a screenshot of rviz (config/trav_nav.rviz) during a subgoal run,
taken headless.

Starts ``subgoal_trial.launch rviz:=true`` (simulator, perception, move_base, rviz and the
operator node that sends the subgoals as rviz's 2D Nav Goal does) on a virtual X server
(``xvfb-run``, software GL), waits ``--delay`` seconds of wall time, grabs the screen with
``xwd`` and writes it as PNG (the XWD dump is decoded here: no ImageMagick needed), then stops
the launch. Needs Debian's xvfb, x11-apps and rviz (``make setup`` installs them).
"""


import numpy as np


def xwd_to_rgb(data: bytes) -> np.ndarray:
    """(H, W, 3) uint8 RGB of an XWD (X Window Dump) ZPixmap with 24/32 bits per pixel."""
    header = np.frombuffer(data[:100], dtype=">u4")
    (header_size, _version, pixmap_format, _depth, width, height, _xoff, byte_order, _unit, _bit_order, _pad,
     bits_per_pixel, bytes_per_line, _visual, red_mask, green_mask, blue_mask, _bits_rgb, _cmap_entries, ncolors) = header[:20]
    if pixmap_format != 2 or bits_per_pixel not in (24, 32):
        raise ValueError(f"unsupported XWD: format {pixmap_format}, {bits_per_pixel} bits per pixel (need ZPixmap, 24/32)")
    offset = int(header_size) + 12 * int(ncolors)
    need = offset + int(bytes_per_line) * int(height)
    if len(data) < need:
        raise ValueError(f"truncated XWD: {len(data)} bytes, need {need}")
    rows = np.frombuffer(data[offset:need], dtype=np.uint8).reshape(int(height), int(bytes_per_line))
    bpp = int(bits_per_pixel) // 8
    px = rows[:, : int(width) * bpp].reshape(int(height), int(width), bpp).astype(np.uint32)
    order = range(bpp) if byte_order == 0 else range(bpp - 1, -1, -1)  # 0 = LSB first
    value = np.zeros(px.shape[:2], np.uint32)
    for shift, k in enumerate(order):
        value |= px[..., k] << np.uint32(8 * shift)

    def channel(mask: int) -> np.ndarray:
        mask = int(mask)
        shift = (mask & -mask).bit_length() - 1
        return ((value & np.uint32(mask)) >> np.uint32(shift)).astype(np.uint8)

    return np.stack([channel(red_mask), channel(green_mask), channel(blue_mask)], axis=-1)


__all__ = [ "xwd_to_rgb"]
