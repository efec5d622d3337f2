r"""Whole-body static equilibrium and torque limits.

With :math:`\tau(q, f) = g(q) - \sum_i J_i(q)^T f_i` (the joint torques
holding the nominal contact forces :math:`f = s\phi_0`):

* :class:`StaticEquilibrium`: the 6 free-flyer rows vanish, divided by
  the weight :math:`m\|g\|` ([-]);
* :class:`TorqueLimits`: :math:`|\tau_j| \le \rho\, \tau^{max}_j` on the
  actuated rows with a finite effort limit, divided by
  :math:`\tau^{max}_j` ([-]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..blocks import BuildContext, Constraint, Rows
from ..exceptions import InvalidInputError
from ..kinematics import velocity_names


@dataclass(frozen=True)
class StaticEquilibrium(Constraint):
    """Newton-Euler equations of the floating base (6 rows).

    Attributes:
        name: Group name.
    """

    name: str = "equilibrium"

    def rows(self, ctx: BuildContext) -> list[Rows]:  # noqa: D102
        tau = ctx.static_torques()
        labels = [
            f"free-flyer {kind} {axis}"
            for kind in ("force", "moment")
            for axis in "xyz"
        ]
        return [Rows.make(self.name, tau[:6] / ctx.weight, 0.0, 0.0, labels)]


@dataclass(frozen=True)
class TorqueLimits(Constraint):
    """Actuated joint torques within a fraction of their effort limits.

    Attributes:
        ratio: :math:`\\rho \\in (0, 1]`, the fraction allowed [-].
        name: Group name.
    """

    ratio: float = 1.0
    name: str = "torque"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.ratio) and 0 < self.ratio <= 1):
            raise InvalidInputError("torque_ratio", self.ratio, "in (0, 1]")

    def rows(self, ctx: BuildContext) -> list[Rows]:  # noqa: D102
        robot = ctx.robot
        model = robot.model
        effort = np.asarray(robot.effort_limits, dtype=float)
        joints = [
            j
            for j in range(6, model.nv)
            if robot.actuated[j] and np.isfinite(effort[j]) and effort[j] > 0
        ]
        if not joints:
            return []
        tau = ctx.static_torques()
        names = velocity_names(model)
        return [
            Rows.make(
                self.name,
                ca.vertcat(*[tau[j] / effort[j] for j in joints]),
                -self.ratio,
                self.ratio,
                [f"torque {names[j]}" for j in joints],
            )
        ]
