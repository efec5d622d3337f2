"""Witness-generated posture suite (benchmarks/posture_suite.py)."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path
from typing import Any

import coal
import numpy as np
import pinocchio as pin
import pytest

from robots import (
    check_collisions,
    custom_surface,
    load_robot,
    surface_placement,
)

PATH = Path(__file__).resolve().parents[1] / "benchmarks/posture_suite.py"
ROBOTS = ("talos", "g1", "romeo")
SEED = 0


def _load_module() -> Any:
    spec = importlib.util.spec_from_file_location("posture_suite", PATH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["posture_suite"] = module
    spec.loader.exec_module(module)
    return module


suite = _load_module()
EDGE_GAP = sys.modules["kneeling"].EDGE_GAP


@pytest.fixture(scope="module")
def generated() -> tuple[list[Any], Any]:
    """Scenarios (5 per robot, seed 0) and the generation counts."""
    stats = suite.GenerationStats()
    scenarios = suite.generate_suite(ROBOTS, 15, SEED, stats=stats)
    return scenarios, stats


def _independent_torques(
    robot: Any, q: np.ndarray, targets: Any, forces: np.ndarray
) -> np.ndarray:
    """tau = g(q) - sum J_i^T f_i, point Jacobians from frame Jacobians."""
    model = robot.model
    data = model.createData()
    tau = pin.computeGeneralizedGravity(model, data, q).copy()
    pin.framesForwardKinematics(model, data, q)
    index = 0
    for target in targets:
        frame_id = model.getFrameId(target.surface.frame)
        J = pin.computeFrameJacobian(
            model, data, q, frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        frame = data.oMf[frame_id]
        surface = frame * target.surface.offset
        for point in target.surface.points:
            world = surface.act(np.asarray(point, dtype=float))
            lever = world - frame.translation
            J_point = J[:3] - pin.skew(lever) @ J[3:]
            tau -= J_point.T @ forces[index]
            index += 1
    assert index == len(forces)
    return tau


def test_generator_counts(generated: tuple[list[Any], Any]) -> None:
    """At least 5 scenarios per robot, every family represented."""
    scenarios, stats = generated
    assert len(scenarios) >= 15
    for robot in ROBOTS:
        assert sum(s.robot == robot for s in scenarios) >= 5
    assert {s.family for s in scenarios} == set(suite.FAMILIES)
    assert sum(stats.kept.values()) == len(scenarios)
    assert sum(stats.attempts.values()) == len(scenarios) + sum(
        stats.rejected.values()
    )


def test_witness_equilibrium_independent(
    generated: tuple[list[Any], Any],
) -> None:
    """Witness forces satisfy whole-body equilibrium, torques, friction."""
    scenarios, _ = generated
    for scenario in scenarios:
        robot = load_robot(scenario.robot)
        q = scenario.witness
        forces = scenario.forces
        tau = _independent_torques(robot, q, scenario.targets, forces)
        weight = pin.computeTotalMass(robot.model) * 9.81
        assert np.max(np.abs(tau[:6])) <= 1e-6 * weight, scenario.name
        limits = robot.effort_limits
        mask = robot.actuated & np.isfinite(limits) & (limits > 0)
        assert np.all(np.abs(tau[mask]) <= limits[mask] * (1 + 1e-6))
        friction = [
            t.friction for t in scenario.targets for _ in t.surface.points
        ]
        normals = [
            t.normal for t in scenario.targets for _ in t.surface.points
        ]
        for f, n, mu in zip(forces, normals, friction):
            fn = float(n @ f)
            ft = float(np.linalg.norm(f - fn * n))
            assert fn >= -1e-6 * weight
            assert ft <= mu * fn + 1e-6 * weight


def test_targets_at_witness(generated: tuple[list[Any], Any]) -> None:
    """Targets are the witness placements, lowest point at z = 0."""
    scenarios, _ = generated
    for scenario in scenarios:
        robot = load_robot(scenario.robot)
        lowest = np.inf
        upward = False
        for target in scenario.targets:
            placement = surface_placement(
                robot, target.surface, scenario.witness
            )
            assert np.allclose(
                placement.homogeneous, target.placement.homogeneous
            )
            lowest = min(lowest, float(target.world_points[:, 2].min()))
            assert target.normal[2] >= suite.WALL_NZ
            upward |= target.normal[2] > suite.UPWARD_NZ
        assert upward
        assert abs(lowest) < 1e-9
        report = check_collisions(robot, scenario.witness)
        reference = check_collisions(robot, robot.reference_posture())
        allowed = np.minimum(suite.MESH_CLEARANCE, reference.distances)
        assert np.all(report.distances >= allowed - 1e-9)
        assert scenario.gm is None or scenario.gm in suite.GM_LADDER


def test_generator_is_seeded() -> None:
    """The same seed gives the same witnesses, another seed others."""
    first = suite.generate_scenarios("g1", 2, 7, families=["feet"])
    second = suite.generate_scenarios("g1", 2, 7, families=["feet"])
    other = suite.generate_scenarios("g1", 2, 8, families=["feet"])
    for a, b in zip(first, second):
        assert np.array_equal(a.witness, b.witness)
    assert not np.array_equal(first[0].witness, other[0].witness)


def test_unknown_family() -> None:
    """An unknown family raises ValueError naming the valid ones."""
    with pytest.raises(ValueError, match="unknown family 'hop'.*feet"):
        suite.generate_scenarios("g1", 1, 0, families=["hop"])


def test_force_lp_infeasible_without_support() -> None:
    """A single point hand cannot hold the robot: the LP says so."""
    robot = load_robot("g1")
    q = robot.reference_posture()
    targets = suite._targets_at(robot, q, ["left_hand"], [0.5])
    assert suite.witness_forces(robot, q, targets) is None


def test_runner_static_and_robust_verified(
    generated: tuple[list[Any], Any], tmp_path: Path
) -> None:
    """The fixed seeded subset (5 scenarios per robot, seed 0), solved
    static and robust from the reference posture and verified on the
    meshes by an independent route (posegen.verify)."""
    scenarios, _ = generated
    records = suite.run_suite(scenarios, progress=False)
    for mode, measured in MEASURED.items():
        attempted = [r for r in records if r[mode]["status"] != "skipped"]
        verified = [r for r in attempted if r[mode]["verified"]]
        # Measured on this machine (seed 0): see MEASURED.
        assert len(verified) >= measured, json.dumps(records, indent=1)
        for record in verified:
            entry = record[mode]
            assert entry["failed"] == []
            assert entry["worst_penetration"] <= 0.005
            assert math.isfinite(entry["solve_time_s"])
    table = suite.summary_table(records, ("static", "robust"))
    assert f"| all | static | {len(scenarios)} |" in table
    out = tmp_path / "suite.json"
    suite.write_json_atomic(out, {"records": records})
    assert json.loads(out.read_text())["records"] == records
    assert list(tmp_path.iterdir()) == [out]


#: Verified postures of the seeded subset per mode, measured (seed 0,
#: fresh polytope fits, 2 mm self-collision margin): 15 of 15 static and
#: 12 of 12 robust (talos_feet_000, g1_feet_hand_001 and
#: romeo_kneeling_004 have no robust G). Before the kneeling family was
#: built by IK the 5th scenario of each robot was talos_feet_004,
#: g1_knees_hands_004 (its static solve failed) and romeo_feet_004, and
#: the counts were 14 of 15 static, 13 of 13 robust.
MEASURED = {"static": 15, "robust": 12}


@pytest.fixture(scope="module")
def kneeling() -> list[Any]:
    """Kneeling scenarios, 2 per robot (seed 3)."""
    return [
        scenario
        for robot in ROBOTS
        for scenario in suite.generate_scenarios(
            robot, 2, 3, families=["kneeling"]
        )
    ]


def _floor_distances(robot: Any, q: np.ndarray) -> dict[int, float]:
    """Signed distance [m] of each joint's meshes to the floor z = 0.

    coal on the collision hulls against a half-space, independently of
    posegen.meshes.
    """
    model = robot.model
    data = model.createData()
    geometry_data = pin.GeometryData(robot.collision_model)
    pin.updateGeometryPlacements(
        model, data, robot.collision_model, geometry_data, q
    )
    floor = coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)
    identity = coal.Transform3s()
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    out: dict[int, float] = {}
    objects = robot.collision_model.geometryObjects
    for k, placement in enumerate(geometry_data.oMg):
        result = coal.DistanceResult()
        transform = coal.Transform3s(placement.rotation, placement.translation)
        distance = coal.distance(
            robot.hulls[k], transform, floor, identity, request, result
        )
        joint = int(objects[k].parentJoint)
        out[joint] = min(out.get(joint, np.inf), float(distance))
    return out


def test_kneeling_family_generated(kneeling: list[Any]) -> None:
    """Every robot gets kneeling scenarios, each with a knee down."""
    assert {s.robot for s in kneeling} == set(ROBOTS)
    for scenario in kneeling:
        assert scenario.family == "kneeling"
        assert scenario.variant in suite.KNEEL_VARIANTS
        names = [t.surface.name for t in scenario.targets]
        assert any(name.endswith("_kneecap") for name in names), names


def test_kneeling_witness_on_the_floor(kneeling: list[Any]) -> None:
    """Kneeling witnesses: edge contacts touch the floor, no mesh below.

    Independent route: coal distances of the collision hulls to the
    half-space z <= 0, and of each edge contact point to its link's hulls.
    """
    for scenario in kneeling:
        robot = load_robot(scenario.robot)
        model = robot.model
        q = scenario.witness
        floor = _floor_distances(robot, q)
        # No mesh below the floor (1e-6 m), contacts or not.
        assert min(floor.values()) >= -1e-6, (scenario.name, floor)
        for target in scenario.targets:
            frame = model.frames[model.getFrameId(target.surface.frame)]
            joint = int(frame.parentJoint)
            points = target.world_points
            # On the floor: soles and palms to the IK's tolerance (1e-6
            # m), edge contacts are projected on it.
            assert np.all(np.abs(points[:, 2]) <= 1e-6), scenario.name
            # Every contact link touches the floor.
            assert floor[joint] <= EDGE_GAP + 1e-6, (scenario.name, joint)
            if not target.surface.name.endswith(
                ("_kneecap", "_toes", "_fist")
            ):
                continue
            assert np.all(np.abs(points[:, 2]) <= 1e-9), scenario.name
            assert target.normal[2] > 1.0 - 1e-9
            # Each edge point is within EDGE_GAP of its link's hulls.
            data = model.createData()
            geometry_data = pin.GeometryData(robot.collision_model)
            pin.updateGeometryPlacements(
                model, data, robot.collision_model, geometry_data, q
            )
            objects = robot.collision_model.geometryObjects
            for point in points:
                nearest = np.inf
                for k, placement in enumerate(geometry_data.oMg):
                    if int(objects[k].parentJoint) != joint:
                        continue
                    result = coal.DistanceResult()
                    nearest = min(
                        nearest,
                        coal.distance(
                            robot.hulls[k],
                            coal.Transform3s(
                                placement.rotation, placement.translation
                            ),
                            coal.Sphere(1e-9),
                            coal.Transform3s(np.eye(3), point),
                            coal.DistanceRequest(),
                            result,
                        ),
                    )
                assert nearest <= EDGE_GAP + 1e-6, (scenario.name, nearest)


def test_kneeling_inline_surfaces_round_trip(kneeling: list[Any]) -> None:
    """to_dict writes the edge surfaces inline; custom_surface rebuilds
    them at the same world points."""
    for scenario in kneeling:
        robot = load_robot(scenario.robot)
        entries = scenario.to_dict()["contacts"]
        for target, entry in zip(scenario.targets, entries):
            spec = entry["surface"]
            if isinstance(spec, str):
                assert spec in robot.surfaces
                continue
            surface = custom_surface(
                robot,
                spec["name"],
                spec["frame"],
                spec["offset"]["position"],
                spec["offset"]["rpy"],
                spec["points"],
                spec["kind"],
            )
            placement = surface_placement(robot, surface, scenario.witness)
            assert np.allclose(
                surface.world_points(placement),
                target.world_points,
                atol=1e-9,
            )


def test_unknown_kneeling_variant() -> None:
    """An unknown kneeling variant raises ValueError naming the valid ones."""
    generator = suite._Generator(load_robot("g1"))
    with pytest.raises(ValueError, match="unknown kneeling variant 'sit'"):
        generator.kneel.spec("sit", np.random.default_rng(0))
