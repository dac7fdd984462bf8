"""``python -m invqp.cli``: the `invqp` command.

Once the command has returned, its output is flushed and the exit handlers have run, the
process leaves without the interpreter's teardown (`leave`): freeing MuJoCo's, Coal's,
Pinocchio's and SciPy's modules object by object took 0.17–0.30 s of each `invqp run`
(benchmarks/run_wall.py) and changes nothing outside the process.
"""

import atexit
import contextlib
import os
import sys
import threading

from invqp.cli import main


def leave(code: int) -> None:
    """End the process with exit status `code` [0–255] as ``sys.exit`` would, minus the
    teardown: the `atexit` handlers run (logging's flush, finalizers), stdout and stderr
    are flushed, then ``os._exit``. With another Python thread still running, a normal
    ``sys.exit`` (which waits for it)."""
    if threading.active_count() > 1:
        raise SystemExit(code)
    run_handlers = getattr(atexit, "_run_exitfuncs", None)
    if run_handlers is None:  # pragma: no cover - not CPython: the ordinary exit
        raise SystemExit(code)
    run_handlers()
    for stream in (sys.stdout, sys.stderr):
        # closed or broken (e.g. a closed pipe): nothing left to keep
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    os._exit(code)


def command() -> None:
    """The `invqp` command as a console-script entry point: `main` on sys.argv, then
    `leave` with its exit status (``[project.scripts] invqp = "invqp.cli.__main__:command"``
    gives the installed command the same exit as ``python -m invqp.cli``)."""
    leave(main())


if __name__ == "__main__":
    command()
