"""The figures of README.md and docs/*.md, generated from the committed results.

    python -m tools.docs_figures            # rewrite every marked block in place
    python -m tools.docs_figures --check    # exit 1 naming the blocks that are stale
    python -m tools.docs_figures --run      # rerun the compares into docs/results/ first

A block is the text between `<!-- figures:NAME -->` and `<!-- /figures -->` (inline or over
several lines); NAME is a key of `BLOCKS`, and this module writes what the block holds from:

* docs/results/<scene>/compare.json: `invqp compare` of scenes/paper_lwr4.toml,
  scenes/paper_lwr4_real.toml and paper_lwr4 with `supervisor.lookahead = false`
  (`RUNS`; `--run` makes them again, about 5 minutes);
* docs/study_results.json and docs/realistic_results.json (docs/study.py and
  docs/realistic_study.py, run by hand);
* scenes/*.toml (the bundled scenes) and the docstring of `invqp/__init__.py` (the API).

tests/test_docs.py checks that every block in the docs is what this module makes.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
MARKER = re.compile(r"<!-- figures:(?P<name>[\w.-]+) -->(?P<body>.*?)<!-- /figures -->", re.S)

#: compare runs: result folder -> (scene file, TOML edits "section.key = value" or none)
RUNS: dict[str, tuple[str, tuple[str, ...]]] = {
    "paper_lwr4": ("scenes/paper_lwr4.toml", ()),
    "paper_lwr4_real": ("scenes/paper_lwr4_real.toml", ()),
    "paper_lwr4_nolookahead": ("scenes/paper_lwr4.toml", ("supervisor.lookahead = false",)),
}

#: the targets of the reproduction issue: reduction 1 − augmented/plain, or a ratio
TARGETS = {"integrated_abs_force": 0.30, "max_abs_force": 0.60, "chattering": 0.25}
TORQUE_STEP_RATIO_TARGET = 10.0
VIOLATION_TARGET_MM = 1.0


# --- the inputs ----------------------------------------------------------------------------


@cache
def compare(name: str) -> dict[str, Any]:
    """docs/results/<name>/compare.json."""
    return json.loads((RESULTS / name / "compare.json").read_text(encoding="utf-8"))


@cache
def study_variant(name: str) -> dict[str, Any]:
    """One variant's runs of docs/study_results.json (docs/study.py)."""
    study = json.loads((ROOT / "docs" / "study_results.json").read_text(encoding="utf-8"))
    return next(v["runs"] for v in study["variants"] if v["name"] == name)


@cache
def realistic(switch: str, setting: str, supervisor: str) -> dict[str, Any]:
    """One run's metrics of docs/realistic_results.json (docs/realistic_study.py)."""
    rows = json.loads((ROOT / "docs" / "realistic_results.json").read_text(encoding="utf-8"))
    return next(
        r["metrics"]
        for r in rows
        if r["switch"] == switch and r["setting"] == setting and r["supervisor"] == supervisor
    )


def scenes() -> list[tuple[str, str]]:
    """(file name, description) of every bundled scene, scenes/*.toml."""
    out = []
    for path in sorted((ROOT / "scenes").glob("*.toml")):
        data = tomllib.loads(path.read_text(encoding="utf-8"))
        out.append((path.name, str(data.get("description", ""))))
    return out


# --- number formats ------------------------------------------------------------------------


def sig(x: float, digits: int = 3) -> str:
    """x to `digits` significant digits, positional, trailing zeros dropped."""
    text = np.format_float_positional(
        float(x), precision=digits, unique=False, fractional=False, trim="-"
    )
    return text.replace("-", "−")


def mm(metres: float) -> str:
    """A length [m] in mm: 3 significant digits from 0.01 mm up, 2 below."""
    value = metres * 1e3
    return sig(value, 3 if abs(value) >= 0.01 else 2)


def violation(metres: float) -> str:
    """A worst violation [m] in mm, "0" where the constraint was never reached (≤ 0: the
    closest approach stayed outside by that much)."""
    return "0" if metres <= 0.0 else mm(metres)


def change(reduction: float) -> str:
    """A reduction 1 − augmented/plain as the change of augmented, e.g. "−43.1 %"."""
    return f"{-100.0 * reduction:+.1f} %".replace("-", "−")


def pct(fraction: float) -> str:
    """A fraction as a whole percentage, e.g. "30 %"."""
    return f"{100 * fraction:.0f} %"


def yes(ok: bool) -> str:
    return "yes" if ok else "**no**"


def diverged(run: dict[str, Any]) -> str:
    if run["diverged_at_s"] is not None:
        return f"at {sig(run['diverged_at_s'])} s"
    return "no"


def settle(run: dict[str, Any]) -> str:
    return "never" if run["settle_time_s"] is None else sig(run["settle_time_s"])


def pulses(run: dict[str, Any]) -> str:
    return f"{sig(run['chattering_hz'])} ({run['activation_pulses']})"


# --- the blocks ----------------------------------------------------------------------------


def paper_lwr4_table() -> str:
    """reproduction.md §2: the headline table of the ideal plant."""
    res = compare("paper_lwr4")
    p, a = res["runs"]["plain"], res["runs"]["augmented"]
    red, paper = res["reduction"], res["paper"]
    worst = max(p["max_violation_m"], a["max_violation_m"]) * 1e3
    chat = f"{change(red['chattering'])}"
    chat = chat if red["chattering"] >= TARGETS["chattering"] else f"**{chat}**"
    ratio = red["max_torque_step_ratio"]
    paper_force = paper["max_abs_force_N"]
    paper_chat = paper["chattering_hz"]
    rows = [
        "| metric | ours plain | ours augmented | ours change | paper (real LWR4+) "
        "| issue target | met? |",
        "|---|---|---|---|---|---|---|",
        f"| max violation [mm] | {violation(p['max_violation_m'])} "
        f"| {violation(a['max_violation_m'])} | — "
        f"| {paper['max_violation']} | ≤ {sig(VIOLATION_TARGET_MM)} mm both "
        f"| {yes(worst <= VIOLATION_TARGET_MM)} |",
        f"| ∫\\|F_z\\| dt [Ns] | {sig(p['integrated_abs_force_Ns'])} "
        f"| {sig(a['integrated_abs_force_Ns'])} | {change(red['integrated_abs_force'])} "
        f"| {change(paper['integrated_abs_force'])} "
        f"| reduction ≥ {pct(TARGETS['integrated_abs_force'])} "
        f"| {yes(red['integrated_abs_force'] >= TARGETS['integrated_abs_force'])} |",
        f"| max \\|F_z\\| [N] | {sig(p['max_abs_force_N'])} | {sig(a['max_abs_force_N'])} "
        f"| {change(red['max_abs_force'])} | {sig(paper_force['plain'])} → "
        f"{sig(paper_force['augmented'])} N, {change(paper['max_abs_force'])} "
        f"| reduction ≥ {pct(TARGETS['max_abs_force'])} "
        f"| {yes(red['max_abs_force'] >= TARGETS['max_abs_force'])} |",
        f"| chattering [Hz] (pulses) | {pulses(p)} | {pulses(a)} | {chat} "
        f"| {paper_chat['plain']:.2f} → {paper_chat['augmented']:.2f} Hz, "
        f"{change(paper['chattering'])} | reduction ≥ {pct(TARGETS['chattering'])} "
        f"| {yes(red['chattering'] >= TARGETS['chattering'])} |",
        f"| first activation [s] | {p['first_activation_s']:.3f} | {a['first_activation_s']:.3f} "
        f"| {red['activation_lead_s']:.3f} s earlier | ≈ {sig(paper['activation_lead_s'])} s "
        f"earlier, ≈ 3.5 s | earlier | {yes(red['activation_lead_s'] > 0)} |",
        f"| max torque step [Nm] | {sig(p['max_torque_step_Nm'])} "
        f"| {sig(a['max_torque_step_Nm'])} | {sig(ratio)}× smaller | not reported "
        f"| ≥ {sig(TORQUE_STEP_RATIO_TARGET)}× smaller "
        f"| {yes(ratio >= TORQUE_STEP_RATIO_TARGET)} |",
        f"| settle time [s] | {settle(p)} | {settle(a)} | — | augmented slower | — "
        f"| {yes(settle_slower(p, a))} (qualitative) |",
        f"| ∫‖F‖ dt [Ns] | {sig(p['integrated_force_norm_Ns'])} "
        f"| {sig(a['integrated_force_norm_Ns'])} | {change(red['integrated_force_norm'])} "
        "| — | — | — |",
    ]
    return "\n" + "\n".join(rows) + "\n\n" + outcome(p, a) + "\n"


def settle_slower(plain: dict[str, Any], augmented: dict[str, Any]) -> bool:
    if augmented["settle_time_s"] is None:
        return True
    if plain["settle_time_s"] is None:
        return False
    return bool(augmented["settle_time_s"] > plain["settle_time_s"])


def outcome(plain: dict[str, Any], augmented: dict[str, Any]) -> str:
    """One sentence: did either run diverge or stop."""
    bad = [
        f"{name} {'diverges' if run['diverged_at_s'] is not None else 'stops'}"
        for name, run in (("plain", plain), ("augmented", augmented))
        if run["diverged_at_s"] is not None or run["stopped_at_s"] is not None
    ]
    if not bad:
        return "Neither run diverges or stops (`diverged_at_s` and `stopped_at_s` are null)."
    return "; ".join(bad).capitalize() + "."


def paper_lwr4_chattering() -> str:
    """reproduction.md §2: the chattering sentence."""
    res = compare("paper_lwr4")
    p, a = res["runs"]["plain"], res["runs"]["augmented"]
    times = a["chattering_hz"] / p["chattering_hz"]
    return (
        f"{sig(times, 2)}× as often per second as the plain one: {sig(a['chattering_hz'])} Hz "
        f"against {sig(p['chattering_hz'])} Hz"
    )


def stale_decay() -> str:
    """README and reproduction.md §2: what issue 14's split decay moved (augmented)."""
    before, after = study_variant("ideal")["augmented"], compare("paper_lwr4")["runs"]["augmented"]
    rise = after["integrated_abs_force_Ns"] / before["integrated_abs_force_Ns"] - 1.0
    return (
        f"∫|F_z| of augmented rises {sig(before['integrated_abs_force_Ns'])} → "
        f"{sig(after['integrated_abs_force_Ns'])} Ns ({100 * rise:+.1f} %), max |F_z| "
        f"{sig(before['max_abs_force_N'])} → {sig(after['max_abs_force_N'])} N, chattering "
        f"{sig(before['chattering_hz'])} → {sig(after['chattering_hz'])} Hz"
    ).replace("-", "−")


def lookahead() -> str:
    """README: the lookahead's effect on the violation (ideal plant)."""
    on, off = compare("paper_lwr4")["runs"], compare("paper_lwr4_nolookahead")["runs"]
    return (
        f"violation {violation(off['plain']['max_violation_m'])} mm → "
        f"{violation(on['plain']['max_violation_m'])} mm plain, "
        f"{violation(off['augmented']['max_violation_m'])} mm → "
        f"{violation(on['augmented']['max_violation_m'])} mm augmented"
    )


def lookahead_bullets() -> str:
    """reproduction.md §6.2: the run without lookahead, against the scene's."""
    on, res = compare("paper_lwr4")["runs"], compare("paper_lwr4_nolookahead")
    off, red = res["runs"], res["reduction"]
    over = [n for n in ("plain", "augmented") if off[n]["max_violation_m"] * 1e3 > 1.0]
    verdict = {
        0: "Neither exceeds the 1 mm target",
        1: f"{over[0].capitalize() if over else ''} exceeds the 1 mm target",
        2: "Both exceed the 1 mm target",
    }[len(over)]
    return "\n".join(
        [
            "",
            f"* Violations: plain {violation(off['plain']['max_violation_m'])} mm, augmented "
            f"{violation(off['augmented']['max_violation_m'])} mm. {verdict}; "
            "with lookahead they are "
            f"{violation(on['plain']['max_violation_m'])} and "
            f"{violation(on['augmented']['max_violation_m'])} mm.",
            f"* Pulses: plain {off['plain']['activation_pulses']} "
            f"({sig(off['plain']['chattering_hz'])} Hz), augmented "
            f"{off['augmented']['activation_pulses']} "
            f"({sig(off['augmented']['chattering_hz'])} Hz).",
            f"* Reductions: ∫|F_z| {change(red['integrated_abs_force'])}, max |F_z| "
            f"{sig(off['plain']['max_abs_force_N'])} → "
            f"{sig(off['augmented']['max_abs_force_N'])} N "
            f"({change(red['max_abs_force'])}).",
            "",
        ]
    )


def realistic_table() -> str:
    """reproduction.md §2b: ideal and realistic plant side by side."""
    ideal, real = compare("paper_lwr4"), compare("paper_lwr4_real")
    ip, ia = ideal["runs"]["plain"], ideal["runs"]["augmented"]
    rp, ra = real["runs"]["plain"], real["runs"]["augmented"]
    red, paper = real["reduction"], real["paper"]
    worst = max(rp["max_violation_m"], ra["max_violation_m"]) * 1e3

    def row(metric: str, key: str, ch: str, pap: str, met: str, fmt: Callable = sig) -> str:
        cells = " | ".join(fmt(r[key]) for r in (ip, ia, rp, ra))
        return f"| {metric} | {cells} | {ch} | {pap} | {met} |"

    def first(x: float) -> str:
        return sig(x, 3)

    rows = [
        "| metric | ideal plain | ideal augm. | realistic plain | realistic augm. "
        "| realistic change | paper (real LWR4+) | met? |",
        "|---|---|---|---|---|---|---|---|",
        row(
            "max violation [mm]",
            "max_violation_m",
            "—",
            paper["max_violation"],
            f"{yes(worst <= VIOLATION_TARGET_MM)} (≤ {sig(VIOLATION_TARGET_MM)} mm)",
            mm,
        ),
        f"| diverged | {' | '.join(diverged(r) for r in (ip, ia, rp, ra))} | — | — "
        f"| {yes(all(r['diverged_at_s'] is None for r in (rp, ra)))} |",
        row(
            "∫\\|F_z\\| dt [Ns]",
            "integrated_abs_force_Ns",
            change(red["integrated_abs_force"]),
            change(paper["integrated_abs_force"]),
            f"{yes(red['integrated_abs_force'] >= TARGETS['integrated_abs_force'])} "
            f"(≥ {pct(TARGETS['integrated_abs_force'])})",
        ),
        row(
            "max \\|F_z\\| [N]",
            "max_abs_force_N",
            change(red["max_abs_force"]),
            f"{sig(paper['max_abs_force_N']['plain'])} → "
            f"{sig(paper['max_abs_force_N']['augmented'])} N, {change(paper['max_abs_force'])}",
            f"{yes(red['max_abs_force'] >= TARGETS['max_abs_force'])} "
            f"(≥ {pct(TARGETS['max_abs_force'])})",
        ),
        row(
            "chattering [Hz]",
            "chattering_hz",
            change(red["chattering"]),
            f"{paper['chattering_hz']['plain']:.2f} → "
            f"{paper['chattering_hz']['augmented']:.2f} Hz, "
            f"{change(paper['chattering'])}",
            f"{yes(red['chattering'] >= TARGETS['chattering'])} (≥ {pct(TARGETS['chattering'])})",
        ),
        row(
            "first activation [s]",
            "first_activation_s",
            f"{sig(red['activation_lead_s'])} s earlier",
            f"≈ {sig(paper['activation_lead_s'])} s earlier",
            yes(red["activation_lead_s"] > 0),
            first,
        ),
        row(
            "max torque step [Nm]",
            "max_torque_step_Nm",
            f"{sig(red['max_torque_step_ratio'], 2)}× smaller",
            "—",
            f"{yes(red['max_torque_step_ratio'] >= TORQUE_STEP_RATIO_TARGET)} "
            f"(≥ {sig(TORQUE_STEP_RATIO_TARGET)}×)",
        ),
        f"| settle within 1 cm [s] | {' | '.join(settle(r) for r in (ip, ia, rp, ra))} | — "
        "| augmented slower | — |",
    ]
    return "\n" + "\n".join(rows) + "\n"


def realistic_readme() -> str:
    """README: the realistic scene in one sentence."""
    real = compare("paper_lwr4_real")["runs"]
    worst = max(r["max_violation_m"] for r in real.values())
    bare = realistic("realistic (paper_lwr4_real)", "paper", "plain")
    return (
        f"both supervisors keep h ≤ {sig(np.ceil(worst * 1e3), 1)} mm "
        f"({violation(real['plain']['max_violation_m'])} mm plain, "
        f"{violation(real['augmented']['max_violation_m'])} mm augmented), "
        "where without estimation "
        f"plain let the ball in by {sig(bare['max_violation_m'] * 1e3)} mm"
    )


def realistic_study() -> str:
    """reproduction.md §2b: the realistic scene without its estimation, then without margin."""
    switch = "realistic (paper_lwr4_real)"
    bare = {n: realistic(switch, "paper", n)["max_violation_m"] for n in ("plain", "augmented")}
    est = {n: realistic(switch, "observer", n)["max_violation_m"] for n in ("plain", "augmented")}
    return (
        f"plain lets the ball in by {mm(bare['plain'])} mm and augmented by "
        f"{mm(bare['augmented'])} mm (§4b); with the estimation alone the violation is "
        f"{mm(est['plain'])} mm plain and {mm(est['augmented'])} mm augmented"
    )


def cycle_ratios() -> str:
    """README: the augmented supervisor's median against the floor (docs/cycle_benchmark.json,
    daqp, no observer, sphere bodies), for 10 and 420 constraints."""
    records = json.loads((ROOT / "docs" / "cycle_benchmark.json").read_text())

    def ratio(rows: int) -> str:
        r = [
            x["ratio_median"] for x in records
            if x.get("kind") == "cycle" and x.get("supervisor") == "augmented"
            and x.get("backend") == "daqp" and x.get("observer") == "none"
            and x.get("bodies") == "sphere" and x.get("constraints") == rows
        ]  # fmt: skip
        low, high = f"{min(r):.2f}", f"{max(r):.2f}"
        return f"{low}×" if low == high else f"{low}–{high}×"

    return (
        f"the augmented supervisor with 10 sphere constraints runs at {ratio(10)}\n"
        f"a lean hand-written plain cycle, 420 constraints at {ratio(420)} "
    )


def scene_table() -> str:
    """README: the bundled scenes, from scenes/*.toml."""
    rows = ["| scene | what it shows |", "|---|---|"]
    rows += [f"| `scenes/{name}` | {description} |" for name, description in scenes()]
    return "\n" + "\n".join(rows) + "\n"


API_GROUP = re.compile(r"^(?P<group>[A-Z][^\n:]*(?:\([^)]*\))?):$")
API_NAME = re.compile(r"^    (?P<name>\w+): (?P<text>.+)$")


def api_entries() -> list[tuple[str, str, str]]:
    """(group, name, one-line description) of the API list in invqp/__init__.py's docstring.

    A group is an unindented line ending in ":"; a name a line "    Name: text", whose text
    continues on lines indented deeper."""
    source = (ROOT / "invqp" / "__init__.py").read_text(encoding="utf-8")
    docstring = source.split('"""', 2)[1]
    entries: list[tuple[str, str, str]] = []
    group = ""
    for line in docstring.splitlines():
        if (m := API_GROUP.match(line)) is not None:
            group = m["group"]
        elif group and (m := API_NAME.match(line)) is not None:
            entries.append((group, m["name"], m["text"]))
        elif group and line.startswith("        ") and entries:
            g, name, text = entries[-1]
            entries[-1] = (g, name, f"{text} {line.strip()}")
        elif not line.strip():
            continue
        else:
            group = ""
    return entries


def api_table() -> str:
    """docs/api.md: every name of `invqp.__all__`, by group, with where it lives."""
    import importlib

    invqp = importlib.import_module("invqp")
    out: list[str] = []
    current = None
    for group, name, text in api_entries():
        if group != current:
            out += ["", f"### {group}", "", "| name | defined in | what it is |", "|---|---|---|"]
            current = group
        module = getattr(getattr(invqp, name), "__module__", None) or "invqp"
        home = ".".join(module.split(".")[:2]) if name != "__version__" else "invqp"
        cell = text.replace("|", "\\|")
        out.append(f"| `invqp.{name}` | `{home}` | {cell} |")
    return "\n".join(out) + "\n\n"


#: block name -> the function that makes its text
BLOCKS: dict[str, Callable[[], str]] = {
    "paper_lwr4": paper_lwr4_table,
    "paper_lwr4.chattering": paper_lwr4_chattering,
    "paper_lwr4.stale_decay": stale_decay,
    "paper_lwr4.lookahead": lookahead,
    "paper_lwr4_nolookahead": lookahead_bullets,
    "paper_lwr4_real": realistic_table,
    "paper_lwr4_real.readme": realistic_readme,
    "paper_lwr4_real.study": realistic_study,
    "scenes": scene_table,
    "cycle_ratios": cycle_ratios,
    "api": api_table,
}


# --- rewriting the docs ----------------------------------------------------------------------


def render(text: str) -> str:
    """`text` with every block's body replaced by what `BLOCKS` makes."""

    def fill(m: re.Match[str]) -> str:
        name = m["name"]
        if name not in BLOCKS:
            raise KeyError(f"unknown figures block {name!r}; known: {', '.join(BLOCKS)}")
        return f"<!-- figures:{name} -->{BLOCKS[name]()}<!-- /figures -->"

    return MARKER.sub(fill, text)


def stale() -> list[str]:
    """The files whose blocks differ from what `render` makes."""
    return [
        str(path.relative_to(ROOT))
        for path in DOCS
        if render(text := path.read_text(encoding="utf-8")) != text
    ]


def run_compares() -> None:
    """`invqp compare` of every `RUNS` entry; only compare.json is kept, in docs/results/."""
    with tempfile.TemporaryDirectory() as tmp:
        for name, (scene, edits) in RUNS.items():
            path = ROOT / scene
            if edits:
                text = path.read_text(encoding="utf-8")
                text = text.replace('"../', f'"{path.parent.parent.as_posix()}/')
                for edit in edits:
                    section, assignment = edit.split(".", 1)
                    text = text.replace(f"[{section}]\n", f"[{section}]\n{assignment}\n", 1)
                path = Path(tmp) / f"{name}.toml"
                path.write_text(text, encoding="utf-8")
            out = Path(tmp) / name
            cmd = [sys.executable, "-m", "invqp.cli", "compare", str(path), "--out", str(out)]
            subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
            (RESULTS / name).mkdir(parents=True, exist_ok=True)
            shutil.copy(out / "compare.json", RESULTS / name / "compare.json")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--check", action="store_true", help="only report stale blocks")
    parser.add_argument("--run", action="store_true", help="rerun the compares first")
    args = parser.parse_args(argv)
    if args.run:
        run_compares()
        compare.cache_clear()
    if args.check:
        files = stale()
        for name in files:
            print(f"{name}: figures differ from the results (python -m tools.docs_figures)")
        return 1 if files else 0
    for path in DOCS:
        text = path.read_text(encoding="utf-8")
        if (new := render(text)) != text:
            path.write_text(new, encoding="utf-8")
            print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
