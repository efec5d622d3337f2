r"""Self-collision: pairs of the robot's bodies kept apart.

Every constrained pair of bodies (:mod:`posegen.bodies`) at least
:math:`\delta` apart: capsules by their exact distance, polytopes by a
separating plane :math:`(w, \beta)` (four more variables per pair, see
:meth:`posegen.bodies.PolytopeSet.self_rows`). Pairs are selected at the
reference posture (:func:`posegen.constraints.collision.select_self_pairs`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from robots import RobotModel

from ..blocks import BuildContext, Constraint, Rows
from ..bodies import CollisionGeometry, body_set
from .collision import (
    DEFAULT_COLLISION_ACTIVATION,
    DEFAULT_COLLISION_GEOMETRY,
    DEFAULT_COLLISION_MARGIN,
    PLANE_MIN_MARGIN,
    check_geometry,
    check_margin,
    initial_planes,
    lower_bounded,
    plane_variable,
    select_self_pairs,
)

if TYPE_CHECKING:
    from ..problem import PostureProblem


@dataclass(frozen=True)
class SelfCollision(Constraint):
    """Pairs of the robot's bodies kept apart.

    Attributes:
        geometry: ``"polytopes"`` or ``"capsules"`` (:mod:`posegen.bodies`).
        pairs: Constrained ``(a, b, minimum distance [m])`` body pairs.
        candidates: Every pair that must stay ``margin`` apart
            (constrained or only checked at the solution).
        relaxed: Pairs closer than the margin at the reference posture
            (kept no closer than there, see :func:`select_self_pairs`).
        margin: Minimum distance of the candidates [m].
        name: Group name.
    """

    geometry: str = DEFAULT_COLLISION_GEOMETRY
    pairs: tuple[tuple[int, int, float], ...] = ()
    candidates: tuple[tuple[int, int], ...] = ()
    relaxed: tuple[tuple[int, int], ...] = ()
    margin: float = DEFAULT_COLLISION_MARGIN
    name: str = "collision"

    def __post_init__(self) -> None:
        check_geometry(self.geometry)
        check_margin("collision_margin", self.margin)

    def rows(self, ctx: BuildContext) -> list[Rows]:  # noqa: D102
        bodies = body_set(ctx.robot, self.geometry)  # type: ignore[arg-type]
        needs_plane = bodies.self_needs_plane()
        rows = []
        for a, b, margin in self.pairs:
            plane = (
                plane_variable(ctx, self.name, a, b) if needs_plane else None
            )
            body_rows = bodies.self_rows(
                ctx.kin,
                a,
                b,
                max(margin, PLANE_MIN_MARGIN) if needs_plane else margin,
                plane,
            )
            rows.append(lower_bounded(self.name, body_rows))
        return rows

    def initial_values(  # noqa: D102
        self, problem: PostureProblem, q: np.ndarray
    ) -> np.ndarray:
        bodies = body_set(problem.robot, self.geometry)  # type: ignore[arg-type]
        if not bodies.self_needs_plane():
            return np.zeros(0)
        return initial_planes(
            bodies,
            problem.environment,
            [(self.name, a, b) for a, b, _ in self.pairs],
            q,
        )

    def with_pairs(self, pairs: Sequence[tuple[int, int]]) -> SelfCollision:
        """The block with more pairs constrained at :attr:`margin`."""
        present = {(a, b) for a, b, _ in self.pairs}
        new = tuple(
            (a, b, self.margin) for a, b in pairs if (a, b) not in present
        )
        return replace(self, pairs=self.pairs + new) if new else self


def self_collision(
    robot: RobotModel,
    q_reference: np.ndarray,
    *,
    geometry: CollisionGeometry = DEFAULT_COLLISION_GEOMETRY,
    margin: float = DEFAULT_COLLISION_MARGIN,
    pairs: Sequence[tuple[int, int]] | None = None,
    activation: float | None = DEFAULT_COLLISION_ACTIVATION,
) -> SelfCollision:
    """The self-collision block, pairs selected at the reference posture.

    Args:
        robot: The robot.
        q_reference: Reference configuration (nq,).
        geometry: ``"polytopes"`` or ``"capsules"``.
        margin: Minimum body distance [m].
        pairs: Candidate body pairs (default: the robot's SRDF-filtered
            collision pairs).
        activation: Only pairs closer than this at the reference [m] are
            constrained at first (None: all).

    Returns:
        The block (see :func:`select_self_pairs`).
    """
    check_geometry(geometry)
    check_margin("collision_margin", margin)
    bodies = body_set(robot, geometry)
    kept, relaxed, constrained = select_self_pairs(
        bodies, q_reference, margin, pairs, activation
    )
    return SelfCollision(
        geometry=geometry,
        pairs=tuple(constrained),
        candidates=tuple(kept),
        relaxed=tuple(relaxed),
        margin=float(margin),
    )
