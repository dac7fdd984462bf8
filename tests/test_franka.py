"""The Franka driver (invqp.drivers.franka) against franky-sim, a MuJoCo server that speaks
the libfranka protocol: each drive gets its own server on a loopback address, started as a
subprocess and ended by the fixture's finalizer whatever the test does. Assertions are in
the robot's time (franky-sim runs slower than real time and stalls under load)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from invqp.cli import main
from invqp.drivers.franka import FrankaDriver, FrankyMissing, import_franky
from invqp.drivers.franka_pipeline import FrankaPipeline
from invqp.exceptions import InvalidInput
from invqp.scene import load_scene

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "franka_ball.toml"
DRIVE_S = 3.0  # [s] of robot time: the ball is in contact from about 0.9 s on
#: one /24 of loopback addresses per test process, so that parallel runs do not collide
_SUBNET = f"127.{20 + os.getpid() % 200}.{os.getpid() // 200 % 250 + 1}"
_next_host = iter(range(10, 250))


def _free_host() -> str:
    return f"{_SUBNET}.{next(_next_host)}"


@pytest.fixture
def franky_sim() -> Iterator[Callable[[], str]]:
    """Start franky-sim servers (each on a fresh loopback address): `start()` returns the
    address once the server accepts connections; every server is stopped at the end."""
    servers: list[subprocess.Popen[str]] = []

    def start() -> str:
        host = _free_host()
        exe = Path(sys.executable).with_name("franky-sim")
        proc = subprocess.Popen(
            [str(exe), "-s", "mujoco", "--hostname", host],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        servers.append(proc)
        deadline = time.monotonic() + 60.0
        assert proc.stdout is not None
        seen = []
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            seen.append(line)
            if "Connect to the server" in line:
                return host
            if not line and proc.poll() is not None:
                break
        raise RuntimeError(f"franky-sim did not start on {host}: {''.join(seen)[-2000:]}")

    yield start
    for proc in servers:
        proc.terminate()
    for proc in servers:
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_pipeline_is_frankys_shaping() -> None:
    """The modelled shaping ramps a 5 Nm step at a·Δ = 0.386 Nm per cycle, as franky-sim's
    echoed τ_J_d does, and the inverted low-pass applies any step up to a·Δ exactly."""
    pipe = FrankaPipeline(compensate_lowpass=False)
    assert pipe.gain == pytest.approx(0.3858695, abs=1e-6)
    y, cycles = np.zeros(7), 0
    target = np.full(7, 5.0)
    while np.abs(y - target).max() > 0.1:
        y = pipe.shape(target, y)
        cycles += 1
    assert 12 <= cycles <= 16  # measured on franky-sim: about 14 cycles
    inverted = FrankaPipeline()
    previous = np.linspace(-3.0, 3.0, 7)
    want = previous + np.linspace(-0.38, 0.38, 7)
    command, applied = inverted.command(want, previous)
    np.testing.assert_allclose(applied, want, atol=1e-12)
    np.testing.assert_allclose(inverted.shape(command, previous), applied, atol=1e-12)
    assert inverted.rate_limit()._max == pytest.approx(0.9 * 0.3858695 / 0.001, rel=1e-6)
    with pytest.raises(InvalidInput, match="cutoff_frequency"):
        FrankaPipeline(cutoff_frequency=0.0)


def test_missing_franky_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without franky the driver's error names the extra that installs it."""
    monkeypatch.setitem(sys.modules, "franky", None)
    with pytest.raises(FrankyMissing, match=r"invqp\[franka\]"):
        import_franky()


def test_no_robot_answers_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    """`invqp drive` at an address nothing listens on exits 2 and says so."""
    host = _free_host()
    assert main(["drive", str(SCENE), "--robot", host, "--duration", "0.5"]) == 2
    err = capsys.readouterr().err
    assert f"no Franka answers at {host}" in err


def test_augmented_keeps_the_distance_unclipped(franky_sim: Callable[[], str]) -> None:
    """Augmented on franky-sim: the ball is kept off (≤ 1 mm) in 3 s of robot time, franky's
    rate limit never clips its torque, no watchdog trip or stop, the measured delay is the
    one the supervisor is told."""
    drive = FrankaDriver(load_scene(SCENE), franky_sim(), "augmented", DRIVE_S).run()
    m, d = drive.metrics, drive.metrics["drive"]
    print(json.dumps({"violations": m["violations"], **d}, indent=1))
    assert drive.stop_reason is None, drive.stop_reason
    assert d["robot_time_s"] >= DRIVE_S - 0.01
    assert m["first_activation_s"] is not None  # the ball did come close
    assert m["violations"]["collision"] <= 1e-3
    assert d["rate_clipped_cycles"] == 0
    assert d["state_delay_cycles"] == 1
    assert d["served_fraction"] > 0.5  # the target is 95 %; freezes must not fail the test
    log = drive.result.log
    assert np.all(np.diff(log["robot_time_ms"]) >= 1)


def test_plain_is_clipped_by_the_rate_limit(franky_sim: Callable[[], str], tmp_path: Path) -> None:
    """Plain (without the rate row, the paper's) through `invqp drive`: franky clips its
    torque jumps, and its violation grows beyond the 0.38 mm it keeps in MuJoCo."""
    out = tmp_path / "plain"
    argv = ["drive", str(SCENE), "--robot", franky_sim(), "--supervisor", "plain"]
    argv += ["--no-rate-row", "--duration", str(DRIVE_S), "--out", str(out)]
    assert main(argv) == 0
    m = json.loads((out / "metrics.json").read_text())
    d = m["drive"]
    print(json.dumps({"violations": m["violations"], **d}, indent=1))
    assert (out / "log.npz").is_file() and (out / "h.png").is_file()
    assert d["rate_clipped_cycles"] > 0 and d["largest_clip_Nm"] > 1.0
    assert m["violations"]["collision"] > 1e-3
    assert any("clipped" in w for w in m["warnings"])


def test_overrun_stops_the_arm_saying_why(franky_sim: Callable[[], str]) -> None:
    """A loop that stalls (a tracker taking 0.5 s) overruns: the arm is handed to franky's
    TorqueStopMotion and the drive says why."""
    scene = load_scene(SCENE)
    stalled = []

    def slow_tracker(t: float) -> None:
        if t > 0.2 and not stalled:
            stalled.append(t)
            time.sleep(0.5)

    driver = FrankaDriver(scene, franky_sim(), "augmented", 1.0, slow_tracker, max_missed_cycles=5)
    drive = driver.run()
    assert drive.stop_reason is not None and drive.stop_reason.startswith("driver: overrun")
    assert drive.metrics["drive"]["robot_time_s"] < 1.0
    assert any("overrun" in w for w in drive.metrics["warnings"])
