"""benchmarks/scenes.py: its JSON records, their floor ratios, and the page it generates."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "scenes.py"
PAGE = ROOT / "docs" / "scene_benchmarks.md"
SAVED = ROOT / "docs" / "scene_benchmarks.json"


def _script(*args: str) -> subprocess.CompletedProcess[str]:
    """Run the benchmark script with this interpreter from the repository root."""
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, cwd=ROOT
    )


@pytest.fixture(scope="module")
def records() -> list[dict]:
    """One short run: paper_lwr4, both supervisors, ideal plant, with the floor."""
    done = _script(
        "--json",
        "--floor",
        "--scenes",
        "paper_lwr4",
        "--fuzz-robots",
        "none",
        "--duration",
        "0.2",
        "--warmup",
        "20",
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_first_record_says_when_where_and_on_which_commit(records: list[dict]) -> None:
    """The run record: date, commit, Python, CPUs, the usable CPUs and the load average."""
    info = records[0]
    assert info["kind"] == "run"
    for key in ("date", "commit", "python", "cpus", "nproc", "load_average", "argv"):
        assert key in info, key
    assert len(info["load_average"]) == 3 and info["nproc"] >= 1


def test_scene_records_have_step_times_and_floor_ratios(records: list[dict]) -> None:
    """A floor record, then one record per supervisor with the step time of the timed
    cycles [µs], the interleaved floor's and ratio = record / floor."""
    floor = [r for r in records if r["kind"] == "floor"]
    scenes = [r for r in records if r["kind"] == "scene"]
    assert len(floor) == 1 and floor[0]["median_us"] > 0 and floor[0]["p99_us"] > 0
    assert {(r["scene"], r["supervisor"], r["plant"]) for r in scenes} == {
        ("paper_lwr4", "plain", "ideal"),
        ("paper_lwr4", "augmented", "ideal"),
    }
    keys = ("median_us", "p99_us", "floor_median_us", "floor_p99_us", "ratio_median", "ratio_p99")
    for r in scenes:
        assert "error" not in r, r.get("error")
        assert r["source"] == "bundled" and r["cycles"] == 100 - 20 and r["rows"] >= 1
        for key in keys:
            assert r[key] > 0, key
        assert r["p99_us"] >= r["median_us"]
        # ratios are rounded to 3 decimals from the rounded times
        assert r["ratio_median"] == pytest.approx(r["median_us"] / r["floor_median_us"], abs=1e-3)
        assert r["ratio_p99"] == pytest.approx(r["p99_us"] / r["floor_p99_us"], abs=1e-3)


def test_markdown_of_a_fresh_run_marks_targets(records: list[dict], tmp_path: Path) -> None:
    """--markdown on a new page writes the markers and one row per scene record."""
    saved = tmp_path / "run.json"
    saved.write_text(json.dumps(records), encoding="utf-8")
    page = tmp_path / "page.md"
    done = _script("--markdown", str(saved), "--page", str(page))
    assert done.returncode == 0, done.stderr
    text = page.read_text(encoding="utf-8")
    assert "<!-- scene-benchmarks:begin (generated) -->" in text
    assert text.count("| paper_lwr4 |") == 2
    augmented = next(line for line in text.splitlines() if "| augmented |" in line)
    assert "met" in augmented or "**missed**" in augmented


def test_saved_page_is_what_markdown_makes_of_the_saved_json(tmp_path: Path) -> None:
    """docs/scene_benchmarks.md is --markdown of docs/scene_benchmarks.json (it cannot drift
    from the data)."""
    page = tmp_path / "scene_benchmarks.md"
    shutil.copy(PAGE, page)
    done = _script("--markdown", str(SAVED), "--page", str(page))
    assert done.returncode == 0, done.stderr
    assert page.read_text(encoding="utf-8") == PAGE.read_text(encoding="utf-8")


def test_performance_page_shows_the_saved_scene_benchmark() -> None:
    """docs/performance.md carries the table of docs/scene_benchmarks.json exactly as
    benchmarks/scenes.py renders it (benchmarks/report.py puts it there)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import scenes as scene_bench
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    records = json.loads(SAVED.read_text(encoding="utf-8"))
    page = (ROOT / "docs" / "performance.md").read_text(encoding="utf-8")
    assert "## Real scenes (issue 16)" in page
    assert scene_bench.markdown(records) in page
