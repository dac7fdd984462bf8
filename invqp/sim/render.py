"""Watch a run: offscreen frames of the plant with its safety geometry, videos and stills.

`SceneRenderer` draws what MuJoCo shows of the plant (the robot's links, the obstacles, the
floor) and adds what only the supervisor knows: the robot's safety bodies (the scene's
``[[robot.bodies]]``) as translucent shapes, red while one of their constraint rows is
active, and a caption with the time stamp, the supervisor and the active constraints. The
extra shapes are pushed into `mujoco.Renderer`'s scene after ``update_scene`` (with
``mjv_initGeom``); the model is not changed.

Two `OnCycle` callbacks for `invqp.simulate(..., on_cycle=...)` use it:

* `VideoRecorder` writes an MP4 (imageio with its ffmpeg plugin) at a real-time frame
  rate: frame i shows the state at t = i / fps [s];
* `SnapshotRecorder` keeps the state of one moment (the closest approach by default) and
  writes a PNG at the end.

Headless rendering needs an OpenGL context without a display: EGL (``MUJOCO_GL=egl``,
Debian packages libegl1 and libgl1-mesa-dri, the default chosen by `invqp.sim.plants.mujoco`) or
OSMesa (``MUJOCO_GL=osmesa``, libosmesa6). `check_rendering` tries both parts (a GL
context and the ffmpeg encoder) and raises `RenderingUnavailable` naming what is missing.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from invqp.sim.plants.mujoco import MujocoPlant  # first: it chooses MUJOCO_GL before mujoco loads

# isort: split
import mujoco

from invqp.exceptions import InvalidInput, RenderingUnavailable
from invqp.geometry.shapes import Box, Capsule, ConvexMesh, Cylinder, RobotBody, Sphere
from invqp.robot.model import RobotModel
from invqp.supervisor.supervisor import StepReport

Image = NDArray[np.uint8]

#: video containers the ffmpeg plugin writes
VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov", ".avi")
BODY_RGBA = (0.15, 0.75, 0.35, 0.35)  # a safety body at rest: translucent green
ACTIVE_RGBA = (0.95, 0.1, 0.1, 0.6)  # one of its rows is active: red
VIOLATION_RGBA = (0.6, 0.0, 0.6, 0.7)  # it is inside its margin (h > 0): purple
#: h [m] above which a body is drawn as inside its margin (the caption gives h exactly)
VIOLATION_SHOWN = 1e-4
OBSTACLE_RGBA = (0.25, 0.45, 0.9, 0.45)  # obstacles: translucent blue (red means active)
_GL_HELP = (
    "offscreen rendering needs an OpenGL context without a display: MUJOCO_GL=egl with the "
    "system libraries libEGL and Mesa's drivers (Debian: apt-get install libegl1 "
    "libgl1-mesa-dri) or MUJOCO_GL=osmesa with libOSMesa (Debian: apt-get install "
    "libosmesa6), set before mujoco is imported"
)


def _gl_setting() -> str:
    return os.environ.get("MUJOCO_GL", "") or "(unset)"


def check_rendering(video: bool = False) -> None:
    """Create a tiny offscreen GL context (and, with `video`, find the ffmpeg encoder).

    Raises:
        RenderingUnavailable: what is missing and how to install it.
    """
    try:
        model = mujoco.MjModel.from_xml_string(
            "<mujoco><worldbody><geom size='0.1'/></worldbody></mujoco>"
        )
        renderer = mujoco.Renderer(model, height=8, width=8)
        renderer.update_scene(mujoco.MjData(model))
        renderer.render()
        renderer.close()
    except Exception as exc:
        raise RenderingUnavailable(
            "OpenGL", f"{type(exc).__name__}: {exc} (MUJOCO_GL={_gl_setting()}); {_GL_HELP}"
        ) from exc
    if video:
        try:
            import imageio.v2  # noqa: F401
            import imageio_ffmpeg

            imageio_ffmpeg.get_ffmpeg_exe()
        except Exception as exc:
            raise RenderingUnavailable(
                "ffmpeg",
                f"{type(exc).__name__}: {exc}; videos need the Python packages imageio and "
                "imageio-ffmpeg (pip install 'invqp[video]'; imageio-ffmpeg ships ffmpeg)",
            ) from exc


def check_output(path: str | Path, suffixes: Sequence[str], what: str) -> Path:
    """An output file path with one of `suffixes` that is not a folder (InvalidInput)."""
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise InvalidInput(what, str(p), f"a file name ending in {' or '.join(suffixes)}")
    if p.is_dir():
        raise InvalidInput(what, str(p), "a file name, not a folder")
    return p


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
                "OpenGL", f"{type(exc).__name__}: {exc} (MUJOCO_GL={_gl_setting()}); {_GL_HELP}"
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
        if isinstance(shape, Sphere):
            kind, size = G.mjGEOM_SPHERE, [shape.radius, 0.0, 0.0]
        elif isinstance(shape, Capsule):
            kind, size = G.mjGEOM_CAPSULE, [shape.radius, shape.length / 2, 0.0]
        elif isinstance(shape, Cylinder):
            kind, size = G.mjGEOM_CYLINDER, [shape.radius, shape.length / 2, 0.0]
        elif isinstance(shape, Box):
            kind, size = G.mjGEOM_BOX, list(map(float, shape.half))
        elif isinstance(shape, ConvexMesh):  # drawn as its bounding box
            v = np.asarray(shape.vertices, dtype=float)
            lo, hi = v.min(axis=0), v.max(axis=0)
            centre = centre + R @ (0.5 * (lo + hi))
            kind, size = G.mjGEOM_BOX, (0.5 * (hi - lo)).tolist()
        else:  # pragma: no cover - RobotBody refuses the other shapes
            return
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


class _Recorder:
    """Common part of the on_cycle recorders: a renderer made at the first cycle."""

    def __init__(
        self,
        robot: RobotModel,
        bodies: Sequence[RobotBody],
        width: int,
        height: int,
        label: str,
        supervised: bool,
    ) -> None:
        self.robot, self.bodies = robot, list(bodies)
        self.size, self.label, self.supervised = (width, height), label, supervised
        self.renderer: SceneRenderer | None = None

    def _renderer_for(self, plant: MujocoPlant) -> SceneRenderer:
        if self.renderer is None:
            self.renderer = SceneRenderer(
                plant.model,
                self.robot,
                self.bodies,
                *self.size,
                label=self.label,
                supervised=self.supervised,
            )
        return self.renderer

    def close(self) -> None:
        """Free the GL context."""
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None


class VideoRecorder(_Recorder):
    """An `OnCycle` callback writing a real-time video of the run.

    Frame i shows the state of the first control cycle at or after t = i / fps [s], so a
    run of duration T [s] gives ceil(T · fps) frames played at `fps` [1/s]. Call `close`
    (or use it as a context manager) to finish the file.

    Args:
        path: the video file (.mp4, .mkv, .mov or .avi).
        robot: a kinematic model of the robot (a fresh one: `scene.build_robot(fresh=True)`).
        bodies: the safety bodies to draw (`scene.bodies`).
        fps: frame rate [1/s].
        width, height: frame size [px] (multiples of 16 encode best).
        label: caption after the time stamp; supervised: see `SceneRenderer`.
    """

    def __init__(
        self,
        path: str | Path,
        robot: RobotModel,
        bodies: Sequence[RobotBody],
        fps: float = 30.0,
        width: int = 640,
        height: int = 480,
        label: str = "",
        supervised: bool = True,
    ) -> None:
        if not (np.isfinite(fps) and fps > 0):
            raise InvalidInput("fps", fps, "a frame rate > 0 [1/s]")
        super().__init__(robot, bodies, width, height, label, supervised)
        self.path = check_output(path, VIDEO_SUFFIXES, "video")
        self.fps = float(fps)
        self.frames = 0
        self._writer: Any = None

    def __call__(self, k: int, t: float, plant: MujocoPlant, report: StepReport) -> None:
        """Write a frame when t [s] has reached the next frame time."""
        if t + 1e-9 < self.frames / self.fps:
            return
        renderer = self._renderer_for(plant)
        _, q, _ = plant.true_state()
        image = renderer.render(t, q, report, plant.data)
        if self._writer is None:
            import imageio.v2 as imageio

            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = imageio.get_writer(
                str(self.path),
                fps=self.fps,
                codec="libx264",
                quality=7,
                macro_block_size=8,
                pixelformat="yuv420p",
                ffmpeg_log_level="error",
            )
        self._writer.append_data(image)
        self.frames += 1

    def close(self) -> None:
        """Finish the video file and free the GL context."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        super().close()

    def __enter__(self) -> VideoRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SnapshotRecorder(_Recorder):
    """An `OnCycle` callback keeping one moment of the run and writing it as a PNG.

    The moment is the cycle at or after `at` [s] or, without `at`, the closest approach:
    the cycle with the largest h among the rows between a robot body and an obstacle
    (any row when there are none). `save` renders it.
    """

    def __init__(
        self,
        path: str | Path,
        robot: RobotModel,
        bodies: Sequence[RobotBody],
        at: float | None = None,
        width: int = 960,
        height: int = 720,
        label: str = "",
        supervised: bool = True,
    ) -> None:
        if at is not None and not (np.isfinite(at) and at >= 0):
            raise InvalidInput("snapshot time", at, "a time >= 0 [s]")
        super().__init__(robot, bodies, width, height, label, supervised)
        self.path = check_output(path, (".png",), "snapshot")
        self.at = at
        self._best = -np.inf
        self._kept: tuple[float, NDArray[np.float64], StepReport, list[Any]] | None = None
        self._plant: MujocoPlant | None = None

    def __call__(self, k: int, t: float, plant: MujocoPlant, report: StepReport) -> None:
        """Keep this cycle's state if it is the moment wanted."""
        if self.at is not None:
            if self._kept is not None or t + 1e-9 < self.at:
                return
            score = 0.0
        else:
            pair = [j for j, nm in enumerate(report.row_names) if "|" in nm]
            h = np.asarray(report.h)[pair] if pair else np.asarray(report.h)
            score = float(h.max()) if h.size else 0.0
            if self._kept is not None and score <= self._best:
                return
        self._best = score
        d = plant.data
        _, q, _ = plant.true_state()
        state = [d.qpos.copy(), d.qvel.copy(), d.mocap_pos.copy(), d.mocap_quat.copy()]
        self._kept, self._plant = (t, q, report, state), plant

    @property
    def time(self) -> float | None:
        """Time [s] of the kept moment (None before the first cycle)."""
        return None if self._kept is None else self._kept[0]

    def save(self) -> Path | None:
        """Write the PNG of the kept moment (None if no cycle ran); frees the GL context."""
        if self._kept is None or self._plant is None:
            return None
        from PIL import Image as PILImage

        t, q, report, (qpos, qvel, mocap_pos, mocap_quat) = self._kept
        model = self._plant.model
        data = mujoco.MjData(model)
        data.qpos[:], data.qvel[:] = qpos, qvel
        data.mocap_pos[:], data.mocap_quat[:] = mocap_pos, mocap_quat
        mujoco.mj_forward(model, data)
        image = self._renderer_for(self._plant).render(t, q, report, data)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        PILImage.fromarray(image).save(self.path)
        self.close()
        return self.path


def side_by_side(videos: Sequence[str | Path], path: str | Path, fps: float) -> int:
    """Write the frames of `videos` next to each other into `path`; the frame count."""
    import imageio.v2 as imageio

    out = check_output(path, VIDEO_SUFFIXES, "video")
    readers: list[Any] = [imageio.get_reader(str(v)) for v in videos]
    writer = imageio.get_writer(
        str(out), fps=fps, codec="libx264", quality=7, macro_block_size=8, ffmpeg_log_level="error"
    )
    count = 0
    try:
        iterators: list[Iterator[Any]] = [iter(r) for r in readers]
        last: list[Image | None] = [None] * len(readers)
        while True:
            frames: list[Image | None] = []
            ended = 0
            for i, it in enumerate(iterators):
                frame = next(it, None)
                if frame is None:
                    ended += 1
                    frame = last[i]  # a run that stopped early (diverged) holds its last frame
                last[i] = frame
                frames.append(frame)
            if ended == len(iterators):
                break
            shape = next(f.shape for f in frames if f is not None)
            filled = [f if f is not None else np.zeros(shape, np.uint8) for f in frames]
            writer.append_data(np.concatenate(filled, axis=1))
            count += 1
    finally:
        writer.close()
        for r in readers:
            r.close()
    return count


__all__ = [
    "SceneRenderer",
    "SnapshotRecorder",
    "VideoRecorder",
    "check_output",
    "check_rendering",
    "side_by_side",
]
