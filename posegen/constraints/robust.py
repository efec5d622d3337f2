r"""Robust equilibrium, the ``"direct"`` formulation (paper eq. 38).

One force set :math:`f_k = s\phi_k` per vertex :math:`g_k` of G (NLP
parameters), each in the friction cones (:class:`~posegen.constraints.
friction.FrictionCones` covers every set), with

.. math::

    \sum_i f_{k,i} + m g_k = 0, \qquad
    \sum_i p_i(q) \times f_{k,i} + c(q) \times m g_k = 0,

divided by the weight :math:`m\|g\|`. The contact points :math:`p_i(q)`
are the robot's (a normal-aligned contact's points turn with its free
yaw).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..blocks import BuildContext, Constraint, Rows
from ..exceptions import InvalidInputError


@dataclass(frozen=True)
class RobustEquilibrium(Constraint):
    """Equilibrium of one force set per acceleration of G.

    Attributes:
        count: Number :math:`K` of accelerations (force sets).
        name: Group name.
    """

    count: int
    name: str = "robust equilibrium"

    def __post_init__(self) -> None:
        if int(self.count) != self.count or self.count < 1:
            raise InvalidInputError(
                "accelerations", self.count, "expected >= 1"
            )

    def force_sets(self) -> int:  # noqa: D102
        return int(self.count)

    def rows(self, ctx: BuildContext) -> list[Rows]:  # noqa: D102
        accelerations = ctx.accelerations()
        if accelerations.shape[0] != self.count:
            raise InvalidInputError(
                "accelerations",
                accelerations.shape[0],
                f"expected {self.count} (the block's count)",
            )
        com = ctx.kin.com()
        points = [
            ctx.kin.point_position(frame, local)
            for frame, local in ctx.point_frames
        ]
        expressions = []
        labels: list[str] = []
        for k in range(self.count):
            g_k = accelerations[k, :].T
            forces = ctx.forces_newtons(k + 1)
            total = ca.sum2(forces) + ctx.mass * g_k
            moment = ctx.mass * ca.cross(com, g_k)
            for i, point in enumerate(points):
                moment += ca.cross(point, forces[:, i])
            expressions.append(ca.vertcat(total, moment) / ctx.weight)
            labels.extend(
                f"g_{k} {kind} {axis}"
                for kind in ("force", "moment")
                for axis in "xyz"
            )
        return [
            Rows.make(self.name, ca.vertcat(*expressions), 0.0, 0.0, labels)
        ]
