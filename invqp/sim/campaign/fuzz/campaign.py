"""Scene fuzzing (`invqp fuzz`): whole scenes drawn from a seed, each run unsupervised, plain
and augmented, and every supervised run classified (docs/reliability.md).

Sample i of a campaign with seed S is drawn by `invqp.sim.campaign.fuzz_scene.draw_scene` from
(S, i) alone (robot, safety bodies, obstacles and their motion, constraints, nominal
controller, plant and estimation) and written as DIR/scenes/NNNN.toml: ``invqp run
DIR/scenes/NNNN.toml --supervisor KIND`` reproduces its metrics exactly (all but the
wall-clock figures). The runs go through the sweep's engines (`invqp.sim.campaign.sweep`: a local
process pool or Ray), one task per (sample, supervisor). A sample whose nominal controller
diverges on its own is redrawn (attempt 1, 2; `MAX_ATTEMPTS` in all) and, if it still
diverges, classified ``nominal_unstable``.

Classes of a supervised run (`classify`), the first that applies:

* ``crashed``: the run raised (the error text is kept in place of its metrics);
* ``nominal_unstable``: the unsupervised run diverged;
* ``supervisor_diverged``: the supervised run diverged and the unsupervised one did not;
* ``stopped``: the fail-safe stop was triggered (``stopped_at_s`` set);
* ``violated``: a distance or self-collision constraint broken by more than 1 mm, a joint
  speed more than 0.05 rad/s over its limit, or a torque limit exceeded (`TOLERANCES`);
* ``relaxed``: some cycle relaxed the constraints (``relaxed_cycles`` > 0);
* ``ok``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
import tomllib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from invqp.exceptions import InvalidInput
from invqp.sim.campaign.fuzz_robots import ROBOTS, parse_robots
from invqp.sim.campaign.fuzz_scene import PLANTS, Draft, draw_scene, write_scene
from invqp.sim.campaign.sweep import ENGINES, SampleTask, _bar, _run_local, _run_ray

SUPERVISED = ("plain", "augmented")
CLASSES = (
    "ok",
    "relaxed",
    "violated",
    "stopped",
    "supervisor_diverged",
    "nominal_unstable",
    "crashed",
)
#: a class that makes `invqp fuzz` exit 3
FAILING = ("supervisor_diverged", "crashed")
MAX_ATTEMPTS = 3
DEFAULT_DURATION = 6.0  # [s]
#: largest tolerated violation per constraint kind, in its unit (m, rad/s, Nm)
TOLERANCES = {
    "distance": 1e-3,
    "self_collision": 1e-3,
    "joint_velocity": 0.05,
    "torque": 1e-6,
}
#: a joint faster than this has run away (the first one names the divergence) [rad/s]
RUNAWAY_SPEED = 10.0
FUZZ_FILE = "fuzz.json"
RUNS_FILE = "fuzz.runs.jsonl"  # the runs as they finish (a restarted campaign reuses them)


# -- classes --------------------------------------------------------------------------------


#: constraints the supervisor adds itself (invqp.Supervisor's drive_limits) and their kinds
DRIVE_LIMITS = {"drive_torque": "torque", "drive_torque_rate": "torque_rate"}


def constraint_kinds(tables: Mapping[str, Any]) -> dict[str, str]:
    """{constraint name: type} of a scene's tables (names default to the type), with the
    drive limits the supervisor adds (`DRIVE_LIMITS`)."""
    out: dict[str, str] = dict(DRIVE_LIMITS)
    for i, c in enumerate(tables.get("constraints", [])):
        out[str(c.get("name", f"{c['type']}_{i}"))] = str(c["type"])
    return out


def broken(metrics: Mapping[str, Any], kinds: Mapping[str, str]) -> dict[str, float]:
    """{constraint name: violation} of the constraints broken beyond `TOLERANCES`."""
    out = {}
    for name, value in (metrics.get("violations") or {}).items():
        tol = TOLERANCES.get(kinds.get(name, ""))
        if tol is not None and value is not None and float(value) > tol:
            out[name] = float(value)
    return out


def classify(
    none: Mapping[str, Any] | None,
    run: Mapping[str, Any] | None,
    kinds: Mapping[str, str],
) -> str:
    """The class of a supervised run (see the module docstring).

    Args:
        none: the unsupervised run's metrics (None or {"error": …} when it raised).
        run: the supervised run's metrics (None or {"error": …} when it raised).
        kinds: {constraint name: type} of the scene.
    """
    if not run or "error" in run:
        return "crashed"
    if none and "error" not in none and none.get("diverged_at_s") is not None:
        return "nominal_unstable"
    if run.get("diverged_at_s") is not None:
        return "supervisor_diverged"
    if run.get("stopped_at_s") is not None:
        return "stopped"
    if broken(run, kinds):
        return "violated"
    if (run.get("relaxed_cycles") or 0) > 0:
        return "relaxed"
    return "ok"


def _zero() -> dict[str, int]:
    return dict.fromkeys(CLASSES, 0)


def counts(samples: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Class counts per robot × plant × supervisor, per supervisor, per robot (supervisor
    divergences), in total, and how many unsupervised runs broke a constraint."""
    by: dict[str, dict[str, dict[str, dict[str, int]]]] = {}
    per_sup = {k: _zero() for k in SUPERVISED}
    total = _zero()
    diverged_by_robot: dict[str, int] = {}
    hits = unsupervised = 0
    for s in samples:
        none = s["runs"].get("none") or {}
        if "error" not in none and none.get("diverged_at_s") is None:
            unsupervised += 1
            hits += any((v or 0.0) > 1e-6 for v in (none.get("violations") or {}).values())
        diverged_by_robot.setdefault(s["robot"], 0)
        for kind, cls in s["class"].items():
            group = by.setdefault(s["robot"], {}).setdefault(s["plant"], {})
            group.setdefault(kind, _zero())[cls] += 1
            per_sup[kind][cls] += 1
            total[cls] += 1
            diverged_by_robot[s["robot"]] += cls == "supervisor_diverged"
    per_sup = {k: v for k, v in per_sup.items() if sum(v.values())}
    return {
        "by_robot": by,
        "by_supervisor": per_sup,
        "total": total,
        "runs": sum(total.values()),
        "supervisor_diverged_by_robot": diverged_by_robot,
        "nominal_hits": {"count": hits, "of": unsupervised},
    }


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
            `invqp.sim.campaign.fuzz_robots.ROBOTS`).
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
    journal = _Journal(out / RUNS_FILE, options)
    bar = _bar(samples * (1 + len(kinds)), f"fuzz seed {seed}", progress)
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


class _Journal:
    """DIR/fuzz.runs.jsonl: every finished run as it arrives, keyed by its scene file's
    sha256 and the supervisor, so that a campaign that was interrupted (a killed process, a
    lost Ray cluster) restarts where it stopped. Only runs of the same code (the same
    invqp/ folder, `code_version`) and the same duration are reused."""

    def __init__(self, path: Path, options: Mapping[str, Any]) -> None:
        self.key = json.dumps(
            {k: options.get(k) for k in ("tree", "diff", "duration")}, sort_keys=True
        )
        self.known: dict[tuple[str, str], dict[str, Any]] = {}
        if path.is_file():
            for line in path.read_text(encoding="utf-8").splitlines():
                try:
                    entry = json.loads(line)
                except json.JSONDecodeError:  # a line cut by the interruption
                    continue
                if entry.get("code") == self.key:
                    self.known[(entry["scene_sha256"], entry["supervisor"])] = entry["metrics"]
        self.file = path.open("a", encoding="utf-8")

    def get(self, digest: str, kind: str) -> dict[str, Any] | None:
        return self.known.get((digest, kind))

    def add(self, digest: str, kind: str, metrics: Mapping[str, Any]) -> None:
        entry = {"scene_sha256": digest, "supervisor": kind, "code": self.key, "metrics": metrics}
        self.file.write(json.dumps(entry, separators=(",", ":")) + "\n")
        self.file.flush()

    def close(self) -> None:
        self.file.close()


def code_version() -> dict[str, Any]:
    """{"commit": the git commit of the invqp source, "tree": the hash of its invqp/ folder
    there, "modified": the files changed under invqp/ since, "diff": the sha256 of those
    changes} (empty when it is not a git checkout)."""
    import subprocess

    root = Path(__file__).resolve().parents[3]

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", "-C", str(root), *args],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout

    try:
        commit, tree = git("rev-parse", "HEAD", "HEAD:invqp").split()
        status = git("status", "--porcelain", "--untracked-files=no", "--", "invqp")
        diff = git("diff", "HEAD", "--", "invqp")
    except (OSError, ValueError, subprocess.SubprocessError):
        return {}
    return {
        "commit": commit,
        "tree": tree,
        "modified": [ln[3:] for ln in status.splitlines()],
        "diff": hashlib.sha256(diff.encode()).hexdigest(),
    }


def dumps(report: Mapping[str, Any]) -> str:
    """fuzz.json's text: JSON with one sample per line."""
    head = {k: v for k, v in report.items() if k != "samples"}
    samples = ",\n".join(json.dumps(s, separators=(",", ":")) for s in report["samples"])
    rest = json.dumps(head, indent=1)[1:]  # the other keys, after "samples"
    return f'{{"samples": [\n{samples}\n],{rest}\n'


def _engine(
    engine: str, tasks: Sequence[SampleTask], workers: int
) -> Callable[[Callable[[dict[str, Any]], None]], Any]:
    if engine == "local":
        return lambda done: _run_local(tasks, workers, done)
    return lambda done: _run_ray(tasks, workers, None, done)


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


# -- the table ------------------------------------------------------------------------------

_SHORT = {
    "ok": "ok",
    "relaxed": "relax",
    "violated": "viol",
    "stopped": "stop",
    "supervisor_diverged": "s-div",
    "nominal_unstable": "n-uns",
    "crashed": "crash",
}


def table(report: Mapping[str, Any]) -> str:
    """One line per robot × plant × supervisor: the class counts and the worst distance
    violation with its sample (diverged runs included: their violation is until then)."""
    head = f"{'robot':<7} {'plant':<9} {'supervisor':<10} {'runs':>4} " + " ".join(
        f"{_SHORT[c]:>5}" for c in CLASSES
    )
    lines = [head + "  worst distance [mm] (sample)"]
    groups: dict[tuple[str, str, str], list[tuple[str, float | None, int]]] = {}
    for s in report["samples"]:
        for kind, cls in s["class"].items():
            m = s["runs"].get(kind) or {}
            v = m.get("max_violation_m") if "error" not in m else None
            groups.setdefault((s["robot"], s["plant"], kind), []).append((cls, v, s["index"]))
    order = {name: i for i, name in enumerate(ROBOTS)}
    for key in sorted(groups, key=lambda g: (order.get(g[0], 99), g[1], g[2])):
        rows = groups[key]
        n = {c: sum(cls == c for cls, _, _ in rows) for c in CLASSES}
        values = [(v, i) for cls, v, i in rows if v is not None and cls != "nominal_unstable"]
        worst = max(values, default=None)
        text = "-" if worst is None else f"{max(worst[0], 0.0) * 1e3:.3f} ({worst[1]})"
        lines.append(
            f"{key[0]:<7} {key[1]:<9} {key[2]:<10} {len(rows):>4} "
            + " ".join(f"{n[c]:>5}" for c in CLASSES)
            + f"  {text}"
        )
    total = report["counts"]["total"]
    lines.append(
        f"{'total':<7} {'':<9} {'':<10} {report['counts']['runs']:>4} "
        + " ".join(f"{total[c]:>5}" for c in CLASSES)
    )
    hits = report["counts"]["nominal_hits"]
    lines.append(f"the nominal alone broke a constraint in {hits['count']} of {hits['of']} samples")
    return "\n".join(lines)


def _runs(report: Mapping[str, Any]) -> list[tuple[Mapping[str, Any], str, str]]:
    """(sample, supervisor, class) of every supervised run."""
    return [(s, k, c) for s in report["samples"] for k, c in s["class"].items()]


def _what(sample: Mapping[str, Any], kind: str, cls: str) -> str:
    """What a run hit, in a few words."""
    m = sample["runs"].get(kind) or {}
    if cls == "crashed":
        return f"raised: {str(m.get('error'))[:160]}"
    if cls == "supervisor_diverged":
        d = (sample.get("diagnosis") or {}).get(kind) or {}
        text = f"diverged at {m.get('diverged_at_s')} s"
        if d.get("joint"):
            text += f"; {d['joint']} ran away first ({d['speed']:.3g} rad/s at {d['at_s']:.3f} s)"
        if d.get("relaxed_rows"):
            text += f"; relaxed before: {', '.join(d['relaxed_rows'][:3])}"
        if m.get("stop_reason"):
            text += f"; stop first: {m['stop_reason']}"
        return text
    if cls == "stopped":
        return f"stopped at {m.get('stopped_at_s')} s: {m.get('stop_reason')}"
    broke = (sample.get("broken") or {}).get(kind) or {}
    return ", ".join(f"{k} {v:.4g}" for k, v in broke.items()) or f"{cls}"


def _scene_text(sample: Mapping[str, Any]) -> str:
    f = sample.get("features") or {}
    obstacles = ", ".join(
        f"{o['shape']}/{o['motion']}" + (f"→{o['aim']}" if o["aim"] != "none" else "")
        for o in f.get("obstacles", [])
    )
    kinds = ", ".join(k for k in f.get("constraints", []) if k != "distance")
    return f"{f.get('controller', '?')}; {obstacles}; +{kinds or 'distance only'}"


def markdown(report: Mapping[str, Any], worst: int = 10) -> str:
    """The campaign's report as Markdown (docs/reliability.md): counts per robot × plant ×
    supervisor, the issue's targets, every supervisor-made divergence, crash and stop, and
    the `worst` largest distance violations of the other runs."""
    c = report["counts"]
    o = report.get("options", {})
    lines = [
        f"Campaign: seed {report['seed']}, {len(report['samples'])} scenes, "
        f"{o.get('duration', '?')} s each, plant {o.get('plant', '?')}, robots "
        f"{', '.join(o.get('robots', []))}"
        + (f", at commit {o['commit'][:9]}" if o.get("commit") else "")
        + (" with local changes to " + ", ".join(o["modified"]) if o.get("modified") else "")
        + f"; {c['runs']} supervised runs. The nominal alone "
        f"broke a constraint in {c['nominal_hits']['count']} of {c['nominal_hits']['of']} "
        "scenes.",
        "",
        "| robot | plant | supervisor | runs | "
        + " | ".join(CLASSES)
        + " | worst distance [mm] (sample) |",
        "|---|---|---|---:|" + "---:|" * len(CLASSES) + "---|",
    ]
    for row in table(report).splitlines()[1:-2]:
        robot, plant, kind, n_runs, *rest = row.split()
        counts_, worst_text = rest[: len(CLASSES)], " ".join(rest[len(CLASSES) :])
        cells = [robot, plant, kind, n_runs, *counts_, worst_text]
        lines.append("| " + " | ".join(cells) + " |")
    total = c["total"]
    cells = ["**total**", "", "", f"**{c['runs']}**", *(f"**{total[k]}**" for k in CLASSES), ""]
    lines.append("| " + " | ".join(cells) + " |")
    runs = _runs(report)
    judged = [(s, k, cl) for s, k, cl in runs if cl not in ("nominal_unstable", "crashed")]
    dist = [
        (max(0.0, float(s["runs"][k].get("max_violation_m") or 0.0)), s["index"], k)
        for s, k, _ in judged
    ]
    within = sum(v <= 1e-3 for v, _, _ in dist)
    top = max(dist, default=(0.0, None, None))
    speed = torque = 0
    for s, k, _ in judged:
        kinds = s.get("features", {}).get("constraint_kinds", {})
        for name, v in (s["runs"][k].get("violations") or {}).items():
            speed += kinds.get(name) == "joint_velocity" and (v or 0) > TOLERANCES["joint_velocity"]
            torque += kinds.get(name) == "torque" and (v or 0) > TOLERANCES["torque"]
    diverged = [r for r in runs if r[2] == "supervisor_diverged"]
    by_robot = c["supervisor_diverged_by_robot"]
    lines += [
        "",
        "Against the targets of issue 14 (over the runs whose nominal was stable and that "
        "did not raise; a diverged or stopped run counts with its violation until then):",
        "",
        f"* supervisor-made divergences: **{len(diverged)}** of {c['runs']} runs "
        f"(per robot: {', '.join(f'{r} {n}' for r, n in by_robot.items())});",
        f"* distance ≤ 1 mm: {within} of {len(dist)} runs "
        f"({100.0 * within / max(len(dist), 1):.1f} %); above 3 mm: "
        f"{sum(v > 3e-3 for v, _, _ in dist)}; worst {top[0] * 1e3:.2f} mm "
        f"(sample {top[1]}, {top[2]});",
        f"* a joint speed more than 0.05 rad/s over its limit: {speed} runs; a torque limit "
        f"exceeded: {torque} runs;",
        f"* fail-safe stops: {total['stopped']}; crashes: {total['crashed']}; nominal "
        f"unstable after {MAX_ATTEMPTS} draws: {total['nominal_unstable'] // 2 or 0} scenes.",
        "",
        "| sample | seed | robot | plant | supervisor | class | what | scene |",
        "|---:|---:|---|---|---|---|---|---|",
    ]
    order = {"crashed": 0, "supervisor_diverged": 1, "stopped": 2}
    listed = sorted(
        (r for r in runs if r[2] in order), key=lambda r: (order[r[2]], r[0]["index"], r[1])
    )
    others = sorted(
        (r for r in judged if r[2] not in order),
        key=lambda r: -float(r[0]["runs"][r[1]].get("max_violation_m") or 0.0),
    )[:worst]
    for s, k, cl in [*listed, *others]:
        lines.append(
            f"| {s['index']} | {s['seed']} | {s['robot']} | {s['plant']} | {k} | {cl} | "
            f"{_what(s, k, cl)} | {_scene_text(s)} |".replace("|  |", "| |")
        )
    return "\n".join(lines) + "\n"


def failing(report: Mapping[str, Any]) -> list[tuple[int, str, str]]:
    """(index, supervisor, class) of every run in a `FAILING` class."""
    return [
        (int(s["index"]), kind, cls)
        for s in report["samples"]
        for kind, cls in s["class"].items()
        if cls in FAILING
    ]


__all__ = [
    "CLASSES",
    "DEFAULT_DURATION",
    "FAILING",
    "MAX_ATTEMPTS",
    "SUPERVISED",
    "TOLERANCES",
    "broken",
    "classify",
    "constraint_kinds",
    "counts",
    "dumps",
    "failing",
    "fuzz",
    "markdown",
    "runaway",
    "table",
]


def _main(argv: Sequence[str] | None = None) -> int:
    """``python -m invqp.sim.campaign.fuzz FUZZ.json``: print the campaign's Markdown report."""
    import sys

    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 1:
        print("usage: python -m invqp.sim.campaign.fuzz FUZZ.json", file=sys.stderr)
        return 2
    print(markdown(json.loads(Path(args[0]).read_text(encoding="utf-8"))), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
