"""Penetration of the real geometry: self and environment (coal).

The posture NLP works on conservative bodies (polytopes or capsules); the
returned posture is checked here on the robot's real collision geometry,
the convex hulls of its collision meshes (a hull contains its mesh, so a
hull distance is a lower bound of the mesh distance: the check is
conservative), with coal's signed distances (EPA penetration depth when
negative). Half-spaces are measured in closed form
(:func:`half_space_distance`). :mod:`posegen.solve` rejects a posture
that penetrates by more than 5 mm, and :mod:`posegen.verify` reports the
same numbers.
"""

from __future__ import annotations

import math

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robots import RobotModel, check_collisions

from .distances import coal_signed_distance, coal_transform
from .environment import Environment, HalfSpace, Obstacle


def geometry_placements(robot: RobotModel, q: npt.ArrayLike) -> list[pin.SE3]:
    """World placement of each collision geometry object at ``q``."""
    model = robot.model
    geometry_model = robot.collision_model
    geometry_data = pin.GeometryData(geometry_model)
    pin.updateGeometryPlacements(
        model,
        model.createData(),
        geometry_model,
        geometry_data,
        np.asarray(q, float),
    )
    return [pin.SE3(placement) for placement in geometry_data.oMg]


def hull_world_points(
    robot: RobotModel, q: npt.ArrayLike
) -> list[tuple[int, np.ndarray]]:
    """World points of each collision hull at ``q``.

    Args:
        robot: The robot.
        q: Configuration (nq,).

    Returns:
        ``(parent joint, points (n, 3) [m])`` per collision geometry
        object, in order: the hull's vertices for polytopes and boxes,
        the shape's centre for curved primitives (spheres, capsules,
        cylinders).
    """
    placements = geometry_placements(robot, q)
    out = []
    objects = robot.collision_model.geometryObjects
    for k, geometry_object in enumerate(objects):
        local = _geometry_vertices(robot.hulls[k])
        local = np.zeros((1, 3)) if local is None else local
        placement = placements[k]
        world = local @ placement.rotation.T + placement.translation
        out.append((int(geometry_object.parentJoint), world))
    return out


def self_penetration(robot: RobotModel, q: npt.ArrayLike) -> tuple[float, str]:
    """Deepest penetration between the robot's collision pairs.

    The pairs are ``robot.collision_pairs``: the SRDF's, without the pairs
    that already touch or penetrate at the reference posture (see
    :mod:`robots.loader`).

    Args:
        robot: The robot.
        q: Configuration (nq,).

    Returns:
        Penetration depth [m] (0 when no pair penetrates; otherwise minus
        the most negative signed distance) and the pair ``"a / b"`` (empty
        when no pair penetrates).
    """
    worst = check_collisions(robot, q).worst
    if worst is None or worst.distance >= 0:
        return 0.0, ""
    return -worst.distance, f"{worst.pair[0]} / {worst.pair[1]}"


def _geometry_vertices(
    geometry: coal.CollisionGeometry,
) -> np.ndarray | None:
    """Vertices (n, 3) [m] of a polytope in its frame (None if curved)."""
    if isinstance(geometry, coal.Convex):
        return np.array(geometry.points(), dtype=float)
    if isinstance(geometry, coal.Box):
        half = np.asarray(geometry.halfSide, dtype=float)
        signs = np.array(
            [[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)],
            dtype=float,
        )
        return signs * half
    return None


def half_space_distance(
    geometry: coal.CollisionGeometry,
    placement: pin.SE3,
    half_space: HalfSpace,
) -> float | None:
    r"""Exact signed distance of a convex shape to a half-space.

    For a polytope, :math:`\min_v n^T v - h` over its world vertices
    :math:`v`; for a sphere, :math:`n^T c - h - r`; for a capsule, the
    lowest end point minus the radius; for a cylinder, its centre's
    height minus :math:`l |a^T n| + r \sqrt{1 - (a^T n)^2}` (half
    length :math:`l`, axis :math:`a`). Negative values are penetration
    depths (the translation along :math:`n` that separates them).

    Args:
        geometry: coal shape (``Convex``, ``Box``, ``Sphere``,
            ``Capsule`` or ``Cylinder``), expressed in its frame.
        placement: World placement of the shape's frame.
        half_space: The obstacle.

    Returns:
        The signed distance [m], or None for other shapes (use coal).
    """
    n = half_space.normal
    h = half_space.offset
    rotation = np.asarray(placement.rotation)
    translation = np.asarray(placement.translation)
    vertices = _geometry_vertices(geometry)
    if vertices is not None:
        world = vertices @ rotation.T + translation
        return float(np.min(world @ n) - h)
    if isinstance(geometry, coal.Sphere):
        return float(n @ translation - h - geometry.radius)
    if isinstance(geometry, coal.Capsule):
        axis = rotation[:, 2] * geometry.halfLength
        ends = np.array([translation - axis, translation + axis])
        return float(np.min(ends @ n) - h - geometry.radius)
    if isinstance(geometry, coal.Cylinder):
        cosine = float(rotation[:, 2] @ n)
        sine = math.sqrt(max(0.0, 1.0 - cosine * cosine))
        return float(
            n @ translation
            - h
            - geometry.halfLength * abs(cosine)
            - geometry.radius * sine
        )
    return None


def coal_distance(
    first: coal.CollisionGeometry,
    first_placement: pin.SE3,
    second: coal.CollisionGeometry,
    second_placement: pin.SE3,
) -> float:
    """Signed distance [m] between two coal shapes (negative: depth).

    Args:
        first: First shape, in its frame.
        first_placement: World placement of the first shape.
        second: Second shape.
        second_placement: World placement of the second shape.

    Returns:
        coal's signed distance (GJK, then EPA when penetrating).
    """
    return coal_signed_distance(
        first,
        coal_transform(first_placement),
        second,
        coal_transform(second_placement),
    )[0]


def obstacle_distance(
    geometry: coal.CollisionGeometry,
    placement: pin.SE3,
    obstacle: Obstacle,
) -> float:
    """Signed distance [m] of a robot shape to an obstacle.

    Half-spaces use the exact formula of :func:`half_space_distance`
    (coal's ``Halfspace`` agrees on convex hulls, see the tests, but the
    closed form does not depend on it); other obstacles use
    :func:`coal_distance` on :meth:`~posegen.environment.Box.coal_geometry`.

    Args:
        geometry: Robot shape (a convex hull or a primitive).
        placement: Its world placement.
        obstacle: The obstacle.

    Returns:
        Signed distance, negative when penetrating.
    """
    if isinstance(obstacle, HalfSpace):
        exact = half_space_distance(geometry, placement, obstacle)
        if exact is not None:
            return exact
    shape, shape_placement = obstacle.coal_geometry()
    return coal_distance(geometry, placement, shape, shape_placement)


def geometry_obstacle_distances(
    robot: RobotModel, environment: Environment, q: npt.ArrayLike
) -> np.ndarray:
    """Signed distances (n_geometries, n_obstacles) [m] of hulls to obstacles.

    Args:
        robot: The robot.
        environment: The obstacles.
        q: Configuration (nq,).

    Returns:
        Negative where a hull penetrates an obstacle (minus the depth);
        see :func:`obstacle_distance`.
    """
    placements = geometry_placements(robot, q)
    out = np.zeros((len(robot.hulls), len(environment)))
    for i, hull in enumerate(robot.hulls):
        for j, obstacle in enumerate(environment):
            out[i, j] = obstacle_distance(hull, placements[i], obstacle)
    return out


def environment_penetration(
    robot: RobotModel, environment: Environment, q: npt.ArrayLike
) -> tuple[float, str]:
    """Deepest penetration of a robot hull into an obstacle.

    No link is exempt: a contact link touches its support at distance 0
    (its contact plane is a supporting plane of its hull).

    Returns:
        Depth [m] (0 if none) and ``"geometry / obstacle"`` (empty if
        none).
    """
    if not len(environment):
        return 0.0, ""
    distances = geometry_obstacle_distances(robot, environment, q)
    i, j = np.unravel_index(int(np.argmin(distances)), distances.shape)
    if distances[i, j] >= 0:
        return 0.0, ""
    name = robot.collision_model.geometryObjects[int(i)].name
    return (
        float(-distances[i, j]),
        f"{name} / {environment.obstacles[int(j)].name}",
    )
