r"""The configuration constraint: a unit free-flyer quaternion.

.. math::

    \|q_{quat}\|^2 - 1 = 0

(:meth:`posegen.kinematics.SymbolicKinematics.configuration_constraints`;
one row per unit-complex or quaternion joint).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import casadi as ca

from ..blocks import BuildContext, Constraint, Rows


@dataclass(frozen=True)
class UnitQuaternion(Constraint):
    """Keep the configuration's quaternions (and unit complexes) unit.

    Attributes:
        name: Group name.
    """

    name: str = "configuration"

    def rows(self, ctx: BuildContext) -> list[Rows]:  # noqa: D102
        config = cast(ca.SX, ctx.kin.configuration_constraints())
        size = int(config.numel())
        labels = [f"configuration {k}" for k in range(size)]
        return [Rows.make(self.name, config, 0.0, 0.0, labels)]
