"""Shared pieces of the wrist-runaway study (issue 14, item 2): the sampled neighbours of
the paper scene, a run with a patched supervisor, and per-cycle logging.

Nothing here changes invqp: the options are subclasses of `invqp.supervisor.supervisor.Supervisor`
installed into `invqp.scene.build` for the duration of a run (see `patched`).
"""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

import invqp
import invqp.scene.build as scene_module
from invqp.scene import Scene, load_scene
from invqp.supervisor.supervisor import Supervisor

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
PAPER = ROOT / "scenes" / "paper_lwr4.toml"
PANDA = ROOT / "scenes" / "panda_ball.toml"
FLANGE0 = np.array([0.59, 0.0, 0.57890848])  # [m] the flange at q0 of the paper scene
SEED = 14  # seed of the neighbourhood (issue 14)


def scene_data(path: Path = PAPER) -> dict[str, Any]:
    """The TOML tables of a scene file."""
    return tomllib.loads(path.read_text())


def neighbour(i: int, seed: int = SEED) -> dict[str, Any]:
    """Sample i of the neighbourhood of issue 14 (paper scene, ideal plant): ball start
    ±0.15 m per axis, speed 0.05–0.35 m/s along +y, radius 0.1–0.3 m, target ±5 cm.

    Returns the drawn values [m, m/s]."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))
    start = np.array([0.59, -0.6, 0.423]) + rng.uniform(-0.15, 0.15, 3)
    speed = rng.uniform(0.05, 0.35)
    radius = rng.uniform(0.1, 0.3)
    target = FLANGE0 + rng.uniform(-0.05, 0.05, 3)
    return {
        "start": start.tolist(),
        "speed": float(speed),
        "radius": float(radius),
        "target": target.tolist(),
    }


def paper_variant(params: dict[str, Any], armature: float | None = None) -> dict[str, Any]:
    """The paper scene's tables with a neighbour's values (and a plant armature [kg m²])."""
    data = copy.deepcopy(scene_data(PAPER))
    ob = data["obstacles"][0]
    ob["radius"] = params["radius"]
    ob["motion"]["start"] = params["start"]
    ob["motion"]["velocity"] = [0.0, params["speed"], 0.0]
    data["controller"]["target"] = params["target"]
    if armature:
        data.setdefault("plant", {})["armature"] = armature
    return data


def load(data: dict[str, Any], path: Path = PAPER) -> Scene:
    return load_scene(path, data)


@contextmanager
def patched(cls: type[Supervisor] | None) -> Iterator[None]:
    """Build the scene's supervisors from `cls` (None: the unpatched Supervisor)."""
    old = scene_module.Supervisor
    if cls is not None:
        scene_module.Supervisor = cls  # type: ignore[misc]
    try:
        yield
    finally:
        scene_module.Supervisor = old  # type: ignore[misc]


def set_model_armature(scene: Scene, armature: float) -> None:
    """Rotor inertia [kg m²] on every joint of the scene's Pinocchio model (crba, aba and
    their derivatives include it)."""
    robot = scene.build_robot()
    robot.model.armature = np.full(robot.model.nv, float(armature))


def run(
    scene: Scene,
    kind: str,
    cls: type[Supervisor] | None = None,
    duration: float | None = None,
    on_cycle: Any = None,
) -> dict[str, Any]:
    """Metrics of one run of `scene` by `kind` with the supervisor class `cls`."""
    with patched(cls):
        res = invqp.simulate(scene, kind, progress=False, duration=duration, on_cycle=on_cycle)
    return dict(res.metrics)


class CycleLog:
    """on_cycle callback keeping what the study plots, per control cycle."""

    def __init__(self) -> None:
        self.rows: dict[str, list[Any]] = {
            k: []
            for k in (
                "t",
                "q",
                "dq",
                "tau_c",
                "tau_no",
                "u",
                "u_no",
                "phi",
                "active",
                "backend",
                "fell_back",
                "relaxed",
                "status",
            )
        }

    def __call__(self, k: int, t: float, plant: Any, rep: Any) -> None:
        r = self.rows
        r["t"].append(t)
        r["q"].append(rep.q.copy())
        r["dq"].append(rep.dq.copy())
        r["tau_c"].append(rep.tau_c.copy())
        r["tau_no"].append(rep.tau_no.copy())
        r["u"].append(np.array(rep.u).copy())
        r["u_no"].append(np.array(rep.u_no).copy())
        r["phi"].append(rep.phi.copy())
        r["active"].append(rep.active.copy())
        r["backend"].append(rep.backend)
        r["fell_back"].append(rep.fell_back)
        r["relaxed"].append(rep.relaxed)
        r["status"].append(getattr(rep, "status", "ok"))

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.array(v) for k, v in self.rows.items()}
