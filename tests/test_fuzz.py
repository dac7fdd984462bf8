"""The scene fuzzer (invqp/sim/fuzz*.py, `invqp fuzz`): reproducible scenes that load, start
feasible and hold nominal gains inside the sampled-data region; the classes; bad options;
`invqp run` reproducing a fuzzed run; and a fuzz subset with no supervisor-made divergence."""

from __future__ import annotations

import json
import math
import time
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from invqp.cli import main
from invqp.exceptions import InvalidInput
from invqp.robot.checks import sampled_data_warnings
from invqp.scene import load_scene
from invqp.scene.models.constraints import SceneWarning
from invqp.sim.campaign import fuzz as fz
from invqp.sim.campaign.fuzz import (
    KINDS,
    MOTIONS,
    OBSTACLE_SHAPES,
    draw_scene,
    draw_seed,
    peak_speed,
    scene_toml,
    write_scene,
)
from invqp.sim.campaign.fuzz import campaign as fz_campaign
from invqp.sim.campaign.fuzz.robots import ROBOTS, parse_robots
from invqp.sim.campaign.report import comparable
from invqp.sim.campaign.vary import sample_seed

#: the fuzz subset of `make test`: seed, scenes, simulated time [s]
SUBSET_SEED, SUBSET_SAMPLES, SUBSET_DURATION = 14, 20, 1.5
#: scenes drawn (not run) for the checks of the generator
DRAWN = 40


@pytest.fixture(scope="module")
def drawn(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[Any, Path]]:
    """DRAWN scenes of seed 3, written to disk: (draft, path)."""
    folder = tmp_path_factory.mktemp("drawn")
    out = []
    for i in range(DRAWN):
        d = draw_scene(3, i, duration=4.0)
        out.append((d, write_scene(d, folder)))
    return out


def test_same_seed_and_index_give_the_same_scene_byte_for_byte(tmp_path: Path) -> None:
    """A sample's scene file and mesh files depend on (seed, index, attempt) only: drawn
    twice they are identical bytes; another seed, index or attempt draws another scene."""
    for i in range(6):
        a, b = draw_scene(5, i, duration=3.0), draw_scene(5, i, duration=3.0)
        pa, pb = write_scene(a, tmp_path / "a"), write_scene(b, tmp_path / "b")
        assert pa.read_bytes() == pb.read_bytes()
        for name in a.meshes:
            assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
        assert a.seed == sample_seed(5, i) == draw_seed(5, i, 0)
    base = scene_toml(draw_scene(5, 0).tables)
    assert scene_toml(draw_scene(6, 0).tables) != base
    assert scene_toml(draw_scene(5, 1).tables) != base
    assert scene_toml(draw_scene(5, 0, attempt=1).tables) != base
    assert draw_seed(5, 0, 1) not in (draw_seed(5, 0, 0), draw_seed(5, 0, 2))


def test_every_drawn_scene_loads_and_covers_every_kind(drawn: list[tuple[Any, Path]]) -> None:
    """Every drawn scene validates as a scene file without a warning (the same tables come
    back), and over the draws every robot, plant, obstacle shape, motion and constraint kind
    occurs."""
    seen: Counter[str] = Counter()
    for draft, path in drawn:
        with warnings.catch_warnings():
            warnings.simplefilter("error", SceneWarning)  # e.g. a limit the drive cannot give
            scene = load_scene(path)
        assert scene.duration == 4.0 and scene.name == draft.tables["name"]
        assert [o.name for o in scene.obstacles] == [o["name"] for o in draft.tables["obstacles"]]
        assert 1 <= len(scene.obstacles) <= 5
        assert {c.type for c in scene.constraints} <= set(KINDS)
        seen.update([f"robot:{draft.robot}", f"plant:{draft.plant}"])
        seen.update(f"shape:{o['shape']}" for o in draft.tables["obstacles"])
        seen.update(f"motion:{o['motion']['type']}" for o in draft.tables["obstacles"])
        seen.update(f"kind:{c['type']}" for c in draft.tables["constraints"])
        seen.update(f"body:{b['shape']}" for b in draft.tables["robot"]["bodies"])
        seen.update([f"controller:{draft.tables['controller']['type']}"])
    expected = (
        [f"robot:{r}" for r in ROBOTS]
        + ["plant:ideal", "plant:realistic"]
        + [f"shape:{s}" for s in OBSTACLE_SHAPES]
        + [f"motion:{m}" for m in MOTIONS]
        + [f"kind:{k}" for k in KINDS]
        + ["body:sphere", "body:capsule", "body:box"]
        + ["controller:joint_impedance", "controller:cartesian_impedance"]
    )
    missing = [e for e in expected if not seen[e]]
    assert not missing, f"never drawn in {DRAWN} scenes: {missing}"


def test_drawn_scenes_start_feasible_with_stable_gains(drawn: list[tuple[Any, Path]]) -> None:
    """At q0 (at rest, t = 0) every constraint row holds (h ≤ 0; distance rows at least
    the margin apart), no obstacle moves faster than 0.5 m/s, and the nominal's gains pass
    the core's sampled-data check (invqp.robot.checks) also on a plant 15 % lighter."""
    for draft, path in drawn:
        scene = load_scene(path)
        sup = scene.build_supervisor("plain")
        assert sup is not None
        q0 = scene.q0
        gravity = sup.robot.gravity(q0)
        h = sup.values(0.0, q0, np.zeros_like(q0), tau=gravity, previous_tau=gravity)
        worst = int(np.nanargmax(h))
        assert np.nanmax(h) <= 0.0, f"{path.name}: {sup.row_names[worst]} h = {h[worst]}"
        for o in draft.features["obstacles"]:
            assert o["speed"] <= 0.5 + 1e-9
        controller = sup.controller
        M = sup.robot.inertia(q0) * 0.85
        warned = sampled_data_warnings(controller, q0, scene.dt, inertia=M)
        assert not warned, f"{path.name}: {warned}"


def test_peak_speed_of_the_step_response() -> None:
    """peak_speed(ζ) is the largest speed of the unit step of x'' + 2ζx' + x = 1 (checked
    against a fine integration on both sides of critical damping)."""
    for zeta in (0.3, 1.0, 2.5):
        x = v = top = 0.0
        dt = 1e-4
        for _ in range(150_000):
            v += (1.0 - x - 2 * zeta * v) * dt
            x += v * dt
            top = max(top, v)
        assert peak_speed(zeta) == pytest.approx(top, rel=1e-3)
    assert peak_speed(1.0) == pytest.approx(math.exp(-1.0))


def _metrics(**kw: Any) -> dict[str, Any]:
    base: dict[str, Any] = {
        "diverged_at_s": None,
        "stopped_at_s": None,
        "relaxed_cycles": 0,
        "violations": {"distance": 0.0, "joint_velocity": 0.0, "torque": 0.0},
    }
    return {**base, **kw}


KIND_OF = {"distance": "distance", "joint_velocity": "joint_velocity", "torque": "torque"}


@pytest.mark.parametrize(
    ("none", "run", "expected"),
    [
        (_metrics(), _metrics(), "ok"),
        (_metrics(), _metrics(relaxed_cycles=3), "relaxed"),
        (_metrics(), _metrics(violations={"distance": 0.0011}), "violated"),
        (_metrics(), _metrics(violations={"distance": 0.0009}), "ok"),
        (_metrics(), _metrics(violations={"joint_velocity": 0.051}), "violated"),
        (_metrics(), _metrics(violations={"joint_velocity": 0.049}), "ok"),
        (_metrics(), _metrics(violations={"torque": 1e-3}), "violated"),
        (_metrics(), _metrics(violations={"drive_torque": 1e-3}), "violated"),
        (_metrics(), _metrics(violations={"approach_speed": 5.0}), "ok"),
        (_metrics(), _metrics(stopped_at_s=1.2, violations={"distance": 0.01}), "stopped"),
        (_metrics(), _metrics(diverged_at_s=2.0, stopped_at_s=1.0), "supervisor_diverged"),
        (_metrics(diverged_at_s=0.5), _metrics(diverged_at_s=2.0), "nominal_unstable"),
        (_metrics(diverged_at_s=0.5), _metrics(), "nominal_unstable"),
        (_metrics(), {"error": "ValueError: boom"}, "crashed"),
        ({"error": "x"}, _metrics(relaxed_cycles=1), "relaxed"),
    ],
)
def test_classes_of_crafted_runs(none: dict[str, Any], run: dict[str, Any], expected: str) -> None:
    """classify: the first class that applies, in the order crashed, nominal_unstable,
    supervisor_diverged, stopped, violated (1 mm, 0.05 rad/s, any torque), relaxed, ok."""
    kinds = {**fz.DRIVE_LIMITS, **KIND_OF, "approach_speed": "approach_speed"}
    assert fz.classify(none, run, kinds) == expected


def test_counts_and_table_of_crafted_samples() -> None:
    """counts: per robot × plant × supervisor × class, per supervisor, per robot's
    supervisor divergences, totals and the nominal's hits; the table has a line per group
    with the worst distance violation and its sample, and `failing` lists the exit-3 runs."""
    runs = {"none": _metrics(violations={"distance": 0.02})}

    def sample(i: int, robot: str, plant: str, plain: str, aug: str, v: float) -> dict[str, Any]:
        r = {**runs, "plain": _metrics(max_violation_m=v), "augmented": _metrics()}
        return {
            "index": i,
            "robot": robot,
            "plant": plant,
            "runs": r,
            "class": {"plain": plain, "augmented": aug},
        }

    samples = [
        sample(0, "ur5", "ideal", "ok", "supervisor_diverged", 0.0005),
        sample(1, "ur5", "ideal", "violated", "ok", 0.004),
        sample(2, "lwr4", "realistic", "relaxed", "crashed", -0.01),
    ]
    c = fz.counts(samples)
    assert c["by_robot"]["ur5"]["ideal"]["plain"]["violated"] == 1
    assert c["by_robot"]["ur5"]["ideal"]["augmented"]["supervisor_diverged"] == 1
    assert c["by_supervisor"]["plain"] == {
        **dict.fromkeys(fz.CLASSES, 0),
        "ok": 1,
        "violated": 1,
        "relaxed": 1,
    }
    assert c["total"]["ok"] == 2 and c["runs"] == 6
    assert c["supervisor_diverged_by_robot"] == {"ur5": 1, "lwr4": 0}
    assert c["nominal_hits"] == {"count": 3, "of": 3}
    text = fz.table({"samples": samples, "counts": c})
    line = next(ln for ln in text.splitlines() if ln.startswith("ur5") and " plain " in ln)
    assert line.endswith("4.000 (1)")
    assert fz.failing({"samples": samples}) == [
        (0, "augmented", "supervisor_diverged"),
        (2, "augmented", "crashed"),
    ]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--robots", "ur5,nosuch"], "lwr4, panda"),
        (["--robots", "kinova"], "continuous joints"),
        (["--samples", "0"], "--samples"),
        (["--duration", "-1"], "--duration"),
        (["--workers", "0"], "--workers"),
        (["--seed", "-3"], "--seed"),
    ],
)
def test_bad_fuzz_options_exit_2(
    args: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Bad options exit 2 naming what is wrong (unknown robots: the valid names), before
    anything is written."""
    base = ["fuzz", "--samples", "2", "--out", str(tmp_path / "out")]
    assert main([*base, *args]) == 2
    assert needle in capsys.readouterr().err
    assert not (tmp_path / "out" / "fuzz.json").exists()


def test_argparse_refusals_and_an_existing_file_exit_2(tmp_path: Path) -> None:
    """--plant / --supervisor / --engine outside their choices, a missing --out and an
    --out that is a file exit 2."""
    out = ["--out", str(tmp_path / "o")]
    for bad in (["--plant", "real"], ["--supervisor", "none"], ["--engine", "dask"]):
        with pytest.raises(SystemExit) as exc:
            main(["fuzz", "--samples", "1", *out, *bad])
        assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["fuzz", "--samples", "1"])
    assert exc.value.code == 2
    file = tmp_path / "file"
    file.write_text("x")
    assert main(["fuzz", "--samples", "1", "--out", str(file)]) == 2
    with pytest.raises(InvalidInput, match="--robots"):
        parse_robots("")


@pytest.fixture(scope="module")
def subset(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path, float]:
    """The fuzz subset: SUBSET_SAMPLES scenes of seed SUBSET_SEED, SUBSET_DURATION s each,
    none + plain + augmented on the local engine with 2 workers: (report, out, wall [s])."""
    out = tmp_path_factory.mktemp("fuzz")
    start = time.perf_counter()
    report = fz.fuzz(
        SUBSET_SAMPLES,
        out,
        seed=SUBSET_SEED,
        workers=2,
        duration=SUBSET_DURATION,
        progress=False,
        diagnose=False,
    )
    return report, out, time.perf_counter() - start


def test_fuzz_json_has_the_contract_shape(subset: tuple[dict[str, Any], Path, float]) -> None:
    """fuzz.json: seed, one sample per index with its seed, robot, plant, scene path,
    the three runs' metrics and the two classes, and counts that add up to the runs."""
    report, out, _ = subset
    on_disk = json.loads((out / "fuzz.json").read_text())
    assert on_disk["seed"] == SUBSET_SEED
    samples = on_disk["samples"]
    assert [s["index"] for s in samples] == list(range(SUBSET_SAMPLES))
    for s in samples:
        assert s["seed"] == draw_seed(SUBSET_SEED, s["index"], s["features"]["attempt"])
        assert s["robot"] in ROBOTS and s["plant"] in ("ideal", "realistic")
        assert s["scene"] == f"scenes/{s['index']:04d}.toml" and (out / s["scene"]).is_file()
        assert set(s["runs"]) == {"none", "plain", "augmented"}
        assert set(s["class"]) == {"plain", "augmented"}
        assert set(s["class"].values()) <= set(fz.CLASSES)
        for m in s["runs"].values():
            assert "error" in m or m["cycles"] <= round(SUBSET_DURATION * 500)
    assert on_disk["counts"]["runs"] == 2 * SUBSET_SAMPLES
    assert sum(on_disk["counts"]["total"].values()) == 2 * SUBSET_SAMPLES


def test_invqp_run_reproduces_a_fuzzed_run(
    subset: tuple[dict[str, Any], Path, float], tmp_path: Path
) -> None:
    """`invqp run DIR/scenes/NNNN.toml --supervisor KIND` gives the metrics fuzz.json holds
    (all but the wall-clock figures), for a realistic-plant sample when there is one."""
    report, out, _ = subset
    samples = [s for s in report["samples"] if "error" not in s["runs"]["augmented"]]
    s = next((s for s in samples if s["plant"] == "realistic"), samples[0])
    main(["run", str(out / s["scene"]), "--supervisor", "augmented", "--out", str(tmp_path)])
    rerun = json.loads((tmp_path / "metrics.json").read_text())
    # the same trajectory; the post-run metrics (the batched damped least-squares force,
    # the final singular value) may differ in the last digits with the BLAS threads of a
    # worker process (one) and of the command (all)
    recorded = comparable(s["runs"]["augmented"])
    again = comparable(rerun)
    assert again.keys() == recorded.keys()
    for key, value in recorded.items():
        if isinstance(value, float) and isinstance(again[key], float):
            assert again[key] == pytest.approx(value, rel=1e-9, abs=1e-15), key
        else:
            assert again[key] == value, key
    assert rerun["cycles"] > 0


def test_fuzz_subset_has_no_supervisor_made_divergence(
    subset: tuple[dict[str, Any], Path, float],
) -> None:
    """Over the subset no supervised run diverges where the nominal alone does not, and
    none raises."""
    report, out, _ = subset
    bad = [
        f"sample {s['index']} (seed {s['seed']}, {s['robot']}, {s['plant']}) [{kind}]: {cls}"
        f" -> invqp run {out / s['scene']} --supervisor {kind}"
        for s in report["samples"]
        for kind, cls in s["class"].items()
        if cls in fz.FAILING
    ]
    assert not bad, "\n".join(bad)


def test_fuzz_json_text_and_markdown_of_crafted_samples() -> None:
    """dumps gives JSON that reads back to the report (one sample per line), and the
    Markdown report lists the failing runs with what they hit and the distance share."""
    runs = {"none": _metrics(), "plain": _metrics(max_violation_m=0.002), "augmented": _metrics()}
    report = {
        "seed": 1,
        "samples": [
            {
                "index": 0,
                "seed": 9,
                "robot": "ur5",
                "plant": "ideal",
                "runs": runs,
                "class": {"plain": "violated", "augmented": "supervisor_diverged"},
                "broken": {"plain": {"distance": 0.002}},
                "diagnosis": {"augmented": {"joint": "wrist_3_joint", "speed": 12.0, "at_s": 1.5}},
                "features": {
                    "controller": "joint_impedance",
                    "constraints": ["distance"],
                    "obstacles": [{"shape": "box", "motion": "linear", "aim": "target"}],
                },
            },
        ],
    }
    report["counts"] = fz.counts(report["samples"])
    text = fz.dumps(report)
    assert json.loads(text) == report and len(text.splitlines()) > 3
    md = fz.markdown(report)
    assert "wrist_3_joint ran away first" in md and "distance 0.002" in md
    assert "distance ≤ 1 mm: 1 of 2 runs (50.0 %)" in md


def test_the_reliability_report_comes_from_its_campaign_file() -> None:
    """docs/reliability.md holds the Markdown report of docs/reliability/fuzz.json as
    `python -m invqp.sim.campaign.fuzz` prints it (the numbers of the page come from the file), and
    that file's counts are those of its samples."""
    root = Path(__file__).resolve().parents[1]
    report = json.loads((root / "docs" / "reliability" / "fuzz.json").read_text())
    assert report["counts"] == fz.counts(report["samples"])
    assert fz.markdown(report) in (root / "docs" / "reliability.md").read_text()


def test_an_interrupted_campaign_resumes_from_its_journal(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every finished run is journalled in fuzz.runs.jsonl; started again in the same
    folder, the campaign runs nothing it has recorded and writes the same samples."""
    first = fz.fuzz(
        2,
        tmp_path,
        seed=4,
        supervisor="plain",
        workers=1,
        duration=0.1,
        progress=False,
        diagnose=False,
    )
    lines = (tmp_path / fz.RUNS_FILE).read_text().splitlines()
    assert len(lines) == 4  # 2 scenes × (none, plain)
    ran: list[int] = []
    real = fz_campaign._engine

    def counting(engine: str, tasks: Any, workers: int) -> Any:
        ran.append(len(tasks))
        return real(engine, tasks, workers)

    monkeypatch.setattr(fz_campaign, "_engine", counting)
    again = fz.fuzz(
        2,
        tmp_path,
        seed=4,
        supervisor="plain",
        workers=1,
        duration=0.1,
        progress=False,
        diagnose=False,
    )
    assert ran == [] and again["samples"] == first["samples"]
    again = fz.fuzz(
        3,
        tmp_path,
        seed=4,
        supervisor="plain",
        workers=1,
        duration=0.1,
        progress=False,
        diagnose=False,
    )
    assert ran == [2] and again["samples"][:2] == first["samples"]
