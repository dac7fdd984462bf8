"""``python -m invqp.sim.campaign.fuzz FUZZ.json``: print the campaign's Markdown report
(docs/reliability.md)."""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path

from invqp.sim.campaign.fuzz.report import markdown


def main(argv: Sequence[str] | None = None) -> int:
    """Print the Markdown report of the fuzz.json named by the one argument; exit 2 on a
    wrong number of arguments."""
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 1:
        print("usage: python -m invqp.sim.campaign.fuzz FUZZ.json", file=sys.stderr)
        return 2
    print(markdown(json.loads(Path(args[0]).read_text(encoding="utf-8"))), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
