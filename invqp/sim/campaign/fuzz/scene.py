"""Draw one whole scene of `invqp fuzz` from (seed, index): robot, bodies, nominal, plant,
supervisor, obstacles and constraints, written as a scene file (docs/reliability.md).

Everything is drawn by ``numpy.random.default_rng(draw_seed(seed, index, attempt))`` in a
fixed order, so a sample depends on (seed, index, attempt) and the options (robots, plants,
duration) only; `scene_toml` writes the tables in a fixed layout with rounded numbers, so the
same draw gives the same file byte for byte. Attempt 0 uses the sweep's sample seed
(`invqp.sim.campaign.vary.sample_seed`); a sample whose nominal controller diverged
alone is redrawn with attempt 1, 2, …

What a draw keeps feasible at the start (checked with Coal at q0, the arm at rest):

* every body ≥ its constraint's margin + 3 cm (scaled by the arm's size) from every obstacle
  over the first 0.5 s, and from every body it is paired with for self-collision;
* moving obstacles never pass closer to the first two joints than their size + 10 % of the
  reach (the arm cannot get out of the way there);
* torque limits ≥ 2.4 × the largest |g(q)| at q0 and at the joint target (+5 % of the
  effort; masses up to ×1.2), but never above the URDF's effort; joint-position limits
  ≥ 0.1 rad around q0; approach-speed limits above the obstacles' speed;
* the nominal's step at a plausible speed: a joint impedance's joints below JOINT_OMEGA and
  each joint's step response peaking below half its URDF velocity limit, a Cartesian step
  peaking below 0.2–1 m/s;
* the nominal gains inside the sampled-data stability region of explicit Euler, with a safety
  factor `SAFETY`: max|eig(M⁻¹D)| Δt ≤ 2 SAFETY and max|eig(M⁻¹K)| Δt² ≤ 4 SAFETY at M(q0)
  (D, K the nominal's joint-space damping and stiffness, Cartesian terms through the
  Jacobian, the null-space projector included).

The parts are drawn by `bodies`, `controller`, `plant`, `obstacles` and `constraints`, in
this order; `scene_file` writes the result.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from invqp.geometry import ConvexMesh
from invqp.sim.campaign.fuzz.bodies import draw_bodies, draw_q0
from invqp.sim.campaign.fuzz.constraints import draw_constraints
from invqp.sim.campaign.fuzz.controller import draw_controller
from invqp.sim.campaign.fuzz.obstacles import draw_obstacles, icosahedron, mesh_obj
from invqp.sim.campaign.fuzz.plant import PLANTS, draw_plant
from invqp.sim.campaign.fuzz.robots import ROBOTS, chain, load_robot
from invqp.sim.campaign.fuzz.world import (
    REFERENCE_REACH,
    Array,
    Draft,
    World,
    draw_seed,
    rounded,
)

CONTROL_RATE = 500.0  # [Hz]
PHYSICS_SUBSTEPS = 4


# -- the scene ---------------------------------------------------------------------------


def draw_scene(
    seed: int,
    index: int,
    attempt: int = 0,
    robots: Sequence[str] = tuple(ROBOTS),
    plants: Sequence[str] = PLANTS,
    duration: float = 6.0,
) -> Draft:
    """Draw sample `index` of a fuzz campaign seeded with `seed` (see the module docstring).

    Args:
        seed: the campaign's seed S.
        index: the sample's index i.
        attempt: 0, then 1, 2, … for redraws of a sample whose nominal diverged.
        robots: short names to draw from (`invqp.sim.campaign.fuzz.robots.ROBOTS`).
        plants: "ideal" and/or "realistic".
        duration: simulated time [s].
    """
    s = draw_seed(seed, index, attempt)
    rng = np.random.default_rng(s)
    stem = f"{index:04d}"
    robot = str(robots[int(rng.integers(len(robots)))])
    plant_kind = str(plants[int(rng.integers(len(plants)))])
    spec = ROBOTS[robot]
    model = load_robot(robot)
    q0 = draw_q0(rng, robot, model)
    segments = chain(model, q0, spec.ee_frame)
    reach = float(sum(sg.length for sg in segments))
    world = World(model, spec.ee_frame, q0, reach / REFERENCE_REACH, reach, segments)
    draw_bodies(rng, world)
    dt = 1.0 / CONTROL_RATE
    controller, q_target, p_target, feats = draw_controller(rng, world, robot, dt)
    plant, supervisor = draw_plant(rng, world, plant_kind == "realistic", s)
    # where the nominal goes: the target, points of its path, the bodies' places
    p0 = model.frame_placement(q0, spec.ee_frame)[0]
    aims: list[tuple[str, Array]] = [("target", p_target), ("target", p_target)]
    for u in rng.uniform(0.3, 0.9, 2):
        if q_target is None:
            aims.append(("path", p0 + u * (p_target - p0)))
        else:
            q = q0 + u * (q_target - q0)
            aims.append(("path", model.frame_placement(q, spec.ee_frame)[0]))
    for body in world.bodies[1:]:
        aims.append(("body", world.body_pose(body, q_target)[1]))
    margin = rounded(rng.uniform(0.0, 0.02)) if rng.random() < 0.6 else 0.0
    obstacles = draw_obstacles(rng, world, aims, margin, duration, stem)
    speed = max(o.speed for o in obstacles)
    constraints = draw_constraints(rng, world, margin, q_target, speed)
    meshes = {}
    for o in obstacles:
        if o.mesh is not None:
            assert isinstance(o.shape, ConvexMesh)
            meshes[o.mesh] = mesh_obj(np.asarray(o.shape.vertices), icosahedron()[1])
    robot_table: dict[str, Any] = {"urdf": spec.urdf, "q0": q0.tolist()}
    if spec.locked_joints:
        robot_table["locked_joints"] = dict(spec.locked_joints)
    robot_table["bodies"] = [b.table for b in world.bodies]
    kinds = [c["type"] for c in constraints]
    obstacle_text = ", ".join(
        f"{o.table['shape']}/{o.motion_kind}" + (f"→{o.aim}" if o.aim != "none" else "")
        for o in obstacles
    )
    description = (
        f"fuzz seed {seed} sample {index}: {robot}, {plant_kind} plant, "
        f"{feats['controller']}, obstacles {obstacle_text}; constraints {', '.join(kinds)}"
    )
    tables: dict[str, Any] = {
        "name": f"fuzz_{stem}",
        "description": description,
        "duration": float(duration),
        "control_rate": CONTROL_RATE,
        "physics_substeps": PHYSICS_SUBSTEPS,
        "robot": robot_table,
        "controller": controller,
        "supervisor": supervisor,
        "plant": plant,
        "obstacles": [o.table for o in obstacles],
        "constraints": constraints,
    }
    features = {
        "attempt": attempt,
        **feats,
        "bodies": [f"{b.table['shape']}@{b.table['frame']}" for b in world.bodies],
        "obstacles": [
            {
                "shape": o.table["shape"],
                "motion": o.motion_kind,
                "aim": o.aim,
                "speed": rounded(o.speed, 3),
            }
            for o in obstacles
        ],
        "constraints": kinds,
    }
    if plant_kind == "realistic":
        features["plant"] = {
            k: plant[k] for k in ("mass_scale", "delay_cycles", "position_noise")
        } | {"velocity_from_positions": plant["velocity_from_positions"]}
    return Draft(tables, meshes, robot, plant_kind, s, features)


__all__ = [
    "CONTROL_RATE",
    "PHYSICS_SUBSTEPS",
    "draw_scene",
]
