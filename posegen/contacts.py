"""Contact targets: a robot surface placed in the world.

A :class:`ContactTarget` is what a posture problem is asked to realise:
which surface of the robot (:mod:`robots.surfaces`), where (a world
placement whose z axis is the normal from the environment into the
robot), with which friction, and how tightly (``"fixed"``, ``"normal"``
or ``"point"``). A grasp surface (``kind == "grasp"``, a hand closed on
a bar, see :func:`robots.surfaces.grasp_surface`) is placed like a
``"fixed"`` contact, and each of its points has its own normal (the bar's
radial direction there, :attr:`ContactTarget.point_normals`): opposing
points make it bilateral. :func:`contact_stance` turns targets into the
:class:`robust_region.stance.Stance` whose CoM regions the posture must
respect.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robots import ContactSurface, RobotModel
from robust_region.contacts import Contact
from robust_region.stance import ComBall, Stance

from .environment import Environment, default_environment
from .exceptions import InvalidInputError
from .kinematics import STANDARD_GRAVITY

#: Contact kinds: 6D placement, normal-aligned with free yaw, position.
CONTACT_KINDS: tuple[str, ...] = ("fixed", "normal", "point")

#: Points on the yaw-invariant disc of a normal-aligned contact.
NORMAL_CONTACT_DISC_POINTS: int = 8


@dataclass(frozen=True)
class ContactTarget:
    """A robot contact surface placed in the world.

    Attributes:
        surface: The robot's contact surface.
        placement: Target world placement of the surface frame (z axis:
            normal from the environment into the robot).
        friction: Friction coefficient :math:`\\mu > 0` [-].
        kind: ``"fixed"`` (the surface frame at ``placement``, 6 rows),
            ``"normal"`` (the surface origin at ``placement``'s origin and
            the surface normal along its z axis; the yaw about the normal
            is free) or ``"point"`` (the origin only). Default:
            ``"fixed"`` for planar and grasp surfaces, ``"point"`` for
            point surfaces; a grasp is always ``"fixed"`` (its points
            and normals turn with the hand).
    """

    surface: ContactSurface
    placement: pin.SE3
    friction: float
    kind: str | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.friction) and self.friction > 0):
            raise InvalidInputError(
                "friction", self.friction, "expected a finite value > 0"
            )
        object.__setattr__(self, "placement", pin.SE3(self.placement))
        kind = self.kind
        if kind is None:
            kind = "point" if self.surface.kind == "point" else "fixed"
        if kind not in CONTACT_KINDS:
            raise InvalidInputError(
                "kind", kind, f"expected one of {', '.join(CONTACT_KINDS)}"
            )
        if self.surface.kind == "grasp" and kind != "fixed":
            raise InvalidInputError(
                "kind",
                kind,
                f"expected 'fixed' for the grasp surface "
                f"{self.surface.name!r}",
            )
        object.__setattr__(self, "kind", kind)

    @property
    def normal(self) -> np.ndarray:
        """Contact normal (3,) in the world frame [-]."""
        return np.array(self.placement.rotation[:, 2])

    @property
    def world_points(self) -> np.ndarray:
        """Target contact points (k, 3) in the world frame [m]."""
        return self.surface.world_points(self.placement)

    @property
    def point_normals(self) -> np.ndarray:
        """Normal (k, 3) of each target contact point, world frame [-].

        :attr:`normal` at every point, except for a grasp (the bar's
        outward radial direction at each point).
        """
        return self.surface.world_normals(self.placement)

    @property
    def region_points(self) -> np.ndarray:
        """World points (k, 3) [m] whose stance the CoM regions use.

        The target points, except for a ``"normal"`` contact with several
        points, whose yaw is free: then the points of a regular polygon
        inscribed in the largest disc about the surface origin that lies
        inside the contact polygon. That disc is inside the contact
        polygon at every yaw, and a force applied at a point inside the
        polygon is a combination of forces at its corners with the same
        direction, so the region of these points is contained in the
        region of the actual points whatever the yaw (conservative).
        """
        points = np.asarray(self.surface.points, dtype=float)
        if self.kind != "normal" or len(points) < 3:
            return self.world_points
        radius = _inscribed_radius(points[:, :2])
        angles = (
            2
            * np.pi
            * np.arange(NORMAL_CONTACT_DISC_POINTS)
            / NORMAL_CONTACT_DISC_POINTS
        )
        local = np.column_stack(
            [radius * np.cos(angles), radius * np.sin(angles), 0 * angles]
        )
        if radius <= 0:
            return np.array(self.placement.translation).reshape(1, 3)
        return local @ self.placement.rotation.T + self.placement.translation

    @property
    def local_points(self) -> np.ndarray:
        """Contact points (k, 3) in the surface's Pinocchio frame [m]."""
        offset = self.surface.offset
        return self.surface.points @ offset.rotation.T + offset.translation


def _inscribed_radius(points: np.ndarray) -> float:
    """Largest radius [m] of a disc about the origin inside conv(points).

    Args:
        points: Polygon vertices (k, 2) [m], k >= 3.

    Returns:
        The distance from the origin to the nearest edge of the convex
        hull, or 0 when the origin is not strictly inside it.
    """
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(points)
    except QhullError:
        return 0.0
    # equations: a x + b y + c <= 0 inside, (a, b) unit.
    return max(float(np.min(-hull.equations[:, 2])), 0.0)


def contact_stance(
    targets: Sequence[ContactTarget],
    mass: float,
    gravity: npt.ArrayLike = STANDARD_GRAVITY,
    friction_scale: float = 1.0,
    *,
    com_ball: ComBall | None = None,
    force_limit: float | None = None,
) -> Stance:
    """The :class:`robust_region.stance.Stance` of the target contacts.

    Args:
        targets: Contact targets.
        mass: Robot mass [kg].
        gravity: Gravity vector (3,) [m/s^2].
        friction_scale: Factor on every friction coefficient [-] (the
            pyramid's inscribed circle).
        com_ball: Optional CoM bounding ball (section II-B safeguard).
        force_limit: Optional per-component force bound [N].

    Returns:
        One point contact per contact point, at its target, with its
        normal (:attr:`ContactTarget.point_normals`: a grasp gives one
        contact per point of the bar's surface, with the radial normal
        there; the stance is then bilateral and needs ``com_ball`` and
        ``force_limit`` for a bounded region).
    """
    contacts = []
    for target in targets:
        normals = (
            target.point_normals
            if target.surface.kind == "grasp"
            else np.tile(target.normal, (len(target.region_points), 1))
        )
        for k, (point, normal) in enumerate(
            zip(target.region_points, normals)
        ):
            contacts.append(
                Contact(
                    point,
                    normal,
                    target.friction * friction_scale,
                    name=f"{target.surface.name}_{k}",
                )
            )
    return Stance(mass, gravity, contacts, com_ball, force_limit)


def shifted_reference(
    robot: RobotModel,
    targets: Sequence[ContactTarget],
    reference: npt.ArrayLike,
) -> np.ndarray:
    """Reference posture translated horizontally under the contacts.

    Moves the base by the mean horizontal offset between the targets and
    the same surfaces at ``reference``, for a warm start and cost
    reference that is close to the contacts.

    Args:
        robot: The robot.
        targets: Contact targets.
        reference: Configuration (nq,).

    Returns:
        The shifted configuration (nq,).
    """
    from robots import surface_placement

    q = np.array(reference, dtype=float)
    offsets = [
        t.placement.translation
        - surface_placement(robot, t.surface, q).translation
        for t in targets
    ]
    q[:2] += np.mean(offsets, axis=0)[:2]
    return q


def targets_environment(
    targets: Sequence[ContactTarget],
    gravity: npt.ArrayLike = STANDARD_GRAVITY,
    *,
    ground: bool = True,
) -> Environment:
    """The default environment of contact targets.

    See :func:`posegen.environment.default_environment`: a floor under the
    lowest contact point (if ``ground``) and a support patch under each
    contact; a point contact has no surface orientation, so it gets no
    patch (its obstacle is unknown), but it bounds the floor. A grasp
    gets, instead of a patch, the bar it holds (radius: its points'
    distance to the surface x axis; length: twice
    :data:`~posegen.environment.GRASP_BAR_HALF_LENGTH`).

    Args:
        targets: Contact targets.
        gravity: Gravity (3,) [m/s^2]; the floor is normal to it.
        ground: Include the floor.
    """
    g = np.asarray(gravity, dtype=float).reshape(3)
    return default_environment(
        [(t.surface.name, t.placement, t.surface.points) for t in targets],
        floor=ground,
        vertical=-g / np.linalg.norm(g),
        patches=[
            t.kind != "point" and t.surface.kind != "grasp" for t in targets
        ],
        bars=[
            _grasp_radius(t.surface.points)
            if t.surface.kind == "grasp"
            else None
            for t in targets
        ],
    )


def _grasp_radius(points: np.ndarray) -> float:
    """Bar radius [m] of grasp points: their distance to the x axis."""
    return float(np.linalg.norm(np.asarray(points)[:, 1:], axis=1).max())
