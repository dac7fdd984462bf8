"""A user-written constraint used from a scene file, and passed to invqp.simulate directly.

The scene names the class `MinHeight` of examples/custom_constraint.py with
``type = "python"`` and ``class = "custom_constraint:MinHeight"``; the table's other keys
(frame, z_min) go to its constructor. The impedance target lies 0.15 m below the flange,
the constraint keeps it above z_min in closed loop with MuJoCo. A second run adds another
MinHeight object through `invqp.simulate(..., constraints=[...])`.
"""

import tempfile
from pathlib import Path

from custom_constraint import MinHeight  # the module next to this script

import invqp

ROBOT = (Path(__file__).resolve().parents[1] / "robots/lwr4plus/lwr4plus.urdf").as_posix()
SCENE = f"""
name = "custom_min_height"
duration = 3.0
[robot]
urdf = "{ROBOT}"
q0 = [0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0]
[controller]
type = "cartesian_impedance"
frame = "lwr_link_7"
stiffness = 300.0
damping = 100.0
target = [0.59, 0.0, 0.429]          # 0.15 m below the flange's start
inertial_damping = 2.0
nullspace_stiffness = [50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 1.0]
nullspace_damping = [5.0, 5.0, 5.0, 5.0, 0.5, 0.5, 0.01]
[supervisor]
type = "augmented"
backend = "analytic"
[[constraints]]
type = "python"
class = "custom_constraint:MinHeight"  # module:Class (a module next to the scene works too)
frame = "lwr_link_7"                    # keyword arguments of MinHeight(...)
z_min = 0.45
"""


def main() -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "custom_min_height.toml"
        path.write_text(SCENE, encoding="utf-8")
        scene = invqp.load_scene(path)
        print(f"constraints from the scene: {[c.name for c in scene.build_constraints()]}")
        result = invqp.simulate(scene, "augmented", progress=False)
        lowest = result.log["p"][:, 2].min()
        print(f"from TOML: z_min 0.450 m, lowest height {lowest:.4f} m")
        extra = MinHeight("lwr_link_7", 0.47, name="above_0_47")
        result = invqp.simulate(scene, "augmented", progress=False, constraints=[extra])
        lowest = result.log["p"][:, 2].min()
        print(f"with constraints=[...]: z_min 0.470 m, lowest height {lowest:.4f} m")
        print(f"rows: {', '.join(result.row_names)}")


if __name__ == "__main__":
    main()
