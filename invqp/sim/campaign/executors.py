"""Running the samples of a campaign: one `SampleTask` per simulation, run by `run_sample`
in a pool of local processes (`run_local`) or as Ray tasks (`run_ray`).

Engines: ``local`` runs the samples in a pool of processes on this machine (each with one
BLAS/OpenMP thread); ``ray`` submits them as Ray tasks, to a cluster
(``ray.init(address=...)``; its nodes need invqp installed and the scene's files at the same
paths) or to a local Ray started with the number of workers asked. Both give the same
metrics for the same seed, except the wall-clock figures
(`invqp.sim.campaign.report.WALL_CLOCK`).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from invqp.exceptions import InvalidInput, InvqpError
from invqp.scene import load_scene
from invqp.sim.campaign.report import json_ready
from invqp.sim.campaign.vary import sample_data

ENGINES = ("local", "ray")
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass(frozen=True)
class SampleTask:
    """Everything a worker needs to run one sample (picklable).

    Attributes:
        scene_file: the scene file (anchors relative paths and names messages).
        base: its TOML tables.
        index, seed, params: the sample.
        supervisor, backend: overrides (None: the scene's).
        duration: simulated time [s] (None: the scene's).
    """

    scene_file: str
    base: dict[str, Any]
    index: int
    seed: int
    params: dict[str, Any]
    supervisor: str | None = None
    backend: str | None = None
    duration: float | None = None


def load_sample(task: SampleTask) -> Any:
    """The validated scene of one sample (SceneError / InvalidInput if a value is bad)."""
    data = sample_data(task.base, task.params, task.seed, task.scene_file)
    return load_scene(task.scene_file, data=data)


def run_sample(task: SampleTask) -> dict[str, Any]:
    """Simulate one sample: {"index", "seed", "params", "metrics"} or, when its scene is
    invalid or the simulation raised, {"index", "seed", "params", "error"}."""
    # imported here: the runner loads MuJoCo, which the parent of a pool needs not load
    from invqp.sim.runner import simulate

    record: dict[str, Any] = {"index": task.index, "seed": task.seed, "params": task.params}
    try:
        scene = load_sample(task)
        result = simulate(
            scene, task.supervisor, task.backend, progress=False, duration=task.duration
        )
    except InvqpError as exc:
        return {**record, "error": str(exc)}
    except Exception as exc:  # a sample that breaks is a finding, not the end of the sweep
        return {**record, "error": f"{type(exc).__name__}: {exc}"}
    return {**record, "metrics": json_ready(result.metrics)}


@contextmanager
def _one_thread_per_worker() -> Iterator[None]:
    """Worker processes started inside get one BLAS/OpenMP thread each (as Ray's do)."""
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    for k in _THREAD_VARS:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_local(
    tasks: Sequence[SampleTask], workers: int, done: Callable[[dict[str, Any]], None]
) -> None:
    """Run the tasks in a pool of `workers` spawned processes; `done` gets each record
    as it finishes (any order)."""
    with (
        _one_thread_per_worker(),
        ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool,
    ):
        futures = [pool.submit(run_sample, t) for t in tasks]
        try:
            for f in as_completed(futures):
                done(f.result())
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def run_ray(
    tasks: Sequence[SampleTask],
    workers: int,
    address: str | None,
    done: Callable[[dict[str, Any]], None],
) -> int:
    """Run on Ray (a cluster at `address`, else a local Ray with `workers` CPUs); `done`
    gets each record as it finishes. Returns the number of CPUs Ray offered."""
    try:  # Ray is optional (pip install 'invqp[ray]')
        import ray
    except ImportError as exc:
        raise InvalidInput(
            "--engine", "ray", "an installed Ray (pip install 'invqp[ray]')"
        ) from exc
    started = not ray.is_initialized()
    if started:
        try:
            if address:
                ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False)
            else:
                ray.init(
                    num_cpus=workers,
                    include_dashboard=False,
                    logging_level=logging.WARNING,
                    log_to_driver=False,
                )
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise InvalidInput(
                "--address", address, f"the address of a running Ray cluster ({exc})"
            ) from exc
    try:
        cpus = int(ray.cluster_resources().get("CPU", workers))
        remote = ray.remote(num_cpus=1, max_retries=0)(run_sample)
        pending = [remote.remote(t) for t in tasks]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                done(ray.get(ref))
    finally:
        if started:
            ray.shutdown()
    return cpus


def progress_bar(total: int, label: str, progress: bool) -> Any:
    """A tqdm bar of `total` runs on a terminal (None when `progress` is off or stderr is
    not a terminal)."""
    if progress and sys.stderr.isatty():
        from tqdm import tqdm

        return tqdm(total=total, desc=label, unit="run")
    return None


__all__ = [
    "ENGINES",
    "SampleTask",
    "load_sample",
    "progress_bar",
    "run_local",
    "run_ray",
    "run_sample",
]
