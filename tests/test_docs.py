"""The docs say what the code and the results say: the generated figures, the scene list,
the API list and the architecture page (issue 15, items 3–5)."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import invqp  # noqa: E402
from tools import docs_figures  # noqa: E402


def results(name: str) -> dict:
    return json.loads((ROOT / "docs" / "results" / name / "compare.json").read_text())


@pytest.mark.parametrize("path", docs_figures.DOCS, ids=lambda p: p.name)
def test_every_figures_block_is_what_the_results_make(path: Path) -> None:
    """Between `<!-- figures:NAME -->` and `<!-- /figures -->` stands what
    tools/docs_figures.py makes from the committed JSON (else: python -m tools.docs_figures)."""
    text = path.read_text(encoding="utf-8")
    for m in docs_figures.MARKER.finditer(text):
        assert m["name"] in docs_figures.BLOCKS, f"{path.name}: unknown block {m['name']!r}"
        expected = docs_figures.BLOCKS[m["name"]]()
        assert m["body"] == expected, f"{path.name}: block {m['name']!r} is stale"


def test_every_block_stands_in_some_doc() -> None:
    used = {
        m["name"]
        for path in docs_figures.DOCS
        for m in docs_figures.MARKER.finditer(path.read_text(encoding="utf-8"))
    }
    assert used == set(docs_figures.BLOCKS)


def test_the_compare_results_are_the_scenes_and_the_variant() -> None:
    """docs/results holds the compares of `RUNS`, both supervisors each, none diverged."""
    for name in docs_figures.RUNS:
        runs = results(name)["runs"]
        assert set(runs) == {"plain", "augmented"}
        assert all(run["diverged_at_s"] is None for run in runs.values())
    assert results("paper_lwr4")["scene"] == "paper_lwr4"
    assert results("paper_lwr4_real")["scene"] == "paper_lwr4_real"
    assert any("lookahead" in d for d in results("paper_lwr4")["departures"]["plain"])
    assert not any(
        "lookahead" in d for d in results("paper_lwr4_nolookahead")["departures"]["plain"]
    )


def test_readme_headline_figures_match_the_json() -> None:
    """Read back from the README's text (not from the generator): the lookahead's
    "X mm → Y mm" violations, the realistic scene's violations and the split decay's
    ∫|F_z|, max |F_z| and chattering agree with the compare results to their rounding."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    num = r"([0-9.]+)"

    def close(text: str, value: float) -> bool:
        """`text` is `value` rounded to the decimals it shows."""
        decimals = len(text.split(".")[1]) if "." in text else 0
        return abs(float(text) - value) <= 0.5 * 10.0**-decimals * (1 + 1e-9)

    on, off = results("paper_lwr4")["runs"], results("paper_lwr4_nolookahead")["runs"]
    m = re.search(rf"violation {num} mm → {num} mm plain, {num} mm → {num} mm augmented", readme)
    assert m is not None, "the README's lookahead sentence"
    for text, run in zip(
        m.groups(), (off["plain"], on["plain"], off["augmented"], on["augmented"]), strict=True
    ):
        assert close(text, run["max_violation_m"] * 1e3), (text, run["max_violation_m"])
    assert "2.09 mm" not in readme and "0.0014 mm" not in readme  # the stale figures of issue 15

    real = results("paper_lwr4_real")["runs"]
    m = re.search(rf"\({num} mm plain, {num} mm augmented\)", readme)
    assert m is not None, "the README's realistic sentence"
    assert close(m[1], real["plain"]["max_violation_m"] * 1e3)
    assert close(m[2], real["augmented"]["max_violation_m"] * 1e3)

    aug = on["augmented"]
    m = re.search(
        rf"∫\|F_z\| of augmented rises {num} → {num} Ns .*?max \|F_z\| {num} → {num} N, "
        rf"chattering {num} → {num} Hz",
        readme,
    )
    assert m is not None, "the README's split-decay sentence"
    assert close(m[2], aug["integrated_abs_force_Ns"])
    assert close(m[4], aug["max_abs_force_N"])
    assert close(m[6], aug["chattering_hz"])


def test_readme_lists_every_bundled_scene() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"<!-- figures:scenes -->(.*?)<!-- /figures -->", readme, re.S)
    assert block is not None
    listed = re.findall(r"`scenes/([\w-]+\.toml)`", block[1])
    assert listed == sorted(p.name for p in (ROOT / "scenes").glob("*.toml"))
    assert len(listed) >= 8


def test_the_api_docstring_lists_exactly_all() -> None:
    """The docstring of invqp/__init__.py names every name of `__all__`, in its order, one
    line each, and docs/api.md (generated from it) does too."""
    entries = docs_figures.api_entries()
    names = [name for _, name, _ in entries]
    assert names == list(invqp.__all__)
    assert len(set(invqp.__all__)) == len(invqp.__all__)
    assert all(text.strip() for _, _, text in entries)
    for name in invqp.__all__:
        assert getattr(invqp, name) is not None
    api = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    assert re.findall(r"^\| `invqp\.(\w+)` \|", api, re.M) == names


def test_the_old_constraint_names_are_not_in_all() -> None:
    from invqp.constraints import RENAMED

    assert not set(RENAMED) & set(invqp.__all__)


def test_architecture_names_existing_modules_and_every_package() -> None:
    page = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    named = set(re.findall(r"`(invqp/[\w/.]+)`", page))
    assert named, "docs/architecture.md names no module"
    missing = sorted(p for p in named if not (ROOT / p).exists())
    assert not missing, f"docs/architecture.md names what does not exist: {missing}"
    packages = sorted(
        p.parent.name for p in (ROOT / "invqp").glob("*/__init__.py") if p.parent.is_dir()
    )
    unnamed = [p for p in packages if f"invqp/{p}/" not in page]
    assert not unnamed, f"docs/architecture.md does not name the packages {unnamed}"
    for step in ("Φ", "(26)", "(7)", "(8)", "(27)", "fail-safe stop", "τ_c"):
        assert step in page, f"the cycle diagram lacks {step!r}"
