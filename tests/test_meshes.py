"""Penetration of the real geometry (posegen.meshes) vs exhaustive checks."""

import numpy as np
import pinocchio as pin
import pytest

from posegen.environment import Bar, Box, Environment, HalfSpace
from posegen.meshes import (
    environment_penetration,
    geometry_obstacle_distances,
    geometry_placements,
    hull_spheres,
    hull_world_points,
    obstacle_distance,
    self_penetration,
)
from robots import check_collisions, load_robot


@pytest.fixture(scope="module")
def talos():
    return load_robot("talos")


def _configurations(robot, count, seed):
    """Random joint configurations about the reference (many collide)."""
    rng = np.random.default_rng(seed)
    lower, upper = robot.lower_limits[7:], robot.upper_limits[7:]
    out = []
    for _ in range(count):
        q = robot.reference_posture()
        q[7:] = np.clip(
            q[7:] + rng.uniform(-1.0, 1.0, len(lower)), lower, upper
        )
        q[2] += rng.uniform(-0.3, 0.1)  # sometimes into the floor
        out.append(q)
    return out


def test_spheres_contain_the_hulls(talos):
    centres, radii = hull_spheres(talos)
    q = talos.reference_posture()
    placements = geometry_placements(talos, q)
    for k, (_, points) in enumerate(hull_world_points(talos, q)):
        centre = (
            placements[k].rotation @ centres[k] + placements[k].translation
        )
        assert np.linalg.norm(points - centre, axis=1).max() <= radii[k] + 1e-9


def test_self_penetration_matches_every_pair(talos):
    seen = 0
    for q in _configurations(talos, 12, 1):
        report = check_collisions(talos, q)
        depth, where = self_penetration(talos, q)
        worst = report.worst
        if worst.distance < 0:
            seen += 1
            assert depth == pytest.approx(-worst.distance, abs=1e-12)
            assert where == f"{worst.pair[0]} / {worst.pair[1]}"
        else:
            assert (depth, where) == (0.0, "")
    assert seen >= 3  # the check was exercised on penetrating postures


def test_environment_penetration_matches_every_pair(talos):
    environment = Environment(
        (
            HalfSpace("floor", [0, 0, 0], [0, 0, 1.0]),
            Box("table", [0.4, -0.3, 0.7], np.eye(3), [0.4, 0.5, 0.1]),
            Bar("rail", [0.2, 0.4, 0.9], [0.6, 0.4, 0.9], 0.03),
        )
    )
    seen = 0
    model, geometry_model = talos.model, talos.collision_model
    geometry_data = pin.GeometryData(geometry_model)
    for q in _configurations(talos, 12, 2):
        # Reference: Pinocchio's own geometry placements, every pair.
        pin.updateGeometryPlacements(
            model, model.createData(), geometry_model, geometry_data, q
        )
        distances = np.array(
            [
                [
                    obstacle_distance(hull, pin.SE3(placement), obstacle)
                    for obstacle in environment
                ]
                for hull, placement in zip(talos.hulls, geometry_data.oMg)
            ]
        )
        assert np.allclose(
            distances, geometry_obstacle_distances(talos, environment, q)
        )
        depth, where = environment_penetration(talos, environment, q)
        i, j = np.unravel_index(int(np.argmin(distances)), distances.shape)
        if distances[i, j] < 0:
            seen += 1
            assert depth == pytest.approx(-distances[i, j], abs=1e-12)
            name = talos.collision_model.geometryObjects[int(i)].name
            assert where == f"{name} / {environment.obstacles[int(j)].name}"
        else:
            assert (depth, where) == (0.0, "")
    assert seen >= 3
