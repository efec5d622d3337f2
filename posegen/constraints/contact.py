r"""Contact placement: each surface frame at its target, by kind.

For every target (position :math:`p_t`, rotation :math:`R_t = (t_1, t_2,
n)`, NLP parameters) and the surface frame's placement :math:`(R(q),
p(q))`:

* all kinds: :math:`p(q) - p_t = 0` (3 rows, [m]);
* ``"fixed"``: :math:`\operatorname{vee}(\operatorname{asym}(R_t^T
  R(q))) = 0` (3 rows, [-]) and :math:`\operatorname{tr}(R_t^T R(q)) \ge
  1` (the vee also vanishes at a half-turn; the trace keeps the angle
  below 90 degrees);
* ``"normal"``: the surface z axis :math:`z(q)` along the normal,
  :math:`t_1^T z = t_2^T z = 0` and :math:`n^T z \ge 0` (free yaw);
* ``"point"``: nothing more.

The sign rows exclude the antipodal solutions, but a start whose surface
faces the wrong way (a palm facing the thigh for a wall beside the robot,
:math:`n^T z \approx -1`) is a local minimiser of their infeasibility:
the equality rows hold there, and turning the frame by :math:`\epsilon`
raises them by :math:`\sin\epsilon` while the sign row gains only
:math:`1 - \cos\epsilon`. :meth:`ContactPlacement.orienting_cost` is a
smooth error with no such point (only a maximum at the exact antipode),
minimised by :func:`posegen.solve.orienting_start` to turn the surfaces
before the full solve.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..blocks import BuildContext, Constraint, Rows

#: Length [m] that weighs position errors against orientation errors in
#: :meth:`ContactPlacement.orienting_cost` (10 cm of position error
#: costs as much as a quarter turn of a ``"normal"`` contact).
ORIENTING_LENGTH: float = 0.1


def _vee_antisymmetric(E: ca.SX) -> ca.SX:
    """Vee of :math:`(E - E^T)/2` (zero iff E is symmetric)."""
    return 0.5 * ca.vertcat(
        E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]
    )


@dataclass(frozen=True)
class ContactPlacement(Constraint):
    """Place every contact target's surface (see the module docstring).

    Attributes:
        name: Group name.
    """

    name: str = "contact"

    def orienting_cost(
        self, ctx: BuildContext, length: float = ORIENTING_LENGTH
    ) -> ca.SX:
        r"""A smooth contact error that turns surfaces the right way.

        .. math::

            e(q) = \sum_t \frac{\|p_t(q) - \hat p_t\|^2}{\ell^2}
            + \sum_{t\ \mathrm{fixed}} \left(3 - \operatorname{tr}(
            R_t^T R(q))\right)
            + \sum_{t\ \mathrm{normal}} \left(1 - n_t^T z(q)\right)

        (:math:`3 - \operatorname{tr} = \tfrac12\|R - R_t\|_F^2 =
        2(1 - \cos\theta)` and :math:`1 - n^T z = 1 - \cos\theta`, with
        :math:`\theta` the orientation error). Unlike the rows, whose
        infeasibility has a local minimum at a half-turn, the only
        stationary points of each orientation term are its minimum
        :math:`\theta = 0` and its maximum :math:`\theta = \pi`, so a
        descent method started anywhere else turns the surface round.

        Args:
            ctx: Build context (its parameters give the targets).
            length: :math:`\ell` [m], see :data:`ORIENTING_LENGTH`.

        Returns:
            :math:`e(q)` [-], 0 exactly at the targets.
        """
        terms = []
        for index, target in enumerate(ctx.data.targets):
            R, p = ctx.kin.frame_placement(
                target.surface.frame, target.surface.offset
            )
            R_t = ctx.target_rotation(index)
            terms.append(ca.sumsqr(p - ctx.target_position(index)) / length**2)
            if target.kind == "fixed":
                terms.append(3.0 - ca.trace(R_t.T @ R))
            elif target.kind == "normal":
                terms.append(1.0 - ca.dot(R_t[:, 2], R[:, 2]))
        return sum(terms, ca.SX(0))

    def rows(self, ctx: BuildContext) -> list[Rows]:  # noqa: D102
        rows: list[Rows] = []
        for index, target in enumerate(ctx.data.targets):
            label = target.surface.name
            R, p = ctx.kin.frame_placement(
                target.surface.frame, target.surface.offset
            )
            R_t = ctx.target_rotation(index)
            rows.append(
                Rows.make(
                    self.name,
                    p - ctx.target_position(index),
                    0.0,
                    0.0,
                    [f"{label} position {axis}" for axis in "xyz"],
                )
            )
            if target.kind == "fixed":
                E = R_t.T @ R
                rows.append(
                    Rows.make(
                        self.name,
                        _vee_antisymmetric(E),
                        0.0,
                        0.0,
                        [f"{label} orientation {axis}" for axis in "xyz"],
                    )
                )
                rows.append(
                    Rows.make(
                        self.name,
                        ca.trace(E) - 1.0,
                        0.0,
                        np.inf,
                        [f"{label} orientation sign"],
                    )
                )
            elif target.kind == "normal":
                z = R[:, 2]
                rows.append(
                    Rows.make(
                        self.name,
                        ca.vertcat(ca.dot(R_t[:, 0], z), ca.dot(R_t[:, 1], z)),
                        0.0,
                        0.0,
                        [f"{label} normal t1", f"{label} normal t2"],
                    )
                )
                rows.append(
                    Rows.make(
                        self.name,
                        ca.dot(R_t[:, 2], z),
                        0.0,
                        np.inf,
                        [f"{label} normal sign"],
                    )
                )
        return rows
