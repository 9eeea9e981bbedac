"""softgrasp: find the shape of an unknown object with an omnidirectional camera and grasp it with two soft fingers."""

import os as _os
import sys as _sys

# MuJoCo picks its OpenGL backend when it is first imported.  A headless Linux machine (no
# X or Wayland display: CI, a cluster node, a lab PC over ssh) renders offscreen through EGL,
# software GL included; a user's own MUJOCO_GL always wins.
if (_sys.platform.startswith("linux") and "MUJOCO_GL" not in _os.environ
        and not (_os.environ.get("DISPLAY") or _os.environ.get("WAYLAND_DISPLAY"))):
    _os.environ["MUJOCO_GL"] = "egl"
