r"""The CoM region constraint of the ``"region"`` formulation (eq. 37).

.. math::

    H c(q) \le b

with :math:`(H, b)` the static polygon's prism (static posture) or the
robust polyhedron P (robust posture) of the contact stance, computed by
:mod:`robust_region`. :math:`H, b` are NLP parameters padded to a fixed
number of rows (``0 c <= 1``) so a new region of the same contact
structure reuses the solver.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..blocks import BuildContext, Constraint, Rows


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
        return [
            Rows.make(
                self.name, H @ ctx.kin.com() - b, -float("inf"), 0.0, labels
            )
        ]
