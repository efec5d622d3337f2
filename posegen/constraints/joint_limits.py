r"""Joint position limits, as bounds on :math:`q`.

.. math::

    q^{min}_j + \delta \le q_j \le q^{max}_j - \delta

on every joint after the free-flyer (whose limits are meaningless:
infinite or huge; its quaternion is held by
:class:`~posegen.constraints.configuration.UnitQuaternion`). Limits come
from the URDF (:attr:`robots.RobotModel.lower_limits`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..blocks import BuildContext, Constraint, Rows
from ..exceptions import InvalidInputError

#: Size of the free-flyer's configuration (position and quaternion).
FREE_FLYER_NQ: int = 7


@dataclass(frozen=True)
class JointLimits(Constraint):
    """Bound the joints to their limits (variable bounds, no rows).

    Attributes:
        margin: Distance :math:`\\delta` kept from each limit [rad or m].
        name: Group name of the bound violations (``"joint limit"``).
    """

    margin: float = 0.0
    name: str = "joint limit"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.margin) and self.margin >= 0):
            raise InvalidInputError(
                "margin", self.margin, "expected a finite value >= 0"
            )

    def rows(self, ctx: BuildContext) -> list[Rows]:  # noqa: D102
        robot = ctx.robot
        lower = np.asarray(robot.lower_limits, dtype=float)[FREE_FLYER_NQ:]
        upper = np.asarray(robot.upper_limits, dtype=float)[FREE_FLYER_NQ:]
        lo = lower + self.margin
        hi = upper - self.margin
        tight = lo > hi  # a range narrower than twice the margin: its middle
        lo[tight] = hi[tight] = 0.5 * (lower[tight] + upper[tight])
        ctx.q_lower[FREE_FLYER_NQ:] = lo
        ctx.q_upper[FREE_FLYER_NQ:] = hi
        return []
