"""The momentum observer's compiled update (`momentum_step`): agreement with its Pinocchio
reference on several arms, β's Cᵀq̇ term against finite differences and Pinocchio's
Coriolis matrix, the kernel selection, and a closed loop under either implementation."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from lwr4 import HOLD, Q0, URDF

import invqp
from invqp import kernels
from invqp.robot.frames import chain_table, inertia_table, kernel_damping
from invqp.robot.model import symmetrised
from invqp.sim.plants.pinocchio import PinocchioPlant, scaled_masses

DT = 0.002
ARMS = ("lwr4plus", "ur5", "panda")


def _arm(name: str) -> invqp.RobotModel:
    """The arm with an armature and a joint damping on every joint (both enter p and β)."""
    if name == "lwr4plus":
        robot = invqp.RobotModel(URDF)
    else:
        robot = invqp.RobotModel.from_example_robot_data(name)
    robot.model.armature[:] = np.linspace(0.01, 0.1, robot.n)
    robot.joint_damping = np.linspace(0.1, 0.7, robot.n)
    return robot


def _terms(robot: invqp.RobotModel, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, ...]:
    """(p, β) of the compiled momentum_step at (q, q̇) (no torque: only the terms)."""
    assert kernels.compiled is not None
    n = robot.n
    chain = chain_table(robot.model)
    assert chain is not None
    terms = np.zeros((2, n))
    kernels.compiled.momentum_step(
        n, *chain, inertia_table(robot.model), np.array(robot.model.gravity.linear),
        kernel_damping(robot.joint_damping, n), 100.0, 0.0, 1, q, dq, None, terms,
        np.zeros(n), np.zeros(n), np.zeros(n),
    )  # fmt: skip
    return terms[0], terms[1]


def _close(a: np.ndarray, b: np.ndarray, tol: float) -> bool:
    """a and b agree to tol relative to b's largest entry (absolute below 1)."""
    return bool(np.abs(a - b).max() <= tol * max(1.0, np.abs(b).max()))


@pytest.mark.parametrize("arm", ARMS)
def test_momentum_kernel_matches_its_reference_on_random_states(arm: str) -> None:
    """On random states, torques and observer states of the arm, the compiled update and
    `MomentumObserver._step_reference` (Pinocchio) write the same p, β, raw estimate,
    τ̂_d and rate to 1e-11 relative, over a restart and two updates, at orders 1 and 2."""
    robot = _arm(arm)
    rng = np.random.default_rng(5)
    n = robot.n
    for trial in range(12):
        order = 1 + trial % 2
        fast, ref = (invqp.MomentumObserver(robot, 50.0 + 10.0 * trial, order) for _ in range(2))
        start = rng.standard_normal((2, n))
        for obs in (fast, ref):
            obs._raw[:], obs._r[:] = 3.0 * start
        t = 0.0
        for step in range(3):
            q = rng.uniform(-2.5, 2.5, n)
            dq = 2.0 * rng.standard_normal(n)
            tau = None if step == 0 else 20.0 * rng.standard_normal(n)
            got = fast.update(t, q, dq, tau)
            with kernels.using("numpy"):
                want = ref.update(t, q, dq, tau)
            pairs = [
                (fast._terms, ref._terms), (fast._raw, ref._raw), (got.torque, want.torque),
                (got.rate, want.rate),
            ]  # fmt: skip
            for a, b in pairs:
                assert _close(a, b, 1e-11), (arm, trial, step, np.abs(a - b).max())
            t += DT * (1 + step)
        assert np.abs(got.rate).max() > 1.0  # the update did move the estimate


@pytest.mark.parametrize("arm", ARMS)
def test_beta_coriolis_term_is_the_kinetic_energy_gradient_and_pinocchios(arm: str) -> None:
    """β + g + D q̇ of the kernel is Cᵀq̇ = ∂(½ q̇ᵀ M(q) q̇)/∂q: central differences of
    Pinocchio's M (1e-7 relative) and Pinocchio's Coriolis matrix (1e-12); p is M q̇ and
    β at rest is −g (1e-12)."""
    robot = _arm(arm)
    m, d = robot.model, robot.model.createData()
    rng = np.random.default_rng(6)
    n, h = robot.n, 1e-6

    def energy(q: np.ndarray, dq: np.ndarray) -> float:
        return 0.5 * float(dq @ symmetrised(pin.crba(m, d, q)) @ dq)

    for _ in range(8):
        q = rng.uniform(-2.5, 2.5, n)
        dq = 2.0 * rng.standard_normal(n)
        p, beta = _terms(robot, q, dq)
        g = pin.computeGeneralizedGravity(m, d, q).copy()
        ct = beta + g + robot.joint_damping * dq
        fd = np.array(
            [(energy(q + h * e, dq) - energy(q - h * e, dq)) / (2 * h) for e in np.eye(n)]
        )
        assert np.abs(ct).max() > 0.1  # the term matters at this speed
        assert _close(ct, fd, 1e-7), np.abs(ct - fd).max()
        C = pin.computeCoriolisMatrix(m, d, q, dq)
        assert _close(ct, C.T @ dq, 1e-12), np.abs(ct - C.T @ dq).max()
        assert _close(p, symmetrised(pin.crba(m, d, q)) @ dq, 1e-12)
        _, at_rest = _terms(robot, q, np.zeros(n))
        assert _close(at_rest, -g, 1e-12)


def test_the_numpy_selection_runs_the_reference(monkeypatch: pytest.MonkeyPatch) -> None:
    """Under `using("numpy")` every update runs `_step_reference`, otherwise none does."""
    calls: list[int] = []
    original = invqp.MomentumObserver._step_reference

    def spy(self: invqp.MomentumObserver, *args: object) -> None:
        calls.append(1)
        original(self, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(invqp.MomentumObserver, "_step_reference", spy)
    obs = invqp.MomentumObserver(invqp.RobotModel(URDF))
    for k in range(3):
        obs.update(k * DT, Q0, np.zeros(7), np.ones(7))
    assert calls == []
    with kernels.using("numpy"):
        for k in range(3, 6):
            obs.update(k * DT, Q0, np.zeros(7), np.ones(7))
    assert len(calls) == 3


def test_invqp_kernel_numpy_in_the_environment_runs_the_reference() -> None:
    """A process started with INVQP_KERNEL=numpy updates the observer with the reference."""
    code = (
        "import numpy as np, invqp\n"
        "calls = []\n"
        "ref = invqp.MomentumObserver._step_reference\n"
        "invqp.MomentumObserver._step_reference = lambda s, *a: (calls.append(1), ref(s, *a))\n"
        f"obs = invqp.MomentumObserver(invqp.RobotModel({str(URDF)!r}))\n"
        "for k in range(4): obs.update(k * 0.002, np.zeros(7), np.ones(7), np.ones(7))\n"
        "print(len(calls))\n"
    )
    env = {**os.environ, "INVQP_KERNEL": "numpy"}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["4"]


def test_a_refused_update_leaves_the_observer_as_it_was() -> None:
    """A measurement not after the previous one, or a torque of the wrong size or not
    finite (also through the supervisor's `_update`), raises InvalidInput and changes
    neither the terms nor the estimate; so does a NaN torque of the extended-state
    observer's `_update`."""
    obs = invqp.MomentumObserver(invqp.RobotModel(URDF))
    obs.update(0.0, Q0, np.ones(7), None)
    obs.update(DT, Q0 + 0.01, np.ones(7), np.ones(7))
    before = (obs._terms.copy(), obs._r.copy(), obs._rate.copy(), obs._t)
    nan = np.full(7, np.nan)
    for t, tau, call in (
        (DT, np.ones(7), obs.update), (0.0, np.ones(7), obs.update),
        (2 * DT, np.ones(6), obs.update), (2 * DT, nan, obs.update), (2 * DT, nan, obs._update),
    ):  # fmt: skip
        with pytest.raises(invqp.InvalidInput):
            call(t, Q0 + 0.02, np.zeros(7), tau)
        assert np.array_equal(before[0], obs._terms)
        assert np.array_equal(before[1], obs._r) and np.array_equal(before[2], obs._rate)
        assert obs._t == before[3]
    with pytest.raises(invqp.InvalidInput):
        invqp.MomentumObserver(invqp.RobotModel(URDF), order=3)
    eso = invqp.ExtendedStateObserver(invqp.RobotModel(URDF), 60.0, DT)
    eso._update(0.0, Q0, np.zeros(7), None)
    state = eso._x.copy() if eso._x is not None else None
    with pytest.raises(invqp.InvalidInput):
        eso._update(DT, Q0, np.zeros(7), nan)
    assert state is not None and np.array_equal(state, eso._x)


@pytest.mark.parametrize("degree", [0, 1])
def test_a_closed_loop_with_the_observer_gives_the_same_torques_either_way(degree: int) -> None:
    """0.8 s of closed loop on a plant 10 % heavier than the model, a ball activating the
    rows: with the momentum observer, the compiled and the NumPy runs apply the same
    torques (1e-8 Nm) and estimate the same τ̂_d (1e-8 Nm)."""
    runs = []
    for name in ("compiled", "numpy"):
        with kernels.using(name):
            robot = invqp.RobotModel(URDF)
            p0, _ = robot.frame_placement(Q0, "lwr_link_7")
            start = p0 + np.array([0.0, -0.3, -0.12])
            ball = invqp.Obstacle("ball", invqp.Sphere(0.15), invqp.Linear(start, [0, 0.2, 0]))
            ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
            controller = invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0, **HOLD)  # type: ignore[arg-type]
            rows = [invqp.DistanceConstraint([ee]), invqp.JointVelocityConstraint(max_velocity=1.0)]
            sup = invqp.Supervisor(
                robot, controller, rows, [ball], degree=degree, dt=DT,
                observer=invqp.MomentumObserver(robot, 100.0),
            )  # fmt: skip
            plant = PinocchioPlant(scaled_masses(invqp.RobotModel(URDF), 1.1), Q0, 500.0)
            taus, estimates, active = [], [], 0
            for k in range(400):
                _, q, dq = plant.measure()
                tau, rep = sup.step(k * DT, q, dq)
                taus.append(tau)
                estimates.append(rep.disturbance)
                active += rep.any_active
                plant.apply(tau, coefficients=rep.torque_coefficients)
            runs.append((np.array(taus), np.array(estimates), active))
    (t_fast, e_fast, active), (t_ref, e_ref, _) = runs
    assert active > 20 and np.abs(e_fast[-1]).max() > 1.0  # rows acted, τ̂_d was found
    assert np.abs(t_fast - t_ref).max() <= 1e-8
    assert np.abs(e_fast - e_ref).max() <= 1e-8
