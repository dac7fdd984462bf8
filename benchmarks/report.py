"""Regenerate docs/performance.md from the benchmarks' JSON.

Reads docs/cycle_benchmark.json (`cycle.py --json --floor`), and when present
docs/startup.json (`startup.py`) and docs/memory.json (`memory.py`); writes the ratio table,
the targets of issue 7 (met / missed), the start-up and memory figures, and the plot
docs/cycle_vs_constraints.png (time against constraint count, log-log). Everything from
the "## History" heading of docs/performance.md on is hand-written and kept as it is.

    python benchmarks/report.py
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
HISTORY = "## History"
# OSCBF (JAX, torque-level CBF filter on a 7-DoF Franka) on this kind of machine, as
# multiples of the lean floor measured in the same session (issue 7): rows → ratio
OSCBF = {10: 2.0, 420: 14.0, 1071: 47.0}
LINEAR_R2 = 0.98  # R² of the 100–1000 fit that counts as linear growth [-]


def cycles_of(records: Sequence[dict]) -> list[dict]:
    """The per-configuration records (older files have no "kind": all are cycles)."""
    return [r for r in records if r.get("kind", "cycle") == "cycle"]


def floor_of(records: Sequence[dict]) -> dict | None:
    """The floor record, if the run had --floor."""
    return next((r for r in records if r.get("kind") == "floor"), None)


def ratios(record: dict, floor: dict | None) -> tuple[float | None, float | None]:
    """(median, p99) of a record as multiples of the floor's: measured alongside the record
    (its own floor blocks) when present, else against the run's pooled floor."""
    if "ratio_median" in record:
        return record["ratio_median"], record["ratio_p99"]
    if floor is None:
        return None, None
    return record["median_us"] / floor["median_us"], record["p99_us"] / floor["p99_us"]


def _x(value: float | None) -> str:
    """A ratio as text ("–" when unknown)."""
    return "–" if value is None else f"{value:.2f}"


def _us(value: float | None) -> str:
    """A time [µs] as text ("–" when unknown)."""
    return "–" if value is None else f"{value:.0f}"


def ratio_table(records: Sequence[dict]) -> str:
    """The Markdown table of every cycle record with its ratios to the floor."""
    floor = floor_of(records)
    lines = [
        "| supervisor | backend | observer | constraints | layout | median [µs] | p99 [µs] "
        "| × floor median | × floor p99 | CPU p99 [µs] | × floor CPU p99 | active share |",
        "|---|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    order = {"plain": 0, "augmented": 1}
    rows = sorted(
        cycles_of(records),
        key=lambda r: (
            r["backend"],
            r["observer"] != "none",
            r["observer"],
            order.get(r["supervisor"], 2),
            r["constraints"],
            r.get("layout", ""),
        ),
    )
    for r in rows:
        m, p = ratios(r, floor)
        lines.append(
            f"| {r['supervisor']} | {r['backend']} | {r['observer']} | {r['constraints']} "
            f"| {r.get('layout', '')} | {r['median_us']:.0f} | {r['p99_us']:.0f} "
            f"| {_x(m)} | {_x(p)} | {_us(r.get('cpu_p99_us'))} | {_x(r.get('ratio_cpu_p99'))} "
            f"| {r.get('active_fraction', float('nan')):.2f} |"
        )
    return "\n".join(lines)


def _judge(values: list[tuple[str, float | None]], limit: float) -> tuple[str, str]:
    """("met" | "missed" | "not measured", the values as text) of ratios against a limit."""
    known = [(k, v) for k, v in values if v is not None]
    if not known:
        return "not measured", "–"
    text = ", ".join(f"{k}: {v:.2f}×" for k, v in known)
    return ("met" if all(v <= limit for _, v in known) else "missed"), text


def targets(
    records: Sequence[dict], startup: Sequence[dict] | None, memory: dict | None
) -> list[tuple[str, str, str]]:
    """(target, status, measured) for each target of issue 7 the benchmarks measure."""
    floor = floor_of(records)
    aug = [r for r in cycles_of(records) if r["supervisor"] == "augmented"]
    aug = [r for r in aug if r["observer"] == "none" and r.get("bodies", "sphere") == "sphere"]

    def picked(n: int, which: int) -> list[tuple[str, float | None]]:
        return [
            (f"{r['backend']} {r.get('layout', n)}", ratios(r, floor)[which])
            for r in aug
            if r["constraints"] == n
        ]

    out = []
    status, text = _judge(picked(10, 0), 1.5)
    out.append(("augmented, 10 constraints: median ≤ 1.5× the floor's", status, text))
    status, text = _judge(picked(10, 1), 2.0)
    cpu = [
        (f"{r['backend']} {r.get('layout', 10)}", r["ratio_cpu_p99"])
        for r in aug
        if r["constraints"] == 10 and "ratio_cpu_p99" in r
    ]
    if cpu:
        cpu_status, cpu_text = _judge(cpu, 2.0)
        text += f"; of CPU times (without preemption): {cpu_text} ({cpu_status})"
    out.append(("augmented, 10 constraints: p99 ≤ 2× the floor's p99", status, text))
    status, text = _judge(picked(420, 0), 7.0)
    out.append(("augmented, 420 constraints: median ≤ 7× the floor's", status, text))
    fits = [
        f
        for f in records
        if f.get("kind") == "linear_fit"
        and f["supervisor"] == "augmented"
        and f["observer"] == "none"
    ]
    if fits:
        ok = all(f["r2"] >= LINEAR_R2 for f in fits)
        text = ", ".join(
            f"{f['backend']}: {f['slope_us_per_constraint']:.2f} µs/constraint, R² {f['r2']:.3f}"
            for f in fits
        )
        out.append(
            (
                f"augmented: linear growth from 100 to 1000 (R² ≥ {LINEAR_R2})",
                "met" if ok else "missed",
                text,
            )
        )
    else:
        out.append(("augmented: linear growth from 100 to 1000", "not measured", "–"))
    runs = [r for r in startup or [] if r.get("kind") == "cli_run"]
    if runs:
        ok = all(r["real_time_factor"] >= 10 for r in runs)
        text = ", ".join(
            f"{r['supervisor']}: {r['real_time_factor']:.1f}× ({r['duration_s']:g} s in "
            f"{r['wall_s']:.1f} s)"
            for r in runs
        )
        out.append(
            (
                "`invqp run scenes/paper_lwr4.toml` ≥ 10× faster than real time",
                "met" if ok else "missed",
                text,
            )
        )
    else:
        out.append(("`invqp run scenes/paper_lwr4.toml` ≥ 10× real time", "not measured", "–"))
    first = [r for r in startup or [] if r.get("kind") == "first_cycle"]
    if first:
        ok = all(r["total_s"] <= 2.0 for r in first)
        text = ", ".join(f"{r['supervisor']}: {r['total_s']:.2f} s" for r in first)
        out.append(("import plus first cycle ≤ 2 s", "met" if ok else "missed", text))
    else:
        out.append(("import plus first cycle ≤ 2 s", "not measured", "–"))
    if memory is None:
        out.append(("memory flat over 10⁶ cycles", "not measured", "–"))
    else:
        text = (
            f"{memory['slope_bytes_per_cycle']:.3g} B/cycle over {memory['cycles']} cycles "
            f"(RSS {memory['rss_start_bytes'] / 1e6:.0f} → {memory['rss_end_bytes'] / 1e6:.0f} MB)"
        )
        if memory["cycles"] < 1_000_000:
            status = f"not measured at 10⁶ cycles ({'flat' if memory['flat'] else 'growing'})"
        else:
            status = "met" if memory["flat"] else "missed"
        out.append(("memory flat over 10⁶ cycles", status, text))
    return out


def targets_table(rows: Sequence[tuple[str, str, str]]) -> str:
    """The targets as a Markdown table."""
    lines = ["| target | status | measured |", "|---|---|---|"]
    lines += [f"| {t} | **{s}** | {m} |" for t, s, m in rows]
    return "\n".join(lines)


def startup_table(startup: Sequence[dict]) -> str:
    """Start-up and real-time-factor records as Markdown."""
    lines = [
        "| supervisor | import [s] | build [s] | first cycle [ms] | total [s] | process [s] |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for r in startup:
        if r.get("kind") == "first_cycle":
            lines.append(
                f"| {r['supervisor']} | {r['import_s']:.2f} | {r['build_s']:.3f} "
                f"| {r['first_cycle_s'] * 1e3:.1f} | {r['total_s']:.2f} "
                f"| {r['process_wall_s']:.2f} |"
            )
    lines += [
        "",
        "| what | supervisor | simulated [s] | wall [s] | real-time factor |",
        "|---|---|---:|---:|---:|",
    ]
    names = {"cli_run": "`invqp run` (whole command)", "simulate": "`simulate` alone"}
    for r in startup:
        if r.get("kind") in names:
            lines.append(
                f"| {names[r['kind']]} | {r['supervisor']} | {r['duration_s']:g} "
                f"| {r['wall_s']:.2f} | {r['real_time_factor']:.1f} |"
            )
    return "\n".join(lines)


def plot(records: Sequence[dict], path: Path) -> None:
    """Median cycle time against constraint count (log-log), observer off: one line per
    supervisor and backend, the floor and OSCBF scaled to this run's floor."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    styles = {"plain": "o--", "augmented": "s-"}
    groups: dict[tuple[str, str], dict[int, list[float]]] = {}
    for r in cycles_of(records):
        if r["observer"] == "none" and r.get("bodies", "sphere") == "sphere":
            key = (r["supervisor"], r["backend"])
            groups.setdefault(key, {}).setdefault(r["constraints"], []).append(r["median_us"])
    for (sup, backend), by_n in sorted(groups.items()):
        n = sorted(by_n)
        y = [sum(by_n[k]) / len(by_n[k]) for k in n]
        ax.plot(n, y, styles.get(sup, "x-"), label=f"{sup}, {backend}")
    floor = floor_of(records)
    if floor is not None:
        f = floor["median_us"]
        ax.axhline(f, color="k", lw=1, label=f"lean plain floor (10 rows): {f:.0f} µs")
        n = sorted(OSCBF)
        ax.plot(n, [OSCBF[k] * f for k in n], "k^:", label="OSCBF (JAX), scaled to this floor")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("constraints (rows)")
    ax.set_ylabel("median cycle time [µs]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def breakdown_table(breakdown: dict) -> str:
    """Markdown table of benchmarks/breakdown.py's parts of one step."""
    lines = [
        f"`benchmarks/breakdown.py`: {breakdown['supervisor']}, {breakdown['layout']}, "
        f"daqp; mean step {breakdown['step_mean_us']:.0f} µs (median "
        f"{breakdown['step_median_us']:.0f} µs) with every part wrapped by a timer.",
        "",
        "| part | calls per cycle | µs per cycle | share |",
        "|---|---:|---:|---:|",
    ]
    lines += [
        f"| {p['part']} | {p['calls_per_cycle']:g} | {p['mean_us_per_cycle']:.1f} "
        f"| {100 * p['share']:.0f} % |"
        for p in breakdown["parts"]
    ]
    return "\n".join(lines)


def render(
    records: Sequence[dict],
    startup: Sequence[dict] | None = None,
    memory: dict | None = None,
    plot_name: str | None = "cycle_vs_constraints.png",
    history: str = "",
    breakdown: dict | None = None,
    scenes: Sequence[dict] | None = None,
) -> str:
    """The whole docs/performance.md text (`scenes`: the records of benchmarks/scenes.py)."""
    floor = floor_of(records)
    parts = [
        "# Supervisor performance",
        "",
        "<!-- Generated by benchmarks/report.py (`make bench`) from docs/cycle_benchmark.json,",
        "     docs/startup.json and docs/memory.json; edit only the History section. -->",
        "",
        "`benchmarks/cycle.py --json --floor`: KUKA LWR4+, Cartesian impedance with the paper",
        "scene's null-space terms, M⁻¹-weighted QP, closed loop at 500 Hz against a Pinocchio",
        "plant, obstacles (r = 0.15 m) sweeping past so that the constraints switch on and off;",
        "the whole `Supervisor.step` call timed with `time.perf_counter`, the garbage collector",
        "off while timing. The floor (`benchmarks/floor.py`) is a lean hand-written *plain*",
        "cycle: example-robot-data's Panda (7 DoF), 10 capsule–sphere distances with rows and",
        "drifts, one daqp QP; it runs in the same process in blocks interleaved with each",
        "record, and the ratios are each record's to the floor blocks around it. Absolute",
        "times are noise on this shared machine; compare ratios. On a loaded machine the",
        "wall-time p99 is mostly other processes' time slices (a preempted step shows",
        "2–5 ms of wall time and its usual CPU time): the CPU-time columns",
        "(`time.thread_time` per step) leave that out.",
        "",
    ]
    info = next((r for r in records if r.get("kind") == "run"), None)
    if info is not None:
        parts += [
            f"Run of {info['date']} on commit {info['commit']} (Python {info['python']}, "
            f"{info['cpus']} CPUs, load average {info['load_average'][0]:.2f} at the start;"
            f" `cycle.py {' '.join(info['argv'])}`).",
            "",
        ]
    if floor is not None:
        parts += [
            f"Floor of this run: median {floor['median_us']:.1f} µs, p99 "
            f"{floor['p99_us']:.1f} µs ({floor.get('cycles', '?')} cycles).",
            "",
        ]
    parts += ["## Targets of issue 7", "", targets_table(targets(records, startup, memory)), ""]
    parts += ["## Cycle time and ratio to the floor", "", ratio_table(records), ""]
    fits = [r for r in records if r.get("kind") == "linear_fit"]
    if fits:
        parts += [
            "Linear fits of the median against the constraint count (100 to 1000 rows):",
            "",
            "| supervisor | backend | observer | slope [µs/constraint] | intercept [µs] | R² |",
            "|---|---|---|---:|---:|---:|",
        ]
        parts += [
            f"| {f['supervisor']} | {f['backend']} | {f['observer']} "
            f"| {f['slope_us_per_constraint']:.3f} | {f['intercept_us']:.0f} | {f['r2']:.4f} |"
            for f in fits
        ]
        parts.append("")
    if plot_name:
        parts += [f"![median cycle time against constraints]({plot_name})", ""]
    if breakdown is not None:
        parts += [
            "## Where the time goes",
            "",
            "What each pass computes and which parts are compiled: docs/kernel.md.",
            "",
            breakdown_table(breakdown),
            "",
        ]
    if scenes:
        import scenes as scene_bench  # benchmarks/scenes.py, beside this file

        parts += [
            "## Real scenes (issue 16)",
            "",
            "`benchmarks/scenes.py --json --floor` (docs/scene_benchmarks.json): the supervisor",
            "step of every bundled scene and of fuzzed scenes of each robot, plain and",
            "augmented, ideal and realistic plants, with the floor in the same run",
            "([scene_benchmarks.md](scene_benchmarks.md) has the same table).",
            "",
            scene_bench.markdown(scenes),
            "",
        ]
    if startup:
        parts += [
            "## Start-up and real-time factor",
            "",
            "`benchmarks/startup.py`: import, scene load and supervisor build, and the first",
            "`step` of scenes/paper_lwr4.toml in a fresh interpreter (best of the repeats);",
            "then simulated time / wall time of `invqp run` (import, simulation, writing the",
            "log and plots) and of `invqp.sim.runner.simulate` alone.",
            "",
            startup_table(startup),
            "",
        ]
    if memory is not None:
        parts += [
            "## Memory",
            "",
            f"`benchmarks/memory.py`: {memory['cycles']} cycles of the augmented supervisor "
            f"with {memory['constraints']} sphere constraints, {memory['plant']} plant, RSS "
            f"sampled every {memory['sample_every']} cycles: {memory['rss_start_bytes'] / 1e6:.1f}"
            f" MB → {memory['rss_end_bytes'] / 1e6:.1f} MB, slope over the second half "
            f"{memory['slope_bytes_per_cycle']:.3g} B/cycle "
            f"({'flat' if memory['flat'] else 'not flat'}: threshold 1 MB per 10⁶ cycles); "
            f"tracked objects {memory['objects_start']} → {memory['objects_end']}.",
            "",
        ]
    text = "\n".join(parts)
    if history.strip():
        text += "\n" + history.strip() + "\n"
    return text


def history_of(text: str) -> str:
    """The hand-written part of an existing performance.md: from the History heading on."""
    i = text.find("\n" + HISTORY)
    if text.startswith(HISTORY):
        return text
    return text[i + 1 :] if i >= 0 else ""


def _load(path: Path) -> Any:
    """JSON of a file, None if it does not exist."""
    return json.loads(path.read_text()) if path.is_file() else None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cycle", type=Path, default=DOCS / "cycle_benchmark.json")
    parser.add_argument("--startup", type=Path, default=DOCS / "startup.json")
    parser.add_argument("--memory", type=Path, default=DOCS / "memory.json")
    parser.add_argument("--breakdown", type=Path, default=DOCS / "breakdown.json")
    parser.add_argument("--scenes", type=Path, default=DOCS / "scene_benchmarks.json")
    parser.add_argument("--out", type=Path, default=DOCS / "performance.md")
    parser.add_argument("--plot", type=Path, default=DOCS / "cycle_vs_constraints.png")
    args = parser.parse_args(argv)
    records = _load(args.cycle)
    if not isinstance(records, list):
        parser.error(f"--cycle {args.cycle}: expected a JSON list from cycle.py --json")
    old = args.out.read_text() if args.out.is_file() else ""
    plot(records, args.plot)
    plot_name = (
        args.plot.name
        if args.plot.parent.resolve() == args.out.parent.resolve()
        else str(args.plot)
    )
    args.out.write_text(
        render(
            records,
            _load(args.startup),
            _load(args.memory),
            plot_name,
            history_of(old),
            _load(args.breakdown),
            _load(args.scenes),
        )
    )
    print(f"wrote {args.out} and {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
