"""The Franka driver's own cost per cycle, on franky-sim (JSON on stdout).

Starts franky-sim (a subprocess on a loopback address), drives scenes/franka_ball.toml
through invqp.drivers.franka for `--duration` s of robot time per supervisor, and reports
per drive: the driver's overhead per cycle beyond the supervisor step (state read, gravity,
franky's shaping, set_torque, record_applied, logging) [µs], the supervisor step [µs], the
fraction of the robot's 1 kHz cycles served, the commands that were in time, the cycles
franky's rate limit clipped, the distance violation and the real-time factor of the
simulator. Targets (docs/franka.md): overhead ≤ 100 µs, ≥ 95 % served, augmented ≤ 1 mm
and never clipped.

    python benchmarks/franka_driver.py                 # augmented and plain, 3 s each
    python benchmarks/franka_driver.py --duration 5 --supervisors augmented
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenes" / "franka_ball.toml"


def start_server(host: str) -> subprocess.Popen[str]:
    """franky-sim on `host`, once it accepts connections."""
    exe = Path(sys.executable).with_name("franky-sim")
    proc = subprocess.Popen(
        [str(exe), "-s", "mujoco", "--hostname", host],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    assert proc.stdout is not None
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if "Connect to the server" in line:
            return proc
        if not line and proc.poll() is not None:
            break
    proc.kill()
    raise RuntimeError(f"franky-sim did not start on {host}")


def drive(kind: str, duration: float, host: str, rate_row: bool) -> dict[str, Any]:
    """One drive's figures."""
    from invqp.drivers.franka import FrankaDriver
    from invqp.scene import load_scene

    result = FrankaDriver(load_scene(SCENE), host, kind, duration, rate_row=rate_row).run()
    m, d = result.metrics, result.metrics["drive"]
    return {
        "supervisor": kind,
        "rate_row": rate_row,
        "robot_time_s": d["robot_time_s"],
        "driver_overhead_us": d["driver_overhead_us"],
        "supervisor_step_us_median": d["supervisor_cycle_us_median"],
        "served_fraction": d["served_fraction"],
        "commands_in_time_fraction": d["commands_in_time_fraction"],
        "rate_clipped_cycles": d["rate_clipped_cycles"],
        "largest_clip_Nm": d["largest_clip_Nm"],
        "violation_mm": m["violations"].get("collision", 0.0) * 1e3,
        "real_time_factor": d["real_time_factor"],
        "stop_reason": result.stop_reason,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=3.0, help="robot time per drive [s]")
    p.add_argument("--supervisors", default="augmented,plain", help="comma-separated")
    args = p.parse_args()
    records = []
    subnet = f"127.{20 + os.getpid() % 200}.{os.getpid() // 200 % 250 + 1}"
    for i, kind in enumerate(args.supervisors.split(",")):
        host = f"{subnet}.{200 + i}"
        server = start_server(host)
        try:  # plain as the paper has it: franky's rate limit unknown to it
            records.append(drive(kind, args.duration, host, rate_row=kind != "plain"))
        finally:
            server.terminate()
            server.wait(timeout=10)
    print(json.dumps({"scene": SCENE.name, "drives": records}, indent=2))


if __name__ == "__main__":
    main()
