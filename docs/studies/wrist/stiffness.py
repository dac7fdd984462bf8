"""Static stiffness K_q = -d(tau_no - g)/dq of the nominal along a traced run (needs
docs/studies/wrist/trace_N.npz from cycle_trace.py N, not committed), with the spring force.

    .venv/bin/python docs/studies/wrist/stiffness.py 38
"""

import sys

import numpy as np

sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parent))
import common

np.set_printoptions(linewidth=220, precision=3, suppress=True)
i = int(sys.argv[1])
sc = common.load(common.paper_variant(common.neighbour(i)))
r = sc.build_robot()
d = np.load(common.HERE / f"trace_{i}.npz")
sup = sc.build_supervisor("augmented")
ctrl = sup.controller
sup.step(0.0, np.array(sc.q0), np.zeros(7))


def tn(q):
    return ctrl.torques(0.0, q, np.zeros(7), None, 0)[0] - r.gravity(q)


for tt in [0.0, 0.5, 1.0, 1.3, 1.45, 1.55, 1.65]:
    k = int(round(tt * 500))
    q = d["q"][k].copy()
    Kq = np.empty((7, 7))
    h = 1e-6
    for j in range(7):
        e = np.zeros(7)
        e[j] = h
        Kq[:, j] = -(tn(q + e) - tn(q - e)) / (2 * h)
    Ks = (Kq + Kq.T) / 2
    w, V = np.linalg.eigh(Ks)
    M = r.inertia(q)
    wm = np.linalg.eigvals(np.linalg.solve(M, Kq))
    p = r.frame_placement(q, r.frame_id("lwr_link_7"))[0]
    F = 300 * np.linalg.norm(ctrl.target - p)
    print(
        tt,
        "spring force [N]",
        round(F, 1),
        "min eig sym K_q [Nm/rad]",
        round(w[0], 3),
        "mode",
        np.round(V[:, 0], 2),
        "min Re eig M^-1 K_q",
        np.round(sorted(wm.real)[:2], 2),
    )
