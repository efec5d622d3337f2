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
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..blocks import BuildContext, Constraint, Rows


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
