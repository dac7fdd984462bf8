"""`ObstacleTable.plan` (invqp/geometry/obstacle_table.py): the states of many times
evaluated at once are those `at` evaluates one time at a time, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from invqp.exceptions import InvalidInput
from invqp.geometry import Obstacle, Sphere
from invqp.geometry.motions import Circular, Linear, ObstacleState, Static, Waypoints
from invqp.geometry.obstacle_table import ObstacleTable

RATE = 500.0


class CountedLinear(Linear):
    """A Linear motion of a subclass (evaluated by its `state`) that counts its calls."""

    calls: int = 0

    def state(self, t: float) -> ObstacleState:
        type(self).calls += 1
        return super().state(t)


def _obstacles() -> list[Obstacle]:
    """One obstacle of each motion the plan evaluates as arrays, and one it does not."""
    ball = Sphere(0.1)
    return [
        Obstacle("static", ball, Static([0.4, -0.2, 0.3])),
        Obstacle("linear", ball, Linear([0.59, -0.7, 0.36], [0.0, 0.12, -0.03])),
        Obstacle("orbit", ball, Circular([0.4, 0.0, 0.78], 0.3, 0.3, phase=-1.5708)),
        Obstacle(
            "tilted",
            ball,
            Circular([0.1, 0.2, 0.5], 0.17, -2.3, axis=[0.3, -1.0, 0.4], phase=0.7),
        ),
        Obstacle(
            "box",
            ball,
            Waypoints(
                [[1.1, 0.0, 0.6], [0.72, 0.0, 0.6], [0.72, 0.0, 0.6], [1.1, 0.1, 0.55]],
                [0.05, 0.4, 0.5, 0.93],
            ),
        ),
        Obstacle("counted", ball, CountedLinear([0.2, 0.1, 0.0], [0.01, 0.0, 0.02])),
    ]


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


def test_planned_states_are_those_of_one_time_at_a_time_bit_for_bit() -> None:
    """Over the cycles of 1.2 s at 500 Hz (before, inside, at and after the waypoints'
    knots) and at random times, every planned state is bit for bit the state the table
    evaluates for that time alone (and the motion's own `state`)."""
    obstacles = _obstacles()
    rng = np.random.default_rng(7)
    times = np.concatenate((np.arange(600) / RATE, rng.uniform(-1.0, 3.0, 200), [0.4, 0.5]))
    planned, single = ObstacleTable(obstacles), ObstacleTable(obstacles)
    planned.plan(times)
    for t in times.tolist():
        got, want = planned.at(t), single.at(t)
        assert _bits(got.jets) == _bits(want.jets), t
        for o in obstacles:
            state = o.motion.state(t)
            assert _bits(got[o.name].position) == _bits(state.position), (o.name, t)
            assert _bits(got[o.name].jerk) == _bits(state.jerk), (o.name, t)


def test_a_planned_time_is_not_evaluated_again() -> None:
    """A motion evaluated by its `state` is called once per planned time: not again by
    `at` for those times, nor by a next plan that shares a time with the last (the
    runner's chunks share their ends)."""
    table = ObstacleTable(_obstacles())
    CountedLinear.calls = 0
    first = np.arange(0, 11) / RATE
    table.plan(first)
    assert CountedLinear.calls == 11
    for t in first.tolist():
        table.at(t)
    assert CountedLinear.calls == 11
    table.plan(np.arange(10, 21) / RATE)
    assert CountedLinear.calls == 21
    table.at(0.5)  # not planned: evaluated
    assert CountedLinear.calls == 22


def test_a_new_motion_after_the_plan_is_read_anew() -> None:
    """An obstacle given a new motion object after the plan is evaluated from it (the
    plan of the old motions is dropped)."""
    obstacles = _obstacles()
    table = ObstacleTable(obstacles)
    table.plan([0.0, 0.1])
    obstacles[1].motion = Linear([0.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    assert np.array_equal(table.at(0.1)["linear"].position, [0.1, 0.0, 0.0])


@pytest.mark.parametrize("times", [[[0.0, 0.1]], [0.0, np.nan], [np.inf]])
def test_plan_refuses_times_that_are_not_finite_1d(times: object) -> None:
    """A 2-D array of times or a non-finite time is refused with InvalidInput."""
    with pytest.raises(InvalidInput):
        ObstacleTable(_obstacles()).plan(times)  # type: ignore[arg-type]


class RaisedCircle(Circular):
    """A Circular motion whose subclass moves otherwise: 1 m higher."""

    def state(self, t: float) -> ObstacleState:
        p, v, a, j = super().state(t)
        return ObstacleState(p + np.array([0.0, 0.0, 1.0]), v, a, j)


def test_a_subclass_that_moves_otherwise_is_planned_by_its_own_state() -> None:
    """Circular's batch form serves Circular itself only: a subclass overriding `state`
    is planned through its `state` (1 m higher), the parent's array form left alone."""
    motion = RaisedCircle([0.4, 0.0, 0.78], 0.3, 0.3)
    table = ObstacleTable([Obstacle("raised", Sphere(0.1), motion)])
    times = np.arange(20) / RATE
    table.plan(times)
    for t in times.tolist():
        np.testing.assert_array_equal(table.at(t)["raised"].position, motion.state(t).position)
    assert motion.jets(times)[0, 0, 2] == pytest.approx(1.78)
