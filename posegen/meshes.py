"""Penetration of the real geometry: self and environment (coal).

The posture NLP works on conservative capsules; the returned posture is
checked here on the robot's real collision geometry, the convex hulls of
its collision meshes (a hull contains its mesh, so a hull distance is a
lower bound of the mesh distance: the check is conservative), with coal's
signed distances (EPA penetration depth when negative). Half-spaces are
measured exactly as the lowest hull vertex's height.
"""

from __future__ import annotations

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robots import RobotModel, check_collisions
from robots.collision import hull_vertices

from .environment import Environment, HalfSpace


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


def geometry_obstacle_distances(
    robot: RobotModel, environment: Environment, q: npt.ArrayLike
) -> np.ndarray:
    """Signed distances (n_geometries, n_obstacles) [m] of hulls to obstacles.

    Args:
        robot: The robot.
        environment: The obstacles.
        q: Configuration (nq,).

    Returns:
        Negative where a hull penetrates an obstacle (minus the depth).
    """
    model = robot.model
    data = model.createData()
    geometry_model = robot.collision_model
    geometry_data = pin.GeometryData(geometry_model)
    pin.updateGeometryPlacements(
        model, data, geometry_model, geometry_data, np.asarray(q, float)
    )
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    shapes = [o.coal_geometry() for o in environment]
    out = np.zeros((len(robot.hulls), len(environment)))
    for i, hull in enumerate(robot.hulls):
        placement = geometry_data.oMg[i]
        transform = coal.Transform3s(placement.rotation, placement.translation)
        for j, obstacle in enumerate(environment):
            if isinstance(obstacle, HalfSpace) and isinstance(
                hull, (coal.Convex, coal.Box)
            ):
                local = hull_vertices(geometry_model.geometryObjects[i])
                vertices = local @ placement.rotation.T + placement.translation
                out[i, j] = float(obstacle.signed_distance(vertices).min())
                continue
            shape, where = shapes[j]
            result = coal.DistanceResult()
            out[i, j] = coal.distance(
                hull,
                transform,
                shape,
                coal.Transform3s(where.rotation, where.translation),
                request,
                result,
            )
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
