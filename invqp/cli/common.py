"""What the commands of `invqp` share: exit codes, the checks of common options, loading the
scene argument, the --video / --snapshot recorders, saving a run with its plots and the
warnings printed once.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from invqp.cli.plot_worker import PlotWorker
from invqp.exceptions import InvalidInput

if TYPE_CHECKING:
    from invqp.scene.build import Scene
    from invqp.sim.result import Result

BAD_INPUT = 2
DIVERGED = 3  # the run finished but diverged or stopped (its results are written)
SCENE_HELP = "scene file (TOML) or the name of a bundled scene (`invqp scenes`)"


def check_out(out: str | None) -> None:
    """--out must be a folder (or not exist yet): an existing file is refused (exit 2)."""
    if out is not None and Path(out).exists() and not Path(out).is_dir():
        raise InvalidInput("--out", out, "an output folder, not an existing file")


def load_scene_argument(args: argparse.Namespace) -> Scene:
    """The scene of args.scene (a path or a bundled scene's name), --duration applied."""
    from invqp.scene import find_scene, load_scene

    scene = load_scene(find_scene(args.scene))
    if args.duration is not None:
        scene.duration = args.duration
    return scene


def check_backend(name: str | None) -> None:
    """--backend must name a backend usable here (exit 2 otherwise)."""
    from invqp.qp import available_backends

    if name is not None and name not in available_backends():
        raise InvalidInput("--backend", name, f"one of {', '.join(available_backends())}")


def check_duration(value: float | None) -> None:
    """--duration must be a simulated time > 0 (exit 2 otherwise)."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise InvalidInput("--duration", value, "a simulated time > 0 [s]")


def recorders_for(args: argparse.Namespace, scene: Any, kind: str) -> tuple[list[Any], Any, Any]:
    """The on_cycle recorders asked by --video / --snapshot (checked before any run):
    (recorders, the chained callback or None, the snapshot recorder or None)."""
    video = getattr(args, "video", None)
    snapshot = getattr(args, "snapshot", None)
    if not video and not snapshot:
        return [], None, None
    from invqp.sim import render

    if video:
        render.check_output(video, render.VIDEO_SUFFIXES, "--video")
    if snapshot:
        render.check_output(snapshot, (".png",), "--snapshot")
    render.check_rendering(video=bool(video))
    robot = scene.build_robot(fresh=True)
    recorders: list[Any] = []
    snap = None
    if video:
        recorders.append(
            render.VideoRecorder(
                video, robot, scene.bodies, fps=args.fps, label=kind, supervised=kind != "none"
            )
        )
    if snapshot:
        snap = render.SnapshotRecorder(
            snapshot,
            robot,
            scene.bodies,
            at=args.snapshot_at,
            label=kind,
            supervised=kind != "none",
        )
        recorders.append(snap)

    def on_cycle(*cycle: Any) -> None:
        for r in recorders:
            r(*cycle)

    return recorders, on_cycle, snap


def finish_recorders(recorders: list[Any], snap: Any) -> None:
    for r in recorders:
        if r is snap:
            path = r.save()
            if path is not None:
                print(f"wrote {path} (t = {r.time:.3f} s)", file=sys.stderr)
        else:
            r.close()
            print(f"wrote {r.path} ({r.frames} frames at {r.fps:g} fps)", file=sys.stderr)


def simulate_recorded(
    args: argparse.Namespace,
    scene: Scene,
    supervisor: str | None,
    backend: str | None,
    duration: float | None,
) -> Any:
    """`simulate` with the --video / --snapshot recorders of args, closed whatever happens."""
    from invqp.sim.runner import simulate

    kind = supervisor or scene.supervisor.type
    recorders, on_cycle, snap = recorders_for(args, scene, kind)
    try:
        return simulate(
            scene, supervisor, backend, duration=duration, on_cycle=on_cycle, deflate_log=True
        )
    finally:
        finish_recorders(recorders, snap)


class PhaseClock:
    """The wall time [s] of a command's phases: ``with clock("simulate"): ...``."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextmanager
    def __call__(self, phase: str) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            elapsed = time.perf_counter() - start
            self.seconds[phase] = self.seconds.get(phase, 0.0) + elapsed

    def record(self, result: Result) -> dict[str, Any]:
        """The phases [s] with the run's cycles, its median `Supervisor.step` and the sum
        of its steps [s]."""
        import numpy as np  # loaded by the run already; not needed to parse arguments

        steps = np.asarray(result.log.get("cycle_time_s", ()), dtype=float)
        return {
            **{f"{phase}_s": round(s, 6) for phase, s in self.seconds.items()},
            "cycles": int(steps.size),
            "median_step_s": float(np.median(steps)) if steps.size else None,
            "steps_s": float(steps.sum()),
        }


def save_with_plots(
    result: Result, out: Path, clock: PhaseClock | None = None, worker: PlotWorker | None = None
) -> None:
    """metrics.json and log.npz of `result` and its PNG plots (`invqp.sim.plots.plot_run`)
    into the folder `out`; `clock` times the phases "write" and "plots" (the wait for the
    plots once the files are written). With a `worker` (started before the run), the
    child draws the plots while the files are written; without one they are drawn here."""
    clock = clock or PhaseClock()
    if worker is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
        worker.draw(result, out)
    with clock("write"):
        result.save(out)
    with clock("plots"):
        if worker is not None:
            worker.wait()
        else:
            from invqp.sim.plots import plot_run  # matplotlib: only once the run is over

            plot_run(result, out)


def run_failed(metrics: dict[str, Any]) -> bool:
    """The run diverged or was stopped by the fail-safe stop (exit DIVERGED)."""
    return metrics.get("diverged_at_s") is not None or metrics.get("stopped_at_s") is not None


def warn_run(scene: str, kind: str, metrics: dict[str, object]) -> None:
    """One line on stderr per warning of a run (those already shown as Python warnings
    before the run, the gain check's, are not repeated)."""
    for line in metrics.get("warnings") or []:  # type: ignore[attr-defined]
        if f"{scene}: {line}" not in SHOWN:
            print(f"warning: {scene} [{kind}]: {line}", file=sys.stderr)


def duration_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="simulated time [s] (> 0; overrides the scene's duration)",
    )


def video_options(p: argparse.ArgumentParser, metavar: str, text: str) -> None:
    p.add_argument("--video", default=None, metavar=metavar, help=text)
    p.add_argument("--fps", type=float, default=30.0, help="video frame rate [1/s] (default 30)")


def snapshot_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--snapshot",
        default=None,
        metavar="FILE.png",
        help="a still of the run (the closest approach, or --snapshot-at)",
    )
    p.add_argument(
        "--snapshot-at", type=float, default=None, metavar="T", help="time of the still [s]"
    )


#: the Python warnings printed so far (`warn_run` does not repeat them)
SHOWN: set[str] = set()


@contextmanager
def one_line_warnings() -> Iterator[None]:
    """Python warnings (a scene's questionable values, ...) as one `warning:` line each."""
    shown = warnings.showwarning

    def show(message: Warning | str, category: type[Warning], *args: object, **kw: object) -> None:
        SHOWN.add(str(message))
        print(f"warning: {message}", file=sys.stderr)

    warnings.showwarning = show  # type: ignore[assignment]
    try:
        yield
    finally:
        warnings.showwarning = shown


__all__ = [
    "BAD_INPUT",
    "DIVERGED",
    "SCENE_HELP",
    "PhaseClock",
    "SHOWN",
    "check_backend",
    "check_duration",
    "check_out",
    "duration_option",
    "finish_recorders",
    "load_scene_argument",
    "one_line_warnings",
    "recorders_for",
    "run_failed",
    "save_with_plots",
    "simulate_recorded",
    "snapshot_options",
    "video_options",
    "warn_run",
]
