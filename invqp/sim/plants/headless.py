"""Headless OpenGL for MuJoCo: import this module before the first ``import mujoco``.

MuJoCo reads ``MUJOCO_GL`` once, when it is imported. On Linux, if neither ``MUJOCO_GL``
nor ``DISPLAY`` is set and mujoco is not loaded yet, importing this module sets
``MUJOCO_GL=egl`` so that offscreen rendering works without a display. Every module of
invqp.sim that imports mujoco imports this one first.
"""

from __future__ import annotations

import os
import sys


def select_offscreen_gl() -> str:
    """Choose ``MUJOCO_GL=egl`` when there is no display and no choice yet; the setting."""
    if (
        sys.platform.startswith("linux")
        and "mujoco" not in sys.modules
        and not os.environ.get("MUJOCO_GL")
        and not os.environ.get("DISPLAY")
    ):
        os.environ["MUJOCO_GL"] = "egl"
    return os.environ.get("MUJOCO_GL", "")


select_offscreen_gl()
