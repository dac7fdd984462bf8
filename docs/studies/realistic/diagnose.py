"""One sample of the realistic neighbourhood with its log: h, the disturbance estimate
against the true unmodelled torque, and where the violation happens.

    .venv/bin/python docs/studies/realistic/diagnose.py --seed 14 --index 7 --kind plain \
        [--set KEY=VALUE ...] [--npz out.npz]

The true unmodelled torque of cycle k is taken from the true states at k and k + 1:
τ_d = M(q̄)(q̇_{k+1} − q̇_k)/Δt + n(q̄, q̇̄) − τ̄_k with the model's M and n at the midpoint and
τ̄_k the mean torque applied over the cycle.
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import common  # noqa: E402

import invqp  # noqa: E402


def true_disturbance(robot, log, dt, augmented):  # type: ignore[no-untyped-def]
    q, dq, tau = log["q"], log["dq"], log["tau_c"]
    n = len(q) - 1
    mean = 0.5 * (tau[:-1] + tau[1:]) if augmented else tau[:-1]
    out = np.zeros((n, q.shape[1]))
    for k in range(n):
        qm, dqm = 0.5 * (q[k] + q[k + 1]), 0.5 * (dq[k] + dq[k + 1])
        dyn = robot.dynamics(qm, dqm)
        out[k] = dyn.M @ ((dq[k + 1] - dq[k]) / dt) + dyn.nle - mean[k]
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=common.SEED)
    ap.add_argument("--index", type=int, required=True)
    ap.add_argument("--kind", default="plain")
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--npz", default=None)
    a = ap.parse_args()
    sup = {}
    for item in a.set:
        key, value = item.split("=", 1)
        sup[key] = tomllib.loads(f"v = {value}")["v"]
    params = common.neighbour(a.index, a.seed)
    scene = common.load(common.variant(params, sup))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = invqp.simulate(scene, a.kind, progress=False, duration=a.duration)
    log = res.log
    dt = 1.0 / scene.control_rate
    robot = scene.build_robot()
    td = true_disturbance(robot, log, dt, a.kind == "augmented")
    est = log["disturbance"][:-1]
    h = log["h_true"][:, res.distance_columns].max(axis=1) if res.distance_columns else None
    k = int(np.argmax(h))
    print(json.dumps({k2: params[k2] for k2 in params if k2 != "noise_seed"}))
    m = res.metrics
    print(
        f"{a.kind}: max violation {m['max_violation_m'] * 1e3:.3f} mm at t={log['t'][k]:.3f} s,"
        f" diverged {m['diverged_at_s']}, chattering {m['chattering_hz']:.1f} Hz"
    )
    err = td - est
    w = slice(max(0, k - 100), min(len(err), k + 20))
    print(
        "estimate error |τ_d − τ̂_d| per joint [Nm]: max over run",
        np.round(np.abs(err).max(axis=0), 3).tolist(),
    )
    print("   rms over run", np.round(np.sqrt((err**2).mean(axis=0)), 3).tolist())
    print("   max in the 0.2 s before the worst", np.round(np.abs(err[w]).max(axis=0), 3).tolist())
    print("true τ_d at worst", np.round(td[min(k, len(td) - 1)], 3).tolist())
    print("est  τ̂_d at worst", np.round(est[min(k, len(est) - 1)], 3).tolist())
    print("dq at worst", np.round(log["dq"][k], 3).tolist())
    # h around the worst
    for j in range(max(0, k - 30), min(len(h), k + 6), 3):
        print(
            f"  t={log['t'][j]:.3f} h_true={h[j] * 1e3:+.3f} mm"
            f"  h_sup={log['h'][j].max() * 1e3:+.3f}"
            f" phi={log['phi'][j].max() * 1e3:+.3f} act={int(log['active'][j].any())}"
        )
    if a.npz:
        np.savez(a.npz, true_disturbance=td, h_max=h, **log)


if __name__ == "__main__":
    main()
