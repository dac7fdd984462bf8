"""Architecture rules that a refactoring must not break."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = f"""
import sys
import numpy as np
import invqp
robot = invqp.RobotModel({str(ROOT / "robots/lwr4plus/lwr4plus.urdf")!r})
ball = invqp.Obstacle("ball", invqp.Sphere(0.2), invqp.Linear([0.59, -0.6, 0.42], [0, 0.1, 0]))
ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
sup = invqp.AugmentedInvarianceControl(
    robot, invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0),
    [invqp.DistanceConstraint([ee])], [ball],
)
q = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])
tau, report = sup.step(0.0, q, np.zeros(7))
assert np.isfinite(tau).all()
print("mujoco" in sys.modules)
"""


def test_supervisor_core_never_imports_mujoco() -> None:
    """Building and stepping a supervisor does not import MuJoCo (one plant among others)."""
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip().splitlines()[-1] == "False"


def test_only_the_sim_package_imports_mujoco() -> None:
    """`import mujoco` appears only under invqp/sim/."""
    offenders = [
        p.relative_to(ROOT)
        for p in (ROOT / "invqp").rglob("*.py")
        if "sim" not in p.relative_to(ROOT / "invqp").parts[:1]
        and ("import mujoco" in p.read_text() or "from mujoco" in p.read_text())
    ]
    assert offenders == []


RUN_SCRIPT = f"""
import sys, tempfile
import invqp
from invqp.sim.result import Result
from invqp.sim.runner import simulate
scene = invqp.load_scene({str(ROOT / "scenes/paper_lwr4.toml")!r})
result = simulate(scene, "augmented", progress=False, duration=0.02)
with tempfile.TemporaryDirectory() as tmp:
    again = Result.load(result.save(tmp))
assert again.metrics == result.metrics and again.row_names == result.row_names
assert again.distance_columns == result.distance_columns
assert (again.log["q"] == result.log["q"]).all() and len(result.log["t"]) == 10
print(sorted(m for m in sys.modules if m == "invqp.sim.plots" or m.split(".")[0] == "matplotlib"))
"""


def test_runner_never_reaches_the_plots() -> None:
    """Simulating, saving and loading a run imports neither invqp.sim.plots nor matplotlib,
    and the loaded run equals the saved one."""
    out = subprocess.run(
        [sys.executable, "-c", RUN_SCRIPT], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"


CLI_RUN_SCRIPT = f"""
import sys, tempfile
from pathlib import Path
from invqp.cli import main
with tempfile.TemporaryDirectory() as tmp:
    argv = ["run", {str(ROOT / "scenes/paper_lwr4.toml")!r}, "--duration", "0.02", "--out", tmp]
    assert main(argv) == 0
    pngs = sorted(p.name for p in Path(tmp).glob("*.png"))
print(pngs)
print(sorted(m for m in sys.modules if m == "invqp.sim.plots" or m.split(".")[0] == "matplotlib"))
"""


def test_invqp_run_draws_its_plots_without_importing_matplotlib() -> None:
    """`invqp run` writes its PNG plots (a child process draws them) and its own process
    imports neither invqp.sim.plots nor matplotlib."""
    out = subprocess.run(
        [sys.executable, "-c", CLI_RUN_SCRIPT], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    pngs, modules = out.stdout.strip().splitlines()[-2:]
    assert pngs == str(["activation.png", "force.png", "h.png", "path.png"])
    assert modules == "[]"


PACKAGE = ROOT / "invqp"
CORE = ("robot", "geometry", "invariance", "constraints", "controllers", "estimation", "qp")
CORE += ("supervisor", "kernels")


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        out[name.removesuffix(".__init__")] = path
    return out


def _imports(path: Path, modules: dict[str, Path]) -> set[str]:
    """The invqp modules `path` imports anywhere (functions included), except under
    `if TYPE_CHECKING:` (never executed)."""
    import ast

    tree = ast.parse(path.read_text())
    skipped = {
        id(n)
        for node in ast.walk(tree)
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
        for n in ast.walk(node)
    }
    out = set()
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("invqp"):
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                out.add(sub if sub in modules else str(node.module))
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("invqp"))
    return {m for m in out if m in modules}


def test_no_import_circle() -> None:
    """No invqp module reaches itself through imports, lazy ones inside functions included
    (a circle such as kinematics ↔ model makes the order of imports matter)."""
    modules = _modules()
    graph = {m: _imports(p, modules) for m, p in modules.items()}
    state: dict[str, int] = {}  # 1: on the path, 2: done
    circles = []

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                circles.append(path[path.index(d) :] + [d])
            elif d not in state:
                visit(d, [*path, d])
        state[m] = 2

    for m in graph:
        if m not in state:
            visit(m, [m])
    assert circles == []


def test_the_core_never_imports_the_scene_sim_cli_or_drivers_layers() -> None:
    """The supervisor's packages (robot … kernels) depend on nothing above them: no
    import of invqp.scene, invqp.sim, invqp.cli or invqp.drivers."""
    modules = _modules()
    above = ("invqp.scene", "invqp.sim", "invqp.cli", "invqp.drivers")
    offenders = {
        m: sorted(d for d in _imports(p, modules) if d.startswith(above))
        for m, p in modules.items()
        if m.split(".")[1:2] and m.split(".")[1] in CORE
    }
    assert {m: d for m, d in offenders.items() if d} == {}


def test_modules_are_short_and_step_reads_on_one_screen() -> None:
    """No Python module of invqp/ is over 400 lines, and `Supervisor.step` is ≤ 80 lines."""
    import ast

    long = {str(p.relative_to(ROOT)): n for p in PACKAGE.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > 400}  # fmt: skip
    assert long == {}
    source = (PACKAGE / "supervisor" / "supervisor.py").read_text()
    step = next(
        n for n in ast.walk(ast.parse(source))
        if isinstance(n, ast.FunctionDef) and n.name == "step"
    )  # fmt: skip
    assert step.end_lineno is not None and step.end_lineno - step.lineno + 1 <= 80


LAYERS = ("exceptions", "kernels", "robot", "geometry", "invariance", "constraints")
LAYERS += ("controllers", "estimation", "qp", "supervisor", "scene", "sim", "drivers", "cli")


def test_packages_import_only_the_layers_below_them() -> None:
    """Dependencies point one way, in the order of docs/architecture.md's table: no module
    of a package imports a package listed after it (lazy imports included)."""
    modules = _modules()

    def layer(module: str) -> str:
        return module.split(".")[1] if "." in module else "invqp"

    upward = sorted(
        f"{m} -> {d}"
        for m, p in modules.items()
        for d in _imports(p, modules)
        if layer(m) in LAYERS
        and layer(d) in LAYERS
        and LAYERS.index(layer(d)) > LAYERS.index(layer(m))
    )
    assert upward == []
    table = (ROOT / "docs" / "architecture.md").read_text()
    rows = [f"`invqp/{name}" for name in LAYERS]
    assert [table.index(row) for row in rows] == sorted(table.index(row) for row in rows)
