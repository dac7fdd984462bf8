"""Scene fuzzing (`invqp fuzz`): whole scenes drawn from a seed, each run unsupervised, plain
and augmented, and every supervised run classified (docs/reliability.md).

Sample i of a campaign with seed S is drawn by `invqp.sim.campaign.fuzz.scene.draw_scene`
from (S, i) alone (robot, safety bodies, obstacles and their motion, constraints, nominal
controller, plant and estimation) and written as DIR/scenes/NNNN.toml: ``invqp run
DIR/scenes/NNNN.toml --supervisor KIND`` reproduces its metrics exactly (all but the
wall-clock figures). The runs go through the sweep's engines
(`invqp.sim.campaign.executors`: a local process pool or Ray), one task per (sample,
supervisor). A sample whose nominal controller diverges on its own is redrawn (attempt 1,
2; `MAX_ATTEMPTS` in all) and, if it still diverges, classified ``nominal_unstable``.

The classes of the runs: `invqp.sim.campaign.fuzz.classes`; the journal of a campaign:
`invqp.sim.campaign.fuzz.journal`; its report: `invqp.sim.campaign.fuzz.report`.
"""

from __future__ import annotations

import hashlib
import math
import os
import time
import tomllib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from invqp.exceptions import InvalidInput
from invqp.sim.campaign.executors import ENGINES, SampleTask, progress_bar, run_local, run_ray
from invqp.sim.campaign.fuzz.classes import (
    MAX_ATTEMPTS,
    SUPERVISED,
    broken,
    classify,
    constraint_kinds,
    counts,
)
from invqp.sim.campaign.fuzz.journal import RunJournal, code_version
from invqp.sim.campaign.fuzz.plant import PLANTS
from invqp.sim.campaign.fuzz.report import dumps
from invqp.sim.campaign.fuzz.robots import parse_robots
from invqp.sim.campaign.fuzz.scene import draw_scene
from invqp.sim.campaign.fuzz.scene_file import write_scene
from invqp.sim.campaign.fuzz.world import Draft

DEFAULT_DURATION = 6.0  # [s]
#: a joint faster than this has run away (the first one names the divergence) [rad/s]
RUNAWAY_SPEED = 10.0
FUZZ_FILE = "fuzz.json"
RUNS_FILE = "fuzz.runs.jsonl"  # the runs as they finish (a restarted campaign reuses them)


# -- the campaign ---------------------------------------------------------------------------


def _check(
    samples: int,
    seed: int,
    plant: str,
    supervisor: str,
    engine: str,
    workers: int | None,
    duration: float,
) -> int:
    if int(samples) != samples or samples < 1:
        raise InvalidInput("--samples", samples, "an integer >= 1")
    if int(seed) != seed or seed < 0:
        raise InvalidInput("--seed", seed, "an integer >= 0")
    if plant not in (*PLANTS, "both"):
        raise InvalidInput("--plant", plant, "ideal, realistic or both")
    if supervisor not in (*SUPERVISED, "both"):
        raise InvalidInput("--supervisor", supervisor, "plain, augmented or both")
    if engine not in ENGINES:
        raise InvalidInput("--engine", engine, f"one of {', '.join(ENGINES)}")
    workers = (os.cpu_count() or 1) if workers is None else workers
    if int(workers) != workers or workers < 1:
        raise InvalidInput("--workers", workers, "an integer >= 1")
    if not (math.isfinite(duration) and duration > 0):
        raise InvalidInput("--duration", duration, "a simulated time > 0 [s]")
    return int(workers)


def _header(seed: int, index: int, draft: Draft, options: Mapping[str, Any]) -> str:
    return (
        f"Drawn by invqp fuzz --seed {seed} (sample {index}, attempt {draft.features['attempt']},"
        f" draw seed {draft.seed}).\n"
        f"Options: robots {','.join(options['robots'])}, plant {options['plant']}, "
        f"duration {options['duration']} s.\n"
        f"Reproduce a run: invqp run <this file> --supervisor none|plain|augmented"
    )


def _write(folder: Path, seed: int, index: int, draft: Draft, options: Mapping[str, Any]) -> Path:
    """Write a draft as folder/NNNN.toml, replacing the files of an earlier attempt."""
    for old in folder.glob(f"{index:04d}_*.obj"):
        old.unlink()
    return write_scene(draft, folder, _header(seed, index, draft, options))


def fuzz(
    samples: int,
    out: str | Path,
    seed: int = 0,
    robots: str | Sequence[str] | None = None,
    plant: str = "both",
    supervisor: str = "both",
    engine: str = "local",
    workers: int | None = None,
    duration: float = DEFAULT_DURATION,
    progress: bool = True,
    diagnose: bool = True,
) -> dict[str, Any]:
    """Draw `samples` scenes, run each unsupervised and supervised, classify, and write
    OUT/fuzz.json and OUT/scenes/.

    Args:
        samples: number of scenes N (>= 1).
        out: output folder (made if missing).
        seed: the campaign's seed S (>= 0).
        robots: short names to draw from (a comma-separated string or names; None: all,
            `invqp.sim.campaign.fuzz.robots.ROBOTS`).
        plant: "ideal", "realistic" or "both" (drawn per sample).
        supervisor: "plain", "augmented" or "both" (the unsupervised run is always made).
        engine: "local" (process pool) or "ray" (a local Ray with `workers` CPUs).
        workers: parallel processes (default: this machine's CPUs).
        duration: simulated time of every run [s].
        progress: a progress bar on a terminal.
        diagnose: rerun each supervisor-made divergence here to name the joint that ran
            away first (`runaway`).

    Every finished run is also appended to OUT/fuzz.runs.jsonl; a campaign started again
    in the same folder with the same code and options reuses the runs recorded there (an
    interrupted campaign resumes).

    Returns:
        the content of fuzz.json.
    """
    names = parse_robots(robots if robots is None or isinstance(robots, str) else ",".join(robots))
    workers = _check(samples, seed, plant, supervisor, engine, workers, duration)
    plants = PLANTS if plant == "both" else (plant,)
    kinds = SUPERVISED if supervisor == "both" else (supervisor,)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InvalidInput("--out", str(out), "an output folder, not an existing file")
    folder = out / "scenes"
    folder.mkdir(parents=True, exist_ok=True)
    # the code the runs use: imported now (the diagnosis reruns here at the end), and the
    # commit it is, for the record
    import invqp.scene.build
    import invqp.sim.runner  # noqa: F401

    options = {
        "robots": list(names),
        "plant": plant,
        "supervisor": supervisor,
        "duration": float(duration),
        "engine": engine,
        "workers": workers,
        **code_version(),
    }
    drafts: dict[int, Draft] = {}
    paths: dict[int, Path] = {}
    runs: dict[int, dict[str, Any]] = {}
    pending = list(range(samples))
    journal = RunJournal(out / RUNS_FILE, options)
    bar = progress_bar(samples * (1 + len(kinds)), f"fuzz seed {seed}", progress)
    start = time.perf_counter()
    try:
        for attempt in range(MAX_ATTEMPTS):
            if not pending:
                break
            tasks: list[SampleTask] = []
            owner: dict[int, tuple[int, str, str]] = {}
            for i in pending:
                draft = draw_scene(seed, i, attempt, names, plants, duration)
                drafts[i], paths[i] = draft, _write(folder, seed, i, draft, options)
                text = paths[i].read_text(encoding="utf-8")
                digest = hashlib.sha256(text.encode()).hexdigest()
                base = tomllib.loads(text)
                runs[i] = {}
                for kind in ("none", *kinds):
                    known = journal.get(digest, kind)
                    if known is not None:  # run by an interrupted campaign of the same code
                        runs[i][kind] = known
                        continue
                    owner[len(tasks)] = (i, kind, digest)
                    tasks.append(SampleTask(str(paths[i]), base, len(tasks), draft.seed, {}, kind))
            if bar is not None:
                bar.total += len(tasks) - (0 if attempt else samples * (1 + len(kinds)))
                bar.refresh()

            def done(
                record: dict[str, Any], owner: dict[int, tuple[int, str, str]] = owner
            ) -> None:
                i, kind, digest = owner[int(record["index"])]
                runs[i][kind] = record.get("metrics") or {"error": str(record.get("error"))}
                journal.add(digest, kind, runs[i][kind])
                if bar is not None:
                    bar.update(1)

            if tasks:
                _engine(engine, tasks, workers)(done)
            pending = [
                i
                for i in pending
                if "error" not in runs[i]["none"]
                and runs[i]["none"].get("diverged_at_s") is not None
            ]
    finally:
        if bar is not None:
            bar.close()
        journal.close()
    wall = time.perf_counter() - start
    records = [_sample(i, drafts[i], paths[i], runs[i], out) for i in range(samples)]
    if diagnose:
        for r in records:
            for kind, cls in r["class"].items():
                if cls == "supervisor_diverged":
                    r.setdefault("diagnosis", {})[kind] = runaway(paths[r["index"]], kind)
    report = {
        "seed": int(seed),
        "samples": records,
        "counts": counts(records),
        "options": options,
        "wall_time_s": wall,
    }
    (out / FUZZ_FILE).write_text(dumps(report))
    return report


def _engine(
    engine: str, tasks: Sequence[SampleTask], workers: int
) -> Callable[[Callable[[dict[str, Any]], None]], Any]:
    if engine == "local":
        return lambda done: run_local(tasks, workers, done)
    return lambda done: run_ray(tasks, workers, None, done)


def _sample(
    index: int, draft: Draft, path: Path, runs: dict[str, Any], out: Path
) -> dict[str, Any]:
    """The fuzz.json record of one sample."""
    kinds = constraint_kinds(draft.tables)
    ordered = {k: runs[k] for k in ("none", *SUPERVISED) if k in runs}
    classes = {k: classify(runs.get("none"), ordered[k], kinds) for k in SUPERVISED if k in runs}
    record: dict[str, Any] = {
        "index": index,
        "seed": draft.seed,
        "robot": draft.robot,
        "plant": draft.plant,
        "scene": path.relative_to(out).as_posix(),
        "runs": ordered,
        "class": classes,
        "features": {**draft.features, "constraint_kinds": kinds},
    }
    violated = {k: broken(ordered[k], kinds) for k, c in classes.items() if c == "violated"}
    if violated:
        record["broken"] = violated
    return record


def runaway(scene_file: str | Path, kind: str) -> dict[str, Any]:
    """Rerun a diverged run and say what ran away: the first joint faster than
    `RUNAWAY_SPEED` (or the fastest at the end), when, and the rows active or relaxed in
    the last 0.1 s before."""
    # imported here: the runner loads MuJoCo (`fuzz` imports it before its runs)
    from invqp.scene import load_scene
    from invqp.sim.runner import simulate

    scene = load_scene(scene_file)
    result = simulate(scene, kind, progress=False)
    log, names = result.log, result.row_names
    joints = scene.build_robot().joint_names
    dq = np.abs(np.asarray(log["dq"]))
    t = np.asarray(log["t"])
    if not len(t):
        return {"joint": None, "at_s": result.metrics.get("diverged_at_s")}
    fast = np.argwhere(dq > RUNAWAY_SPEED)
    k, j = (int(fast[0, 0]), int(fast[0, 1])) if len(fast) else (len(t) - 1, int(dq[-1].argmax()))
    recent = slice(max(0, len(t) - int(0.1 * scene.control_rate)), len(t))
    active = np.asarray(log["active"])[recent].any(axis=0)
    slack = np.asarray(log["slack"])[recent].max(axis=0) if len(names) else np.zeros(0)
    return {
        "joint": joints[j],
        "joint_index": j,
        "at_s": float(t[k]),
        "speed": float(dq[k, j]),
        "diverged_at_s": result.metrics.get("diverged_at_s"),
        "active_rows": [names[i] for i in np.nonzero(active)[0]][:12],
        "relaxed_rows": [names[i] for i in np.nonzero(slack > 1e-9)[0]][:12],
    }


__all__ = [
    "DEFAULT_DURATION",
    "FUZZ_FILE",
    "RUNAWAY_SPEED",
    "RUNS_FILE",
    "fuzz",
    "runaway",
]
