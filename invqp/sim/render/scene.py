"""Images of a plant state with its safety geometry: `SceneRenderer`.

`SceneRenderer` draws what MuJoCo shows of the plant (the robot's links, the obstacles, the
floor) and adds what only the supervisor knows: the robot's safety bodies (the scene's
``[[robot.bodies]]``) as translucent shapes, red while one of their constraint rows is
active, and a caption with the time stamp, the supervisor and the active constraints. The
extra shapes are pushed into `mujoco.Renderer`'s scene after ``update_scene`` (with
``mjv_initGeom``); the model is not changed.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from invqp.sim.plants import headless  # noqa: F401  (first: MUJOCO_GL before mujoco loads)

# isort: split
import mujoco

from invqp.exceptions import InvalidInput, RenderingUnavailable
from invqp.geometry import RobotBody
from invqp.robot.model import RobotModel
from invqp.sim.render.checks import GL_HELP, gl_setting
from invqp.supervisor.supervisor import StepReport

Image = NDArray[np.uint8]

BODY_RGBA = (0.15, 0.75, 0.35, 0.35)  # a safety body at rest: translucent green
ACTIVE_RGBA = (0.95, 0.1, 0.1, 0.6)  # one of its rows is active: red
VIOLATION_RGBA = (0.6, 0.0, 0.6, 0.7)  # it is inside its margin (h > 0): purple
#: h [m] above which a body is drawn as inside its margin (the caption gives h exactly)
VIOLATION_SHOWN = 1e-4
OBSTACLE_RGBA = (0.25, 0.45, 0.9, 0.45)  # obstacles: translucent blue (red means active)


class SceneRenderer:
    """Images of a plant state with the safety bodies and the active constraints.

    Args:
        model: the plant's compiled MuJoCo model (`MujocoPlant.model`).
        robot: a kinematic model of the robot (places the safety bodies; not shared with
            the supervisor, whose Pinocchio data it would otherwise overwrite).
        bodies: the safety bodies to draw.
        width, height: image size [px] (at most the plant's offscreen buffer, 1920x1080).
        camera: name of a MuJoCo camera of the plant.
        label: text after the time stamp (e.g. the supervisor's name).
        supervised: the reports' active rows are applied (False for an unsupervised run:
            bodies are then red only inside their margin).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        robot: RobotModel,
        bodies: Sequence[RobotBody],
        width: int = 640,
        height: int = 480,
        camera: str = "overview",
        label: str = "",
        supervised: bool = True,
    ) -> None:
        self.model, self.robot, self.bodies = model, robot, list(bodies)
        self.label, self.supervised, self.camera = label, supervised, camera
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            raise InvalidInput("camera", camera, "the name of a camera of the plant")
        limit = (int(model.vis.global_.offwidth), int(model.vis.global_.offheight))
        if not (0 < width <= limit[0] and 0 < height <= limit[1]):
            raise InvalidInput("size", (width, height), f"within 1..{limit[0]}x{limit[1]} px")
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as exc:
            raise RenderingUnavailable(
                "OpenGL", f"{type(exc).__name__}: {exc} (MUJOCO_GL={gl_setting()}); {GL_HELP}"
            ) from exc
        self._frames = [robot.frame_id(b.frame) for b in self.bodies]
        self._body_index = {b.name: i for i, b in enumerate(self.bodies)}
        self._obstacle_geoms = {
            g
            for g in range(model.ngeom)
            if (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "").startswith("obstacle:")
        }
        self._rows: list[int] | None = None  # report row -> body index (-1: not a body row)
        self._font = _font(max(12, height // 28))

    def close(self) -> None:
        """Free the GL context."""
        self._renderer.close()

    # -- rows ------------------------------------------------------------------------------
    def _row_bodies(self, names: Sequence[str]) -> list[int]:
        """For each row ("constraint:body|obstacle"), the index of its robot body or -1."""
        out = []
        for name in names:
            _, _, pair = name.partition(":")
            body, bar, _ = pair.partition("|")
            out.append(self._body_index.get(body, -1) if bar else -1)
        return out

    # -- drawing ---------------------------------------------------------------------------
    def render(
        self, t: float, q: NDArray[np.float64], report: StepReport | None, data: mujoco.MjData
    ) -> Image:
        """The image (height, width, 3) of `data`, the plant state at t [s] (joints q [rad]).

        `report` colours the bodies (red: a row is active; purple: h > VIOLATION_SHOWN) and
        lists the closest pair and the active constraints in the caption.
        """
        r = self._renderer
        r.update_scene(data, camera=self.camera)
        for i in range(r.scene.ngeom):
            geom = r.scene.geoms[i]
            if geom.objtype == mujoco.mjtObj.mjOBJ_GEOM and geom.objid in self._obstacle_geoms:
                geom.rgba[:] = OBSTACLE_RGBA
        colours = [BODY_RGBA] * len(self.bodies)
        active_names: list[str] = []
        violated_names: list[str] = []
        closest = ""
        if report is not None and len(report.row_names):
            if self._rows is None or len(self._rows) != len(report.row_names):
                self._rows = self._row_bodies(report.row_names)
            colours = list(colours)
            pair = [j for j, b in enumerate(self._rows) if b >= 0]
            if pair:
                j = max(pair, key=lambda i: float(report.h[i]))
                closest = f"closest: {report.row_names[j]}  h = {1e3 * float(report.h[j]):+.3f} mm"
            for j, b in enumerate(self._rows):
                violated = bool(report.h[j] > VIOLATION_SHOWN) and b >= 0
                active = self.supervised and bool(report.active[j])
                if active:
                    active_names.append(report.row_names[j])
                if violated:
                    violated_names.append(report.row_names[j])
                if b >= 0 and violated:
                    colours[b] = VIOLATION_RGBA
                elif b >= 0 and active and colours[b] != VIOLATION_RGBA:
                    colours[b] = ACTIVE_RGBA
        for body, fid, rgba in zip(self.bodies, self._frames, colours, strict=True):
            self._add_body(body, fid, q, rgba)
        image = np.asarray(r.render(), dtype=np.uint8).copy()
        lines = [f"t = {t:6.2f} s" + (f"   {self.label}" if self.label else "")]
        if closest:
            lines.append(closest)
        if active_names:
            lines.append("active: " + ", ".join(active_names))
        if violated_names:
            lines.append("inside margin: " + ", ".join(violated_names))
        return _caption(image, lines, self._font)

    def _add_body(self, body: RobotBody, fid: int, q: NDArray[np.float64], rgba: Any) -> None:
        scene = self._renderer.scene
        if scene.ngeom >= scene.maxgeom:
            return
        pos, rot = self.robot.frame_placement(q, fid)
        centre = pos + rot @ np.asarray(body.offset, dtype=float)
        R = rot @ np.asarray(body.rotation, dtype=float)
        shape, G = body.shape, mujoco.mjtGeom
        geom = shape.mjcf_geom(bounding_box=True)  # a convex mesh: its bounding box
        if geom is None:  # a triangle mesh: not drawn
            return
        if geom.pos is not None:  # the bounding box's centre in the body frame
            centre = centre + R @ np.asarray(geom.pos, dtype=float)
        kind, size = getattr(G, f"mjGEOM_{geom.type.upper()}"), geom.size
        mujoco.mjv_initGeom(
            scene.geoms[scene.ngeom],
            type=kind,
            size=np.asarray(size, dtype=float),
            pos=np.asarray(centre, dtype=float),
            mat=np.ascontiguousarray(R, dtype=float).ravel(),
            rgba=np.asarray(rgba, dtype=np.float32),
        )
        scene.ngeom += 1


def _font(size: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # pragma: no cover - Pillow < 10.1: a fixed bitmap font
        return ImageFont.load_default()


_ALERTS = ("active:", "inside margin:")


def _caption(image: Image, lines: Sequence[str], font: Any) -> Image:
    """`lines` written top-left on a dark band (white; the active and violated ones red)."""
    from PIL import Image as PILImage
    from PIL import ImageDraw

    pil = PILImage.fromarray(image)
    draw = ImageDraw.Draw(pil, "RGBA")
    pad, y = 6, 6.0
    for text in lines:
        box = draw.textbbox((pad, y), text, font=font)
        draw.rectangle((box[0] - 3, box[1] - 2, box[2] + 3, box[3] + 2), fill=(0, 0, 0, 150))
        draw.text(
            (pad, y),
            text,
            font=font,
            fill=(255, 90, 90) if text.startswith(_ALERTS) else (255, 255, 255),
        )
        y = float(box[3]) + 6
    return np.asarray(pil, dtype=np.uint8)
