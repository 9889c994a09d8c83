"""``run_if_installed PACKAGE EXECUTABLE [ARGS...]``: exec a ROS node if its package is installed.

Used by launch files for optional nodes (``move_base.launch optional:=true``): on a ROS Noetic
machine with ros-noetic-navigation it replaces itself with the real node, passing on every
argument (so ``__name``, remappings and private parameters stay as roslaunch set them); where the
package is missing (Debian 12 does not package navigation) it logs one clear warning and idles
until shut down, so that the launch keeps running and tests can report a skip.
"""

import os
import sys
from typing import List, Optional


def find_executable(package: str, executable: str) -> Optional[str]:
    """Path of ``executable`` of ROS package ``package``, or None when either is not installed."""
    import rospkg
    from roslib.packages import find_node

    try:
        rospkg.RosPack().get_path(package)
    except rospkg.ResourceNotFound:
        return None
    paths = find_node(package, executable)
    return paths[0] if paths else None


def main(argv: Optional[List[str]] = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) < 2:
        sys.stderr.write("usage: run_if_installed PACKAGE EXECUTABLE [ARGS...]\n")
        raise SystemExit(2)
    package, executable, rest = argv[0], argv[1], argv[2:]
    path = find_executable(package, executable)
    if path is not None:
        os.execv(path, [path] + rest)
    import rospy

    rospy.init_node(executable, argv=[executable] + rest)
    rospy.logwarn(
        "%s/%s is not installed; not starting it. On ROS Noetic: apt install ros-noetic-navigation; "
        "on Debian 12 (no navigation packages): make setup NAVIGATION_SRC=<navigation source tarball or folder>.",
        package,
        executable,
    )
    rospy.spin()
