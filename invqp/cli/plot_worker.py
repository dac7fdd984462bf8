"""A run's PNG plots drawn by a child process, so that they cost the command less wall time.

`invqp run` starts a `PlotWorker` before it simulates: the child (``python -m
invqp.cli.plot_worker``) imports matplotlib and `invqp.sim.plots` on the other core while
the run goes on, and the command's own process never imports matplotlib. When the run
ends the command hands the `Result` to the child through a pipe (`draw`), writes
metrics.json and log.npz while the child draws (h.png, the costliest figure, in a fork of
the child, the others in the child itself: two cores draw at once, the imports shared),
and waits for it (`wait`): the plots are
in the output folder when the command returns, as before. A child that cannot draw
(matplotlib missing, a crash) makes `wait` draw the plots in the command's process, so the
error, if any, is the one `invqp.sim.plots.plot_run` raises there.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from invqp.sim.result import Result


class PlotWorker:
    """The child process that draws one run's plots (`invqp.sim.plots.plot_run`)."""

    def __init__(self) -> None:
        self._result: Result | None = None
        self._out: Path | None = None
        self._process: subprocess.Popen[bytes] | None = subprocess.Popen(
            [sys.executable, "-m", __name__],
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,  # a child that fails is replaced, its error shown here
        )

    def draw(self, result: Result, out: Path) -> None:
        """Hand `result` to the child, which draws its plots into the existing folder `out`."""
        self._result, self._out = result, Path(out)
        process = self._process
        if process is None or process.stdin is None:
            return
        try:
            pickle.dump((result, str(out)), process.stdin, protocol=pickle.HIGHEST_PROTOCOL)
            process.stdin.close()
        except (BrokenPipeError, OSError):  # the child died: `wait` draws here
            pass

    def wait(self) -> None:
        """Until the child has drawn the plots (drawn here if it could not)."""
        process, self._process = self._process, None
        ok = False
        if process is not None:
            process.wait()
            ok = process.returncode == 0
        if not ok and self._result is not None and self._out is not None:
            from invqp.sim.plots import plot_run  # the child failed: draw them here

            plot_run(self._result, self._out)

    def cancel(self) -> None:
        """Stop the child without drawing (the run failed before it had a result)."""
        process, self._process = self._process, None
        if process is not None:
            process.kill()
            process.wait()


#: the figure a forked child draws beside the others (the costliest: one panel per
#: constraint), so that the two cores draw at once
FORKED_FIGURES = ("h",)


def main() -> int:
    """The child: import the plotting first, then draw the (Result, folder) read from stdin,
    h.png in a fork of itself (its imports shared) and the other figures here; exit 1
    when a figure could not be drawn."""
    from invqp.sim import plots

    plots._pyplot()  # matplotlib and its Agg backend, while the parent simulates
    stdin = sys.stdin.buffer
    try:
        result, out = pickle.load(stdin)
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
    raise SystemExit(main())
