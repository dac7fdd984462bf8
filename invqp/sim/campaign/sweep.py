"""Monte-Carlo campaigns: N full simulations of a scene with keys of its file drawn per sample.

`sweep` checks everything first (the ``KEY=DIST`` variations, `invqp.sim.campaign.vary`;
their key paths; one sample's scene), draws each sample's values from its own seed, runs the
samples on an engine (`invqp.sim.campaign.executors`: a local process pool or Ray) and
returns the content of sweep.json (`invqp.sim.campaign.report`: outcomes, worst cases,
summary). A sample depends on (S, i) only: not on N, the engine or the number of workers;
`rerun_task` runs one sample again from its seed and params.

The names of `vary`, `executors` and `report` stay importable from here.
"""

from __future__ import annotations

import hashlib
import math
import os
import time
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from invqp.exceptions import InvalidInput
from invqp.scene import SceneError, load_scene
from invqp.sim.campaign.executors import (
    ENGINES,
    SampleTask,
    load_sample,
    progress_bar,
    run_local,
    run_ray,
    run_sample,
)
from invqp.sim.campaign.report import (
    OUTCOMES,
    WALL_CLOCK,
    WORST,
    comparable,
    differences,
    failed_samples,
    load_report,
    outcome,
    summary,
    worst_cases,
    write,
)
from invqp.sim.campaign.vary import (
    Distribution,
    Variation,
    draw_params,
    parse_distribution,
    parse_key,
    parse_vary,
    sample_data,
    sample_seed,
    set_key,
)


def scene_tables(scene_file: str | Path) -> tuple[Any, dict[str, Any], str]:
    """(validated Scene, its TOML tables, sha256 of the file) of a scene file."""
    scene = load_scene(scene_file)  # every problem of the file itself, with its key path
    raw = Path(scene_file).read_bytes()
    return scene, tomllib.loads(raw.decode("utf-8")), hashlib.sha256(raw).hexdigest()


def sweep(
    scene_file: str | Path,
    samples: int,
    vary: Sequence[str | Variation] = (),
    seed: int = 0,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
    supervisor: str | None = None,
    backend: str | None = None,
    duration: float | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run `samples` simulations of a scene with the `vary` keys drawn per sample.

    Everything is checked before any simulation: the variations, their key paths and one
    sample's scene (bad input raises InvalidInput / SceneError). A sample whose drawn
    values make its scene invalid, or whose simulation raises, is recorded with an
    "error" instead of "metrics".

    Args:
        scene_file: the scene file (TOML).
        samples: number of samples N (>= 1).
        vary: ``KEY=DIST`` strings or `Variation`s.
        seed: the sweep's seed S (>= 0).
        engine: "local" (process pool) or "ray".
        workers: processes (local) or CPUs of the local Ray (default: this machine's CPUs).
        address: a Ray cluster to submit to (engine "ray"; its CPUs decide the parallelism).
        supervisor, backend, duration: overrides as in `invqp.simulate`.
        progress: a progress bar on a terminal.

    Returns:
        the content of sweep.json (see `write`).
    """
    # imported here: the runner loads MuJoCo, which `invqp sweep --help` needs not load
    from invqp.sim.runner import SUPERVISORS

    if int(samples) != samples or samples < 1:
        raise InvalidInput("--samples", samples, "an integer >= 1")
    if int(seed) != seed or seed < 0:
        raise InvalidInput("--seed", seed, "an integer >= 0")
    if engine not in ENGINES:
        raise InvalidInput("--engine", engine, f"one of {', '.join(ENGINES)}")
    if address is not None and engine != "ray":
        raise InvalidInput("--address", address, "used with --engine ray only")
    workers = (os.cpu_count() or 1) if workers is None else workers
    if int(workers) != workers or workers < 1:
        raise InvalidInput("--workers", workers, "an integer >= 1")
    if supervisor is not None and supervisor not in SUPERVISORS:
        raise InvalidInput("--supervisor", supervisor, f"one of {', '.join(SUPERVISORS)}")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise InvalidInput("--duration", duration, "a simulated time > 0 [s]")
    variations = [v if isinstance(v, Variation) else parse_vary(v) for v in vary]
    keys = [v.key for v in variations]
    if len(set(keys)) != len(keys):
        raise InvalidInput("--vary", keys, "each key varied once")
    scene, base, digest = scene_tables(scene_file)
    file = str(scene_file)
    tasks = []
    for i in range(samples):
        s = sample_seed(seed, i)
        params = draw_params(variations, s)
        sample_data(base, params, s, file)  # every key path leads somewhere (InvalidInput)
        tasks.append(SampleTask(file, base, i, s, params, supervisor, backend, duration))
    try:  # the drawn keys are keys of a scene (SceneError names them)
        load_sample(tasks[0])
    except SceneError as exc:
        raise SceneError(exc.file, exc.key, f"{exc.message} (sample 0, drawn by --vary)") from exc

    results: list[dict[str, Any]] = []
    kind = supervisor or scene.supervisor.type
    bar = progress_bar(samples, f"sweep {scene.name} [{kind}]", progress)

    def done(record: dict[str, Any]) -> None:
        results.append(record)
        if bar is not None:
            bar.update(1)

    start = time.perf_counter()
    try:
        if engine == "local":
            run_local(tasks, int(workers), done)
            parallel = int(workers)
        else:
            parallel = run_ray(tasks, int(workers), address, done)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - start
    results.sort(key=lambda r: r["index"])
    classes = {r["index"]: outcome(r) for r in results}
    return {
        "scene": scene.name,
        "scene_file": file,
        "scene_sha256": digest,
        "supervisor": kind,
        "backend": backend,
        "duration_s": scene.duration if duration is None else float(duration),
        "seed": int(seed),
        "vary": [str(v) for v in variations],
        "engine": engine,
        "address": address,
        "workers": parallel,
        "wall_time_s": wall,
        "samples": results,
        "counts": {c: sum(v == c for v in classes.values()) for c in OUTCOMES},
        "worst": worst_cases(results),
        "summary": summary(results),
        "diverged": [i for i, c in classes.items() if c == "diverged"],
        "stopped": [i for i, c in classes.items() if c == "stopped"],
        "errors": [i for i, c in classes.items() if c == "error"],
        "failed_samples": failed_samples(results),
    }


def rerun_task(report: Mapping[str, Any], index: int, scene_file: str | Path) -> SampleTask:
    """The task of sample `index` of a sweep report, on `scene_file` (InvalidInput if the
    index is not in the report)."""
    by_index = {r.get("index"): r for r in report["samples"]}
    if index not in by_index:
        raise InvalidInput(
            "--index", index, f"a sample index of the sweep (0..{len(by_index) - 1})"
        )
    r = by_index[index]
    _, base, _ = scene_tables(scene_file)
    return SampleTask(
        str(scene_file),
        base,
        int(index),
        int(r["seed"]),
        dict(r["params"]),
        report.get("supervisor"),
        report.get("backend"),
        report.get("duration_s"),
    )


__all__ = [
    "ENGINES",
    "OUTCOMES",
    "WALL_CLOCK",
    "WORST",
    "Distribution",
    "SampleTask",
    "Variation",
    "comparable",
    "differences",
    "draw_params",
    "failed_samples",
    "load_report",
    "load_sample",
    "outcome",
    "parse_distribution",
    "parse_key",
    "parse_vary",
    "rerun_task",
    "run_sample",
    "sample_data",
    "sample_seed",
    "scene_tables",
    "set_key",
    "summary",
    "sweep",
    "worst_cases",
    "write",
]
