"""A fuzz campaign's report: fuzz.json's text (`dumps`), the table `invqp fuzz` prints
(`table`) and the Markdown of docs/reliability.md (`markdown`,
``python -m invqp.sim.campaign.fuzz FUZZ.json``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

from invqp.sim.campaign.fuzz.classes import CLASSES, MAX_ATTEMPTS, TOLERANCES
from invqp.sim.campaign.fuzz.robots import ROBOTS


def dumps(report: Mapping[str, Any]) -> str:
    """fuzz.json's text: JSON with one sample per line."""
    head = {k: v for k, v in report.items() if k != "samples"}
    samples = ",\n".join(json.dumps(s, separators=(",", ":")) for s in report["samples"])
    rest = json.dumps(head, indent=1)[1:]  # the other keys, after "samples"
    return f'{{"samples": [\n{samples}\n],{rest}\n'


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


__all__ = [
    "dumps",
    "markdown",
    "table",
]
