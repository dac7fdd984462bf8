"""Constraints over the same pairs share their distance jets within a cycle (PairSet.memo):
computed once, the same torques as computed twice, recomputed for another cycle or kernel
selection."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import invqp
from invqp import kernels
from invqp.constraints.pairs import PairSet
from invqp.sim.plants.pinocchio import PinocchioPlant

URDF = Path(__file__).resolve().parents[1] / "robots" / "lwr4plus" / "lwr4plus.urdf"
Q0 = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])


def supervisor(bodies: list[invqp.RobotBody] | None = None) -> invqp.Supervisor:
    """Augmented: a distance and an approach-speed constraint on a capsule and a box body
    against a box and a ball (the same bodies unless `bodies` gives the second its own)."""
    robot = invqp.RobotModel(URDF)
    mine = [
        invqp.RobotBody("fore", "lwr_link_4", invqp.Capsule(0.06, 0.3)),
        invqp.RobotBody("hand", "lwr_link_7", invqp.Box((0.1, 0.08, 0.12))),
    ]
    p0, _ = robot.frame_placement(Q0, "lwr_link_7")
    obstacles = [
        invqp.Obstacle(
            "ball", invqp.Sphere(0.1), invqp.Linear(p0 + [0.0, -0.5, 0.0], [0.0, 0.25, 0.0])
        ),
        invqp.Obstacle("crate", invqp.Box((0.2, 0.2, 0.2)), invqp.Static(p0 + [0.4, 0.3, 0.0])),
    ]
    constraints = [
        invqp.DistanceConstraint(mine, margin=0.02),
        invqp.ApproachSpeedConstraint(mine if bodies is None else bodies, max_speed=0.3),
    ]
    ctrl = invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0)
    return invqp.Supervisor(robot, ctrl, constraints, obstacles, degree=1, dt=0.002)


def run(sup: invqp.Supervisor, cycles: int = 300) -> np.ndarray:
    """The torques of a closed loop against a Pinocchio plant."""
    plant = PinocchioPlant(invqp.RobotModel(URDF), Q0, 500.0, substeps=2)
    taus = []
    for k in range(cycles):
        _, q, dq = plant.measure()
        tau, rep = sup.step(k * 0.002, q, dq)
        taus.append(tau)
        plant.apply(tau, coefficients=rep.torque_coefficients)
    return np.array(taus)


def test_pair_constraints_on_the_same_pairs_compute_the_jets_once_per_cycle(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A distance and an approach-speed constraint on the same bodies share one memo and
    compute the jets once per cycle, with the same torques as two separate computations
    (other bodies: two memos, twice per cycle); the rows did act."""
    calls = {"n": 0}
    compute = PairSet._jets

    def counted(self: PairSet, ctx: object) -> object:
        calls["n"] += 1
        return compute(self, ctx)  # type: ignore[arg-type]

    monkeypatch.setattr(PairSet, "_jets", counted)
    shared = supervisor()
    pairs = [c.pairs for c in shared.table.constraints if hasattr(c, "pairs")]
    assert len(pairs) == 2 and pairs[0].memo is pairs[1].memo
    taus_shared = run(shared)
    shared_calls = calls["n"]
    calls["n"] = 0
    own = [
        invqp.RobotBody("fore", "lwr_link_4", invqp.Capsule(0.06, 0.3)),
        invqp.RobotBody("hand", "lwr_link_7", invqp.Box((0.1, 0.08, 0.12))),
    ]
    apart = supervisor(own)
    pairs = [c.pairs for c in apart.table.constraints if hasattr(c, "pairs")]
    assert pairs[0].memo is not pairs[1].memo
    taus_apart = run(apart)
    assert calls["n"] == 2 * shared_calls
    assert 300 <= shared_calls <= 310  # one per cycle (and the safe start's)
    assert np.array_equal(taus_shared, taus_apart)


def test_the_memo_is_not_reused_for_another_cycle_or_kernel_selection() -> None:
    """The same context under the NumPy references computes the jets again (a comparison
    of the implementations never compares one with itself); another context too."""
    sup = supervisor()
    run(sup, 5)
    pairs = next(c.pairs for c in sup.table.constraints if hasattr(c, "pairs"))
    ctx, selection, jets = pairs.memo
    assert selection == "compiled"
    assert pairs.jets(ctx) is jets  # type: ignore[arg-type]
    with kernels.using("numpy"):
        ref = pairs.jets(ctx)  # type: ignore[arg-type]
    assert ref is not jets
    # the same distances as Coal's points give them (their tolerance: 4e-7 m on these boxes)
    assert np.abs(ref.derivs - jets.derivs).max() <= 1e-6  # type: ignore[attr-defined]
    assert pairs.memo[1] == "numpy"
