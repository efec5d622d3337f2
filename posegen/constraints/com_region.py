r"""The CoM region constraint of the ``"region"`` formulation (eq. 37).

.. math::

    H c(q) \le b

with :math:`(H, b)` the static polygon's prism (static posture) or the
robust polyhedron P (robust posture) of the contact stance, computed by
:mod:`robust_region`. :math:`H, b` are NLP parameters padded to a fixed
number of rows (``0 c <= 1``) so a new region of the same contact
structure reuses the solver. It is written with a lifted CoM variable
:math:`z` (3 entries):

.. math::

    z - c(q) = 0, \qquad H z \le b

The facet rows are then linear in :math:`z` with 3 non-zeros each,
instead of each depending on every joint through :math:`c(q)`: the
constraint Jacobian of talos's robust problem loses about 7,000
non-zeros (192 dense facet rows), which makes the solver faster to
create and each IPOPT iteration cheaper. Both kinds of rows are in the
block's group: relaxing it (the elastic diagnosis of
:mod:`posegen.solve`) relaxes the region.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ..blocks import BuildContext, Constraint, Rows

if TYPE_CHECKING:
    from ..problem import PostureProblem


@dataclass(frozen=True)
class ComInRegion(Constraint):
    """Keep the CoM in the problem data's region.

    Attributes:
        name: Group name.
    """

    name: str = "com region"

    def rows(self, ctx: BuildContext) -> list[Rows]:  # noqa: D102
        region = ctx.data.com_region
        if region is None:
            return []
        H, b = ctx.region()
        facets = int(region.H.shape[0])
        labels = [
            f"facet {i}" if i < facets else f"facet {i} (padding)"
            for i in range(int(b.numel()))
        ]
        com = ctx.variable(("com", self.name), 3)
        return [
            Rows.make(
                self.name,
                ca.vertcat(com - ctx.kin.com(), H @ com - b),
                np.concatenate([np.zeros(3), np.full(len(labels), -np.inf)]),
                np.zeros(3 + len(labels)),
                [f"lifted CoM {axis}" for axis in "xyz"] + labels,
            )
        ]

    def initial_values(  # noqa: D102
        self, problem: PostureProblem, q: np.ndarray
    ) -> np.ndarray:
        if problem.data.com_region is None:
            return np.zeros(0)
        return problem.com(q)
