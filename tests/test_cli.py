"""The `invqp` command line (README.md, docs/scenes.md): commands, files, keys, exit codes."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from invqp.cli import main

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenes" / "paper_lwr4.toml"
# the installed console script of this interpreter's environment (.venv/bin/invqp)
INVQP = Path(sys.executable).parent / "invqp"
if not INVQP.exists():  # pragma: no cover - an interpreter outside a venv
    INVQP = Path(shutil.which("invqp") or "invqp")

METRIC_KEYS = {
    "supervisor",
    "max_violation_m",
    "integrated_abs_force_Ns",
    "integrated_force_norm_Ns",
    "max_abs_force_N",
    "chattering_hz",
    "first_activation_s",
    "max_torque_step_Nm",
    "settle_time_s",
    "cycles",
    "cycle_time_us_median",
    "cycle_time_us_p99",
    "qp_fallbacks",
    "relaxed_cycles",
}
LOG_KEYS = {"t", "q", "dq", "tau_c", "tau_no", "h", "phi", "active", "F"}


def paper_copy(directory: Path, duration: float, name: str = "paper_short.toml") -> Path:
    """scenes/paper_lwr4.toml with another duration and an absolute URDF path, else identical."""
    text = PAPER.read_text(encoding="utf-8")
    text, n_dur = re.subn(r"(?m)^duration = [^\n#]*", f"duration = {duration}", text)
    urdf = (ROOT / "robots" / "lwr4plus" / "lwr4plus.urdf").as_posix()
    text, n_urdf = re.subn(r'(?m)^urdf = "[^"]*"', f'urdf = "{urdf}"', text)
    assert n_dur == 1 and n_urdf == 1
    path = directory / name
    path.write_text(text, encoding="utf-8")
    data, original = tomllib.loads(text), tomllib.loads(PAPER.read_text(encoding="utf-8"))
    assert data["duration"] == duration and data["robot"]["urdf"] == urdf
    for key in ("controller", "supervisor", "obstacles", "constraints", "plant"):
        assert data[key] == original[key]
    return path


def invoke(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """invqp.cli.main(argv) in-process: (exit code, stdout, stderr); argparse's exit included."""
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def scenes(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A 4 s and a 6 s copy of the paper scene and a broken one (negative obstacle radius)."""
    d = tmp_path_factory.mktemp("scenes")
    short = paper_copy(d, 4.0)
    six = paper_copy(d, 6.0, "paper_six.toml")
    text = short.read_text(encoding="utf-8")
    bad_text, n = re.subn(r"(?m)^radius = 0\.2\b", "radius = -0.2", text)
    assert n == 1
    bad = d / "negative_radius.toml"
    bad.write_text(bad_text, encoding="utf-8")
    return {"short": short, "six": six, "bad": bad}


@pytest.fixture(scope="module")
def run_dir(scenes: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`invqp run` (augmented, the scene's default) on the 4 s scene, in-process."""
    out = tmp_path_factory.mktemp("run") / "out"
    assert main(["run", str(scenes["short"]), "--out", str(out)]) == 0
    return out


# -- listing commands ------------------------------------------------------------------------


def test_backends_subprocess_lists_analytic_first_and_daqp():
    """The installed `invqp backends` exits 0 and lists analytic first, then daqp among others."""
    proc = subprocess.run([str(INVQP), "backends"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    names = proc.stdout.split()
    assert names[0] == "analytic"
    assert "daqp" in names
    assert len(names) == len(set(names))


def test_scenes_lists_paper_scene_with_its_description(capsys):
    """`invqp scenes` shows paper_lwr4 on one line with the first line of its description."""
    code, out, _ = invoke(["scenes"], capsys)
    assert code == 0
    description = tomllib.loads(PAPER.read_text(encoding="utf-8"))["description"]
    lines = [ln for ln in out.splitlines() if ln.split()[:1] == ["paper_lwr4"]]
    assert len(lines) == 1
    assert description.splitlines()[0].strip() in lines[0]


# -- bad input: exit 2, one line naming the file and key, no traceback ------------------------


def test_negative_radius_subprocess_exits_2_naming_file_and_key(scenes):
    """A real `invqp run` on a scene with radius = -0.2 exits 2 with one line naming the file,
    the key obstacles[0].radius and the expectation, and no traceback."""
    proc = subprocess.run(
        [str(INVQP), "run", str(scenes["bad"]), "--out", str(scenes["bad"].parent / "x")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert str(scenes["bad"]) in lines[0]
    assert "obstacles[0].radius" in lines[0]
    assert "> 0" in lines[0] and "-0.2" in lines[0]
    assert not (scenes["bad"].parent / "x").exists()  # rejected before anything ran


@pytest.mark.parametrize("command", ["run", "compare"])
def test_negative_radius_in_process_for_run_and_compare(command, scenes, capsys):
    """Both simulating commands reject the broken scene with exit 2 and the key path."""
    code, out, err = invoke([command, str(scenes["bad"])], capsys)
    assert code == 2
    assert err.strip() == (
        f"invqp: error: {scenes['bad']}: obstacles[0].radius: must be > 0, got -0.2"
    )
    assert out == ""


def test_missing_scene_file_exits_2_naming_the_file(tmp_path, capsys):
    """A scene file that does not exist: exit 2, one line with its path, no traceback."""
    missing = tmp_path / "nowhere.toml"
    code, _, err = invoke(["run", str(missing)], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert str(missing) in err and "Traceback" not in err


@pytest.mark.parametrize("command", ["run", "compare"])
def test_unknown_backend_exits_2_naming_it_and_the_valid_ones(command, scenes, capsys):
    """`--backend nope`: exit 2, one line naming the backend and listing analytic as valid."""
    code, _, err = invoke([command, str(scenes["short"]), "--backend", "nope"], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert "backend" in lines[0] and "'nope'" in lines[0] and "analytic" in lines[0]


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["run", "{short}", "--bogus"], "--bogus"),
        (["run", "{short}", "--supervisor", "foo"], "foo"),
        (["frobnicate"], "frobnicate"),
        (["run"], "scene"),
    ],
    ids=["unknown-option", "bad-supervisor", "unknown-command", "missing-scene-argument"],
)
def test_bad_options_exit_2_with_one_error_line(argv, needle, scenes, capsys):
    """Bad options exit 2 with the usage and one `error:` line naming the problem."""
    argv = [a.format(short=scenes["short"]) for a in argv]
    code, out, err = invoke(argv, capsys)
    assert code == 2
    errors = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(errors) == 1 and needle in errors[0]
    assert "Traceback" not in err and out == ""


def test_scenes_with_missing_directory_is_bad_input(tmp_path, capsys):
    """`invqp scenes --dir` on a folder that does not exist is bad input (exit 2 naming it)."""
    code, _, err = invoke(["scenes", "--dir", str(tmp_path / "none")], capsys)
    assert code == 2 and str(tmp_path / "none") in err


def test_unknown_backend_names_the_option(capsys):
    """`--backend nope` is refused before anything runs, naming the option and the choices."""
    code, _, err = invoke(["run", "scenes/paper_lwr4.toml", "--backend", "nope"], capsys)
    assert code == 2 and "--backend" in err and "analytic" in err


# -- run -------------------------------------------------------------------------------------


def test_run_writes_metrics_with_every_interface_key(run_dir):
    """metrics.json of a 4 s run holds every documented metric (docs/reproduction.md §7)."""
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert not METRIC_KEYS - set(metrics)
    assert metrics["supervisor"] == "augmented"
    assert metrics["cycles"] == 2000  # 4 s at 500 Hz
    assert metrics["max_violation_m"] <= 1e-3
    assert metrics["first_activation_s"] is not None and 2.5 < metrics["first_activation_s"] < 4
    assert metrics["cycle_time_us_median"] <= metrics["cycle_time_us_p99"]
    assert metrics["integrated_abs_force_Ns"] <= metrics["integrated_force_norm_Ns"] + 1e-12


def test_run_writes_the_time_series(run_dir):
    """log.npz holds t, q, dq, tau_c, tau_no, h, phi, active, F with one row per cycle."""
    with np.load(run_dir / "log.npz") as log:
        assert not LOG_KEYS - set(log.files)
        n = len(log["t"])
        assert n == 2000
        np.testing.assert_allclose(np.diff(log["t"]), 0.002)
        assert log["q"].shape == log["dq"].shape == log["tau_c"].shape == (n, 7)
        assert log["tau_no"].shape == (n, 7) and log["F"].shape == (n, 3)
        assert log["h"].shape == log["phi"].shape == log["active"].shape
        assert log["h"].shape[0] == n and log["active"].dtype == bool
        assert log["active"].any()
        metrics = json.loads((run_dir / "metrics.json").read_text())
        assert log["h"].max() == pytest.approx(metrics["max_violation_m"])


def test_run_writes_png_plots(run_dir):
    """The run folder holds PNG plots (real PNG files, not empty)."""
    pngs = sorted(run_dir.glob("*.png"))
    assert pngs
    for png in pngs:
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png.name


def test_run_prints_the_metrics_as_json(scenes, tmp_path, capsys):
    """`invqp run` prints metrics.json's content as JSON on stdout (plain supervisor, 4 s)."""
    out_dir = tmp_path / "plain"
    code, out, _ = invoke(
        ["run", str(scenes["short"]), "--supervisor", "plain", "--out", str(out_dir)], capsys
    )
    assert code == 0
    printed = json.loads(out)
    assert printed == json.loads((out_dir / "metrics.json").read_text())
    assert printed["supervisor"] == "plain" and printed["max_violation_m"] <= 1e-3


def test_run_without_plots_and_with_timings(scenes, tmp_path, capsys):
    """--no-plots writes metrics.json and log.npz only; --timings prints each phase [s] and
    the median step as one JSON line on stderr."""
    out_dir = tmp_path / "bare"
    argv = ["run", str(scenes["short"]), "--duration", "0.1", "--out", str(out_dir)]
    code, _, err = invoke([*argv, "--no-plots", "--timings"], capsys)
    assert code == 0
    assert sorted(p.name for p in out_dir.iterdir()) == ["log.npz", "metrics.json"]
    line = [ln for ln in err.splitlines() if ln.startswith("timings: ")][-1]
    timings = json.loads(line.removeprefix("timings: "))
    assert {"load_s", "simulate_s", "write_s"} <= set(timings) and "plots_s" not in timings
    assert timings["cycles"] == 50 and 0 < timings["median_step_s"] < timings["simulate_s"]


def test_plots_drawn_here_when_the_child_cannot(scenes, tmp_path, monkeypatch):
    """A plot child that fails (here: its drawing raises) is replaced by drawing in the
    command's own process: the PNG plots are written all the same."""
    from invqp.cli import plot_worker

    def broken(stream):
        raise RuntimeError("no plots here")

    monkeypatch.setattr(plot_worker, "draw_from", broken)
    out_dir = tmp_path / "fallback"
    argv = ["run", str(scenes["short"]), "--duration", "0.1", "--out", str(out_dir)]
    assert main(argv) == 0
    assert {"force.png", "h.png", "activation.png", "path.png"} <= {
        p.name for p in out_dir.iterdir()
    }


def test_module_command_leaves_with_its_output_exit_code_and_files(scenes, tmp_path):
    """`python -m invqp.cli run` skips the interpreter's teardown yet exits 3 when stopped
    (here 0: the run is fine), prints the whole metrics JSON, writes its files and plots."""
    out_dir = tmp_path / "module"
    argv = ["run", str(scenes["short"]), "--duration", "0.1", "--out", str(out_dir)]
    proc = subprocess.run(
        [sys.executable, "-m", "invqp.cli", *argv], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == json.loads((out_dir / "metrics.json").read_text())
    assert {"force.png", "h.png", "activation.png", "path.png", "log.npz"} <= {
        p.name for p in out_dir.iterdir()
    }


@pytest.mark.parametrize("thread", [False, True])
def test_leave_runs_exit_handlers_flushes_and_keeps_the_code(thread):
    """`leave(code)`: the atexit handlers run, buffered stdout is flushed, the exit status is
    the code; with another thread running it waits for it (an ordinary exit)."""
    script = (
        "import atexit, sys, threading, time\n"
        "from invqp.cli.__main__ import leave\n"
        "atexit.register(lambda: print('handler', flush=True))\n"
        f"if {thread}:\n"
        "    threading.Thread(target=lambda: (time.sleep(0.3), print('thread'))).start()\n"
        "sys.stdout.write('buffered ')\n"
        "leave(3)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 3, proc.stderr
    assert proc.stdout.split() == (
        ["buffered", "thread", "handler"] if thread else ["buffered", "handler"]
    )


def test_unsupervised_run_violates_what_augmented_prevents(scenes, tmp_path, capsys):
    """Over 6 s `--supervisor none` lets the ball 5+ cm into the margin; augmented keeps ≤ 1 mm."""
    results = {}
    for kind in ("none", "augmented"):
        out_dir = tmp_path / kind
        code, _, err = invoke(
            ["run", str(scenes["six"]), "--supervisor", kind, "--out", str(out_dir)], capsys
        )
        assert code == 0, err
        results[kind] = json.loads((out_dir / "metrics.json").read_text())
    assert results["none"]["supervisor"] == "none"
    assert results["none"]["max_violation_m"] > 0.05
    assert results["none"]["first_activation_s"] is None  # no supervisor: never active
    assert results["augmented"]["max_violation_m"] <= 1e-3


# -- compare ---------------------------------------------------------------------------------


def test_compare_writes_report_and_prints_table(scenes, tmp_path, capsys):
    """`invqp compare` writes compare.json (scene, runs, reductions as fractions, paper), the
    figures, and prints a table with plain and augmented columns."""
    out_dir = tmp_path / "cmp"
    code, out, err = invoke(["compare", str(scenes["short"]), "--out", str(out_dir)], capsys)
    assert code == 0, err
    report = json.loads((out_dir / "compare.json").read_text())
    assert report["scene"] == "paper_lwr4"
    plain, aug = report["runs"]["plain"], report["runs"]["augmented"]
    assert not METRIC_KEYS - set(plain) and not METRIC_KEYS - set(aug)
    assert plain["supervisor"] == "plain" and aug["supervisor"] == "augmented"
    red = report["reduction"]
    expected = 1 - aug["integrated_abs_force_Ns"] / plain["integrated_abs_force_Ns"]
    assert red["integrated_abs_force"] == pytest.approx(expected)
    assert red["max_abs_force"] == pytest.approx(
        1 - aug["max_abs_force_N"] / plain["max_abs_force_N"]
    )
    assert -1.0 < red["max_torque_step"] <= 1.0  # a fraction, not a percentage
    assert report["paper"]["integrated_abs_force"] == pytest.approx(0.897)
    for name in ("force.png", "h.png", "activation.png"):
        assert (out_dir / name).read_bytes()[:4] == b"\x89PNG", name
    header = next(ln for ln in out.splitlines() if ln.startswith("metric"))
    assert [c.strip() for c in header.split("|")][:3] == ["metric", "plain", "augmented"]
    assert "max violation" in out and "chattering" in out
    assert "departures from the paper" in out and "lookahead" in out
    assert "lookahead: a row is also activated" in "".join(report["departures"]["augmented"])
