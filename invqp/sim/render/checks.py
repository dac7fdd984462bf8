"""Can this machine render? The OpenGL and ffmpeg checks, and the output file checks.

Headless rendering needs an OpenGL context without a display: EGL (``MUJOCO_GL=egl``,
Debian packages libegl1 and libgl1-mesa-dri, the default chosen by
`invqp.sim.plants.headless`) or OSMesa (``MUJOCO_GL=osmesa``, libosmesa6). `check_rendering`
tries both parts (a GL context and the ffmpeg encoder) and raises `RenderingUnavailable`
naming what is missing.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from invqp.sim.plants import headless  # noqa: F401  (first: MUJOCO_GL before mujoco loads)

# isort: split
import mujoco

from invqp.exceptions import InvalidInput, RenderingUnavailable

#: video containers the ffmpeg plugin writes
VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov", ".avi")
GL_HELP = (
    "offscreen rendering needs an OpenGL context without a display: MUJOCO_GL=egl with the "
    "system libraries libEGL and Mesa's drivers (Debian: apt-get install libegl1 "
    "libgl1-mesa-dri) or MUJOCO_GL=osmesa with libOSMesa (Debian: apt-get install "
    "libosmesa6), set before mujoco is imported"
)


def gl_setting() -> str:
    """The MUJOCO_GL setting, for messages."""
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
            "OpenGL", f"{type(exc).__name__}: {exc} (MUJOCO_GL={gl_setting()}); {GL_HELP}"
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
