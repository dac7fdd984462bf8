"""The LWR4+ the tests share: its URDF, the paper scene's start configuration and the
controller terms that hold the arm's free degrees of freedom (scenes/paper_lwr4.toml)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

URDF = Path(__file__).resolve().parents[1] / "robots" / "lwr4plus" / "lwr4plus.urdf"
Q0 = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])  # [rad]
HOLD = {
    "inertial_damping": 2.0,
    "nullspace_stiffness": [50.0] * 6 + [1.0],
    "nullspace_damping": [5.0] * 4 + [0.5, 0.5, 0.01],
}
