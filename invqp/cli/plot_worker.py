"""A run's PNG plots drawn by a child process, so that they cost the command less wall time.

`invqp run` starts a `PlotWorker` before it simulates: a fork of the command (it shares
the modules already imported, so it only adds matplotlib and `invqp.sim.plots`, on the
other core while the run goes on; where there is no fork, a new ``python -m
invqp.cli.plot_worker``), and the command's own process never imports matplotlib. When the
run ends the command hands the `Result` to the child through a pipe (`draw`), writes
metrics.json and log.npz while the child draws (h.png, the costliest figure, in a fork of
the child, the others in the child itself: two cores draw at once), and waits for it
(`wait`): the plots are in the output folder when the command returns, as before. A child
that cannot draw (matplotlib missing, a crash) makes `wait` draw the plots in the
command's process, so the error, if any, is the one `invqp.sim.plots.plot_run` raises
there.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import pickle
import subprocess
import sys
from pathlib import Path
from typing import IO, TYPE_CHECKING

if TYPE_CHECKING:
    from invqp.sim.result import Result

#: the figure a fork of the child draws beside the others (the costliest: one panel per
#: constraint), so that the two cores draw at once
FORKED_FIGURES = ("h",)


class PlotWorker:
    """The child process that draws one run's plots (`invqp.sim.plots.plot_run`)."""

    def __init__(self) -> None:
        self._result: Result | None = None
        self._out: Path | None = None
        self._pid: int | None = None
        self._process: subprocess.Popen[bytes] | None = None
        self._pipe: IO[bytes]
        if hasattr(os, "fork"):
            read, write = os.pipe()
            pid = os.fork()
            if pid == 0:  # the child: draw, then leave without the parent's exit handlers
                code = 1
                try:
                    os.close(write)
                    _quiet()
                    code = draw_from(os.fdopen(read, "rb"))
                finally:
                    os._exit(code)
            os.close(read)
            self._pid, self._pipe = pid, os.fdopen(write, "wb")
        else:  # pragma: no cover - Windows: a new interpreter
            self._process = subprocess.Popen(
                [sys.executable, "-m", __name__],
                stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,  # a child that fails is replaced, its error shown here
            )
            assert self._process.stdin is not None
            self._pipe = self._process.stdin

    def draw(self, result: Result, out: Path) -> None:
        """Hand `result` to the child, which draws its plots into the existing folder `out`."""
        self._result, self._out = result, Path(out)
        try:
            drawn = dataclasses.replace(result, deflated={})  # the log.npz streams: not drawn
            pickle.dump((drawn, str(out)), self._pipe, protocol=pickle.HIGHEST_PROTOCOL)
            self._pipe.close()
        except (BrokenPipeError, OSError):  # the child died: `wait` draws here
            pass

    def _join(self) -> bool:
        """Wait for the child; True when it drew every figure."""
        pid, self._pid = self._pid, None
        process, self._process = self._process, None
        if not self._pipe.closed:
            with contextlib.suppress(OSError):  # the child is gone already
                self._pipe.close()
        if pid is not None:
            return os.waitpid(pid, 0)[1] == 0
        if process is not None:  # pragma: no cover - Windows
            return process.wait() == 0
        return False

    def wait(self) -> None:
        """Until the child has drawn the plots (drawn here if it could not)."""
        if not self._join() and self._result is not None and self._out is not None:
            from invqp.sim.plots import plot_run  # the child failed: draw them here

            plot_run(self._result, self._out)

    def cancel(self) -> None:
        """Stop the child without drawing (the run failed before it had a result)."""
        self._result = None
        self._join()  # the closed pipe without a result: the child ends at once


def _quiet() -> None:
    """The child's stdout and stderr to /dev/null (the command prints; its errors are the
    fallback's)."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    os.close(devnull)


def draw_from(stream: IO[bytes]) -> int:
    """The child's work: import the plotting first, then draw the (Result, folder) read from
    `stream`, h.png in a fork of itself and the other figures here; 0 when every figure
    was drawn (or no result came: cancelled), else 1."""
    from invqp.sim import plots

    plots._pyplot()  # matplotlib and its Agg backend, while the parent simulates
    try:
        result, out = pickle.load(stream)
    except EOFError:  # cancelled, or the parent ended without a result
        return 0
    if not hasattr(os, "fork"):  # pragma: no cover - Windows: one process draws all
        plots.plot_run(result, out)
        return 0
    pid = os.fork()
    if pid == 0:  # the fork: its figure, then out without the parent's exit handlers
        code = 1
        try:
            plots.plot_run(result, out, FORKED_FIGURES)
            code = 0
        finally:
            os._exit(code)
    rest = [name for name in plots.FIGURES if name not in FORKED_FIGURES]
    plots.plot_run(result, out, rest)
    _, status = os.waitpid(pid, 0)
    return 0 if status == 0 else 1


if __name__ == "__main__":
    raise SystemExit(draw_from(sys.stdin.buffer))
