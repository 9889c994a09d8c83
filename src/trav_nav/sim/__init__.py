"""The synthetic greenhouse: procedural scenes, MuJoCo offscreen rendering, laser and robot.

MuJoCo picks its GL backend when it is first imported. The simulator renders offscreen only, so
unless the caller chose a backend, use OSMesa (Debian's libosmesa6), which needs no display or GPU;
`MUJOCO_GL=egl` selects a GPU where one exists.
"""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
