"""The variations of a sweep: ``KEY=DIST`` options parsed, and each sample's values drawn.

A variation is ``KEY=DIST``: KEY is a dotted path with indices into the scene file's TOML
tables (``obstacles[0].motion.velocity[1]``, ``plant.mass_scale``; indices count from 0, a
missing last key is added, so defaults can be varied) and DIST one of

* ``uniform(a,b)``: a ≤ x < b, a < b;
* ``normal(mean,std)``: Gaussian, std ≥ 0;
* ``choice(v1,v2,…)``: one of the values (numbers, true/false, or strings).

Reproducibility: sample i of a sweep with seed S has its own seed `sample_seed` (S, i)
``= numpy.random.SeedSequence(S, spawn_key=(i,)).generate_state(1)[0]`` (the seed of
``SeedSequence(S).spawn(N)[i]``); its values are drawn by ``numpy.random.default_rng(seed_i)``
in the order of the variations (`draw_params`), and seed_i also seeds the plant's
measurement noise (``plant.seed``, unless that key is varied; `sample_data`).
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from invqp.exceptions import InvalidInput
from invqp.scene.errors import SceneError

_IDENT = r"[A-Za-z_][A-Za-z0-9_-]*"
_KEY = re.compile(rf"{_IDENT}(\[\d+\])*(\.{_IDENT}(\[\d+\])*)*")
_TOKEN = re.compile(rf"({_IDENT})|\[(\d+)\]")
_DIST = re.compile(r"([a-z]+)\((.*)\)")
_DISTS = "uniform(a,b), normal(mean,std) or choice(v1,v2,...)"

PathPart = str | int


# -- variations -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Distribution:
    """What one varied key is drawn from.

    Attributes:
        kind: "uniform", "normal" or "choice".
        args: (a, b) [the key's unit], (mean, std) or the values to choose from.
    """

    kind: str
    args: tuple[Any, ...]

    def draw(self, rng: np.random.Generator) -> Any:
        """One value, from `rng`."""
        if self.kind == "uniform":
            return float(rng.uniform(self.args[0], self.args[1]))
        if self.kind == "normal":
            return float(rng.normal(self.args[0], self.args[1]))
        return self.args[int(rng.integers(len(self.args)))]

    def __str__(self) -> str:
        return f"{self.kind}({','.join(map(str, self.args))})"


@dataclass(frozen=True)
class Variation:
    """A scene key and the distribution its value is drawn from.

    Attributes:
        key: the key path as written ("obstacles[0].motion.velocity[1]").
        path: its parts (names and indices).
        dist: the distribution.
    """

    key: str
    path: tuple[PathPart, ...]
    dist: Distribution

    def __str__(self) -> str:
        return f"{self.key}={self.dist}"


def parse_key(key: str) -> tuple[PathPart, ...]:
    """The parts of a dotted key path with indices (InvalidInput if malformed)."""
    if not _KEY.fullmatch(key):
        raise InvalidInput(
            "--vary",
            key,
            "a key path of names and [indices], e.g. obstacles[0].motion.velocity[1]",
        )
    return tuple(m.group(1) if m.group(1) else int(m.group(2)) for m in _TOKEN.finditer(key))


def _number(text: str, what: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise InvalidInput("--vary", what, f"{_DISTS} with numbers, got {text!r}") from None
    if not math.isfinite(x):
        raise InvalidInput("--vary", what, f"finite numbers, got {text!r}")
    return x


def _choice_value(text: str) -> Any:
    """A number, true/false, or a (possibly quoted) string."""
    if text in ("true", "false"):
        return text == "true"
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        return text[1:-1]
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_distribution(text: str) -> Distribution:
    """``uniform(a,b)``, ``normal(mean,std)`` or ``choice(v1,…)`` (InvalidInput otherwise)."""
    m = _DIST.fullmatch(text.strip())
    if not m:
        raise InvalidInput("--vary", text, _DISTS)
    kind, inner = m.group(1), m.group(2)
    items = [s.strip() for s in inner.split(",")]
    if kind in ("uniform", "normal"):
        if len(items) != 2:
            raise InvalidInput("--vary", text, f"{kind} with two numbers")
        a, b = (_number(s, text) for s in items)
        if kind == "uniform" and not a < b:
            raise InvalidInput("--vary", text, "uniform(a,b) with a < b")
        if kind == "normal" and b < 0:
            raise InvalidInput("--vary", text, "normal(mean,std) with std >= 0")
        return Distribution(kind, (a, b))
    if kind == "choice":
        if not inner.strip() or any(not s for s in items):
            raise InvalidInput("--vary", text, "choice(v1,v2,...) with at least one value")
        return Distribution(kind, tuple(_choice_value(s) for s in items))
    raise InvalidInput("--vary", text, _DISTS)


def parse_vary(text: str) -> Variation:
    """A ``KEY=DIST`` option (InvalidInput naming what is wrong)."""
    key, eq, dist = text.partition("=")
    if not eq or not key.strip() or not dist.strip():
        raise InvalidInput("--vary", text, f"KEY=DIST, DIST one of {_DISTS}")
    key = key.strip()
    return Variation(key, parse_key(key), parse_distribution(dist))


def _show(path: Sequence[PathPart]) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def set_key(data: dict[str, Any], path: Sequence[PathPart], value: Any, file: str = "") -> None:
    """Set data[path] = value in TOML tables (a missing last key or table is added).

    Raises:
        SceneError: the path does not lead to a value of the file (``file: key: message``
            naming the part of the path that is wrong).
    """
    key = _show(path)

    def error(upto: int, message: str) -> SceneError:
        return SceneError(file or "scene", _show(path[:upto]), f"{message} (--vary {key})")

    node: Any = data
    for depth, part in enumerate(path):
        last = depth == len(path) - 1
        if isinstance(part, int):
            if not isinstance(node, list):
                raise error(depth, f"not a list, cannot take [{part}]")
            if part >= len(node):
                raise error(depth + 1, f"index out of range: the file has {len(node)} entries")
        elif not isinstance(node, dict):
            raise error(depth, f"not a table, cannot take .{part}")
        elif part not in node:
            if last:
                node[part] = value
                return
            if isinstance(path[depth + 1], int):
                raise error(depth + 1, "no such key in the scene file")
            node[part] = {}
        if last:
            if isinstance(node[part], dict | list):
                raise error(depth + 1, "a table or a list, not a value that can be drawn")
            node[part] = value
            return
        node = node[part]


def sample_seed(seed: int, index: int) -> int:
    """The seed of sample `index` of a sweep seeded with `seed` (see the module docstring)."""
    return int(np.random.SeedSequence(seed, spawn_key=(index,)).generate_state(1)[0])


def draw_params(variations: Sequence[Variation], seed: int) -> dict[str, Any]:
    """{key: value} of one sample, drawn from its own seed."""
    rng = np.random.default_rng(seed)
    return {v.key: v.dist.draw(rng) for v in variations}


def sample_data(
    base: Mapping[str, Any], params: Mapping[str, Any], seed: int, file: str = ""
) -> dict[str, Any]:
    """The scene file's tables with a sample's values set (and plant.seed = seed)."""
    data = copy.deepcopy(dict(base))
    if "plant.seed" not in params:
        set_key(data, ("plant", "seed"), int(seed), file)
    for key, value in params.items():
        set_key(data, parse_key(key), value, file)
    return data


# -- one sample -----------------------------------------------------------------------------


__all__ = [
    "Distribution",
    "PathPart",
    "Variation",
    "draw_params",
    "parse_distribution",
    "parse_key",
    "parse_vary",
    "sample_data",
    "sample_seed",
    "set_key",
]
