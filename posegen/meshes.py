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
import weakref

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robots import RobotModel

from .distances import coal_signed_distance, coal_transform
from .environment import Environment, HalfSpace, Obstacle


def geometry_placements(robot: RobotModel, q: npt.ArrayLike) -> list[pin.SE3]:
    """World placement of each collision geometry object at ``q``."""
    # oMg = oMi[parent] * placement, without a GeometryData (which
    # allocates the collision results of every pair: 2 ms for talos).
    model = robot.model
    data = model.createData()
    pin.forwardKinematics(model, data, np.asarray(q, float))
    return [
        data.oMi[g.parentJoint] * g.placement
        for g in robot.collision_model.geometryObjects
    ]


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


#: Per robot, the bounding sphere of each collision hull (see
#: :func:`hull_spheres`).
_SPHERES: weakref.WeakKeyDictionary[
    RobotModel, tuple[np.ndarray, np.ndarray]
] = weakref.WeakKeyDictionary()

#: Per robot, the geometry indices (2, n) of ``robot.collision_pairs``.
_PAIR_INDICES: weakref.WeakKeyDictionary[RobotModel, np.ndarray] = (
    weakref.WeakKeyDictionary()
)


def points_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """A sphere containing points (n, 3) [m]: centre (3,) [m], radius [m].

    The centre of their bounding box and the farthest point from it.
    """
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    return centre, float(np.linalg.norm(points - centre, axis=1).max())


def _bounding_sphere(
    geometry: coal.CollisionGeometry,
) -> tuple[np.ndarray, float]:
    """A sphere (centre (3,) [m], radius [m]) containing a convex shape.

    In the shape's frame: the centre of the vertices' bounding box and the
    farthest vertex for polytopes and boxes; the exact bound of the
    shape's own dimensions for spheres, capsules and cylinders (centred
    on their frame origin, axis along z).
    """
    vertices = _geometry_vertices(geometry)
    if vertices is not None:
        return points_sphere(vertices)
    radius = float(geometry.radius)
    half = float(getattr(geometry, "halfLength", 0.0))
    if isinstance(geometry, coal.Cylinder):
        return np.zeros(3), math.hypot(radius, half)
    return np.zeros(3), radius + half  # sphere (half = 0) or capsule


def hull_spheres(robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """Bounding spheres of the collision hulls, cached per robot.

    Returns:
        Centres (n, 3) [m] in each geometry object's frame and radii (n,)
        [m], indexed like ``robot.collision_model.geometryObjects``.
    """
    if robot not in _SPHERES:
        spheres = [_bounding_sphere(hull) for hull in robot.hulls]
        centres = np.array([c for c, _ in spheres]).reshape(-1, 3)
        radii = np.array([r for _, r in spheres], dtype=float)
        _SPHERES[robot] = (centres, radii)
    return _SPHERES[robot]


def _world_spheres(
    robot: RobotModel, placements: list[pin.SE3]
) -> tuple[np.ndarray, np.ndarray]:
    """World centres (n, 3) [m] and radii (n,) [m] of the hull spheres."""
    centres, radii = hull_spheres(robot)
    rotations = np.array([p.rotation for p in placements])
    translations = np.array([p.translation for p in placements])
    world = np.einsum("kij,kj->ki", rotations, centres) + translations
    return world.reshape(-1, 3), radii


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
    # Only pairs whose bounding spheres overlap can penetrate.
    placements = geometry_placements(robot, q)
    centres, radii = _world_spheres(robot, placements)
    if robot not in _PAIR_INDICES:
        index = {
            g.name: k
            for k, g in enumerate(robot.collision_model.geometryObjects)
        }
        _PAIR_INDICES[robot] = (
            np.array(
                [[index[a], index[b]] for a, b in robot.collision_pairs],
                dtype=int,
            )
            .reshape(-1, 2)
            .T
        )
    first, second = _PAIR_INDICES[robot]
    overlap = np.linalg.norm(centres[first] - centres[second], axis=1) < (
        radii[first] + radii[second]
    )
    depth, where = 0.0, ""
    for k in np.flatnonzero(overlap):
        i, j = int(first[k]), int(second[k])
        distance = coal_signed_distance(
            robot.hulls[i],
            coal_transform(placements[i]),
            robot.hulls[j],
            coal_transform(placements[j]),
        )[0]
        if -distance > depth:
            a, b = robot.collision_pairs[k]
            depth, where = -distance, f"{a} / {b}"
    return depth, where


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
    placements = geometry_placements(robot, q)
    centres, radii = _world_spheres(robot, placements)
    # A lower bound of each hull's distance (an obstacle's point distance
    # is 1-Lipschitz); the exact distance only where it may be negative.
    distances = np.column_stack(
        [o.signed_distance(centres) - radii for o in environment]
    )
    for i, j in zip(*np.nonzero(distances < 0.0)):
        distances[i, j] = obstacle_distance(
            robot.hulls[i], placements[i], environment.obstacles[j]
        )
    i, j = np.unravel_index(int(np.argmin(distances)), distances.shape)
    if distances[i, j] >= 0:
        return 0.0, ""
    name = robot.collision_model.geometryObjects[int(i)].name
    return (
        float(-distances[i, j]),
        f"{name} / {environment.obstacles[int(j)].name}",
    )
