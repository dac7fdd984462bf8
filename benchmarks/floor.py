"""The floor: a lean, hand-written *plain* supervisor cycle that `cycle.py` is compared with.

Pure Python over Pinocchio, Coal and daqp on example-robot-data's Panda reduced to 7 DoF
(finger joints locked). Per cycle, given (q, q̇, τ_des):

* computeAllTerms (M, nle, world joint Jacobians), computeMinverse, and
  computeJointJacobiansTimeVariation on a second Data (J̇);
* updateGeometryPlacements + computeDistances: 10 capsule-vs-sphere pairs (8 capsules fitted
  to the link collision meshes, 2 tool capsules on the hand, one obstacle sphere);
* per pair the row r = nᵀJ_p (on the link's support), ḋ = r q̇, drift = n·(J̇_p q̇);
* second-order barrier rows r q̈ + drift ≥ −k1 ḋ − k0 (d − d_min) with q̈ = M⁻¹(τ − nle);
* one daqp QP: min ‖τ − τ_des‖² under those 10 rows and |τ| ≤ τ_max.

The timed cycle is the "lean glue" variant (Coal's unit normal, cross products as one
product with the Levi-Civita tensor) with an adversarial τ_des (pushing along −Σ rows, so
that several rows are active), cycling over 64 states near the Franka "ready" posture.
`Floor.checks()` compares ḋ and the drift with finite differences, the lean glue with the
naive one, and the daqp solution with quadprog (when installed) and the KKT conditions.

    python benchmarks/floor.py 3000          # checks, then timing; last line is JSON
"""

from __future__ import annotations

import argparse
import gc
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import coal
import daqp
import numpy as np
import pinocchio as pin
from scipy.optimize import nnls

from invqp.robot.model import resolve_package_uri

PANDA_URI = "package://panda_description/urdf/panda.urdf"
Q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])  # Franka "ready" [rad]
TAU_MAX = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])  # [Nm]
K0, K1, DMIN = 100.0, 20.0, 0.05  # barrier gains [1/s²], [1/s]; minimum distance [m]
OBSTACLE_POS = np.array([0.45, 0.25, 0.45])  # [m]
OBSTACLE_R = 0.08  # [m]
LINKS = [f"panda_link{i}" for i in range(1, 8)] + ["panda_hand"]
# two tool capsules on the hand: (frame, centre [m], radius [m], half length [m])
TOOL_CAPSULES = {
    "tool_a": ("panda_hand", np.array([0.0, 0.0, 0.13]), 0.03, 0.04),
    "tool_b": ("panda_hand", np.array([0.0, 0.0, 0.21]), 0.02, 0.03),
}
PAIRS = 10
STATES = 64
INF = 1e30
pc = time.perf_counter
tc = time.thread_time


def panda_urdf() -> Path:
    """The Panda URDF of the installed example-robot-data package."""
    path = resolve_package_uri(PANDA_URI)
    if path is None:
        raise FileNotFoundError(
            f"{PANDA_URI} not found: the floor needs the example-robot-data package "
            "(pip install example-robot-data)"
        )
    return path


def load_panda7() -> pin.Model:
    """The Panda reduced to 7 DoF (both finger joints locked at 0)."""
    model = pin.buildModelFromUrdf(str(panda_urdf()))
    lock = [model.getJointId("panda_finger_joint1"), model.getJointId("panda_finger_joint2")]
    return pin.buildReducedModel(model, lock, pin.neutral(model))


def fit_capsule(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
    """A crude capsule around a vertex cloud [m]: PCA axis, radius 0.85 × the largest radial
    distance. Returns (centre (3,), rotation (3, 3) whose z axis is the capsule's axis,
    radius [m], half length of the segment [m])."""
    v = np.asarray(vertices, float)
    c = v.mean(axis=0)
    d = v - c
    _, U = np.linalg.eigh(d.T @ d)
    ax = U[:, -1]
    t = d @ ax
    radial = d - np.outer(t, ax)
    r = float(np.max(np.linalg.norm(radial, axis=1)))
    tmin, tmax = float(t.min()), float(t.max())
    c = c + 0.5 * (tmin + tmax) * ax
    half = max(0.5 * (tmax - tmin) - r, 1e-3)
    z = ax / np.linalg.norm(ax)
    x = np.cross(z, [1.0, 0, 0]) if abs(z[0]) < 0.9 else np.cross(z, [0, 1.0, 0])
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return c, R, r * 0.85, half


def robot_capsules() -> dict[str, tuple[str, np.ndarray, np.ndarray, float, float]]:
    """name → (frame, centre in frame [m], rotation in frame, radius [m], half length [m]):
    one capsule per link fitted to its collision mesh, then the two tool capsules."""
    mesh_dir = panda_urdf().parents[1] / "meshes" / "collision"
    loader = coal.MeshLoader()
    caps = {}
    for link in LINKS:
        mesh = loader.load(str(mesh_dir / (link.replace("panda_", "") + ".stl")))
        c, R, r, h = fit_capsule(mesh.vertices())
        caps[link] = (link, c, R, r, h)
    for name, (frame, c, r, h) in TOOL_CAPSULES.items():
        caps[name] = (frame, c, np.eye(3), r, h)
    return caps


def build_capsule_geom(model: pin.Model) -> pin.GeometryModel:
    """Robot capsules + one obstacle sphere on the universe, one pair per capsule."""
    gm = pin.GeometryModel()
    ids = []
    for name, (frame, c, R, r, h) in robot_capsules().items():
        fid = model.getFrameId(frame)
        f = model.frames[fid]
        go = pin.GeometryObject(
            name, f.parentJoint, fid, f.placement * pin.SE3(R, c), coal.Capsule(r, 2 * h)
        )
        ids.append(gm.addGeometryObject(go))
    obstacle = pin.GeometryObject(
        "obstacle", 0, 0, pin.SE3(np.eye(3), OBSTACLE_POS), coal.Sphere(OBSTACLE_R)
    )
    io = gm.addGeometryObject(obstacle)
    for i in ids:
        gm.addCollisionPair(pin.CollisionPair(i, io))
    return gm


def _levi_civita() -> np.ndarray:
    """(9, 3) tensor E with (a ⊗ b).reshape(9) @ E = a × b."""
    E = np.zeros((9, 3))
    for i, j, k, s in [(0, 1, 2, 1), (1, 2, 0, 1), (2, 0, 1, 1)]:
        E[3 * i + j, k] = s
        E[3 * j + i, k] = -s
    return E


EPS = _levi_civita()


def xrow(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of two (n, 3) arrays."""
    return (a[:, :, None] * b[:, None, :]).reshape(-1, 9) @ EPS


class Floor:
    """The lean plain cycle's model, workspaces, 64 test states and their τ_des.

    Args:
        seed: of the states (the reference draws them with seed 6).
    """

    def __init__(self, seed: int = 6) -> None:
        self.model = load_panda7()
        self.data = self.model.createData()
        self.data2 = self.model.createData()
        self.gm = build_capsule_geom(self.model)
        self.gd = self.gm.createData()
        if len(self.gm.collisionPairs) != PAIRS:
            raise RuntimeError(f"expected {PAIRS} pairs, built {len(self.gm.collisionPairs)}")
        self.pair_joint = np.array(
            [self.gm.geometryObjects[cp.first].parentJoint for cp in self.gm.collisionPairs]
        )
        # the support of each pair's joint: columns of the joints up to it
        self.mask = (np.arange(7)[None, :] < self.pair_joint[:, None]).astype(float)
        self.qp = daqp.Model()
        self.bu = np.concatenate([TAU_MAX, np.full(PAIRS, INF)])
        self.bl = np.concatenate([-TAU_MAX, np.zeros(PAIRS)])
        self.qp.setup(np.eye(7), np.zeros(7), np.zeros((PAIRS, 7)), self.bu, self.bl)
        self.results = list(self.gd.distanceResults)  # stay live across computeDistances
        self.P1 = np.empty((PAIRS, 3))
        self.P2 = np.empty((PAIRS, 3))
        self.D = np.empty(PAIRS)
        self.U = np.empty((PAIRS, 6))  # [n | p × n] per pair
        self.NRM = np.empty((PAIRS, 3))
        # the draws in the reference's order: the check state, then the timed states
        rng = np.random.default_rng(seed)
        self.q_check = Q0 + 0.05 * rng.standard_normal(7)
        self.v_check = 0.5 * rng.standard_normal(7)
        self.tau_check = 30 * rng.standard_normal(7)
        self.qs = [Q0 + 0.05 * rng.standard_normal(7) for _ in range(STATES)]
        self.vs = [0.5 * rng.standard_normal(7) for _ in range(STATES)]
        self.taus_random = [30 * rng.standard_normal(7) for _ in range(STATES)]
        self.taus = []  # adversarial: 400 Nm along −Σ rows
        for q, v, tau in zip(self.qs, self.vs, self.taus_random, strict=True):
            A = self.cycle(q, v, tau)[2]
            s = A.sum(axis=0)
            self.taus.append(-400.0 * s / np.linalg.norm(s))
        self.i = 0

    def _dynamics(self, q: np.ndarray, v: np.ndarray) -> None:
        """The three Pinocchio passes and the distances."""
        pin.computeAllTerms(self.model, self.data, q, v)
        pin.computeMinverse(self.model, self.data, q)
        pin.computeJointJacobiansTimeVariation(self.model, self.data2, q, v)
        pin.updateGeometryPlacements(self.model, self.data, self.gm, self.gd)
        pin.computeDistances(self.gm, self.gd)

    def cycle(self, q: np.ndarray, v: np.ndarray, tau_des: np.ndarray) -> tuple[Any, ...]:
        """One naive-glue cycle at q [rad], q̇ [rad/s], τ_des [Nm]: (τ, daqp exit flag, A,
        lower bounds of A τ [Nm-free units], d [m], rows, ḋ [m/s], drift [m/s²])."""
        self._dynamics(q, v)
        for i, r in enumerate(self.gd.distanceResults):
            self.D[i] = r.min_distance
            self.P1[i] = r.getNearestPoint1()
            self.P2[i] = r.getNearestPoint2()
        P1, D, mask = self.P1, self.D, self.mask
        J, dJ = self.data.J, self.data2.dJ
        N = self.P1 - self.P2
        N /= np.linalg.norm(N, axis=1)[:, None]
        rows = (N @ J[:3] + np.cross(P1, N) @ J[3:]) * mask
        mv = mask * v
        JQ = mv @ J.T
        dJQ = mv @ dJ.T
        w = JQ[:, 3:]
        vp = JQ[:, :3] + np.cross(w, P1)
        acc = dJQ[:, :3] + np.cross(dJQ[:, 3:], P1) + np.cross(w, vp)
        drift = np.einsum("ij,ij->i", N, acc)
        ddot = np.einsum("ij,ij->i", N, vp)
        A = rows @ self.data.Minv
        lower = A @ self.data.nle - drift - K1 * ddot - K0 * (D - DMIN)
        self.bl[7:] = lower
        self.qp.update(f=-tau_des, A=A, bupper=self.bu, blower=self.bl)
        x, _, flag, _ = self.qp.solve()
        return x, flag, A, lower, D.copy(), rows, ddot, drift

    def cycle_lean(self, q: np.ndarray, v: np.ndarray, tau_des: np.ndarray) -> tuple[Any, ...]:
        """The same cycle with the lean glue (the timed one); the same outputs."""
        self._dynamics(q, v)
        D, P1, NRM, U, mask = self.D, self.P1, self.NRM, self.U, self.mask
        for i, r in enumerate(self.results):
            D[i] = r.min_distance
            P1[i] = r.getNearestPoint1()
            NRM[i] = r.normal  # unit, from the robot's geometry to the obstacle
        N = U[:, :3]
        np.negative(NRM, out=N)  # the gradient of d with respect to p1
        U[:, 3:] = xrow(P1, N)
        J = self.data.J
        rows = (U @ J) * mask
        mv = mask * v
        JQ = mv @ J.T
        dJQ = mv @ self.data2.dJ.T
        vo, w = JQ[:, :3], JQ[:, 3:]
        # n·(J̇l v) + (p × n)·(J̇a v) + n·(w × v_o) + (n·w)(w·p) − (n·p)|w|²
        drift = (
            np.einsum("ij,ij->i", U, dJQ)
            + np.einsum("ij,ij->i", N, xrow(w, vo))
            + np.einsum("ij,ij->i", N, w) * np.einsum("ij,ij->i", w, P1)
            - np.einsum("ij,ij->i", N, P1) * np.einsum("ij,ij->i", w, w)
        )
        A = rows @ self.data.Minv
        ddot = rows @ v
        self.bl[7:] = A @ self.data.nle - drift - K1 * ddot - K0 * (D - DMIN)
        self.qp.update(f=-tau_des, A=A, bupper=self.bu, blower=self.bl)
        x, _, flag, _ = self.qp.solve()
        return x, flag, A, self.bl[7:].copy(), D.copy(), rows, ddot, drift

    def step(self) -> None:
        """The timed cycle: the lean glue at the next state, adversarial τ_des."""
        self.i = (self.i + 1) % STATES
        self.cycle_lean(self.qs[self.i], self.vs[self.i], self.taus[self.i])

    # -- self-checks ----------------------------------------------------------------------
    def _distances(self, q: np.ndarray) -> np.ndarray:
        """The 10 distances at q [m]."""
        pin.computeDistances(self.model, self.data2, self.gm, self.gd, q)
        return np.array([r.min_distance for r in self.gd.distanceResults])

    def _point_velocity(self, q: np.ndarray, v: np.ndarray, p_local: pin.SE3, j: int):
        """World velocity [m/s] of a point fixed on joint j's body at q, q̇."""
        pin.computeJointJacobians(self.model, self.data2, q)
        p = self.data2.oMi[j].act(p_local)
        twist = pin.getJointJacobian(self.model, self.data2, j, pin.ReferenceFrame.WORLD) @ v
        return twist[:3] + np.cross(twist[3:], p)

    def checks(self, step: float = 1e-6) -> dict[str, Any]:
        """Largest errors of ḋ [m/s] and the drift [m/s²] against central differences along
        q + s q̇ (step [s]), of the lean glue against the naive one, and of the daqp
        solution against quadprog (None if not installed) and the KKT conditions."""
        q, v, h = self.q_check, self.v_check, step
        out = self.cycle(q, v, np.zeros(7))
        ddot, drift = out[6], out[7]
        fd = (self._distances(q + h * v) - self._distances(q - h * v)) / (2 * h)
        self.cycle(q, v, np.zeros(7))
        N = self.P1 - self.P2
        N /= np.linalg.norm(N, axis=1)[:, None]
        errs = []
        for i in range(PAIRS):
            j = int(self.pair_joint[i])
            p_local = self.data.oMi[j].actInv(self.P1[i].copy())
            a_fd = (
                self._point_velocity(q + h * v, v, p_local, j)
                - self._point_velocity(q - h * v, v, p_local, j)
            ) / (2 * h)
            errs.append(abs(N[i] @ a_fd - drift[i]))
        # an adversarial τ_des, so that the QP has active rows
        s = self.cycle(q, v, self.tau_check)[2].sum(axis=0)
        tau_des = -400.0 * s / np.linalg.norm(s)
        naive = [np.array(o, copy=True) for o in self.cycle(q, v, tau_des)]
        lean = self.cycle_lean(q, v, tau_des)
        glue = max(float(np.max(np.abs(a - b))) for a, b in zip(naive, lean, strict=True))
        x, flag, A, lower = naive[0], int(naive[1]), naive[2], naive[3]
        try:
            import quadprog

            G = np.vstack([-np.eye(7), np.eye(7), A])
            b = np.concatenate([-TAU_MAX, -TAU_MAX, lower])
            x_ref = quadprog.solve_qp(np.eye(7), tau_des, G.T, b, 0)[0]
            qp_ref = float(np.max(np.abs(x - x_ref)))
        except ImportError:
            qp_ref = None
        return {
            "ddot_fd_error": float(np.max(np.abs(fd - ddot))),
            "ddot_max": float(np.max(np.abs(ddot))),
            "drift_fd_error": float(max(errs)),
            "drift_max": float(np.max(np.abs(drift))),
            "lean_vs_naive_error": glue,
            "qp_vs_quadprog_error": qp_ref,
            "qp_kkt_residual": kkt_residual(x, tau_des, A, lower),
            "qp_exitflag": flag,
            "qp_active_rows": active_rows(x, A, lower),
        }


def kkt_residual(x: np.ndarray, tau_des: np.ndarray, A: np.ndarray, lower: np.ndarray) -> float:
    """Largest violation of the KKT conditions of min ½‖τ − τ_des‖² s.t. A τ ≥ lower,
    |τ| ≤ τ_max at τ = x: primal infeasibility, and the stationarity residual with
    nonnegative multipliers on the active rows (found by nonnegative least squares)."""
    G = np.vstack([A, np.eye(7), -np.eye(7)])  # G τ ≥ b
    b = np.concatenate([lower, -TAU_MAX, -TAU_MAX])
    slack = G @ x - b
    active = slack <= 1e-7 * (1.0 + np.abs(b))
    if np.any(active):
        _, stationarity = nnls(G[active].T, x - tau_des)
    else:
        stationarity = float(np.linalg.norm(x - tau_des))
    return float(max(stationarity, max(0.0, -float(slack.min()))))


def active_rows(x: np.ndarray, A: np.ndarray, lower: np.ndarray) -> int:
    """Number of barrier rows and torque bounds active at τ = x."""
    return int(np.sum(A @ x <= lower + 1e-7) + np.sum(np.abs(x) >= TAU_MAX - 1e-7))


def floor_cycle(seed: int = 6) -> Callable[[], None]:
    """A zero-argument callable: one lean floor cycle per call (a new `Floor`)."""
    return Floor(seed).step


def time_calls(fn: Callable[[], Any], cycles: int, warmup: int = 200) -> np.ndarray:
    """Per-call times [µs] of `cycles` calls of fn after `warmup` calls, each timed with
    time.perf_counter around the call, the garbage collector off while timing."""
    return time_calls_cpu(fn, cycles, warmup)[0]


def time_calls_cpu(
    fn: Callable[[], Any], cycles: int, warmup: int = 200
) -> tuple[np.ndarray, np.ndarray]:
    """As `time_calls`, and the thread's CPU time of each call [µs] (time.thread_time,
    read outside the perf_counter pair): unlike the wall time it leaves out the time the
    thread was preempted, so it shows the cycle's own tail on a loaded machine."""
    for _ in range(warmup):
        fn()
    wall = np.empty(cycles)
    cpu = np.empty(cycles)
    was = gc.isenabled()
    gc.collect()
    gc.disable()
    try:
        for k in range(cycles):
            c0 = tc()
            t0 = pc()
            fn()
            wall[k] = pc() - t0
            cpu[k] = tc() - c0
    finally:
        if was:
            gc.enable()
    return wall * 1e6, cpu * 1e6


def stats(us: np.ndarray) -> dict[str, float]:
    """Median and 99th percentile of times [µs]."""
    return {
        "median_us": round(float(np.median(us)), 2),
        "p99_us": round(float(np.percentile(us, 99)), 2),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("cycles", nargs="?", type=int, default=3000, help="timed cycles")
    parser.add_argument("--warmup", type=int, default=200)
    args = parser.parse_args(argv)
    if args.cycles < 1:
        parser.error(f"cycles: expected a count ≥ 1, got {args.cycles}")
    floor = Floor()
    checks = floor.checks()
    for k, val in checks.items():
        print(f"check {k}: {val if val is None else format(val, '.3g')}")
    us, cpu = time_calls_cpu(floor.step, args.cycles, args.warmup)
    record = {
        "floor": "lean plain cycle, Panda 7 DoF, 10 capsule distance rows, daqp",
        **stats(us),
        **{f"cpu_{k}": v for k, v in stats(cpu).items()},
        "cycles": args.cycles,
    }
    print(json.dumps(record))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
