"""The keys every [[constraints]] table takes (`ConstraintModel`), and name checks."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import Field, ValidationInfo, field_validator

from invqp.constraints import Constraint
from invqp.geometry import RobotBody
from invqp.scene.models.base import SceneModel, _unique
from invqp.scene.models.context import check_existing, fail
from invqp.scene.models.fields import Name, Negative, Priority


class ConstraintModel(SceneModel):
    """Base of the [[constraints]] tables: the keys every constraint takes."""

    type: str = Field(description="the constraint type (one of the kinds below)")
    name: Name | None = Field(
        None, description="unique name (default: the type; <type>_<index> when it repeats)"
    )
    gamma: Negative | None = Field(
        None, description="γ < 0 of its rows (default: [supervisor].gamma) [unit/sʳ]"
    )
    priority: Priority | None = Field(
        None,
        description="0..5: when the set must be relaxed, rows of a higher priority are "
        "relaxed less (default by kind: torque and torque_rate 5, distance 4, "
        "joint_position 3, approach_speed 2, speeds 1)",
    )

    @field_validator("name")
    @classmethod
    def _unique_name(cls, name: str, info: ValidationInfo) -> str:
        return _unique("constraint", name, info)

    def common(self) -> dict[str, Any]:
        """name, gamma and priority as keyword arguments."""
        out: dict[str, Any] = {"name": self.name, "gamma": self.gamma}
        if self.priority is not None:
            out["priority"] = self.priority
        return out

    def build(self, bodies: dict[str, RobotBody], search: Path | None = None) -> Constraint:
        """A new (unbound) constraint."""
        raise NotImplementedError


def existing(names: list[str] | None, valid: list[str], kind: str) -> list[str] | None:
    """`names` (None: the default, every one), each one of `valid`, at least one."""
    if names is None:
        return None
    if not names:
        fail(f"must name at least one {kind}")
    check_existing(names, valid, kind)
    return names
