r"""Independent verification of a returned posture.

A :class:`~posegen.solve.PostureSolution` is never trusted by its own
constraint values: :func:`verify_posture` recomputes every criterion by a
route that shares nothing with the CasADi NLP of :mod:`posegen.problem`:

* kinematics, Jacobians, gravity torques and the CoM by numeric Pinocchio
  (``pin.framesForwardKinematics``, ``pin.computeGeneralizedGravity``,
  frame Jacobians, ``pin.centerOfMass``), through
  :func:`posegen.metrics.contact_points` and
  :func:`posegen.metrics.joint_torques`;
* distances on the **real** collision geometry (convex hulls of the
  meshes, :attr:`robots.RobotModel.hulls`) with coal, instead of the
  capsules of the NLP;
* the friction cones as the **true** circular cones (the NLP uses an
  inscribed pyramid by default);
* robust equilibrium by a separate SOCP of :mod:`robust_region`
  (:func:`robust_region.feasibility.equilibrium_slack`) at the **real**
  contact points and the CoM recomputed by Pinocchio.

Each criterion gives one :class:`Check`: the worst measured value, its
tolerance (same unit), whether it passes, and where the worst value
occurs (a contact point, a joint, a pair of geometry names...).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from robots import check_collisions
from robust_region.feasibility import BALL_TOL, SLACK_TOL, equilibrium_slack

from .environment import Environment
from .exceptions import InvalidInputError
from .kinematics import configuration_names, velocity_names
from .meshes import geometry_obstacle_distances
from .metrics import joint_torques, real_stance
from .solve import PostureSolution

#: Valid contact target kinds (see :func:`target_kind`).
TARGET_KINDS: tuple[str, ...] = ("fixed", "normal", "point")

#: Names of the checks, in the order of :attr:`PostureVerification.checks`
#: (``force sets`` only in direct mode, ``robust equilibrium`` only for
#: robust postures).
CHECK_NAMES: tuple[str, ...] = (
    "configuration",
    "com",
    "equilibrium",
    "force sets",
    "friction",
    "torque",
    "joint limits",
    "contact position",
    "contact orientation",
    "self penetration",
    "environment penetration",
    "robust equilibrium",
)

#: Names of the 6 free-flyer rows of :math:`\tau` (Pinocchio's free-flyer
#: velocity: linear then angular, in the base frame).
_BASE_ROWS: tuple[str, ...] = (
    "force x",
    "force y",
    "force z",
    "moment x",
    "moment y",
    "moment z",
)


@dataclass(frozen=True)
class Check:
    """Outcome of one verification criterion.

    Attributes:
        name: Criterion, one of :data:`CHECK_NAMES`.
        value: Worst measured quantity, in ``unit`` (see
            :func:`verify_posture` for its sign convention per check).
        tol: Tolerance, in ``unit``.
        ok: Whether the criterion passes.
        where: Where the worst value occurs (e.g. a contact point and a
            force set, a joint, a pair of geometry names); empty when
            there is nothing to check.
        unit: Unit of ``value`` and ``tol``, e.g. ``"m"``, ``"rad"``,
            ``"N"``, ``"-"``.
    """

    name: str
    value: float
    tol: float
    ok: bool
    where: tuple[str, ...] = ()
    unit: str = "-"

    def line(self) -> str:
        """One human-readable line: status, name, value, tol, where."""
        place = " / ".join(self.where) if self.where else "-"
        return (
            f"{'PASS' if self.ok else 'FAIL'} {self.name:<24} "
            f"{self.value: .3e} (tol {self.tol:.1e}) [{self.unit}] "
            f"at {place}"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return {
            "name": self.name,
            "value": float(self.value),
            "tol": float(self.tol),
            "ok": bool(self.ok),
            "where": list(self.where),
            "unit": self.unit,
        }


@dataclass(frozen=True)
class PostureVerification:
    """All checks of one posture.

    Attributes:
        checks: One :class:`Check` per criterion, in the order of
            :data:`CHECK_NAMES`.
    """

    checks: tuple[Check, ...]

    @property
    def ok(self) -> bool:
        """Whether every check passes."""
        return all(c.ok for c in self.checks)

    @property
    def failed(self) -> list[Check]:
        """The failed checks, in order."""
        return [c for c in self.checks if not c.ok]

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the checks present."""
        return tuple(c.name for c in self.checks)

    def __getitem__(self, name: str) -> Check:
        """The check called ``name``.

        Raises:
            KeyError: If there is no such check (the message lists the
                present ones).
        """
        for check in self.checks:
            if check.name == name:
                return check
        raise KeyError(
            f"no check {name!r}; present checks are "
            f"{', '.join(repr(n) for n in self.names)}"
        )

    def summary(self) -> str:
        """One line per check (see :meth:`Check.line`)."""
        return "\n".join(c.line() for c in self.checks)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary: ``ok``, ``failed`` names and checks."""
        return {
            "ok": self.ok,
            "failed": [c.name for c in self.failed],
            "checks": [c.to_dict() for c in self.checks],
        }


def target_kind(target: Any) -> str:
    """Kind of a contact target: ``"fixed"``, ``"normal"`` or ``"point"``.

    ``"fixed"`` targets fix the full placement of the surface frame,
    ``"normal"`` ones its origin and normal (free yaw about the normal),
    ``"point"`` ones the position of the contact point only. A target
    without a ``kind`` attribute is ``"fixed"`` for ``"surface"``
    surfaces and ``"point"`` for ``"point"`` surfaces.

    Args:
        target: A :class:`~posegen.problem.ContactTarget`.

    Returns:
        The kind.

    Raises:
        InvalidInputError: If the target's kind is not one of
            :data:`TARGET_KINDS`.
    """
    kind = getattr(target, "kind", None)
    if kind is None:
        return "fixed" if target.surface.kind == "surface" else "point"
    if kind not in TARGET_KINDS:
        raise InvalidInputError(
            "kind", kind, f"expected one of {', '.join(TARGET_KINDS)}"
        )
    return str(kind)


def _worst(
    items: Sequence[tuple[float, tuple[str, ...]]],
    default: float = 0.0,
) -> tuple[float, tuple[str, ...]]:
    """Largest value and its place (``default, ()`` when empty)."""
    if not items:
        return default, ()
    value, where = max(items, key=lambda item: item[0])
    return float(value), where


def _point_names(solution: PostureSolution) -> list[str]:
    """``surface[k]`` of every contact point, in force order."""
    return [
        f"{target.surface.name}[{k}]"
        for target in solution.problem.targets
        for k in range(len(target.surface.points))
    ]


def _check_configuration(solution: PostureSolution, tol: float) -> Check:
    """Unit norm of the free-flyer quaternion."""
    model = solution.problem.robot.model
    errors = []
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.shortname() == "JointModelFreeFlyer":
            quaternion = solution.q[joint.idx_q + 3 : joint.idx_q + 7]
            errors.append(
                (
                    abs(float(np.linalg.norm(quaternion)) - 1.0),
                    (model.names[j],),
                )
            )
    value, where = _worst(errors)
    return Check("configuration", value, tol, value <= tol, where, "-")


def _check_com(
    solution: PostureSolution, com: np.ndarray, tol: float
) -> Check:
    """Reported CoM against ``pin.centerOfMass``."""
    value = float(np.linalg.norm(com - np.asarray(solution.com)))
    return Check("com", value, tol, value <= tol, ("com",), "m")


def _check_equilibrium(
    solution: PostureSolution, tau: np.ndarray, tol: float
) -> Check:
    """Free-flyer rows of the static torques over the weight."""
    problem = solution.problem
    weight = problem.mass * float(np.linalg.norm(problem.gravity))
    root = problem.robot.model.names[1]
    rows = [
        (abs(float(tau[k])) / weight, (root, _BASE_ROWS[k])) for k in range(6)
    ]
    value, where = _worst(rows)
    return Check("equilibrium", value, tol, value <= tol, where, "-")


def _check_force_sets(
    solution: PostureSolution, points: np.ndarray, com: np.ndarray, tol: float
) -> Check:
    """Newton-Euler of each direct-mode force set at the real points."""
    problem = solution.problem
    assert problem.accelerations is not None
    weight = problem.mass * float(np.linalg.norm(problem.gravity))
    rows = []
    for k, (g_k, forces) in enumerate(
        zip(
            np.asarray(problem.accelerations.accelerations),
            np.asarray(solution.force_sets),
        )
    ):
        total = forces.sum(axis=0) + problem.mass * g_k
        moment = np.cross(points, forces).sum(axis=0) + problem.mass * (
            np.cross(com, g_k)
        )
        rows.append(
            (float(np.abs(total).max()) / weight, (f"set {k}", "force"))
        )
        rows.append(
            (float(np.abs(moment).max()) / weight, (f"set {k}", "moment"))
        )
    value, where = _worst(rows)
    return Check("force sets", value, tol, value <= tol, where, "-")


def _check_friction(solution: PostureSolution, tol: float) -> Check:
    r"""Nominal and direct-mode forces in the true circular cones."""
    problem = solution.problem
    scale = problem.mass * float(np.linalg.norm(problem.gravity))
    scale /= problem.n_points
    normals = np.concatenate([t.point_normals for t in problem.targets])
    mu = np.concatenate(
        [np.full(len(t.surface.points), t.friction) for t in problem.targets]
    )
    names = _point_names(solution)
    sets = [("nominal", np.asarray(solution.forces))] + [
        (f"set {k}", np.asarray(f))
        for k, f in enumerate(np.asarray(solution.force_sets))
    ]
    rows = []
    for label, forces in sets:
        f_n = np.einsum("ij,ij->i", forces, normals)
        f_t = np.linalg.norm(forces - f_n[:, None] * normals, axis=1)
        violation = np.maximum(f_t - mu * f_n, -f_n)
        for i, v in enumerate(violation):
            rows.append((float(v), (names[i], label)))
    value, where = _worst(rows)
    return Check(
        "friction", value, tol * scale, value <= tol * scale, where, "N"
    )


def _check_torque(
    solution: PostureSolution, tau: np.ndarray, tol: float
) -> Check:
    """Worst ratio of the static torque to the effort limit, minus 1."""
    robot = solution.problem.robot
    effort = np.asarray(robot.effort_limits, dtype=float)
    actuated = np.asarray(robot.actuated, dtype=bool)
    names = velocity_names(robot.model)
    rows = [
        (abs(float(tau[j])) / effort[j] - 1.0, (names[j],))
        for j in range(robot.model.nv)
        if actuated[j] and math.isfinite(effort[j]) and effort[j] > 0
    ]
    value, where = _worst(rows, default=-1.0)
    return Check("torque", value, tol, value <= tol, where, "-")


def _check_joint_limits(solution: PostureSolution, tol: float) -> Check:
    """Signed worst excursion of the joints beyond their limits."""
    robot = solution.problem.robot
    q = np.asarray(solution.q, dtype=float)
    lower = np.asarray(robot.lower_limits, dtype=float)
    upper = np.asarray(robot.upper_limits, dtype=float)
    names = configuration_names(robot.model)
    # Index 7 onwards: the free-flyer's bounds are meaningless.
    rows = [
        (float(max(lower[i] - q[i], q[i] - upper[i])), (names[i],))
        for i in range(7, robot.model.nq)
    ]
    value, where = _worst(rows)
    return Check("joint limits", value, tol, value <= tol, where, "rad")


def _surface_placements(solution: PostureSolution) -> list[pin.SE3]:
    """World placement of each target's surface frame at ``q``."""
    model = solution.problem.robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.asarray(solution.q))
    return [
        data.oMf[model.getFrameId(t.surface.frame)] * t.surface.offset
        for t in solution.problem.targets
    ]


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle [rad] between two vectors (accurate near 0)."""
    return float(math.atan2(np.linalg.norm(np.cross(a, b)), a @ b))


def _check_contacts(
    solution: PostureSolution,
    placements: Sequence[pin.SE3],
    position_tol: float,
    orientation_tol: float,
) -> tuple[Check, Check]:
    """Contact position and orientation checks."""
    positions = []
    orientations = []
    for target, actual in zip(solution.problem.targets, placements):
        kind = target_kind(target)
        name = target.surface.name
        points = target.surface.world_points(actual)
        if kind == "normal":
            origin = np.asarray(target.placement.translation)
            n = target.normal
            positions.append(
                (
                    float(np.linalg.norm(actual.translation - origin)),
                    (name, "origin"),
                )
            )
            for k, p in enumerate(points):
                positions.append(
                    (abs(float(n @ (p - origin))), (name, f"plane[{k}]"))
                )
            orientations.append(
                (_angle(actual.rotation[:, 2], n), (name, "normal"))
            )
        else:
            for k, (p, p_target) in enumerate(
                zip(points, target.world_points)
            ):
                positions.append(
                    (float(np.linalg.norm(p - p_target)), (name, f"[{k}]"))
                )
            if kind == "fixed":
                error = target.placement.rotation.T @ actual.rotation
                orientations.append(
                    (float(np.linalg.norm(pin.log3(error))), (name, "log3"))
                )
    position, where_p = _worst(positions)
    orientation, where_o = _worst(orientations)
    return (
        Check(
            "contact position",
            position,
            position_tol,
            position <= position_tol,
            where_p,
            "m",
        ),
        Check(
            "contact orientation",
            orientation,
            orientation_tol,
            orientation <= orientation_tol,
            where_o,
            "rad",
        ),
    )


def _check_self_penetration(solution: PostureSolution, tol: float) -> Check:
    """Deepest penetration of the robot's collision pairs (hulls)."""
    report = check_collisions(solution.problem.robot, solution.q)
    worst = report.worst
    if worst is None:
        return Check("self penetration", 0.0, tol, True, (), "m")
    value = max(0.0, -worst.distance)
    return Check("self penetration", value, tol, value <= tol, worst.pair, "m")


def _check_environment(
    solution: PostureSolution, environment: Environment, tol: float
) -> Check:
    """Deepest penetration of a robot hull into an obstacle."""
    robot = solution.problem.robot
    if not len(environment):
        return Check("environment penetration", 0.0, tol, True, (), "m")
    distances = geometry_obstacle_distances(robot, environment, solution.q)
    i, j = np.unravel_index(int(np.argmin(distances)), distances.shape)
    where = (
        robot.collision_model.geometryObjects[int(i)].name,
        environment.obstacles[int(j)].name,
    )
    value = max(0.0, -float(distances[i, j]))
    return Check(
        "environment penetration", value, tol, value <= tol, where, "m"
    )


def _check_robust(
    solution: PostureSolution, com: np.ndarray, tol: float
) -> Check:
    """Robust equilibrium SOCP at the real contacts and CoM."""
    problem = solution.problem
    accelerations = problem.accelerations
    if accelerations is None:
        raise InvalidInputError(
            "accelerations", None, "a robust posture needs the set G"
        )
    stance = real_stance(solution)
    where = (f"{len(accelerations)} accelerations",)
    if not stance.in_com_ball(com, BALL_TOL)[0]:
        return Check(
            "robust equilibrium", -math.inf, tol, False, ("com ball",), "-"
        )
    slack = float(equilibrium_slack(stance, com, accelerations))
    return Check("robust equilibrium", slack, tol, slack >= -tol, where, "-")


def verify_posture(
    solution: PostureSolution,
    *,
    penetration_tol: float = 0.005,
    placement_tol: float = 1e-5,
    orientation_tol: float = 1e-4,
    equilibrium_tol: float = 1e-6,
    friction_tol: float = 1e-6,
    torque_tol: float = 1e-6,
    limit_tol: float = 1e-9,
    quaternion_tol: float = 1e-6,
    robust_tol: float = SLACK_TOL,
    environment: Environment | None = None,
) -> PostureVerification:
    r"""Verify a posture by routes independent of its NLP.

    Checks, with the sign convention of :attr:`Check.value` (a check
    passes when ``value <= tol``, except ``robust equilibrium``):

    ``configuration``
        :math:`|\|q_{quat}\| - 1|` of the free-flyer [-].
    ``com``
        :math:`\|c_{pin}(q) - c\|`, ``pin.centerOfMass`` against the
        solution's CoM [m] (tolerance ``placement_tol``).
    ``equilibrium``
        Largest free-flyer row of
        :math:`\tau = g(q) - \sum_i J_i(q)^T f_i` over :math:`m\|g\|` [-],
        with :math:`J_i` the point Jacobians at the **actual** contact
        points (:func:`posegen.metrics.joint_torques`).
    ``force sets`` (direct mode only)
        For each force set :math:`f_k`, the largest component of
        :math:`\sum_i f_{k,i} + m g_k` and
        :math:`\sum_i p_i \times f_{k,i} + c \times m g_k` at the actual
        points :math:`p_i` and Pinocchio's CoM, over :math:`m\|g\|`
        ([-] and [m]; tolerance ``equilibrium_tol``).
    ``friction``
        Largest :math:`\max(\|f_t\| - \mu f_n, -f_n)` [N] over the
        nominal forces and every direct-mode force set, in the true
        circular cone of the target normal :math:`n` of each point (a
        grasp's points each have their own, the bar's radial direction
        there) (:math:`f_n = n^T f`); tolerance ``friction_tol`` times
        :math:`m\|g\|/n_p` [N]. The angle between the actual and target
        normals is part of ``contact orientation``.
    ``torque``
        :math:`\max_j |\tau_j| / \tau_j^{max} - 1` [-] over the actuated
        joints with a finite positive effort limit (``-1`` when there is
        none).
    ``joint limits``
        :math:`\max_j \max(l_j - q_j, q_j - u_j)` [rad] over the joints
        (entries 7 onwards of ``q``; negative: inside by that much).
    ``contact position``
        ``"fixed"`` and ``"point"`` targets: largest distance between an
        actual contact point and its target [m]. ``"normal"`` targets
        (free yaw): the distance of the surface origin to the target
        origin, and :math:`|n^T (p - p_0)|` of every actual point
        :math:`p` to the target plane.
    ``contact orientation``
        ``"fixed"``: :math:`\|\log_3(R_t^T R)\|` [rad]; ``"normal"``: the
        angle between the actual surface z axis and the target normal
        [rad]; ``"point"`` targets are not checked.
    ``self penetration``
        :math:`\max(0, -\min d)` [m] over ``robot.collision_pairs``, coal
        signed distances on the convex hulls
        (:func:`robots.check_collisions`). Pairs that already penetrate
        at the reference posture need no exclusion here: the loader
        (``robots.loader._collision_pairs``) already removed every pair
        at distance :math:`\le 0` at ``half_sitting`` (and, without an
        SRDF, adjacent pairs and pairs closer than 1 mm), with a warning.
    ``environment penetration``
        :math:`\max(0, -\min d)` [m] between every collision hull of the
        robot (placed by ``pin.updateGeometryPlacements``) and every
        obstacle; exact closed form for half-spaces
        (:func:`half_space_distance`), coal signed distance (GJK/EPA)
        for boxes and bars. Links in contact are not exempt: touching
        their support gives a distance of about 0, within
        ``penetration_tol``.
    ``robust equilibrium`` (robust postures with G only)
        The friction slack :math:`t^*` [-] (units of the weight) of the
        robust-equilibrium SOCP of
        :func:`robust_region.feasibility.equilibrium_slack` at the actual
        contact points with the true friction and the problem's
        safeguards (:func:`posegen.metrics.real_stance`) and Pinocchio's
        CoM; passes when the CoM is in the stance's CoM ball and
        :math:`t^* \ge -` ``robust_tol`` (as
        :func:`robust_region.is_in_equilibrium`).

    Args:
        solution: The posture.
        penetration_tol: Accepted penetration depth [m].
        placement_tol: Accepted contact position error and CoM
            discrepancy [m].
        orientation_tol: Accepted contact orientation error [rad].
        equilibrium_tol: Accepted free-flyer residual over the weight [-].
        friction_tol: Accepted cone violation, in units of the mean
            point load :math:`m\|g\|/n_p` [-].
        torque_tol: Accepted relative excess over the effort limits [-].
        limit_tol: Accepted excursion beyond the joint limits [rad] (or
            [m] for prismatic joints).
        quaternion_tol: Accepted error of the quaternion's norm [-].
        robust_tol: Accepted negative friction slack of the robust SOCP
            [-] (units of the weight).
        environment: Obstacles to check; default the problem's
            ``environment`` attribute (no obstacle if it has none).

    Returns:
        The checks.

    Raises:
        InvalidInputError: If a tolerance is negative or not finite, the
            solution's arrays do not match its problem, or a target has
            an unknown kind.
    """
    tolerances = {
        "penetration_tol": penetration_tol,
        "placement_tol": placement_tol,
        "orientation_tol": orientation_tol,
        "equilibrium_tol": equilibrium_tol,
        "friction_tol": friction_tol,
        "torque_tol": torque_tol,
        "limit_tol": limit_tol,
        "quaternion_tol": quaternion_tol,
        "robust_tol": robust_tol,
    }
    _validate(solution, tolerances)
    problem = solution.problem
    if environment is None:
        environment = getattr(problem, "environment", None) or Environment()
    model = problem.robot.model
    data = model.createData()
    com = np.array(pin.centerOfMass(model, data, np.asarray(solution.q)))
    tau = joint_torques(solution)
    placements = _surface_placements(solution)
    points = np.concatenate(
        [
            t.surface.world_points(p)
            for t, p in zip(problem.targets, placements)
        ]
    )
    position, orientation = _check_contacts(
        solution, placements, placement_tol, orientation_tol
    )
    checks = [
        _check_configuration(solution, quaternion_tol),
        _check_com(solution, com, placement_tol),
        _check_equilibrium(solution, tau, equilibrium_tol),
    ]
    if len(solution.force_sets) and problem.accelerations is not None:
        checks.append(
            _check_force_sets(solution, points, com, equilibrium_tol)
        )
    checks += [
        _check_friction(solution, friction_tol),
        _check_torque(solution, tau, torque_tol),
        _check_joint_limits(solution, limit_tol),
        position,
        orientation,
        _check_self_penetration(solution, penetration_tol),
        _check_environment(solution, environment, penetration_tol),
    ]
    if problem.robust and problem.accelerations is not None:
        checks.append(_check_robust(solution, com, robust_tol))
    return PostureVerification(tuple(checks))


def _validate(
    solution: PostureSolution, tolerances: Mapping[str, float]
) -> None:
    """Check the tolerances and the shapes of the solution's arrays."""
    for key, value in tolerances.items():
        if not (math.isfinite(value) and value >= 0):
            raise InvalidInputError(key, value, "expected a finite value >= 0")
    problem = solution.problem
    expected = {
        "q": (problem.robot.model.nq,),
        "forces": (problem.n_points, 3),
    }
    for key, shape in expected.items():
        actual = np.shape(getattr(solution, key))
        if actual != shape:
            raise InvalidInputError(key, actual, f"expected shape {shape}")
    sets = np.shape(solution.force_sets)
    if len(sets) != 3 or sets[1:] != (problem.n_points, 3):
        raise InvalidInputError(
            "force_sets", sets, f"expected shape (K, {problem.n_points}, 3)"
        )
