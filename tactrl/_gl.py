"""Pick an offscreen OpenGL backend for MuJoCo before it is imported (read once at ``import mujoco``)."""

from __future__ import annotations

import ctypes.util
import os
import sys


def choose_mujoco_gl() -> None:
    """Default ``MUJOCO_GL`` to ``egl`` on a headless Linux box that has libEGL; never override a choice."""
    if "MUJOCO_GL" in os.environ or "mujoco" in sys.modules:
        return
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY") and ctypes.util.find_library("EGL"):
        os.environ["MUJOCO_GL"] = "egl"
