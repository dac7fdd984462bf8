"""2 kHz control, k0 = 5 and armature against the runaways of samples 38 and 20 (4 s each).

.venv/bin/python docs/studies/wrist/rate_check.py base 2kHz k5 arm0.1
"""

import sys

sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parent))
from concurrent.futures import ProcessPoolExecutor

import common


def go(arg):
    i, variant = arg
    data = common.paper_variant(common.neighbour(i))
    arm = 0.0
    if variant == "2kHz":
        data["control_rate"] = 2000.0
        data["physics_substeps"] = 1
    elif variant == "k5":
        data["supervisor"]["gains"] = [5.0]
    elif variant.startswith("arm"):
        arm = float(variant[3:])
        data.setdefault("plant", {})["armature"] = arm
    sc = common.load(data)
    if arm:
        common.set_model_armature(sc, arm)
    m = common.run(sc, "augmented", duration=4.0)
    return (
        i,
        variant,
        m.get("diverged_at_s"),
        m.get("stopped_at_s"),
        m.get("stop_reason"),
        m["max_violation_m"],
    )


if __name__ == "__main__":
    args = [(i, v) for i in [38, 20] for v in sys.argv[1:]]
    with ProcessPoolExecutor(2) as p:
        for r in p.map(go, args):
            print(r, flush=True)
