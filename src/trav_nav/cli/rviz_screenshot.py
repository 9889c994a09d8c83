"""``trav_nav rviz-screenshot``: see :mod:`trav_nav.ros.rviz_screenshot`."""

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

from ..base.constants import GREENHOUSE_DATES
from ..ros.rviz_screenshot import xwd_to_rgb


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="docs/rviz_subgoal.png", help="PNG file (default: %(default)s)")
    parser.add_argument("--delay", type=float, default=40.0,
                        help="wall seconds after the start before the shot (default: %(default)s; the trial ends after about 70)")
    parser.add_argument("--house-seed", type=int, default=2, help="house (default: %(default)s; the bundle was trained on 0)")
    parser.add_argument("--variant", default="A", choices=GREENHOUSE_DATES)
    parser.add_argument("--size", default="1312x900", help="screen size WxH (default: %(default)s, the rviz config's window)")
    parser.add_argument("--display", type=int, default=97, help="X display number for Xvfb (default: %(default)s)")


def run(args) -> int:
    for tool in ("xvfb-run", "xwd", "roslaunch"):
        if shutil.which(tool) is None:
            sys.stderr.write(f"trav_nav rviz-screenshot: {tool} not found (make setup installs xvfb, x11-apps and rviz; "
                             "source the workspace)\n")
            return 2
    from trav_nav.experiments.subgoal_trials import SubgoalTrialConfig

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

    from trav_nav.base.io_utils import write_bytes_atomic

    ok, png = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:
        raise RuntimeError("PNG encoding failed")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(out, png.tobytes())
    print(json.dumps({"screenshot": str(out), "size": list(rgb.shape[1::-1]), "trial": cfg.name, "log": str(tmp / "launch.log")}))
    return 0

