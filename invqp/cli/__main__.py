"""``python -m invqp.cli``: the `invqp` command."""

from invqp.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
