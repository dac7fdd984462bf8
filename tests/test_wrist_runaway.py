"""The augmented wrist runaway of issue 14 (docs/reliability.md): a neighbour of the paper
scene where τ_c − τ_no keeps a null-space torque no row watches, and the stretched Cartesian
spring's negative stiffness along the elbow-wrist self-motion lets it run away; the split
decay of (27) (`stale_decay`) holds it."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

import invqp
from invqp.constraints.base import Constraint, ConstraintTerms
from invqp.robot.dynamics import Dynamics
from invqp.scene import Scene, load_scene

PAPER = Path(__file__).resolve().parents[1] / "scenes" / "paper_lwr4.toml"


def neighbour_scene() -> Scene:
    """The paper scene with a faster, larger ball passing closer, and the set point moved:
    ball from (0.576, −0.513, 0.410) m at 0.337 m/s along +y, radius 0.253 m, target
    (0.605, −0.013, 0.539) m (the nominal alone hits the ball)."""
    data = tomllib.loads(PAPER.read_text())
    data = copy.deepcopy(data)
    ball = data["obstacles"][0]
    ball["radius"] = 0.2528
    ball["motion"]["start"] = [0.5764, -0.5131, 0.4100]
    ball["motion"]["velocity"] = [0.0, 0.3370, 0.0]
    data["controller"]["target"] = [0.6049, -0.0130, 0.5394]
    return load_scene(PAPER, data)


@pytest.fixture(autouse=True)
def _restore_supervisor_init():
    """The tests patch the supervisors' stale_decay; nothing leaks."""
    original = invqp.Supervisor.__init__
    yield
    invqp.Supervisor.__init__ = original  # type: ignore[method-assign]


def run(stale_decay: float | None) -> dict:
    import functools

    original = invqp.Supervisor.__init__

    @functools.wraps(original)
    def init(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        kwargs["stale_decay"] = stale_decay
        original(self, *args, **kwargs)

    invqp.Supervisor.__init__ = init  # type: ignore[method-assign]
    try:
        return invqp.simulate(neighbour_scene(), "augmented", progress=False, duration=3.0).metrics
    finally:
        invqp.Supervisor.__init__ = original  # type: ignore[method-assign]


def test_the_split_decay_holds_the_wrist_the_paper_decay_does_not() -> None:
    """With the paper's (27) (one decay k₀ = 1 1/s of τ_c − τ_no) joint 6 runs past 1.5×
    its velocity limit within 3 s and the fail-safe stop brakes the arm; with the default
    split decay the run completes: no stop, no divergence, ≤ 1 mm."""
    paper = run(None)
    assert paper["stopped_at_s"] is not None and "lwr_joint_6" in paper["stop_reason"]
    split = run(invqp.supervisor.supervisor.STALE_DECAY)
    assert split["stopped_at_s"] is None and split["diverged_at_s"] is None
    assert split["max_violation_m"] <= 1e-3


class FreshProjector(NamedTuple):
    """A supervisor's stale projector computed afresh at one state, with what it read."""

    sup: invqp.Supervisor
    P: np.ndarray
    PM: np.ndarray
    dyn: Dynamics
    terms: list[ConstraintTerms]
    task: np.ndarray


def fresh_projector(extra: list[Constraint]) -> FreshProjector:
    """The neighbour scene's arm with an elbow distance row and the `extra` constraints,
    stepped once at a fixed state; P and P M computed afresh (not the step's cached)."""
    scene = neighbour_scene()
    base = scene.build_supervisor("augmented", None, scene.plant, ())
    elbow = invqp.RobotBody("elbow", "lwr_link_4", invqp.Sphere(0.08))
    constraints = [invqp.DistanceConstraint([elbow]), *extra]
    sup = invqp.Supervisor(
        base.robot, base.controller, constraints, [base.obstacles["ball"]], degree=1
    )
    q, dq = np.array([0.1, -0.4, 0.2, 1.2, -0.1, -1.4, 0.3]), np.full(7, 0.05)
    sup.step(0.0, q, dq)
    chain = sup.chain.values
    dyn = sup.robot.dynamics(q, dq, chain[0], True)
    terms = sup.table.terms(0.0, q, dq, dyn, chain, sup.obstacle_states(0.0), 1)
    task = sup.controller.task_directions(q)
    assert sup.chain.stale is not None
    sup.chain.stale.reset()
    P, PM = sup.chain.stale.projector(task, dyn, terms, sup.table.degrees)
    return FreshProjector(sup, P, PM, dyn, terms, task)


def test_stale_projector_leaves_the_rows_and_the_task_alone() -> None:
    """P of the split decay is a projector (P² = P) that keeps the nominal's task
    directions (P Jᵀ = Jᵀ) and every state row's direction M a_i: a_iᵀ(I − P) = 0, so the
    faster decay moves no row's h⁽ʳ⁾."""
    sup, P, PM, dyn, terms, task = fresh_projector([])
    np.testing.assert_allclose(P @ P, P, atol=1e-8)
    np.testing.assert_allclose(P @ task, task, atol=1e-8)
    np.testing.assert_allclose(PM, P @ dyn.M, atol=1e-12)
    for r, tm in zip(sup.table.degrees, terms, strict=True):
        if r > 1:
            np.testing.assert_allclose(tm.rows @ (np.eye(7) - P), 0.0, atol=1e-8)
    assert np.linalg.matrix_rank(P, tol=1e-8) < 7  # something is left to decay fast


def _projector_of(joints: list[str] | None) -> tuple[invqp.Supervisor, np.ndarray, np.ndarray]:
    """`fresh_projector` with position limits of `joints` (None: all): the supervisor, its
    stale projector and the general factorisation's."""
    from invqp.supervisor.augmentation import _projector

    sup, P, PM, dyn, terms, task = fresh_projector([invqp.JointPositionConstraint(joints)])
    np.testing.assert_allclose(PM, P @ dyn.M, atol=1e-12)
    cols = [tm.rows for r, tm in zip(sup.table.degrees, terms, strict=True) if r > 1]
    B = np.concatenate([task, *(dyn.M @ c.T for c in cols)], axis=1)
    return sup, P, _projector(B, dyn.M, dyn.Minv)


def test_position_limits_on_every_joint_make_the_stale_projector_the_identity() -> None:
    """Position limits on all seven joints span the joint space (M a_i = ±e_j): the split
    decay's P is I without a factorisation, which the regularised one approaches to 1e-5;
    limits on three joints leave the factorised P, a proper projector of rank < 7."""
    sup, P, general = _projector_of(None)
    assert sup.chain.stale is not None and sup.chain.stale.full_span
    np.testing.assert_array_equal(P, np.eye(7))
    np.testing.assert_allclose(general, np.eye(7), atol=1e-5)
    sup, P, general = _projector_of(["lwr_joint_1", "lwr_joint_2", "lwr_joint_3"])
    assert sup.chain.stale is not None and not sup.chain.stale.full_span
    np.testing.assert_array_equal(P, general)
    assert np.linalg.matrix_rank(P, tol=1e-8) < 7
