"""The cycle kernels: one table of what is compiled, where its NumPy reference lives, and
when the compiled one applies.

The kernels carry most of a cycle's arithmetic: the frame jets and frame motion
(`invqp.robot.kinematics`), the distance jets of robot spheres against balls and against
the closest features of half-spaces, boxes, capsules, cylinders and convex meshes, of
capsules against balls, of self-collision pairs and of the feature path's pairs, with
their closest points (GJK) and the features holding them (`invqp.constraints.pairs`), the
invariance functions with lookahead and policy over every row in one call
(`invqp.invariance.cycle_policy`), the implicit nominal step
(`invqp.supervisor.augmentation`), the Cartesian impedance law
(`invqp.controllers.cartesian_impedance`), the QP's fast path (`invqp.qp.fast_path`) and
its relaxed problem in u alone (`invqp.qp.relaxed_newton`), and the estimation: the
extended-state observer's step, the momentum observer's update and the sensing
compensation's delay bridge (`invqp.estimation`, with the chain's ABA and CRBA). Each is
an entry point of the C extension
`invqp.kernels._kernel` (invqp/kernels/_kernel.c, built by `pip install`) and has a named
NumPy reference; `KERNELS` lists them with the condition under which the compiled one
runs (docs/kernel.md prints the table and says how to add a kernel). The tests compare
every entry with its reference on random inputs.

A caller asks for the compiled entry point with the facts that decide whether it applies,
and runs the reference when it gets None::

    kernel = kernels.compiled_for("frame_jets", chain=table.chain)
    if kernel is None:
        return frame_jets_reference(robot, frame_ids, jet, degree)

Which implementation is selected: "compiled" by default, "numpy" (the references, e.g. to
debug a change to the equations) with ``INVQP_KERNEL=numpy`` in the environment, with
`use("numpy")` (the process default), or with ``with using("numpy"):`` for one block of
the current thread or asyncio task only (a `contextvars.ContextVar`: other threads keep
their selection). A missing build is not silent: importing invqp then warns once and runs
the references.
"""

from __future__ import annotations

import importlib
import os
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from types import ModuleType
from typing import Any, NamedTuple

from invqp.exceptions import UnknownName

IMPLEMENTATIONS = ("compiled", "numpy")
#: the compiled kernels' bound on the number of joints n (their stack work arrays)
MAX_JOINTS = 64
#: a compiled entry point, as `compiled_for` returns it
EntryPoint = Callable[..., Any]


class Kernel(NamedTuple):
    """One compiled kernel: its C entry point, its NumPy reference and when it applies.

    Attributes:
        name: the entry point in invqp/kernels/_kernel.c (an attribute of `compiled`).
        reference: "package.module:function" (or "package.module:Class.method") of its
            NumPy reference, imported lazily by `reference`.
        applies: the caller's facts (keyword arguments) → whether the compiled one may run;
            when it returns False the caller runs the reference.
        when: the same condition in words (docs/kernel.md, error messages).
    """

    name: str
    reference: str
    applies: Callable[..., bool]
    when: str


def _has_chain(*, chain: object) -> bool:
    """A chain table (or True: the caller says it has one) — not None and not False."""
    return chain is not None and chain is not False


_CHAIN = (
    "the robot has a chain table (`invqp.robot.frames.chain_table`: revolute and prismatic joints "
    f"in parent-first order, n ≤ {MAX_JOINTS})"
)

#: every compiled kernel by its entry point's name
KERNELS: dict[str, Kernel] = {
    k.name: k
    for k in (
        Kernel(
            "frame_jets",
            "invqp.robot.kinematics:frame_jets_reference",
            _has_chain,
            _CHAIN,
        ),
        Kernel(
            "frame_motion",
            "invqp.robot.kinematics:frame_motion_reference",
            _has_chain,
            _CHAIN,
        ),
        Kernel(
            "sphere_pairs",
            "invqp.constraints.pairs.sphere_path:SpherePath._sphere_jets_reference",
            lambda *, spheres, featured, degree: spheres and not featured and degree <= 1,
            "every pair given is a robot sphere against a sphere obstacle (no obstacle "
            "feature to find) and the degree is ≤ 1",
        ),
        Kernel(
            "sphere_features",
            "invqp.constraints.pairs.sphere_path:SpherePath._sphere_jets_reference",
            lambda *, spheres, closed_form, degree, n: (
                spheres and closed_form and degree <= 1 and n <= MAX_JOINTS
            ),
            "every pair given is a robot sphere, some obstacle is a sphere, half-space, box, "
            "capsule, cylinder (a closed-form closest feature) or convex mesh (its hull's "
            f"nearest point found in the kernel), the degree is ≤ 1 and n ≤ {MAX_JOINTS}; the "
            "pairs of other obstacles (triangle meshes) take the reference in the same call",
        ),
        Kernel(
            "self_pairs",
            "invqp.constraints.self_collision:SelfCollisionConstraint._distances_reference",
            lambda *, cores, degree, n: cores and degree <= 1 and n <= MAX_JOINTS,
            "every self-collision body is a sphere or a capsule, the degree is ≤ 1 and "
            f"n ≤ {MAX_JOINTS} (the pairs whose cores touch or whose core lines are "
            "parallel are left to the reference)",
        ),
        Kernel(
            "self_features",
            "invqp.constraints.self_collision:self_feature_jets_reference",
            lambda *, degree, n: degree <= 1 and n <= MAX_JOINTS,
            "some self-collision body is not a sphere or a capsule (its closest points and "
            f"features found first), the degree is ≤ 1 and n ≤ {MAX_JOINTS}",
        ),
        Kernel(
            "feature_pairs",
            "invqp.constraints.pairs.feature_path:FeaturePath._feature_distances_reference",
            lambda *, known_bodies, degree, n: known_bodies and degree <= 1 and n <= MAX_JOINTS,
            "the feature pairs' robot bodies are boxes, capsules, cylinders or meshes, the "
            f"degree is ≤ 1 and n ≤ {MAX_JOINTS} (Coal's closest points name the features; "
            "the kernel differentiates their distance)",
        ),
        Kernel(
            "capsule_balls",
            "invqp.constraints.pairs.feature_path:FeaturePath._feature_jets_reference",
            lambda *, capsule_balls, degree, switch_safe: (
                capsule_balls and degree <= 1 and not (switch_safe and degree >= 1)
            ),
            "every feature pair is a capsule body against a sphere obstacle, the degree is "
            "≤ 1, and at degree 1 the switch-safe blend is off",
        ),
        Kernel(
            "pair_features",
            "invqp.constraints.pairs.pair_features:PairClassifier.classify_reference",
            lambda *, convex: convex,
            "some pair given has no triangle mesh (both shapes are spheres, half-spaces, "
            "boxes, capsules, cylinders or convex meshes); the pairs with one take the "
            "reference in the same call",
        ),
        Kernel(
            "convex_distance",
            "invqp.constraints.pairs.closest_points:ClosestPoints.find_reference",
            lambda *, convex: convex,
            "some pair given has no triangle mesh (both shapes are spheres, half-spaces, "
            "boxes, capsules, cylinders or convex meshes); the pairs with one, and the pairs "
            "that touch or overlap, take the reference (Coal) in the same call",
        ),
        Kernel(
            "feature_features",
            "invqp.constraints.pairs.feature_path:FeaturePath._closest_features_reference",
            lambda *, convex: convex,
            "some feature pair has no triangle mesh (its robot body a box, capsule, "
            "cylinder or convex mesh, its obstacle a sphere, half-space, box, capsule, "
            "cylinder or convex mesh); the pairs with one, and the pairs that touch or "
            "overlap, take the reference in the same call",
        ),
        Kernel(
            "invariance_rows",
            "invqp.invariance.policy:invariance_rows_reference",
            lambda *, relative_degree, plain_margin: 1 <= relative_degree <= 3 and not plain_margin,
            "the rows' relative degree is 1, 2 or 3 and no disturbance margin enters the "
            "plain supervisor's deceleration",
        ),
        Kernel(
            "policy_blocks",
            "invqp.invariance.cycle_policy:policy_blocks_reference",
            lambda *, max_degree: max_degree <= 3,
            "every constraint's relative degree is at most 3; terms that are not float64 "
            "arrays take the reference (with invariance_rows per block) in the same call",
        ),
        Kernel(
            "impedance_at",
            "invqp.controllers.cartesian_impedance:CartesianImpedance._torques_reference",
            _has_chain,
            _CHAIN,
        ),
        Kernel(
            "implicit_nominal",
            "invqp.supervisor.augmentation:implicit_nominal_reference",
            lambda *, n: n <= MAX_JOINTS,
            f"n ≤ {MAX_JOINTS} joints",
        ),
        Kernel(
            "qp_fast",
            "invqp.qp.fast_path:qp_fast_reference",
            lambda *, n: n <= MAX_JOINTS,
            f"n ≤ {MAX_JOINTS} (when the QP's fast path is on; off, neither runs)",
        ),
        Kernel(
            "relaxed_newton",
            "invqp.qp.relaxed_newton_reference:relaxed_newton_reference",
            lambda *, n: n <= MAX_JOINTS,
            f"n ≤ {MAX_JOINTS} (the relaxed QP in u alone: its bounds kept for soft weights "
            "within BOUNDED_SPREAD of each other, else without bounds)",
        ),
        Kernel(
            "extended_state_step",
            "invqp.estimation.observers.extended_state:ExtendedStateObserver._step_reference",
            _has_chain,
            _CHAIN,
        ),
        Kernel(
            "momentum_step",
            "invqp.estimation.observers.momentum:MomentumObserver._step_reference",
            _has_chain,
            _CHAIN,
        ),
        Kernel(
            "sensing_predict",
            "invqp.estimation.sensing:SensingCompensator._predict_reference",
            _has_chain,
            _CHAIN,
        ),
    )
}

compiled: ModuleType | None
try:
    compiled = importlib.import_module("invqp.kernels._kernel")
except ImportError as exc:  # a source tree without `pip install -e .`
    compiled = None
    _why = str(exc)
else:
    _why = ""

_default = os.environ.get("INVQP_KERNEL", "compiled")
if _default not in IMPLEMENTATIONS:
    raise UnknownName("INVQP_KERNEL implementation", _default, list(IMPLEMENTATIONS))
if _default == "compiled" and compiled is None:
    warnings.warn(
        f"invqp's compiled kernels are not built ({_why}); running the NumPy references "
        "(same results, several times slower): run `pip install -e .` to build them",
        RuntimeWarning,
        stacklevel=2,
    )
    _default = "numpy"

#: the selection of `using` blocks in this context (None: the process default, `use`)
_selected: ContextVar[str | None] = ContextVar("invqp_kernel", default=None)


def current() -> str:
    """The implementation selected here: "compiled" or "numpy" (a `using` block's, else
    the process default)."""
    name = _selected.get()
    return _default if name is None else name


def compiled_for(name: str, **facts: object) -> EntryPoint | None:
    """The compiled entry point `name` when the compiled implementation is selected and
    KERNELS[name].applies(**facts); else None (the caller runs the reference).

    Raises:
        UnknownName: `name` is not in KERNELS.
        TypeError: the facts are not the ones KERNELS[name].applies takes.
    """
    selected = _selected.get()
    key = (name, _default if selected is None else selected, *facts.items())
    try:  # the answer depends on the name, the selection and the facts only
        return _answers[key]
    except KeyError:
        pass
    except TypeError:  # a fact that cannot be hashed (an array): asked every time
        return _compiled_for(name, facts)
    entry = _answers[key] = _compiled_for(name, facts)
    return entry


#: compiled_for's answers, by (name, selection, facts): a few dozen entries (facts are
#: sizes and flags; a fact that is an object, e.g. a chain table, is not cached)
_answers: dict[tuple[object, ...], EntryPoint | None] = {}


def _compiled_for(name: str, facts: dict[str, object]) -> EntryPoint | None:
    kernel = KERNELS.get(name)
    if kernel is None:
        raise UnknownName("kernel", name, sorted(KERNELS))
    if compiled is None or current() != "compiled" or not kernel.applies(**facts):
        return None
    entry: EntryPoint = getattr(compiled, name)
    return entry


def reference(name: str) -> Callable[..., Any]:
    """The NumPy reference of kernel `name`, imported from KERNELS[name].reference.

    Raises:
        UnknownName: `name` is not in KERNELS.
    """
    kernel = KERNELS.get(name)
    if kernel is None:
        raise UnknownName("kernel", name, sorted(KERNELS))
    module, _, qualname = kernel.reference.partition(":")
    # imported here, not at the top: the references' modules import this one
    target: Any = importlib.import_module(module)
    for part in qualname.split("."):
        target = getattr(target, part)
    found: Callable[..., Any] = target
    return found


def _check(name: str) -> str:
    if name not in IMPLEMENTATIONS:
        raise UnknownName("kernel implementation", name, list(IMPLEMENTATIONS))
    if name == "compiled" and compiled is None:
        raise UnknownName("kernel implementation (not built)", name, ["numpy"])
    return name


def use(name: str) -> None:
    """Set the process default implementation ("compiled" or "numpy"): what every thread
    runs outside a `using` block (like ``INVQP_KERNEL`` at import).

    Raises:
        UnknownName: another name, or "compiled" when the extension is not built.
    """
    global _default
    _default = _check(name)


@contextmanager
def using(name: str) -> Iterator[None]:
    """Run a block with the named implementation in this thread (or asyncio task) only,
    then restore the previous selection; other threads are not affected.

    Raises:
        UnknownName: as `use`.
    """
    token = _selected.set(_check(name))
    try:
        yield
    finally:
        _selected.reset(token)
