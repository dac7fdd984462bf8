"""Runs a patched copy of invqp/supervisor/supervisor.py (recommended.patch applied to a copy) with
stale_decay on the paper scene and a neighbour, to check the patch against the prototype.

    .venv/bin/python docs/studies/wrist/check_patch.py PATCHED_SUPERVISOR.py [index ...]
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import common  # noqa: E402


def patched_class(path: str, rate: float = 20.0) -> type:
    spec = importlib.util.spec_from_file_location("invqp._supervisor_patched", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)

    class WithStaleDecay(mod.Supervisor):  # type: ignore[name-defined,misc]
        def __init__(self, *a: Any, **k: Any) -> None:
            if k.get("degree", 0) == 1:
                k.setdefault("stale_decay", rate)
            super().__init__(*a, **k)

    return WithStaleDecay


def main() -> None:
    cls = patched_class(sys.argv[1])
    for i in [int(x) for x in sys.argv[2:]] or [-1]:
        data = common.scene_data() if i < 0 else common.paper_variant(common.neighbour(i))
        m = common.run(common.load(data), "augmented", cls)
        print(
            i,
            {
                k: m.get(k)
                for k in (
                    "max_violation_m",
                    "integrated_abs_force_Ns",
                    "max_abs_force_N",
                    "chattering_hz",
                    "stopped_at_s",
                )
            },
        )


if __name__ == "__main__":
    main()
