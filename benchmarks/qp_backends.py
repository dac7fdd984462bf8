"""Time CorrectiveQP.solve per backend for k = 1, 10, 100 rows (n = 7).

Each problem sequence drifts slowly (like consecutive 2 ms control cycles) and has a
few violated rows. Two paths per backend: with the fast path (8) on (the default; the
backend only runs when (8) is rejected) and with it off (every call hits the backend).

    python benchmarks/qp_backends.py            # table
    python benchmarks/qp_backends.py --json     # list of records
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from invqp.qp import CorrectiveQP, available_backends  # noqa: E402

N = 7


def problems(k: int, count: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """A slowly drifting sequence of (u_no, G, h) with min(k, 1 + k // 40) violated rows."""
    rng = np.random.default_rng(seed + k)
    G0 = rng.standard_normal((k, N))
    dG = rng.standard_normal((k, N))
    n_viol = min(k, 1 + k // 40)
    margin = rng.uniform(0.5, 3.0, k)
    margin[:n_viol] = -rng.uniform(0.1, 0.5, n_viol)
    u0 = rng.standard_normal(N)
    out = []
    for t in range(count):
        s = np.sin(2 * np.pi * t / count)
        G = G0 + 0.02 * s * dG
        u_no = u0 + 0.1 * np.cos(2 * np.pi * t / count) * np.ones(N)
        h = G @ u_no + margin * (1.0 + 0.1 * s)
        out.append((u_no, G, h))
    return out


def time_backend(name: str, k: int, fast_path: bool, calls: int, warmup: int) -> dict:
    qp = CorrectiveQP(N, backend=name, fast_path=fast_path)
    seq = problems(k, 200)
    for i in range(warmup):
        qp.solve(*seq[i % len(seq)])
    times = np.empty(calls)
    paths: dict[str, int] = {}
    clock = time.perf_counter
    for i in range(calls):
        u_no, G, h = seq[i % len(seq)]
        t0 = clock()
        sol = qp.solve(u_no, G, h)
        times[i] = clock() - t0
        paths[sol.backend] = paths.get(sol.backend, 0) + 1
    return {
        "backend": name,
        "rows": k,
        "fast_path": fast_path,
        "median_us": round(float(np.median(times)) * 1e6, 2),
        "p99_us": round(float(np.percentile(times, 99)) * 1e6, 2),
        "paths": paths,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print a JSON list of records")
    ap.add_argument("--calls", type=int, default=3000, help="timed calls per case")
    ap.add_argument("--warmup", type=int, default=300)
    ap.add_argument("--backends", nargs="*", default=None, help="default: all available")
    ap.add_argument("--rows", nargs="*", type=int, default=[1, 10, 100])
    args = ap.parse_args()
    names = args.backends or available_backends()
    records = []
    for name in names:
        for k in args.rows:
            for fast in (True, False):
                calls = args.calls if name != "osqp" or k < 100 else max(args.calls // 5, 200)
                records.append(time_backend(name, k, fast, calls, args.warmup))
    if args.json:
        print(json.dumps(records, indent=1))
        return
    print(f"{'backend':15s} {'rows':>5s} {'fast':>5s} {'median_us':>10s} {'p99_us':>9s}  paths")
    for r in records:
        print(
            f"{r['backend']:15s} {r['rows']:5d} {'on' if r['fast_path'] else 'off':>5s} "
            f"{r['median_us']:10.2f} {r['p99_us']:9.2f}  {r['paths']}"
        )


if __name__ == "__main__":
    main()
