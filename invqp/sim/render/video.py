"""Videos and stills of a run: the `OnCycle` callbacks of `invqp.simulate(..., on_cycle=...)`.

* `VideoRecorder` writes an MP4 (imageio with its ffmpeg plugin) at a real-time frame
  rate: frame i shows the state at t = i / fps [s];
* `SnapshotRecorder` keeps the state of one moment (the closest approach by default) and
  writes a PNG at the end;
* `side_by_side` puts the frames of several videos next to each other.

Both recorders draw with `invqp.sim.render.scene.SceneRenderer`.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from invqp.sim.plants.mujoco import MujocoPlant  # first: it chooses MUJOCO_GL before mujoco loads

# isort: split
import mujoco

from invqp.exceptions import InvalidInput
from invqp.geometry import RobotBody
from invqp.robot.model import RobotModel
from invqp.sim.render.checks import VIDEO_SUFFIXES, check_output
from invqp.sim.render.scene import Image, SceneRenderer
from invqp.supervisor.supervisor import StepReport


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
