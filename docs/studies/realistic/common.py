"""Shared pieces of the realistic-neighbourhood study (issue 14, item 2, last bullet).

The neighbourhood of the paper scene on the realistic plant: the scene
`scenes/paper_lwr4_real.toml` with, per sample, the ball's start ±0.15 m per axis, its speed
0.05–0.35 m/s along +y, its radius 0.1–0.3 m, the controller's target ±5 cm around the
flange's start, and the plant: masses ×0.85–1.2, each joint's friction ×0.5–2, a delay of
0, 1 or 2 cycles and encoder noise σ 0–5e-5 rad. Sample i of seed S depends on (S, i) only.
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
from invqp.scene import Scene, load_scene

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
REAL = ROOT / "scenes" / "paper_lwr4_real.toml"
FLANGE0 = np.array([0.59, 0.0, 0.57890848])  # [m] the flange at q0 of the paper scene
FRICTION0 = np.array([1.0, 1.0, 1.0, 1.0, 0.4, 0.1, 0.1])  # [Nm] the scene's friction
SEED = 14  # seed of the neighbourhood (issue 14)


def neighbour(i: int, seed: int = SEED) -> dict[str, Any]:
    """Sample i of the realistic neighbourhood: the drawn values [m, m/s, -, Nm, cycles, rad]."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))
    start = np.array([0.59, -0.6, 0.423]) + rng.uniform(-0.15, 0.15, 3)
    speed = rng.uniform(0.05, 0.35)
    radius = rng.uniform(0.1, 0.3)
    target = FLANGE0 + rng.uniform(-0.05, 0.05, 3)
    mass = rng.uniform(0.85, 1.2)
    friction = FRICTION0 * rng.uniform(0.5, 2.0, 7)
    delay = int(rng.integers(0, 3))
    noise = rng.uniform(0.0, 5e-5)
    return {
        "start": start.tolist(),
        "speed": float(speed),
        "radius": float(radius),
        "target": target.tolist(),
        "mass_scale": float(mass),
        "joint_friction": friction.tolist(),
        "delay_cycles": delay,
        "position_noise": float(noise),
        "noise_seed": int(rng.integers(0, 2**31)),
    }


def variant(params: dict[str, Any], supervisor: dict[str, Any] | None = None) -> dict[str, Any]:
    """The realistic scene's tables with a neighbour's values (and [supervisor] overrides)."""
    data = tomllib.loads(REAL.read_text())
    data = copy.deepcopy(data)
    ob = data["obstacles"][0]
    ob["radius"] = params["radius"]
    ob["motion"]["start"] = params["start"]
    ob["motion"]["velocity"] = [0.0, params["speed"], 0.0]
    data["controller"]["target"] = params["target"]
    plant = data["plant"]
    plant["mass_scale"] = params["mass_scale"]
    plant["joint_friction"] = params["joint_friction"]
    plant["delay_cycles"] = params["delay_cycles"]
    plant["position_noise"] = params["position_noise"]
    plant["seed"] = params["noise_seed"]
    data["supervisor"].update(supervisor or {})
    return data


@contextmanager
def without_friction_floor() -> Iterator[None]:
    """Build plain supervisors as before the friction floor (the stated margin only)."""
    import invqp.scene.build as scene_module

    old = scene_module.plain_margin
    scene_module.plain_margin = lambda margin, friction, n: margin  # type: ignore[assignment]
    try:
        yield
    finally:
        scene_module.plain_margin = old


def load(data: dict[str, Any]) -> Scene:
    return load_scene(REAL, data)


KEYS = (
    "max_violation_m",
    "diverged_at_s",
    "stopped_at_s",
    "max_torque_step_Nm",
    "integrated_abs_force_Ns",
    "max_abs_force_N",
    "chattering_hz",
    "relaxed_cycles",
)


def run(scene: Scene, kind: str, duration: float | None = None) -> dict[str, Any]:
    """The study's metrics of one run of `scene` by `kind`."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = invqp.simulate(scene, kind, progress=False, duration=duration)
    return {k: res.metrics.get(k) for k in KEYS}
