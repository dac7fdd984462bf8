"""The plant's own offscreen camera: aiming the fixed camera and rendering an image.

`OffscreenCamera.render` never raises: without an OpenGL context (no display and
``MUJOCO_GL`` neither egl nor osmesa when mujoco was imported, or missing system libraries)
it returns None and keeps the reason, logged once, in `OffscreenCamera.render_error`.
Drawing the supervisor's safety bodies on top is `invqp.sim.render`'s job.
"""

from __future__ import annotations

import logging
import os
import sys

import numpy as np
from numpy.typing import NDArray

from invqp.sim.plants import headless  # noqa: F401  (first: MUJOCO_GL before mujoco loads)

# isort: split
import mujoco

from invqp.sim.plants.mjcf import CAMERA, OFFSCREEN, quat_of_matrix

Array = NDArray[np.float64]

log = logging.getLogger(__name__)


def aim_camera(
    model: mujoco.MjModel, scratch: mujoco.MjData, qpos_index: NDArray[np.int_], q: Array
) -> None:
    """Aim the fixed camera at the arm's bounding box at q [rad], from the front-right.

    `scratch` is a MuJoCo data the kinematics are computed in (not the simulation's);
    `qpos_index` are the qpos addresses of the joints of q.
    """
    m, d = model, scratch
    d.qpos[qpos_index] = q
    mujoco.mj_kinematics(m, d)
    bodies = [b for b in range(1, m.nbody) if m.body_mocapid[b] < 0]
    pts = d.xpos[bodies] if bodies else np.zeros((1, 3))
    center = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    radius = max(0.4, float(np.linalg.norm(pts - center, axis=1).max()))
    z = np.array([1.0, -1.3, 0.8])
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA)
    m.cam_pos[cid] = center + 4.0 * radius * z
    m.cam_quat[cid] = quat_of_matrix(np.column_stack([x, y, z]))


class OffscreenCamera:
    """Images of a MuJoCo model's states through a `mujoco.Renderer` made on first use.

    Args:
        model: the compiled model (its offscreen buffer bounds the image size).
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self._model = model
        self._renderer: mujoco.Renderer | None = None
        self._renderer_size: tuple[int, int] | None = None
        #: why the last render returned None ("" after a successful render)
        self.render_error = ""

    def render(
        self, data: mujoco.MjData, width: int = 640, height: int = 480, camera: str = CAMERA
    ) -> NDArray[np.uint8] | None:
        """An RGB image (height, width, 3) uint8 of `data`, or None.

        None (with the reason logged once and kept in `render_error`) when no OpenGL context
        can be created — run with MUJOCO_GL=egl or MUJOCO_GL=osmesa and the matching system
        library — or when the size [px] exceeds the reserved offscreen buffer. Never raises.
        """
        gl = os.environ.get("MUJOCO_GL", "").lower()
        if (
            sys.platform.startswith("linux")
            and gl in ("", "glfw", "glx")
            and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
        ):
            return self._no_image(
                f"no display and MUJOCO_GL={gl!r} when mujoco was imported; offscreen "
                "rendering needs MUJOCO_GL=egl (libegl1, libgl1-mesa-dri) or MUJOCO_GL=osmesa "
                "(libosmesa6) set before mujoco is imported"
            )
        try:
            w, h = int(width), int(height)
            if not (0 < w <= OFFSCREEN[0] and 0 < h <= OFFSCREEN[1]):
                return self._no_image(f"size {w}x{h} outside 1..{OFFSCREEN[0]}x{OFFSCREEN[1]}")
            if self._renderer is None or self._renderer_size != (w, h):
                self.close()
                self._renderer = mujoco.Renderer(self._model, height=h, width=w)
                self._renderer_size = (w, h)
            self._renderer.update_scene(data, camera=camera)
            image = np.asarray(self._renderer.render(), dtype=np.uint8).copy()
        except Exception as exc:  # no GL context, bad camera, ...
            return self._no_image(
                f"{type(exc).__name__}: {exc} (MUJOCO_GL={gl!r}; offscreen rendering needs "
                "MUJOCO_GL=egl with libegl1/libgl1-mesa-dri or MUJOCO_GL=osmesa with libosmesa6, "
                "set before mujoco is imported)"
            )
        self.render_error = ""
        return image

    def _no_image(self, reason: str) -> NDArray[np.uint8] | None:
        """Log (once per distinct reason) and keep why there is no image; None."""
        if reason != self.render_error:
            log.warning("plant.render: no image: %s", reason)
        self.render_error = reason
        return None

    def close(self) -> None:
        """Free the renderer's GL context (if any)."""
        if self._renderer is not None:
            try:
                self._renderer.close()
            except Exception as exc:  # pragma: no cover - GL teardown
                log.debug("renderer close failed: %s", exc)
            self._renderer, self._renderer_size = None, None
