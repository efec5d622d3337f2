r"""A frame point held in a world box (a reach target without contact).

.. math::

    p_t - \epsilon \le p(q) + R(q) l \le p_t + \epsilon

per axis, with the target :math:`p_t` an NLP parameter and the tolerance
:math:`\epsilon \ge 0` [m] (0: an equality). No force acts there.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np
import numpy.typing as npt

from ..blocks import BuildContext, Constraint, Rows, finite_vector
from ..exceptions import InvalidInputError


@dataclass(frozen=True, eq=False)
class FramePosition(Constraint):
    """A point of a frame within ``tolerance`` of a world target.

    Attributes:
        frame: Pinocchio frame name.
        target: World target (3,) [m].
        tolerance: Half-width of the box per axis [m].
        point: The point in the frame (3,) [m].
        name: Group name (and of the parameter ``"<name> target"``).
    """

    frame: str
    target: npt.ArrayLike
    tolerance: float = 0.0
    point: npt.ArrayLike = (0.0, 0.0, 0.0)
    name: str = "frame position"

    def __post_init__(self) -> None:
        for key in ("target", "point"):
            object.__setattr__(
                self, key, finite_vector(getattr(self, key), key)
            )
        if not (math.isfinite(self.tolerance) and self.tolerance >= 0):
            raise InvalidInputError(
                "tolerance", self.tolerance, "expected a finite value >= 0"
            )

    def parameters(self) -> Mapping[str, np.ndarray]:  # noqa: D102
        return {f"{self.name} target": np.asarray(self.target)}

    def rows(self, ctx: BuildContext) -> list[Rows]:  # noqa: D102
        R, p = ctx.kin.frame_placement(self.frame)
        world = p + R @ ca.DM(np.asarray(self.point))
        error = world - ctx.parameter(f"{self.name} target")
        return [
            Rows.make(
                self.name,
                error,
                -self.tolerance,
                self.tolerance,
                [f"{self.frame} {axis}" for axis in "xyz"],
            )
        ]
