"""Load the paper's scene file, shorten it and simulate it with MuJoCo from Python.

The same as `invqp run scenes/paper_lwr4.toml` with a 5 s duration: the ball reaches the
end-effector sphere at about 3.2 s and the augmented supervisor keeps them apart.
"""

from pathlib import Path

import invqp

SCENE = Path(__file__).resolve().parents[1] / "scenes/paper_lwr4.toml"


def main() -> None:
    scene = invqp.load_scene(SCENE)
    scene.duration = 5.0  # [s] the whole experiment is 14 s
    result = invqp.simulate(scene, "augmented")
    m = result.metrics
    print(f"scene: {scene.name} ({m['cycles']} cycles, supervisor {m['supervisor']})")
    print(f"max violation: {1e3 * m['max_violation_m']:.4f} mm")
    print(f"first activation: {m['first_activation_s']:.3f} s")
    print(f"max |F_z|: {m['max_abs_force_N']:.3f} N")
    print(f"max torque step: {m['max_torque_step_Nm']:.4f} Nm")
    print(f"logged series: {', '.join(sorted(result.log))}")


if __name__ == "__main__":
    main()
