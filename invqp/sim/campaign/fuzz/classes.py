"""The classes of a supervised fuzz run (`classify`), the first that applies:

* ``crashed``: the run raised (the error text is kept in place of its metrics);
* ``nominal_unstable``: the unsupervised run diverged;
* ``supervisor_diverged``: the supervised run diverged and the unsupervised one did not;
* ``stopped``: the fail-safe stop was triggered (``stopped_at_s`` set);
* ``violated``: a distance or self-collision constraint broken by more than 1 mm, a joint
  speed more than 0.05 rad/s over its limit, or a torque limit exceeded (`TOLERANCES`);
* ``relaxed``: some cycle relaxed the constraints (``relaxed_cycles`` > 0);
* ``ok``.

A sample whose nominal diverges alone is drawn again, `MAX_ATTEMPTS` times in all, before it
is classified ``nominal_unstable``; `counts` sums the classes of a campaign.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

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
#: largest tolerated violation per constraint kind, in its unit (m, rad/s, Nm)
TOLERANCES = {
    "distance": 1e-3,
    "self_collision": 1e-3,
    "joint_velocity": 0.05,
    "torque": 1e-6,
}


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
    "DRIVE_LIMITS",
    "FAILING",
    "MAX_ATTEMPTS",
    "SUPERVISED",
    "TOLERANCES",
    "broken",
    "classify",
    "constraint_kinds",
    "counts",
    "failing",
]
