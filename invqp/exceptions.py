"""Exceptions raised by invqp. Each carries the data that explains it."""

from __future__ import annotations


class InvqpError(Exception):
    """Base class of every invqp error."""


class InvalidInput(InvqpError, ValueError):
    """A value given by the user is impossible (wrong shape, sign, name...).

    Attributes:
        what: name of the offending argument or key.
        value: the value received.
        expected: a description of what was expected.
    """

    def __init__(self, what: str, value: object, expected: str) -> None:
        self.what = what
        self.value = value
        self.expected = expected
        super().__init__(f"{what}: {expected}, got {value!r}")


class NumericalFailure(InvqpError, ArithmeticError):
    """A computation inside a control cycle gave a non-finite or singular result (a
    constraint's terms, the implicit step, an observer's estimate), as opposed to a value
    the user gave (`InvalidInput`). The supervisor answers it with its fail-safe stop.

    Attributes:
        what: what failed (a constraint's name, "implicit nominal step", "observer", ...).
        value: the offending value.
        expected: what it should have been.
    """

    def __init__(self, what: str, value: object, expected: str) -> None:
        self.what = what
        self.value = value
        self.expected = expected
        super().__init__(f"{what}: {expected}, got {value!r}")


class UnknownName(InvqpError, KeyError):
    """A name (frame, joint, backend, body...) that does not exist.

    Attributes:
        kind: what kind of name ("frame", "backend", ...).
        name: the name asked for.
        valid: the names that exist.
    """

    def __init__(self, kind: str, name: str, valid: list[str] | tuple[str, ...]) -> None:
        self.kind = kind
        self.name = name
        self.valid = list(valid)
        super().__init__(f"unknown {kind} {name!r}; valid names: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError quotes its message otherwise
        return str(self.args[0])


class BackendUnavailable(InvqpError, RuntimeError):
    """A QP backend is known but its library does not import here."""

    def __init__(self, name: str, reason: str) -> None:
        self.name = name
        self.reason = reason
        super().__init__(f"QP backend {name!r} is not available: {reason}")


class RenderingUnavailable(InvqpError, RuntimeError):
    """Offscreen rendering or video encoding cannot work here (a library is missing).

    Attributes:
        part: what is missing ("OpenGL", "ffmpeg").
        reason: why, and what to install.
    """

    def __init__(self, part: str, reason: str) -> None:
        self.part = part
        self.reason = reason
        super().__init__(f"cannot render ({part}): {reason}")
