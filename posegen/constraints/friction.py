r"""Friction cones of every contact force, every force set.

For a scaled force :math:`\phi` at a contact of rotation :math:`(t_1,
t_2, n)` and friction :math:`\mu` (NLP parameters; the rotation is the
target's, times a constant point frame :math:`L_k` whose z axis is the
point's own normal for a grasp surface, :math:`R_t L_k`):

* ``"pyramid"`` (default): :math:`n^T\phi \ge 0` and the
  :math:`n_s`-sided pyramid inscribed in the circular cone,
  :math:`\mu \cos(\pi / n_s)\, n^T \phi - a_k^T \phi \ge 0` with
  :math:`a_k` unit tangent directions. The CoM regions are then computed
  with the friction :math:`\mu\cos(\pi/n_s)` of the circle inscribed in
  the pyramid, so the region and the cones agree (and are conservative
  for the true circular cone). Linear cones made IPOPT converge fast.
* ``"circular"``: :math:`n^T\phi \ge 0` and :math:`\mu^2 (n^T\phi)^2 -
  \|\phi_t\|^2 \ge 0`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from robust_region.contacts import frame_from_normal

from ..blocks import BuildContext, Constraint, Rows
from ..exceptions import InvalidInputError

#: Friction cone models.
FRICTION_CONES: tuple[str, ...] = ("pyramid", "circular")

#: Default number of sides of the friction pyramid.
DEFAULT_CONE_SIDES: int = 8


def friction_rows(
    phi: ca.SX,
    rotation: ca.SX,
    friction: ca.SX | float,
    cone: str,
    sides: int,
) -> ca.SX:
    """Friction constraints (all >= 0) of one scaled force.

    Args:
        phi: Scaled force (3, 1).
        rotation: Contact rotation (3, 3); its columns are (t1, t2, n).
        friction: Coefficient :math:`\\mu` [-].
        cone: ``"pyramid"`` or ``"circular"``.
        sides: Number of pyramid sides.

    Returns:
        Column of expressions that must be >= 0.
    """
    t1, t2, n = rotation[:, 0], rotation[:, 1], rotation[:, 2]
    normal = ca.dot(n, phi)
    if cone == "circular":
        tangential = ca.vertcat(ca.dot(t1, phi), ca.dot(t2, phi))
        return ca.vertcat(
            normal, friction**2 * normal**2 - ca.sumsqr(tangential)
        )
    radius = friction * math.cos(math.pi / sides)
    rows = [normal]
    for k in range(sides):
        angle = 2 * math.pi * k / sides
        a = math.cos(angle) * t1 + math.sin(angle) * t2
        rows.append(radius * normal - ca.dot(a, phi))
    return ca.vertcat(*rows)


@dataclass(frozen=True)
class FrictionCones(Constraint):
    """Unilateral contact forces inside their friction cones.

    Attributes:
        cone: ``"pyramid"`` or ``"circular"``.
        sides: Number of pyramid sides (>= 4).
        name: Group name.
    """

    cone: str = "pyramid"
    sides: int = DEFAULT_CONE_SIDES
    name: str = "friction"

    def __post_init__(self) -> None:
        if self.cone not in FRICTION_CONES:
            raise InvalidInputError(
                "friction_cone", self.cone, "expected 'pyramid' or 'circular'"
            )
        if int(self.sides) != self.sides or self.sides < 4:
            raise InvalidInputError("cone_sides", self.sides, "expected >= 4")

    @property
    def friction_scale(self) -> float:
        """Factor on :math:`\\mu` of the cone's inscribed circle [-]."""
        return (
            math.cos(math.pi / self.sides) if self.cone == "pyramid" else 1.0
        )

    def rows(self, ctx: BuildContext) -> list[Rows]:  # noqa: D102
        expressions = []
        labels: list[str] = []
        for set_index, force_set in enumerate(ctx.forces):
            prefix = "" if set_index == 0 else f"g_{set_index - 1} "
            index = 0
            for t, target in enumerate(ctx.data.targets):
                rotation = ctx.target_rotation(t)
                friction = ctx.target_friction(t)
                normals = target.surface.normals
                for k in range(len(target.surface.points)):
                    point_rotation = (
                        rotation
                        if normals is None
                        else rotation @ ca.DM(frame_from_normal(normals[k]))
                    )
                    rows = friction_rows(
                        force_set[3 * index : 3 * index + 3],
                        point_rotation,
                        friction,
                        self.cone,
                        int(self.sides),
                    )
                    expressions.append(rows)
                    name = ctx.point_names[index]
                    labels.append(f"{prefix}{name} unilateral")
                    labels.extend(
                        f"{prefix}{name} cone {k}"
                        for k in range(int(rows.numel()) - 1)
                    )
                    index += 1
        if not expressions:
            return []
        return [
            Rows.make(self.name, ca.vertcat(*expressions), 0.0, np.inf, labels)
        ]
