"""Monte-Carlo sweeps (invqp/sim/campaign/sweep.py, `invqp sweep`): variations, seeds,
engines, rerun."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from invqp.cli import main
from invqp.exceptions import InvalidInput
from invqp.scene import SceneError
from invqp.sim.campaign import sweep as sw

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenes" / "paper_lwr4.toml"
# the ball starts close and fast, so that every sample of a 1 s run touches the constraint
VARY = [
    "obstacles[0].motion.velocity[1]=uniform(0.2,0.3)",
    "obstacles[0].motion.start[1]=uniform(-0.42,-0.38)",
    "plant.mass_scale=choice(0.95,1.0,1.05)",
]
DURATION = 1.0


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    """4 samples of the paper scene on the local engine (2 processes), written to disk."""
    report = sw.sweep(PAPER, 4, VARY, seed=7, workers=2, duration=DURATION, progress=False)
    out = tmp_path_factory.mktemp("sweep")
    return report, sw.write(report, out)


def test_local_sweep_records_every_sample_and_the_worst(
    local_sweep: tuple[dict[str, Any], Path],
) -> None:
    """sweep.json holds every sample with its seed, params (inside their distributions) and
    metrics, the worst sample of each metric, and the summary figure is written."""
    report, path = local_sweep
    on_disk = json.loads(path.read_text())
    assert on_disk["engine"] == "local" and on_disk["scene"] == "paper_lwr4"
    samples = on_disk["samples"]
    assert [s["index"] for s in samples] == [0, 1, 2, 3]
    assert [s["seed"] for s in samples] == [sw.sample_seed(7, i) for i in range(4)]
    assert len({s["seed"] for s in samples}) == 4
    for s in samples:
        p = s["params"]
        assert 0.2 <= p["obstacles[0].motion.velocity[1]"] < 0.3
        assert -0.42 <= p["obstacles[0].motion.start[1]"] < -0.38
        assert p["plant.mass_scale"] in (0.95, 1.0, 1.05)
        assert s["metrics"]["cycles"] == round(DURATION * 500)
        assert s["metrics"]["first_activation_s"] is not None  # the sample did touch
    for key, worst in on_disk["worst"].items():
        values = [s["metrics"][key] for s in samples if s["metrics"][key] is not None]
        assert worst["value"] == max(values)
        assert samples[worst["index"]]["metrics"][key] == worst["value"]
    assert (path.parent / "sweep.png").stat().st_size > 10_000


def test_ray_engine_gives_the_local_metrics(local_sweep: tuple[dict[str, Any], Path]) -> None:
    """A real local Ray with 2 workers gives the same params and metrics (wall-clock
    figures excepted) as the local process pool for the same seed."""
    local, _ = local_sweep
    ray = sw.sweep(
        PAPER, 4, VARY, seed=7, engine="ray", workers=2, duration=DURATION, progress=False
    )
    assert ray["engine"] == "ray" and ray["workers"] == 2
    assert len(ray["samples"]) == 4
    for a, b in zip(local["samples"], ray["samples"], strict=True):
        assert (a["index"], a["seed"], a["params"]) == (b["index"], b["seed"], b["params"])
        assert sw.comparable(a["metrics"]) == sw.comparable(b["metrics"])
    assert {k: v["index"] for k, v in local["worst"].items()} == {
        k: v["index"] for k, v in ray["worst"].items()
    }


def test_rerun_reproduces_a_sample_exactly(
    local_sweep: tuple[dict[str, Any], Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """`invqp sweep SCENE --rerun sweep.json --index i` reruns sample i alone in this process
    with the metrics recorded by the pool (wall-clock figures excepted)."""
    report, path = local_sweep
    out = tmp_path / "again"
    code = main(["sweep", str(PAPER), "--rerun", str(path), "--index", "2", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    assert "identical" in capsys.readouterr().err
    again = json.loads((out / "metrics.json").read_text())
    assert sw.comparable(again) == sw.comparable(report["samples"][2]["metrics"])


def test_samples_depend_on_seed_and_index_only() -> None:
    """A sample's seed and values depend on (S, i) alone: the same for any N, different
    for another index or another S; the drawn value is the one the scene is built with."""
    variations = [sw.parse_vary(v) for v in VARY]
    seeds = [sw.sample_seed(3, i) for i in range(50)]
    assert len(set(seeds)) == 50 and sw.sample_seed(4, 0) != seeds[0]
    assert sw.draw_params(variations, seeds[5]) == sw.draw_params(variations, seeds[5])
    assert sw.draw_params(variations, seeds[5]) != sw.draw_params(variations, seeds[6])
    # SeedSequence(S).spawn(N)[i] for any N
    spawned = np.random.SeedSequence(3).spawn(7)[5].generate_state(1)[0]
    assert seeds[5] == int(spawned)
    _, base, _ = sw.scene_tables(PAPER)
    params = sw.draw_params(variations, seeds[5])
    task = sw.SampleTask(str(PAPER), base, 5, seeds[5], params)
    scene = sw.load_sample(task)
    motion = scene.obstacles[0].motion.state(0.0)
    assert motion.velocity[1] == params["obstacles[0].motion.velocity[1]"]
    assert motion.position[1] == params["obstacles[0].motion.start[1]"]
    assert scene.plant["mass_scale"] == params["plant.mass_scale"]
    assert scene.plant["seed"] == seeds[5]  # the plant's noise is seeded per sample
    assert base["obstacles"][0]["motion"]["velocity"][1] == 0.1  # the base is untouched


def test_distributions_draw_within_their_support() -> None:
    """uniform stays in [a, b), normal has the asked mean and spread, choice picks only its
    values (numbers, booleans and strings)."""
    rng = np.random.default_rng(0)
    u = sw.parse_distribution("uniform(-1, 2.5)")
    xs = np.array([u.draw(rng) for _ in range(2000)])
    assert xs.min() >= -1 and xs.max() < 2.5 and abs(xs.mean() - 0.75) < 0.1
    n = sw.parse_distribution("normal(1.0,0.1)")
    ys = np.array([n.draw(rng) for _ in range(2000)])
    assert abs(ys.mean() - 1.0) < 0.01 and abs(ys.std() - 0.1) < 0.01
    c = sw.parse_distribution("choice(plain, 'augmented', 3, 0.5, true)")
    assert c.args == ("plain", "augmented", 3, 0.5, True)
    assert {repr(c.draw(rng)) for _ in range(200)} == {repr(v) for v in c.args}


@pytest.mark.parametrize(
    "text",
    [
        "obstacles[0].radius",
        "=uniform(0,1)",
        "obstacles[0].radius=uniform(1,0)",
        "obstacles[0].radius=uniform(0)",
        "obstacles[0].radius=uniform(a,b)",
        "obstacles[0].radius=normal(0,-1)",
        "obstacles[0].radius=gauss(0,1)",
        "obstacles[0].radius=choice()",
        "obstacles[0].radius=uniform(0,inf)",
        "obstacles..radius=uniform(0,1)",
        "obstacles[x].radius=uniform(0,1)",
    ],
)
def test_bad_vary_syntax_is_refused(text: str) -> None:
    """A --vary that is not KEY=DIST with a valid key path and distribution raises
    InvalidInput naming --vary."""
    with pytest.raises(InvalidInput) as err:
        sw.parse_vary(text)
    assert str(err.value).startswith("--vary: ")


@pytest.mark.parametrize(
    ("vary", "key", "says"),
    [
        ("obstacles[0].motion.velocty[1]=uniform(0,1)", "obstacles[0].motion.velocty", "no such"),
        ("obstacles[3].radius=uniform(0.1,0.2)", "obstacles[3]", "out of range"),
        ("obstacles[0]=uniform(0,1)", "obstacles[0]", "not a value"),
        ("duration.x=uniform(0,1)", "duration", "not a table"),
        ("plant.mass_scal=uniform(0.9,1.1)", "plant.mass_scal", "unknown key"),
        ("obstacles[0].radius=uniform(-0.3,-0.2)", "obstacles[0].radius", "must be > 0"),
    ],
)
def test_unknown_key_paths_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], vary: str, key: str, says: str
) -> None:
    """A key path the scene does not have, or a drawn value the scene refuses, exits 2 with
    `file: key.path: message` before any simulation runs (no output written)."""
    out = tmp_path / "out"
    code = main(["sweep", str(PAPER), "--samples", "3", "--vary", vary, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert f"{PAPER}: {key}: " in err and says in err and "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize(
    "args",
    [
        ["--samples", "0"],
        ["--samples", "2", "--workers", "0"],
        ["--samples", "2", "--seed", "-1"],
        ["--samples", "2", "--address", "127.0.0.1:6379"],
        ["--samples", "2", "--duration", "0"],
        [],
        ["--rerun", "missing.json"],
    ],
)
def test_bad_sweep_options_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str]
) -> None:
    """Impossible sweep options (no samples, no workers, a Ray address without the Ray
    engine, a rerun without its file or index) exit 2 with a message."""
    code = main(["sweep", str(PAPER), *args, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("invqp: error: --"), err


def test_set_key_adds_a_default_key_but_not_a_path() -> None:
    """A missing last key (a default) is added, a missing table on the way too, but a
    missing list is an error naming the key."""
    data: dict[str, Any] = {"plant": {}, "obstacles": [{"radius": 0.2}]}
    sw.set_key(data, ("plant", "mass_scale"), 1.1, "x.toml")
    sw.set_key(data, ("controller", "stiffness"), 200.0, "x.toml")
    sw.set_key(data, ("obstacles", 0, "radius"), 0.3, "x.toml")
    assert data == {
        "plant": {"mass_scale": 1.1},
        "controller": {"stiffness": 200.0},
        "obstacles": [{"radius": 0.3}],
    }
    with pytest.raises(SceneError, match=r"x\.toml: robot\.bodies: no such key"):
        sw.set_key(data, ("robot", "bodies", 0, "radius"), 0.1, "x.toml")
