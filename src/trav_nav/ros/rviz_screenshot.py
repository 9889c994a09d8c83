"""``trav_nav rviz-screenshot``: a screenshot of rviz (config/trav_nav.rviz) during a subgoal run,
taken headless.

Starts ``subgoal_trial.launch rviz:=true`` (simulator, perception, move_base, rviz and the
operator node that sends the subgoals as rviz's 2D Nav Goal does) on a virtual X server
(``xvfb-run``, software GL), waits ``--delay`` seconds of wall time, grabs the screen with
``xwd`` and writes it as PNG (the XWD dump is decoded here: no ImageMagick needed), then stops
the launch. Needs Debian's xvfb, x11-apps and rviz (``make setup`` installs them).
"""

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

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


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="docs/rviz_subgoal.png", help="PNG file (default: %(default)s)")
    parser.add_argument("--delay", type=float, default=40.0,
                        help="wall seconds after the start before the shot (default: %(default)s; the trial ends after about 70)")
    parser.add_argument("--house-seed", type=int, default=2, help="house (default: %(default)s; the bundle was trained on 0)")
    parser.add_argument("--variant", default="A", choices=("A", "B"))
    parser.add_argument("--size", default="1312x900", help="screen size WxH (default: %(default)s, the rviz config's window)")
    parser.add_argument("--display", type=int, default=97, help="X display number for Xvfb (default: %(default)s)")


def run(args) -> int:
    for tool in ("xvfb-run", "xwd", "roslaunch"):
        if shutil.which(tool) is None:
            sys.stderr.write(f"trav_nav rviz-screenshot: {tool} not found (make setup installs xvfb, x11-apps and rviz; "
                             "source the workspace)\n")
            return 2
    from trav_nav.control.subgoal_trials import SubgoalTrialConfig

    cfg = SubgoalTrialConfig(house_seed=args.house_seed, variant=args.variant)
    tmp = Path(tempfile.mkdtemp(prefix="trav_nav_rviz_"))
    launch_args = [a for a in cfg.launch_args(tmp / "trial.json")] + ["rviz:=true"]
    port = 11400 + args.display
    env = dict(os.environ, ROS_MASTER_URI=f"http://127.0.0.1:{port}", ROS_HOSTNAME="127.0.0.1", LIBGL_ALWAYS_SOFTWARE="1")
    auth = tmp / "Xauthority"  # xvfb-run's cookie; xwd needs it to open the display
    cmd = ["xvfb-run", "-n", str(args.display), "-f", str(auth), "-s", f"-screen 0 {args.size}x24",
           "roslaunch", "-p", str(port), "trav_nav", "subgoal_trial.launch", *launch_args]
    log = open(tmp / "launch.log", "w")
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    try:
        deadline = time.monotonic() + args.delay
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                sys.stderr.write(f"trav_nav rviz-screenshot: the launch ended early (exit {proc.returncode}); log: {tmp / 'launch.log'}\n")
                return 1
            time.sleep(1.0)
        dump = subprocess.run(["xwd", "-root", "-silent", "-display", f":{args.display}"], capture_output=True, check=True,
                              env=dict(os.environ, XAUTHORITY=str(auth))).stdout
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
        log.close()
    rgb = xwd_to_rgb(dump)
    import cv2

    from trav_nav.io_utils import write_bytes_atomic

    ok, png = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:
        raise RuntimeError("PNG encoding failed")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(out, png.tobytes())
    print(json.dumps({"screenshot": str(out), "size": list(rgb.shape[1::-1]), "trial": cfg.name, "log": str(tmp / "launch.log")}))
    return 0


__all__ = ["add_arguments", "run", "xwd_to_rgb"]
