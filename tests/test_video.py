"""Videos and stills of runs (invqp/sim/render/, `invqp run --video/--snapshot`)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenes" / "paper_lwr4.toml"
INVQP = Path(sys.executable).parent / "invqp"


def _invqp(*args: str | Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(INVQP), *map(str, args)],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        timeout=120,
    )


def _red(image: np.ndarray) -> int:
    """Pixels of the highlight red (strong red, little green and blue)."""
    rgb = image.astype(int)
    return int(np.count_nonzero((rgb[..., 0] > 150) & (rgb[..., 1] < 70) & (rgb[..., 2] < 70)))


def test_run_video_has_one_frame_per_period_and_shows_motion(tmp_path: Path) -> None:
    """`run --video` writes an MP4 with ceil(duration x fps) frames in which the scene moves,
    and `--snapshot` a PNG of the scene."""
    duration, fps = 0.6, 25.0
    video, still = tmp_path / "run.mp4", tmp_path / "still.png"
    done = _invqp(
        "run", PAPER, "--duration", duration, "--fps", fps, "--video", video,
        "--snapshot", still, "--out", tmp_path / "out",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    frames = iio.imread(video)
    assert frames.shape[0] == math.ceil(duration * fps - 1e-9)
    assert frames.shape[1:] == (480, 640, 3)
    # the ball moves 6 cm: below the caption band, the first and last frames differ
    moved = np.abs(frames[0, 120:].astype(int) - frames[-1, 120:].astype(int)).max(axis=2)
    assert np.count_nonzero(moved > 30) > 500
    consecutive = [np.abs(frames[i].astype(int) - frames[i + 1]).mean() for i in range(5)]
    assert min(consecutive) > 0  # every frame is a new one (the time stamp at least)
    image = iio.imread(still)
    assert image.shape == (720, 960, 3) and image.std() > 10
    assert (tmp_path / "out" / "metrics.json").is_file()


def test_active_row_turns_its_body_red() -> None:
    """A safety body is drawn red while its constraint row is active, not otherwise."""
    from invqp.scene import load_scene
    from invqp.sim.plants.mujoco import MujocoPlant
    from invqp.sim.render import SceneRenderer

    scene = load_scene(PAPER)
    robot = scene.build_robot(fresh=True)
    sup = scene.build_supervisor("plain", None)
    assert sup is not None
    plant = MujocoPlant(robot, list(sup.obstacles.values()), scene.control_rate, scene.q0)
    _, q, dq = plant.true_state()
    _, report = sup.step(0.0, q, dq)
    renderer = SceneRenderer(plant.model, robot, scene.bodies, 320, 240)
    try:
        report.active[:] = False
        calm = renderer.render(0.0, q, report, plant.data)
        report.active[:] = True
        alarm = renderer.render(0.0, q, report, plant.data)
    finally:
        renderer.close()
    assert report.row_names[0] == "distance:ee|ball"  # then the drive's torque rows
    assert all(name.startswith("drive_torque:") for name in report.row_names[1:])
    assert _red(alarm) > _red(calm) + 200


def test_compare_video_writes_both_runs_and_side_by_side(tmp_path: Path) -> None:
    """`compare --video DIR` writes one video per supervisor and one with both side by side."""
    done = _invqp(
        "compare", PAPER, "--duration", 0.2, "--video", tmp_path / "v", "--out", tmp_path / "o"
    )
    assert done.returncode == 0, done.stderr
    plain = iio.imread(tmp_path / "v" / "plain.mp4")
    augmented = iio.imread(tmp_path / "v" / "augmented.mp4")
    both = iio.imread(tmp_path / "v" / "side_by_side.mp4")
    assert plain.shape == augmented.shape and plain.shape[0] == 6  # 0.2 s at 30 fps
    assert both.shape == (6, 480, 1280, 3)


def test_without_offscreen_gl_the_error_names_the_libraries(tmp_path: Path) -> None:
    """Without an offscreen GL context (GLFW, no display) `--video` fails before running,
    with exit 1 and a message naming the system packages for EGL and OSMesa."""
    done = _invqp(
        "run", PAPER, "--video", tmp_path / "v.mp4", "--out", tmp_path / "out",
        env={"MUJOCO_GL": "glfw", "DISPLAY": "", "WAYLAND_DISPLAY": ""},
    )  # fmt: skip
    assert done.returncode == 1
    assert "libegl1" in done.stderr and "libosmesa6" in done.stderr
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "out").exists() and not (tmp_path / "v.mp4").exists()


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["--video", "run.gif"], "--video"),
        (["--snapshot", "still.jpg"], "--snapshot"),
        (["--duration", "0"], "--duration"),
        (["--duration", "-1"], "--duration"),
    ],
)
def test_bad_video_options_exit_2(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    args: list[str],
    named: str,
) -> None:
    """A video or still with an unknown extension, or a duration <= 0, is refused with exit
    2 and a message naming the option, before anything runs."""
    from invqp.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["run", str(PAPER), *args, "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err.startswith(f"invqp: error: {named}: ")
    assert not (tmp_path / "out").exists()
