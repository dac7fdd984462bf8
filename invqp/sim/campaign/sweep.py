"""Monte-Carlo campaigns: N full simulations of a scene with keys of its file drawn per sample.

A variation is ``KEY=DIST``: KEY is a dotted path with indices into the scene file's TOML
tables (``obstacles[0].motion.velocity[1]``, ``plant.mass_scale``; indices count from 0, a
missing last key is added, so defaults can be varied) and DIST one of

* ``uniform(a,b)``: a ≤ x < b, a < b;
* ``normal(mean,std)``: Gaussian, std ≥ 0;
* ``choice(v1,v2,…)``: one of the values (numbers, true/false, or strings).

Reproducibility: sample i of a sweep with seed S has its own seed
``seed_i = numpy.random.SeedSequence(S, spawn_key=(i,)).generate_state(1)[0]`` (the seed of
``SeedSequence(S).spawn(N)[i]``); its values are drawn by ``numpy.random.default_rng(seed_i)``
in the order of the variations, and seed_i also seeds the plant's measurement noise
(``plant.seed``, unless that key is varied). A sample depends on (S, i) only: not on N, the
engine or the number of workers. `rerun` runs one sample again from its seed and params.

Engines: ``local`` runs the samples in a pool of processes on this machine; ``ray`` submits
them as Ray tasks, to a cluster (``ray.init(address=...)``; its nodes need invqp installed and
the scene's files at the same paths) or to a local Ray started with the number of workers
asked. Both give the same metrics for the same seed, except the wall-clock figures
(`WALL_CLOCK`).
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import re
import sys
import time
import tomllib
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from invqp.exceptions import InvalidInput, InvqpError

ENGINES = ("local", "ray")
#: metrics measured with a wall clock: they differ between any two runs
WALL_CLOCK = frozenset({"cycle_time_us_median", "cycle_time_us_p99"})
#: metrics whose largest value is the worst case, reported in sweep.json's "worst"
WORST = (
    "max_violation_m",
    "max_abs_force_N",
    "integrated_abs_force_Ns",
    "integrated_force_norm_Ns",
    "chattering_hz",
    "max_torque_step_Nm",
    "settle_time_s",
    "qp_fallbacks",
    "relaxed_cycles",
)
#: what became of a sample (`outcome`), counted in sweep.json's "counts"
OUTCOMES = ("completed", "diverged", "stopped", "error")
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
_IDENT = r"[A-Za-z_][A-Za-z0-9_-]*"
_KEY = re.compile(rf"{_IDENT}(\[\d+\])*(\.{_IDENT}(\[\d+\])*)*")
_TOKEN = re.compile(rf"({_IDENT})|\[(\d+)\]")
_DIST = re.compile(r"([a-z]+)\((.*)\)")
_DISTS = "uniform(a,b), normal(mean,std) or choice(v1,v2,...)"

PathPart = str | int


# -- variations -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Distribution:
    """What one varied key is drawn from.

    Attributes:
        kind: "uniform", "normal" or "choice".
        args: (a, b) [the key's unit], (mean, std) or the values to choose from.
    """

    kind: str
    args: tuple[Any, ...]

    def draw(self, rng: np.random.Generator) -> Any:
        """One value, from `rng`."""
        if self.kind == "uniform":
            return float(rng.uniform(self.args[0], self.args[1]))
        if self.kind == "normal":
            return float(rng.normal(self.args[0], self.args[1]))
        return self.args[int(rng.integers(len(self.args)))]

    def __str__(self) -> str:
        return f"{self.kind}({','.join(map(str, self.args))})"


@dataclass(frozen=True)
class Variation:
    """A scene key and the distribution its value is drawn from.

    Attributes:
        key: the key path as written ("obstacles[0].motion.velocity[1]").
        path: its parts (names and indices).
        dist: the distribution.
    """

    key: str
    path: tuple[PathPart, ...]
    dist: Distribution

    def __str__(self) -> str:
        return f"{self.key}={self.dist}"


def parse_key(key: str) -> tuple[PathPart, ...]:
    """The parts of a dotted key path with indices (InvalidInput if malformed)."""
    if not _KEY.fullmatch(key):
        raise InvalidInput(
            "--vary",
            key,
            "a key path of names and [indices], e.g. obstacles[0].motion.velocity[1]",
        )
    return tuple(m.group(1) if m.group(1) else int(m.group(2)) for m in _TOKEN.finditer(key))


def _number(text: str, what: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise InvalidInput("--vary", what, f"{_DISTS} with numbers, got {text!r}") from None
    if not math.isfinite(x):
        raise InvalidInput("--vary", what, f"finite numbers, got {text!r}")
    return x


def _choice_value(text: str) -> Any:
    """A number, true/false, or a (possibly quoted) string."""
    if text in ("true", "false"):
        return text == "true"
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        return text[1:-1]
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_distribution(text: str) -> Distribution:
    """``uniform(a,b)``, ``normal(mean,std)`` or ``choice(v1,…)`` (InvalidInput otherwise)."""
    m = _DIST.fullmatch(text.strip())
    if not m:
        raise InvalidInput("--vary", text, _DISTS)
    kind, inner = m.group(1), m.group(2)
    items = [s.strip() for s in inner.split(",")]
    if kind in ("uniform", "normal"):
        if len(items) != 2:
            raise InvalidInput("--vary", text, f"{kind} with two numbers")
        a, b = (_number(s, text) for s in items)
        if kind == "uniform" and not a < b:
            raise InvalidInput("--vary", text, "uniform(a,b) with a < b")
        if kind == "normal" and b < 0:
            raise InvalidInput("--vary", text, "normal(mean,std) with std >= 0")
        return Distribution(kind, (a, b))
    if kind == "choice":
        if not inner.strip() or any(not s for s in items):
            raise InvalidInput("--vary", text, "choice(v1,v2,...) with at least one value")
        return Distribution(kind, tuple(_choice_value(s) for s in items))
    raise InvalidInput("--vary", text, _DISTS)


def parse_vary(text: str) -> Variation:
    """A ``KEY=DIST`` option (InvalidInput naming what is wrong)."""
    key, eq, dist = text.partition("=")
    if not eq or not key.strip() or not dist.strip():
        raise InvalidInput("--vary", text, f"KEY=DIST, DIST one of {_DISTS}")
    key = key.strip()
    return Variation(key, parse_key(key), parse_distribution(dist))


def _show(path: Sequence[PathPart]) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def set_key(data: dict[str, Any], path: Sequence[PathPart], value: Any, file: str = "") -> None:
    """Set data[path] = value in TOML tables (a missing last key or table is added).

    Raises:
        SceneError: the path does not lead to a value of the file (``file: key: message``
            naming the part of the path that is wrong).
    """
    from invqp.scene import SceneError

    key = _show(path)

    def error(upto: int, message: str) -> SceneError:
        return SceneError(file or "scene", _show(path[:upto]), f"{message} (--vary {key})")

    node: Any = data
    for depth, part in enumerate(path):
        last = depth == len(path) - 1
        if isinstance(part, int):
            if not isinstance(node, list):
                raise error(depth, f"not a list, cannot take [{part}]")
            if part >= len(node):
                raise error(depth + 1, f"index out of range: the file has {len(node)} entries")
        elif not isinstance(node, dict):
            raise error(depth, f"not a table, cannot take .{part}")
        elif part not in node:
            if last:
                node[part] = value
                return
            if isinstance(path[depth + 1], int):
                raise error(depth + 1, "no such key in the scene file")
            node[part] = {}
        if last:
            if isinstance(node[part], dict | list):
                raise error(depth + 1, "a table or a list, not a value that can be drawn")
            node[part] = value
            return
        node = node[part]


def sample_seed(seed: int, index: int) -> int:
    """The seed of sample `index` of a sweep seeded with `seed` (see the module docstring)."""
    return int(np.random.SeedSequence(seed, spawn_key=(index,)).generate_state(1)[0])


def draw_params(variations: Sequence[Variation], seed: int) -> dict[str, Any]:
    """{key: value} of one sample, drawn from its own seed."""
    rng = np.random.default_rng(seed)
    return {v.key: v.dist.draw(rng) for v in variations}


def sample_data(
    base: Mapping[str, Any], params: Mapping[str, Any], seed: int, file: str = ""
) -> dict[str, Any]:
    """The scene file's tables with a sample's values set (and plant.seed = seed)."""
    data = copy.deepcopy(dict(base))
    if "plant.seed" not in params:
        set_key(data, ("plant", "seed"), int(seed), file)
    for key, value in params.items():
        set_key(data, parse_key(key), value, file)
    return data


# -- one sample -----------------------------------------------------------------------------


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
    from invqp.scene import load_scene

    data = sample_data(task.base, task.params, task.seed, task.scene_file)
    return load_scene(task.scene_file, data=data)


def run_sample(task: SampleTask) -> dict[str, Any]:
    """Simulate one sample: {"index", "seed", "params", "metrics"} or, when its scene is
    invalid or the simulation raised, {"index", "seed", "params", "error"}."""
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
    return {**record, "metrics": _plain(result.metrics)}


def _plain(value: Any) -> Any:
    """JSON-ready copy (numpy scalars to Python)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


# -- engines --------------------------------------------------------------------------------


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


def _run_local(
    tasks: Sequence[SampleTask], workers: int, done: Callable[[dict[str, Any]], None]
) -> None:
    import multiprocessing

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


def _run_ray(
    tasks: Sequence[SampleTask],
    workers: int,
    address: str | None,
    done: Callable[[dict[str, Any]], None],
) -> int:
    """Run on Ray; the number of CPUs Ray offered."""
    import logging

    try:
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


def _bar(total: int, label: str, progress: bool) -> Any:
    if progress and sys.stderr.isatty():
        from tqdm import tqdm

        return tqdm(total=total, desc=label, unit="run")
    return None


# -- the sweep ------------------------------------------------------------------------------


def scene_tables(scene_file: str | Path) -> tuple[Any, dict[str, Any], str]:
    """(validated Scene, its TOML tables, sha256 of the file) of a scene file."""
    from invqp.scene import load_scene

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
    from invqp.scene import SceneError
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
    bar = _bar(samples, f"sweep {scene.name} [{kind}]", progress)

    def done(record: dict[str, Any]) -> None:
        results.append(record)
        if bar is not None:
            bar.update(1)

    start = time.perf_counter()
    try:
        if engine == "local":
            _run_local(tasks, int(workers), done)
            parallel = int(workers)
        else:
            parallel = _run_ray(tasks, int(workers), address, done)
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


def outcome(record: Mapping[str, Any]) -> str:
    """What became of a sample: "error" (no metrics), "diverged" (diverged_at_s set, even
    if it stopped first), "stopped" (a fail-safe stop, stopped_at_s set) or "completed"."""
    metrics = record.get("metrics")
    if not metrics:
        return "error"
    if metrics.get("diverged_at_s") is not None:
        return "diverged"
    if metrics.get("stopped_at_s") is not None:
        return "stopped"
    return "completed"


def failed_samples(samples: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The diverged and stopped samples, each {"index", "outcome", "at_s" (the time of the
    divergence or of the stop [s]), "stop_reason", "max_violation_m" (until then: a
    diverged run's is truncated, no bound on the run)}, in index order."""
    out = []
    for r in samples:
        kind = outcome(r)
        if kind not in ("diverged", "stopped"):
            continue
        m = r["metrics"]
        out.append(
            {
                "index": int(r["index"]),
                "outcome": kind,
                "at_s": m.get("diverged_at_s" if kind == "diverged" else "stopped_at_s"),
                "stop_reason": m.get("stop_reason"),
                "max_violation_m": m.get("max_violation_m"),
            }
        )
    return out


def worst_cases(samples: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """{metric: {"index", "value"}}: the completed sample (`outcome`) with the largest value
    of each `WORST` metric (samples without the metric, or with null, are left out). A
    diverged or stopped sample is not among them: its figures cover a truncated or braked
    run, and a truncated violation is no bound (they are in "failed_samples")."""
    out: dict[str, dict[str, Any]] = {}
    completed = [r for r in samples if outcome(r) == "completed"]
    for key in WORST:
        best: tuple[float, int] | None = None
        for r in completed:
            v = (r.get("metrics") or {}).get(key)
            if v is None or not math.isfinite(float(v)):
                continue
            if best is None or float(v) > best[0]:
                best = (float(v), int(r["index"]))
        if best is not None:
            out[key] = {"index": best[1], "value": best[0]}
    return out


def summary(samples: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, float]]:
    """{metric: {"min", "median", "p95", "max", "mean", "count"}} over the completed samples
    (`outcome`; the others are counted in sweep.json's "counts")."""
    out: dict[str, dict[str, float]] = {}
    completed = [r for r in samples if outcome(r) == "completed"]
    for key in WORST:
        values = [
            float(v)
            for r in completed
            if (v := (r.get("metrics") or {}).get(key)) is not None and math.isfinite(float(v))
        ]
        if values:
            a = np.asarray(values)
            out[key] = {
                "min": float(a.min()),
                "median": float(np.median(a)),
                "p95": float(np.percentile(a, 95)),
                "max": float(a.max()),
                "mean": float(a.mean()),
                "count": len(values),
            }
    return out


def comparable(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """The metrics without the wall-clock figures (equal between engines and reruns)."""
    return {k: v for k, v in metrics.items() if k not in WALL_CLOCK}


def write(report: Mapping[str, Any], out: str | Path, figure: bool = True) -> Path:
    """Write DIR/sweep.json (and the summary figure DIR/sweep.png); the json's path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "sweep.json"
    path.write_text(json.dumps(report, indent=2) + "\n")
    if figure:
        from invqp.sim.plots import plot_sweep

        plot_sweep(report, out / "sweep.png")
    return path


# -- rerun ----------------------------------------------------------------------------------


def load_report(path: str | Path) -> dict[str, Any]:
    """A sweep.json (InvalidInput if it is not one)."""
    p = Path(path)
    try:
        report = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise InvalidInput("--rerun", str(p), "an existing sweep.json") from exc
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidInput("--rerun", str(p), f"a readable sweep.json ({exc})") from exc
    if not isinstance(report, dict) or not isinstance(report.get("samples"), list):
        raise InvalidInput("--rerun", str(p), "a sweep.json written by `invqp sweep`")
    return report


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


def differences(recorded: Mapping[str, Any], rerun: Mapping[str, Any]) -> dict[str, Any]:
    """{metric: (recorded, rerun)} of the comparable metrics that differ."""
    a, b = comparable(recorded), comparable(_plain(dict(rerun)))
    return {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}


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
    "set_key",
    "summary",
    "sweep",
    "worst_cases",
    "write",
]
