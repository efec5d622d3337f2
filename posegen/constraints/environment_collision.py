r"""Environment collision: the robot's bodies kept off the obstacles.

Every body at least ``margin`` from every obstacle of the
:class:`~posegen.environment.Environment`, except a contact link (and the
links just below it) from the obstacles that support its contact
(:func:`posegen.constraints.collision.environment_candidates`). A
half-space gives exact rows; a box or a bar a separating plane. Obstacles
are NLP parameters.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from robots import RobotModel

from ..blocks import BuildContext, Constraint, Rows
from ..bodies import CollisionGeometry, body_set
from ..environment import Environment, HalfSpace
from .collision import (
    DEFAULT_COLLISION_GEOMETRY,
    DEFAULT_ENVIRONMENT_ACTIVATION,
    PLANE_MIN_MARGIN,
    check_geometry,
    check_margin,
    environment_candidates,
    initial_planes,
    lower_bounded,
    plane_variable,
)

if TYPE_CHECKING:
    from ..contacts import ContactTarget
    from ..problem import PostureProblem

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class EnvironmentCollision(Constraint):
    """The robot's bodies kept off the obstacles.

    Attributes:
        geometry: ``"polytopes"`` or ``"capsules"``.
        pairs: Constrained ``(body, obstacle)`` index pairs.
        candidates: Every pair that must stay apart (constrained or only
            checked at the solution).
        margin: Minimum body-obstacle distance [m].
        name: Group name.
    """

    geometry: str = DEFAULT_COLLISION_GEOMETRY
    pairs: tuple[tuple[int, int], ...] = ()
    candidates: tuple[tuple[int, int], ...] = ()
    margin: float = 0.0
    name: str = "environment"

    def __post_init__(self) -> None:
        check_geometry(self.geometry)
        check_margin("environment_margin", self.margin)

    def rows(self, ctx: BuildContext) -> list[Rows]:  # noqa: D102
        bodies = body_set(ctx.robot, self.geometry)  # type: ignore[arg-type]
        obstacles = ctx.data.environment.obstacles
        # A separating plane needs a positive margin: with 0, w = 0 would
        # satisfy its rows whatever the bodies do.
        plane_margin = max(self.margin, PLANE_MIN_MARGIN)
        rows = []
        for k, o in self.pairs:
            obstacle = obstacles[o]
            needs_plane = not isinstance(obstacle, HalfSpace)
            body_rows = bodies.obstacle_rows(
                ctx.kin,
                k,
                obstacle,
                plane_margin if needs_plane else self.margin,
                plane_variable(ctx, self.name, k, o) if needs_plane else None,
                ctx.obstacle(o),
            )
            rows.append(lower_bounded(self.name, body_rows))
        return rows

    def plane_pairs(self, environment: Environment) -> list[tuple[int, int]]:
        """The pairs with a separating plane, in variable order."""
        return [
            (k, o)
            for k, o in self.pairs
            if not isinstance(environment.obstacles[o], HalfSpace)
        ]

    def initial_values(  # noqa: D102
        self, problem: PostureProblem, q: np.ndarray
    ) -> np.ndarray:
        bodies = body_set(problem.robot, self.geometry)  # type: ignore[arg-type]
        return initial_planes(
            bodies,
            problem.environment,
            [
                ("environment", k, o)
                for k, o in self.plane_pairs(problem.environment)
            ],
            q,
        )

    def with_pairs(
        self, pairs: Sequence[tuple[int, int]]
    ) -> EnvironmentCollision:
        """The block with more pairs constrained."""
        present = set(self.pairs)
        new = tuple(p for p in pairs if p not in present)
        return replace(self, pairs=self.pairs + new) if new else self


def environment_collision(
    robot: RobotModel,
    targets: Sequence[ContactTarget],
    environment: Environment,
    q_reference: np.ndarray,
    *,
    geometry: CollisionGeometry = DEFAULT_COLLISION_GEOMETRY,
    margin: float = 0.0,
    activation: float | None = DEFAULT_ENVIRONMENT_ACTIVATION,
) -> EnvironmentCollision:
    """The environment block, pairs selected at the reference posture.

    Args:
        robot: The robot.
        targets: Contact targets (their links may touch their supports).
        environment: The obstacles.
        q_reference: Reference configuration (nq,).
        geometry: ``"polytopes"`` or ``"capsules"``.
        margin: Minimum body-obstacle distance [m].
        activation: Only pairs closer than this at the reference [m] are
            constrained at first (None: all).

    Returns:
        The block.
    """
    check_geometry(geometry)
    check_margin("environment_margin", margin)
    bodies = body_set(robot, geometry)
    candidates = environment_candidates(robot, targets, environment, bodies)
    values = bodies.obstacle_distances(
        bodies.world(q_reference), environment.obstacles, candidates
    )
    limit = np.inf if activation is None else max(activation, margin)
    active = [p for p, d in zip(candidates, values) if d < limit]
    logger.info(
        "environment: %d obstacles, %d body-obstacle pairs (%d "
        "constrained at first)",
        len(environment),
        len(candidates),
        len(active),
    )
    return EnvironmentCollision(
        geometry=geometry,
        pairs=tuple(active),
        candidates=tuple(candidates),
        margin=float(margin),
    )
