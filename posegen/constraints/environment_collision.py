r"""Environment collision: the robot's bodies kept off the obstacles.

Every body at least ``margin`` from every obstacle of the
:class:`~posegen.environment.Environment`, except a contact link (and the
links just below it) from the obstacles that support its contact
(:func:`posegen.constraints.collision.environment_candidates`): those may
touch their supports but not go into them by more than
:data:`~posegen.environment.TOUCH_ALLOWANCE` (touch rows, group
:data:`SUPPORT_GROUP`, :func:`posegen.constraints.collision.touch_pairs`).
A half-space gives exact rows; a box or a bar a separating plane. Touch
rows use the plane of the supporting half-space or box face, or for a bar
one separating plane per contact. Obstacles are NLP parameters.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from robots import RobotModel

from ..blocks import BuildContext, Constraint, Rows
from ..bodies import (
    CollisionGeometry,
    body_set,
    touch_bar_rows,
    touch_rows,
)
from ..environment import TOUCH_ALLOWANCE, Bar, Environment, HalfSpace
from .collision import (
    DEFAULT_COLLISION_GEOMETRY,
    DEFAULT_ENVIRONMENT_ACTIVATION,
    PLANE_MIN_MARGIN,
    TouchPair,
    check_geometry,
    check_margin,
    environment_candidates,
    initial_planes,
    lower_bounded,
    plane_variable,
    touch_pairs,
)

if TYPE_CHECKING:
    from ..contacts import ContactTarget
    from ..problem import PostureProblem

logger = logging.getLogger(__name__)

#: Constraint group of the touch rows (and of their planes' variable keys,
#: ``("plane", group, target, obstacle)``). Not ``"environment"``: the
#: phase one of :func:`posegen.solve.solve_posture`, which opens the
#: collision and environment rows, keeps them, so that its posture has
#: the contact links on their supports (a hand placed on a bar from
#: below would otherwise start through it), with each bar's plane held
#: at its start, the contact's tangent plane.
SUPPORT_GROUP: str = "support"


@dataclass(frozen=True)
class EnvironmentCollision(Constraint):
    """The robot's bodies kept off the obstacles.

    Attributes:
        geometry: ``"polytopes"`` or ``"capsules"``.
        pairs: Constrained ``(body, obstacle)`` index pairs.
        candidates: Every pair that must stay apart (constrained or only
            checked at the solution).
        margin: Minimum body-obstacle distance [m].
        touches: Joints of the links in contact kept on or above their
            supports (all constrained, group :data:`SUPPORT_GROUP`).
        name: Group name.
    """

    geometry: str = DEFAULT_COLLISION_GEOMETRY
    pairs: tuple[tuple[int, int], ...] = ()
    candidates: tuple[tuple[int, int], ...] = ()
    margin: float = 0.0
    touches: tuple[TouchPair, ...] = ()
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
        for touch in self.touches:
            obstacle = obstacles[touch.obstacle]
            if isinstance(obstacle, Bar):
                continue
            body_rows = touch_rows(
                ctx.kin,
                touch.joint,
                touch.vertices,
                obstacle,
                touch.face,
                touch.allowance,
                touch.label,
                ctx.obstacle(touch.obstacle),
            )
            rows.append(lower_bounded(SUPPORT_GROUP, body_rows))
        for (target, o), members in self.bar_touches(
            ctx.data.environment
        ).items():
            body_rows = touch_bar_rows(
                ctx.kin,
                [(t.joint, t.vertices, t.allowance, t.label) for t in members],
                obstacles[o],  # type: ignore[arg-type]
                plane_variable(ctx, SUPPORT_GROUP, target, o),
                ctx.obstacle(o),
            )
            rows.append(lower_bounded(SUPPORT_GROUP, body_rows))
        return rows

    def plane_pairs(self, environment: Environment) -> list[tuple[int, int]]:
        """The pairs with a separating plane, in variable order.

        The touch planes (:meth:`bar_touches`) come after them.
        """
        return [
            (k, o)
            for k, o in self.pairs
            if not isinstance(environment.obstacles[o], HalfSpace)
        ]

    def bar_touches(
        self, environment: Environment
    ) -> dict[tuple[int, int], list[TouchPair]]:
        """Touch pairs on bars by ``(target, obstacle)``, in plane order.

        Each group shares one separating plane (see
        :func:`posegen.bodies.touch_bar_rows`).
        """
        groups: dict[tuple[int, int], list[TouchPair]] = {}
        for touch in self.touches:
            if isinstance(environment.obstacles[touch.obstacle], Bar):
                groups.setdefault((touch.target, touch.obstacle), []).append(
                    touch
                )
        return groups

    def initial_values(  # noqa: D102
        self, problem: PostureProblem, q: np.ndarray
    ) -> np.ndarray:
        bodies = body_set(problem.robot, self.geometry)  # type: ignore[arg-type]
        planes = initial_planes(
            bodies,
            problem.environment,
            [
                ("environment", k, o)
                for k, o in self.plane_pairs(problem.environment)
            ],
            q,
        )
        touch = [
            _initial_touch_plane(
                problem.targets[target],
                problem.environment.obstacles[o],  # type: ignore[arg-type]
            )
            for target, o in self.bar_touches(problem.environment)
        ]
        return np.concatenate([planes, *touch])

    def with_pairs(
        self, pairs: Sequence[tuple[int, int]]
    ) -> EnvironmentCollision:
        """The block with more pairs constrained."""
        present = set(self.pairs)
        new = tuple(p for p in pairs if p not in present)
        return replace(self, pairs=self.pairs + new) if new else self


def _initial_touch_plane(target: ContactTarget, obstacle: Bar) -> np.ndarray:
    """A bar's touch plane ``(w, beta)`` (4,): the contact's tangent plane.

    The plane through the target contact points normal to the contact
    normal :math:`n`, moved back if needed so that the bar is behind it:
    :math:`w = n`, :math:`\\beta = \\max(n^T \\bar p, \\max_j n^T g_j + r)`
    with :math:`\\bar p` the points' mean, :math:`g_j` the bar's ends and
    :math:`r` its radius. For a contact point on the bar with a radial
    normal it is the bar's tangent plane there, on which the touching
    links end up. The phase one of :func:`posegen.solve.solve_posture`
    holds it (the touch rows stay), so its posture has the hand on the
    bar's outer side rather than through it.
    """
    w = np.asarray(target.normal, dtype=float)
    ends = np.array([obstacle.a, obstacle.b], dtype=float)
    beta = max(
        float(w @ target.world_points.mean(axis=0)),
        float((ends @ w).max()) + obstacle.radius,
    )
    return np.append(w, beta)


def environment_collision(
    robot: RobotModel,
    targets: Sequence[ContactTarget],
    environment: Environment,
    q_reference: np.ndarray,
    *,
    geometry: CollisionGeometry = DEFAULT_COLLISION_GEOMETRY,
    margin: float = 0.0,
    activation: float | None = DEFAULT_ENVIRONMENT_ACTIVATION,
    touch_allowance: float = TOUCH_ALLOWANCE,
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
        touch_allowance: Depth [m] a link in contact may reach into its
            support (:func:`~posegen.constraints.collision.touch_pairs`).

    Returns:
        The block.

    Raises:
        InvalidInputError: On an unknown geometry, or a negative margin or
            allowance.
    """
    check_geometry(geometry)
    check_margin("environment_margin", margin)
    bodies = body_set(robot, geometry)
    touches = touch_pairs(
        robot, targets, environment, bodies, allowance=touch_allowance
    )
    candidates = environment_candidates(robot, targets, environment, bodies)
    values = bodies.obstacle_distances(
        bodies.world(q_reference), environment.obstacles, candidates
    )
    limit = np.inf if activation is None else max(activation, margin)
    active = [p for p, d in zip(candidates, values) if d < limit]
    logger.info(
        "environment: %d obstacles, %d body-obstacle pairs (%d "
        "constrained at first), %d touch pairs (joint, support)",
        len(environment),
        len(candidates),
        len(active),
        len(touches),
    )
    return EnvironmentCollision(
        geometry=geometry,
        pairs=tuple(active),
        candidates=tuple(candidates),
        margin=float(margin),
        touches=tuple(touches),
    )
