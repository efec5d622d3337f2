r"""Posture scenario suite generated from witness postures.

Nobody hand-picks these scenarios: each one is derived from a random
**witness** configuration :math:`q_w` near the reference posture, which
realises the contacts by construction.

1. Sample :math:`q_w`: the actuated joints with a finite effort limit are
   perturbed uniformly about ``half_sitting`` (clipped to the limits),
   the base as in the reference. A witness whose collision meshes come
   closer than :data:`MESH_CLEARANCE` (or than at the reference, for the
   pairs already that close there, e.g. fingers) is rejected.
2. The contact surfaces of a *family* (:data:`FAMILIES`) are placed where
   the witness has them. The whole witness is first re-oriented so that
   the primary support (a foot) is flat, then shifted so that its lowest
   contact point is at :math:`z = 0`; the other contacts keep their tilt
   (slopes, steps, tables, walls). Every contact normal must point
   against gravity or be horizontal (a wall), and at least one support
   must have :math:`n_z > 0.7`.

   The ``kneeling`` family is not sampled but built
   (:mod:`kneeling`): a template of kneeling joint angles (one knee and
   the other foot, both knees and the toes, or both knees and the palms
   or fists) is solved by inverse kinematics for its contacts on the
   floor, the NLP's polytope of every other link above it, and the
   meshes and the NLP's polytopes apart; knees, toes and fists touch the
   floor along an edge of their hull (custom surfaces with the floor's
   normal), soles and palms lie flat on it.
3. The scenario is kept only if the whole-body static equilibrium LP at
   :math:`q_w` (:func:`witness_forces`) is feasible:

   .. math::

       \tau = g(q_w) - \sum_i J_i(q_w)^T f_i, \quad
       \tau_{0:6} = 0, \quad |\tau_j| \le \tau^{max}_j, \quad
       f_i \in \mathcal{P}_i,

   with :math:`\mathcal{P}_i` a pyramid inside the cone of the NLP's
   pyramid (hence inside the circular cone).
4. A robust set :math:`G` = :func:`robust_region.accelerations.lozenge`
   of the largest :math:`g_m` of :data:`GM_LADDER` for which the witness
   CoM is robustly in equilibrium for the stance of the contact points;
   None (static only) when even the smallest fails.

The runner builds :func:`posegen.build_posture_problem` (collisions on,
default environment with a floor) for the static and the robust posture,
solves it with :func:`posegen.solve_posture` and verifies every success
with :func:`posegen.verify.verify_posture`.

Usage::

    python benchmarks/posture_suite.py --count 100 --seed 0 \
        --robots talos g1 romeo --out benchmarks/out/posture_suite.json
    python benchmarks/posture_suite.py --quick
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.optimize import linprog

ROOT = Path(__file__).resolve().parents[1]
for _path in (ROOT, ROOT / "benchmarks"):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

from common import write_text_atomic  # noqa: E402
from kneeling import KNEEL_VARIANTS, KneelIK  # noqa: E402

from posegen import (  # noqa: E402
    ContactTarget,
    PostureSolveError,
    build_posture_problem,
    solve_posture,
)
from posegen.bodies import CollisionGeometry  # noqa: E402
from posegen.meshes import environment_penetration  # noqa: E402
from posegen.problem import (  # noqa: E402
    DEFAULT_COLLISION_GEOMETRY,
    DEFAULT_CONE_SIDES,
    Formulation,
    contact_stance,
    targets_environment,
)
from posegen.verify import verify_posture  # noqa: E402
from robots import (  # noqa: E402
    ContactSurface,
    RobotModel,
    check_collisions,
    load_robot,
    surface_placement,
)
from robust_region.accelerations import (  # noqa: E402
    STANDARD_GRAVITY,
    AccelerationSet,
    lozenge,
)
from robust_region.feasibility import is_in_equilibrium  # noqa: E402

logger = logging.getLogger("posture_suite")

#: Scenario families: name -> description.
FAMILIES: dict[str, str] = {
    "feet": "both feet",
    "feet_hand": "both feet + one hand point or palm (table or wall)",
    "feet_palms": "both feet + both palms",
    "foot_hand": "one foot + one hand point or palm",
    "kneeling": "one or both knees + the other foot, the toes or the "
    "hands (IK-built witness, see kneeling.KNEEL_VARIANTS)",
}

#: Gravity [m/s^2].
GRAVITY = STANDARD_GRAVITY

#: Robust lateral amplitudes tried, largest first [m/s^2].
GM_LADDER: tuple[float, ...] = (1.5, 1.0, 0.5)

#: Minimum mesh distance of a witness [m] (pairs closer at the reference
#: must not get closer than there).
MESH_CLEARANCE = 0.005

#: Half-width of the uniform joint perturbation [rad].
JOINT_NOISE = 0.3

#: Half-width of the arm perturbation in the hand families [rad].
ARM_NOISE = 0.6

#: Friction coefficients are drawn uniformly in this range [-].
FRICTION_RANGE = (0.5, 0.8)

#: A support is "upward" when its normal's z component exceeds this [-].
UPWARD_NZ = 0.7

#: A non-support contact normal may point this much downward [-] (walls).
WALL_NZ = -0.1

#: Sides of the witness force pyramid (see :func:`witness_forces`).
WITNESS_CONE_SIDES = 8

#: Fraction of the effort limits the witness forces may use [-] (a margin
#: so that the witness is strictly inside the NLP's torque bounds).
WITNESS_TORQUE_RATIO = 0.9

#: Mean normal of the support is clipped to this [-] before flattening.
_EPS = 1e-12

#: Largest mesh penetration [m] of a witness into its default
#: environment (contact links touch their supports at 0).
WITNESS_PENETRATION: float = 1e-3

#: Per-component contact force bound of every scenario, in robot weights.
FORCE_LIMIT_FACTOR: float = 2.0


@dataclass(frozen=True)
class SuiteScenario:
    """One generated scenario, feasible at its witness by construction.

    Attributes:
        name: Unique name, e.g. ``"talos_feet_hand_003"``.
        robot: Robot catalog name.
        family: One of :data:`FAMILIES`.
        witness: Witness configuration (nq,), read-only.
        targets: Contact targets at the witness.
        forces: Witness contact forces (n_points, 3) [N], world frame,
            applied by the environment on the robot, read-only.
        gm: Robust lateral amplitude [m/s^2], None when static only.
        force_limit: Per-component contact force bound [N] (section II-B
            safeguard: :data:`FORCE_LIMIT_FACTOR` times the weight, an
            actuator-strength bound that keeps the regions of bilateral
            stances, e.g. palms on opposite walls, bounded).
        variant: The kneeling variant (:data:`kneeling.KNEEL_VARIANTS`)
            of a ``kneeling`` scenario, else None.
    """

    name: str
    robot: str
    family: str
    witness: np.ndarray
    targets: tuple[ContactTarget, ...]
    forces: np.ndarray
    gm: float | None
    force_limit: float | None = None
    variant: str | None = None

    @property
    def accelerations(self) -> AccelerationSet | None:
        """The robust set G (lozenge of :attr:`gm`), or None."""
        return None if self.gm is None else lozenge(self.gm, GRAVITY)

    @property
    def n_contacts(self) -> int:
        """Number of contact surfaces."""
        return len(self.targets)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (targets as position + rotation).

        A surface that is not the robot's catalog surface of that name
        (the knee, toe and fist edges of ``kneeling``) is written inline, as
        :mod:`posegen.scenario` reads it: ``{"name", "frame", "offset":
        {"position", "rpy"}, "points"}`` [m, rad].
        """
        catalog = load_robot(self.robot).surfaces
        return {
            "name": self.name,
            "robot": self.robot,
            "family": self.family,
            "variant": self.variant,
            "gm": self.gm,
            "force_limit": self.force_limit,
            "witness": self.witness.tolist(),
            "contacts": [
                {
                    "surface": _surface_entry(t.surface, catalog),
                    "kind": t.kind,
                    "friction": t.friction,
                    "position": t.placement.translation.tolist(),
                    "rotation": t.placement.rotation.tolist(),
                }
                for t in self.targets
            ],
        }


def _surface_entry(
    surface: ContactSurface, catalog: Mapping[str, ContactSurface]
) -> str | dict[str, Any]:
    """A surface's name if it is the catalog's, else its inline object."""
    known = catalog.get(surface.name)
    if (
        known is not None
        and known.frame == surface.frame
        and known.kind == surface.kind
        and known.points.shape == surface.points.shape
        and np.allclose(known.points, surface.points)
        and np.allclose(known.offset.homogeneous, surface.offset.homogeneous)
    ):
        return surface.name
    return {
        "name": surface.name,
        "frame": surface.frame,
        "offset": {
            "position": surface.offset.translation.tolist(),
            "rpy": pin.rpy.matrixToRpy(surface.offset.rotation).tolist(),
        },
        "points": surface.points.tolist(),
        "kind": surface.kind,
    }


@dataclass
class GenerationStats:
    """Counts of the generator, per family.

    Attributes:
        attempts: Witnesses sampled.
        kept: Scenarios kept.
        rejected: Rejection reasons (``(family, reason)`` -> count).
        static_only: Kept scenarios without a robust G.
        variants: Kept ``kneeling`` scenarios per variant.
    """

    attempts: Counter[str] = field(default_factory=Counter)
    kept: Counter[str] = field(default_factory=Counter)
    rejected: Counter[tuple[str, str]] = field(default_factory=Counter)
    static_only: Counter[str] = field(default_factory=Counter)
    variants: Counter[str] = field(default_factory=Counter)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return {
            "attempts": dict(self.attempts),
            "kept": dict(self.kept),
            "static_only": dict(self.static_only),
            "kneeling_variants": dict(self.variants),
            "rejected": {
                f"{family}: {reason}": n
                for (family, reason), n in sorted(self.rejected.items())
            },
        }


# ---------------------------------------------------------------------------
# Kinematics helpers


def _perturbed_indices(robot: RobotModel) -> list[tuple[int, int]]:
    """``(idx_q, idx_v)`` of the 1-dof joints with a finite effort limit."""
    model = robot.model
    indices = []
    for joint in model.joints[1:]:
        if joint.nq != 1 or joint.nv != 1:
            continue
        limit = robot.effort_limits[joint.idx_v]
        if robot.actuated[joint.idx_v] and math.isfinite(limit) and limit > 0:
            indices.append((joint.idx_q, joint.idx_v))
    return indices


def _arm_q_indices(robot: RobotModel) -> set[int]:
    """Configuration indices of the joints moving one hand only."""
    model = robot.model
    supports = []
    for name in ("left_hand", "right_hand"):
        frame = model.frames[model.getFrameId(robot.surface(name).frame)]
        supports.append(set(model.supports[frame.parentJoint]))
    arm_joints = (supports[0] ^ supports[1]) - {0}
    return {model.joints[j].idx_q for j in arm_joints if model.joints[j].nq}


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation (3, 3) taking the unit vector a to b."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis)
    c = float(np.dot(a, b))
    if s < _EPS:
        if c > 0:
            return np.eye(3)
        perp = np.cross(a, [1.0, 0, 0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(a, [0, 1.0, 0])
        return pin.AngleAxis(np.pi, perp / np.linalg.norm(perp)).matrix()
    return pin.AngleAxis(math.atan2(s, c), axis / s).matrix()


def _rotate_base(q: np.ndarray, rotation: np.ndarray, pivot: np.ndarray):
    """Rotate the free-flyer of ``q`` by ``rotation`` about ``pivot``."""
    q = q.copy()
    base = pin.XYZQUATToSE3(q[:7])
    position = pivot + rotation @ (base.translation - pivot)
    new = pin.SE3(rotation @ base.rotation, position)
    q[:7] = pin.SE3ToXYZQUAT(new)
    return q


def _targets_at(
    robot: RobotModel,
    q: np.ndarray,
    surfaces: Sequence[str],
    frictions: Sequence[float],
) -> tuple[ContactTarget, ...]:
    """Contact targets where the configuration ``q`` has the surfaces."""
    return tuple(
        ContactTarget(
            robot.surface(name), surface_placement(robot, name, q), mu
        )
        for name, mu in zip(surfaces, frictions)
    )


def point_jacobians(
    robot: RobotModel, q: np.ndarray, targets: Sequence[ContactTarget]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Contact points, normals and stacked point Jacobians at ``q``.

    As in :func:`posegen.metrics.joint_torques`: the ``LOCAL_WORLD_ALIGNED``
    frame Jacobian of the surface frame, shifted to each contact point.

    Args:
        robot: The robot.
        q: Configuration (nq,).
        targets: Contact targets (their points are read at ``q``).

    Returns:
        Points (n, 3) [m], normals (n, 3) [-], Jacobians (n, 3, nv).
    """
    model = robot.model
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    points, normals, jacobians = [], [], []
    for target in targets:
        frame_id = model.getFrameId(target.surface.frame)
        placement = data.oMf[frame_id]
        J = pin.getFrameJacobian(
            model, data, frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        for local in target.local_points:
            world = placement.act(np.asarray(local, dtype=float))
            lever = world - placement.translation
            points.append(world)
            normals.append(target.normal)
            jacobians.append(J[:3] - pin.skew(lever) @ J[3:])
    return np.array(points), np.array(normals), np.array(jacobians)


def _tangents(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents orthogonal to a unit normal."""
    helper = np.array([1.0, 0, 0])
    if abs(normal @ helper) > 0.9:
        helper = np.array([0, 1.0, 0])
    t1 = np.cross(normal, helper)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(normal, t1)


def witness_forces(
    robot: RobotModel,
    q: np.ndarray,
    targets: Sequence[ContactTarget],
    *,
    torque_ratio: float = 1.0,
    cone_sides: int = WITNESS_CONE_SIDES,
    force_limit: float | None = None,
) -> np.ndarray | None:
    r"""Contact forces in whole-body static equilibrium at ``q`` (LP).

    Solves, with HiGHS, the feasibility problem in the forces
    :math:`f_i` (world frame, on the robot):

    .. math::

        \tau = g(q) - \sum_i J_i^T f_i,\quad \tau_{0:6} = 0,\quad
        |\tau_j| \le \rho\,\tau^{max}_j,\quad
        a_k^T f_i \le \mu_i' \, n_i^T f_i,\quad n_i^T f_i \ge 0,

    over the actuated joints with a finite positive effort limit, with
    :math:`a_k` the ``cone_sides`` unit tangents and
    :math:`\mu' = \mu \cos^2(\pi/8)`: that pyramid's vertices lie on the
    circle inscribed in the NLP's 8-sided pyramid whatever its
    orientation, so the forces are feasible for the NLP and for the true
    circular cone. The objective (total normal force) only picks a point.

    Args:
        robot: The robot.
        q: Configuration (nq,).
        targets: Contact targets (points read at ``q``).
        torque_ratio: :math:`\rho`, fraction of the effort limits [-].
        cone_sides: Sides of the pyramid.
        force_limit: Bound on each force component [N] (None: none).

    Returns:
        The forces (n_points, 3) [N], or None when infeasible (or when
        HiGHS fails).
    """
    model = robot.model
    data = model.createData()
    gravity_torque = pin.computeGeneralizedGravity(model, data, q).copy()
    _, normals, jacobians = point_jacobians(robot, q, targets)
    n = len(normals)
    # JT: (nv, 3n), generalized force of the contact forces.
    JT = np.concatenate([J.T for J in jacobians], axis=1)
    frictions = [t.friction for t in targets for _ in t.local_points]
    scale = math.cos(math.pi / DEFAULT_CONE_SIDES) ** 2
    rows = []
    for i, (normal, mu) in enumerate(zip(normals, frictions)):
        t1, t2 = _tangents(normal)
        for k in range(cone_sides):
            angle = 2 * math.pi * k / cone_sides
            row = np.zeros(3 * n)
            direction = math.cos(angle) * t1 + math.sin(angle) * t2
            row[3 * i : 3 * i + 3] = direction - mu * scale * normal
            rows.append(row)
        row = np.zeros(3 * n)
        row[3 * i : 3 * i + 3] = -normal
        rows.append(row)
    limits = robot.effort_limits
    torque_rows = [
        j
        for j in range(model.nv)
        if robot.actuated[j] and math.isfinite(limits[j]) and limits[j] > 0
    ]
    A_torque = JT[torque_rows]
    bound = torque_ratio * limits[torque_rows]
    g_rows = gravity_torque[torque_rows]
    # tau = g - JT f <= bound and >= -bound.
    A_ub = np.vstack([np.array(rows), A_torque, -A_torque])
    b_ub = np.concatenate(
        [np.zeros(len(rows)), bound + g_rows, bound - g_rows]
    )
    objective = np.concatenate([normal for normal in normals])
    weight = robot_mass(robot) * float(np.linalg.norm(GRAVITY))
    result = linprog(
        objective / weight,
        A_ub=A_ub,
        b_ub=b_ub,
        A_eq=JT[:6],
        b_eq=gravity_torque[:6],
        bounds=[
            (None, None)
            if force_limit is None
            else (-force_limit, force_limit)
        ]
        * (3 * n),
        method="highs",
    )
    if result.status != 0:
        return None
    return np.asarray(result.x).reshape(n, 3)


def robot_mass(robot: RobotModel) -> float:
    """Total mass of the robot [kg]."""
    return float(pin.computeTotalMass(robot.model))


def equilibrium_residuals(
    robot: RobotModel,
    q: np.ndarray,
    targets: Sequence[ContactTarget],
    forces: np.ndarray,
) -> tuple[float, float, float]:
    """Independent check of witness forces by Pinocchio.

    Args:
        robot: The robot.
        q: Configuration (nq,).
        targets: Contact targets.
        forces: Forces (n_points, 3) [N].

    Returns:
        The largest free-flyer row of :math:`\\tau` over :math:`m\\|g\\|`
        [-], the largest :math:`|\\tau_j|/\\tau^{max}_j` over the finitely
        limited actuated joints [-], and the largest circular-cone
        violation :math:`\\|f_t\\| - \\mu f_n` over :math:`m\\|g\\|` [-].
    """
    model = robot.model
    data = model.createData()
    tau = pin.computeGeneralizedGravity(model, data, q).copy()
    _, normals, jacobians = point_jacobians(robot, q, targets)
    for J, f in zip(jacobians, forces):
        tau -= J.T @ f
    weight = robot_mass(robot) * float(np.linalg.norm(GRAVITY))
    limits = robot.effort_limits
    mask = robot.actuated & np.isfinite(limits) & (limits > 0)
    torque = float(np.max(np.abs(tau[mask]) / limits[mask]))
    frictions = [t.friction for t in targets for _ in t.local_points]
    cone = -np.inf
    for f, normal, mu in zip(forces, normals, frictions):
        fn = float(normal @ f)
        ft = float(np.linalg.norm(f - fn * normal))
        cone = max(cone, ft - mu * fn, -fn)
    return float(np.max(np.abs(tau[:6]))) / weight, torque, cone / weight


# ---------------------------------------------------------------------------
# Generator


def _contacts_of(family: str, rng: np.random.Generator) -> tuple[str, ...]:
    """Surface names of a family (random hand/foot choices)."""
    side = str(rng.choice(["left", "right"]))
    hand = str(rng.choice(["hand", "palm"]))
    if family == "feet":
        return ("left_foot", "right_foot")
    if family == "feet_hand":
        return ("left_foot", "right_foot", f"{side}_{hand}")
    if family == "feet_palms":
        return ("left_foot", "right_foot", "left_palm", "right_palm")
    if family == "foot_hand":
        other = "right" if side == "left" else "left"
        return (f"{side}_foot", f"{other}_{hand}")
    raise ValueError(f"unknown family {family!r}; one of {list(FAMILIES)}")


#: A witness: configuration, contact targets, contact forces [N] and the
#: kneeling variant (None for the other families).
Witness = tuple[np.ndarray, tuple[ContactTarget, ...], np.ndarray, str | None]


class _Generator:
    """Per-robot witness sampler (caches index sets and reference data)."""

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self.reference = robot.reference_posture("half_sitting")
        self.perturbed = _perturbed_indices(robot)
        self.arms = _arm_q_indices(robot)
        report = check_collisions(robot, self.reference)
        self.reference_distances = np.array(report.distances)
        self.mass = robot_mass(robot)
        self.force_limit = (
            FORCE_LIMIT_FACTOR * self.mass * float(np.linalg.norm(GRAVITY))
        )
        self._kneel: KneelIK | None = None

    @property
    def kneel(self) -> KneelIK:
        """The kneeling witness builder (built on first use)."""
        if self._kneel is None:
            self._kneel = KneelIK(
                self.robot,
                self.reference,
                self.perturbed,
                mesh_clearance=MESH_CLEARANCE,
                gravity=GRAVITY,
            )
        return self._kneel

    def sample_witness(
        self, family: str, rng: np.random.Generator
    ) -> np.ndarray:
        """Perturbed reference configuration (before placing contacts)."""
        robot = self.robot
        q = self.reference.copy()
        hands = "hand" in family or "palm" in family
        for idx_q, _ in self.perturbed:
            noise = ARM_NOISE if hands and idx_q in self.arms else JOINT_NOISE
            q[idx_q] += rng.uniform(-noise, noise)
        q[7:] = np.clip(q[7:], robot.lower_limits[7:], robot.upper_limits[7:])
        return q

    def collision_free(self, q: np.ndarray) -> bool:
        """Whether no mesh pair is closer than allowed (see module doc)."""
        report = check_collisions(self.robot, q)
        allowed = np.minimum(MESH_CLEARANCE, self.reference_distances)
        return bool(np.all(np.asarray(report.distances) >= allowed - 1e-9))

    def place(
        self,
        q: np.ndarray,
        surfaces: Sequence[str],
        frictions: Sequence[float],
        primary: Sequence[str],
    ) -> tuple[np.ndarray, tuple[ContactTarget, ...]]:
        """Flatten the primary support, put the lowest point at z = 0."""
        robot = self.robot
        placements = [surface_placement(robot, s, q) for s in primary]
        normal = np.mean([p.rotation[:, 2] for p in placements], axis=0)
        pivot = np.mean([p.translation for p in placements], axis=0)
        q = _rotate_base(
            q, _rotation_between(normal, np.array([0, 0, 1.0])), pivot
        )
        targets = _targets_at(robot, q, surfaces, frictions)
        lowest = min(float(t.world_points[:, 2].min()) for t in targets)
        q[2] -= lowest
        return q, _targets_at(robot, q, surfaces, frictions)

    def robust_gm(
        self, q: np.ndarray, targets: Sequence[ContactTarget]
    ) -> float | None:
        """Largest :data:`GM_LADDER` amplitude robust at the witness CoM."""
        model = self.robot.model
        com = pin.centerOfMass(model, model.createData(), q)
        # The NLP's region uses the friction of the circle inscribed in
        # its pyramid, so test with the same scaled friction.
        stance = contact_stance(
            targets,
            self.mass,
            GRAVITY,
            friction_scale=math.cos(math.pi / DEFAULT_CONE_SIDES),
            force_limit=self.force_limit,
        )
        for gm in GM_LADDER:
            if is_in_equilibrium(stance, com, lozenge(gm, GRAVITY)):
                return gm
        return None

    def attempt(
        self, family: str, rng: np.random.Generator
    ) -> tuple[Witness | None, str]:
        """One witness; returns ``(result or None, rejection reason)``."""
        if family == "kneeling":
            return self._attempt_kneeling(rng)
        surfaces = _contacts_of(family, rng)
        frictions = [float(rng.uniform(*FRICTION_RANGE)) for _ in surfaces]
        q = self.sample_witness(family, rng)
        supports = [s for s in surfaces if "foot" in s]
        primary = [str(rng.choice(supports))]
        if not self.collision_free(q):
            return None, "self collision"
        q, targets = self.place(q, surfaces, frictions, primary)
        return self._accept(q, targets, None)

    def _attempt_kneeling(
        self, rng: np.random.Generator
    ) -> tuple[Witness | None, str]:
        """One kneeling witness, built by IK (:mod:`kneeling`).

        The variant is drawn uniformly; a ``knees_hands`` witness whose
        IK does not reach the floor with the drawn hand surface (hand
        point or palm) is tried once with the other one, from the same
        template.
        """
        variant = str(rng.choice(list(KNEEL_VARIANTS)))
        spec = self.kneel.spec(variant, rng)
        q, reason = self.kneel.solve(spec)
        if q is None and variant == "knees_hands":
            spec = self.kneel.other_hands(spec)
            q, reason = self.kneel.solve(spec)
        if q is None:
            return None, reason
        frictions = [
            float(rng.uniform(*FRICTION_RANGE)) for _ in spec.contacts
        ]
        q, targets = self.kneel.targets(spec, q, frictions)
        if not self.collision_free(q):
            return None, "self collision"
        return self._accept(q, targets, variant)

    def _accept(
        self,
        q: np.ndarray,
        targets: tuple[ContactTarget, ...],
        variant: str | None,
    ) -> tuple[Witness | None, str]:
        """The checks every witness passes (see the module docstring)."""
        normals = [t.normal for t in targets]
        if not any(n[2] > UPWARD_NZ for n in normals):
            return None, "no upward support"
        if any(n[2] < WALL_NZ for n in normals):
            return None, "normal against gravity"
        # The witness must also be feasible for the environment the
        # library builds from these contacts (floor, support patches).
        depth, _ = environment_penetration(
            self.robot, targets_environment(targets, GRAVITY), q
        )
        if depth > WITNESS_PENETRATION:
            return None, "environment penetration"
        forces = witness_forces(
            self.robot,
            q,
            targets,
            torque_ratio=WITNESS_TORQUE_RATIO,
            force_limit=self.force_limit,
        )
        if forces is None:
            return None, "force LP infeasible"
        return (q, targets, forces, variant), ""


def generate_scenarios(
    robot_name: str,
    count: int,
    seed: int,
    *,
    families: Sequence[str] = tuple(FAMILIES),
    max_attempts: int = 400,
    stats: GenerationStats | None = None,
) -> list[SuiteScenario]:
    """Generate ``count`` kept scenarios for one robot.

    Families are cycled in order; each kept scenario uses up to
    ``max_attempts`` witnesses of its family (a family that keeps failing
    is skipped, with a warning).

    Args:
        robot_name: Robot catalog name.
        count: Number of scenarios wanted.
        seed: Seed of ``numpy.random.default_rng`` (combined with the
            robot name, so that robots get different streams).
        families: Families to cycle through.
        max_attempts: Witnesses per scenario before giving up a family.
        stats: Counts to update (optional).

    Returns:
        The kept scenarios (fewer than ``count`` only if every family
        gave up).
    """
    for family in families:
        if family not in FAMILIES:
            raise ValueError(
                f"unknown family {family!r}; one of {list(FAMILIES)}"
            )
    robot = load_robot(robot_name)
    generator = _Generator(robot)
    stats = stats if stats is not None else GenerationStats()
    salt = sum(ord(c) * 31**k for k, c in enumerate(robot_name)) % 2**31
    rng = np.random.default_rng([seed, salt])
    active = list(families)
    scenarios: list[SuiteScenario] = []
    turn = 0
    while len(scenarios) < count and active:
        family = active[turn % len(active)]
        for _ in range(max_attempts):
            stats.attempts[family] += 1
            result, reason = generator.attempt(family, rng)
            if result is not None:
                break
            stats.rejected[(family, reason)] += 1
        else:
            logger.warning(
                "%s: family %s gave no scenario in %d attempts, skipped",
                robot_name,
                family,
                max_attempts,
            )
            active.remove(family)
            continue
        q, targets, forces, variant = result
        gm = generator.robust_gm(q, targets)
        stats.kept[family] += 1
        if variant is not None:
            stats.variants[variant] += 1
        if gm is None:
            stats.static_only[family] += 1
        q.setflags(write=False)
        forces.setflags(write=False)
        scenarios.append(
            SuiteScenario(
                name=f"{robot_name}_{family}_{len(scenarios):03d}",
                robot=robot_name,
                family=family,
                witness=q,
                targets=targets,
                forces=forces,
                gm=gm,
                force_limit=generator.force_limit,
                variant=variant,
            )
        )
        turn += 1
    return scenarios


def generate_suite(
    robot_names: Sequence[str],
    count: int,
    seed: int,
    *,
    families: Sequence[str] = tuple(FAMILIES),
    stats: GenerationStats | None = None,
) -> list[SuiteScenario]:
    """Scenarios of several robots, ``count`` split evenly between them.

    Args:
        robot_names: Robot catalog names.
        count: Total number of scenarios (at least one per robot).
        seed: Random seed.
        families: Families to cycle through.
        stats: Counts to update (optional).

    Returns:
        The scenarios, robot by robot.
    """
    per_robot = max(1, math.ceil(count / len(robot_names)))
    scenarios = []
    for name in robot_names:
        scenarios += generate_scenarios(
            name, per_robot, seed, families=families, stats=stats
        )
    return scenarios


# ---------------------------------------------------------------------------
# Runner


def _worst_penetration(verification: Any) -> float | None:
    """Largest self/environment penetration of a verification [m]."""
    values = []
    for name in ("self penetration", "environment penetration"):
        try:
            values.append(float(verification[name].value))
        except KeyError:
            continue
    return max(values) if values else None


def build_scenario_problem(
    scenario: SuiteScenario,
    robust: bool,
    *,
    formulation: Formulation = "region",
    collision_geometry: CollisionGeometry = DEFAULT_COLLISION_GEOMETRY,
) -> Any:
    """The suite's posture problem of a scenario (static or robust).

    Collisions on, ``half_sitting`` reference, the default environment
    with a floor, the scenario's force limit; the robust posture uses the
    scenario's G in ``formulation`` (``"region"``, eq. 37, or
    ``"direct"``, eq. 38).
    """
    return build_posture_problem(
        load_robot(scenario.robot),
        scenario.targets,
        accelerations=scenario.accelerations if robust else None,
        formulation=formulation,
        collisions=True,
        reference="half_sitting",
        environment=None,
        ground=True,
        collision_geometry=collision_geometry,
        force_limit=scenario.force_limit,
    )


def solve_scenario(
    scenario: SuiteScenario,
    robust: bool,
    *,
    collision_geometry: CollisionGeometry = DEFAULT_COLLISION_GEOMETRY,
    **ipopt_options: Any,
) -> dict[str, Any]:
    """Build, solve and verify the static or robust posture.

    Args:
        scenario: The scenario.
        robust: Robust posture (lozenge of ``scenario.gm``) or static.
        collision_geometry: ``"capsules"`` or ``"polytopes"``.
        **ipopt_options: Passed to :func:`posegen.solve_posture`.

    Returns:
        A record: ``status`` (``"solved"``, ``"failed"``, ``"skipped"``
        when robust without a G, or ``"error"``), ``verified``, ``failed``
        check names, ``reason``, ``iterations``, ``solve_time_s`` (IPOPT
        time, [s]), ``wall_time_s`` (build + solve + verify, [s]) and
        ``worst_penetration`` [m].
    """
    record: dict[str, Any] = {
        "status": "skipped",
        "verified": False,
        "failed": [],
        "reason": None,
        "iterations": None,
        "solve_time_s": None,
        "wall_time_s": None,
        "worst_penetration": None,
    }
    if robust and scenario.gm is None:
        record["reason"] = "no robust G at the witness"
        return record
    start = time.perf_counter()
    try:
        problem = build_scenario_problem(
            scenario, robust, collision_geometry=collision_geometry
        )
        solution = solve_posture(problem, **ipopt_options)
    except PostureSolveError as error:
        record.update(
            status="failed",
            reason=f"{error.status}: {error.worst_group}",
            message=str(error),
            iterations=error.iterations,
            wall_time_s=time.perf_counter() - start,
        )
        return record
    except Exception as error:  # noqa: BLE001 (recorded, suite goes on)
        logger.exception("%s: unexpected error", scenario.name)
        record.update(
            status="error",
            reason=f"{type(error).__name__}: {error}",
            wall_time_s=time.perf_counter() - start,
        )
        return record
    verification = verify_posture(solution)
    record.update(
        status="solved",
        verified=bool(verification.ok),
        failed=[c.name for c in verification.failed],
        reason=None if verification.ok else "verification",
        iterations=int(solution.iterations),
        solve_time_s=float(solution.time_s),
        wall_time_s=time.perf_counter() - start,
        worst_penetration=_worst_penetration(verification),
    )
    if not verification.ok:
        logger.info("%s: %s", scenario.name, verification.summary())
    return record


def run_suite(
    scenarios: Sequence[SuiteScenario],
    *,
    modes: Sequence[str] = ("static", "robust"),
    progress: bool = True,
    collision_geometry: CollisionGeometry = DEFAULT_COLLISION_GEOMETRY,
    **ipopt_options: Any,
) -> list[dict[str, Any]]:
    """Solve and verify every scenario in every mode.

    Args:
        scenarios: From :func:`generate_suite`.
        modes: ``"static"`` and/or ``"robust"``.
        progress: Show a tqdm progress bar.
        collision_geometry: ``"capsules"`` or ``"polytopes"``.
        **ipopt_options: Passed to :func:`posegen.solve_posture`.

    Returns:
        One record per scenario: the scenario's identity and one
        :func:`solve_scenario` record per mode.
    """
    from tqdm import tqdm

    records = []
    for scenario in tqdm(scenarios, disable=not progress, desc="postures"):
        record: dict[str, Any] = {
            "name": scenario.name,
            "robot": scenario.robot,
            "family": scenario.family,
            "variant": scenario.variant,
            "n_contacts": scenario.n_contacts,
            "gm": scenario.gm,
        }
        for mode in modes:
            record[mode] = solve_scenario(
                scenario,
                mode == "robust",
                collision_geometry=collision_geometry,
                **ipopt_options,
            )
        records.append(record)
    return records


def _percentile(values: Sequence[float], p: float) -> float:
    return float(np.percentile(values, p)) if values else float("nan")


def summary_table(
    records: Sequence[dict[str, Any]], modes: Sequence[str]
) -> str:
    """Markdown summary: success per robot and mode, failure reasons.

    A success is a solved **and** verified posture; the rate is over the
    scenarios attempted in that mode (robust: those with a G).
    """
    lines = [
        "| robot | mode | attempted | solved | verified | median t [s] "
        "| p90 t [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    reasons: Counter[str] = Counter()
    robots_seen = sorted({r["robot"] for r in records})
    for robot in robots_seen + ["all"]:
        for mode in modes:
            rows = [
                r[mode]
                for r in records
                if (robot == "all" or r["robot"] == robot)
                and r[mode]["status"] != "skipped"
            ]
            solved = [r for r in rows if r["status"] == "solved"]
            verified = [r for r in solved if r["verified"]]
            times = [r["solve_time_s"] for r in solved]
            lines.append(
                f"| {robot} | {mode} | {len(rows)} | {len(solved)} "
                f"| {len(verified)} | {_percentile(times, 50):.2f} "
                f"| {_percentile(times, 90):.2f} |"
            )
    for r in records:
        for mode in modes:
            entry = r[mode]
            if entry["status"] in ("failed", "error"):
                reasons[f"{mode} {entry['status']}: {entry['reason']}"] += 1
            elif entry["status"] == "solved" and not entry["verified"]:
                key = f"{mode} unverified: {', '.join(entry['failed'])}"
                reasons[key] += 1
    lines.append("")
    lines.append("Failures by reason:")
    if not reasons:
        lines.append("  (none)")
    for reason, n in reasons.most_common():
        lines.append(f"  {n:3d}  {reason}")
    return "\n".join(lines)


def family_table(
    records: Sequence[dict[str, Any]], modes: Sequence[str]
) -> str:
    """Markdown table per family (kneeling also per variant) and robot.

    Each cell is ``verified / attempted`` in that mode; the last column is
    the largest mesh penetration (self or environment) of the verified
    postures [mm].
    """
    header = " | ".join(f"{mode} verified" for mode in modes)
    lines = [
        f"| family | robot | scenarios | {header} | max penetration [mm] |",
        "|---|---|---|" + "---|" * len(modes) + "---|",
    ]
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for record in records:
        family = record["family"]
        if record.get("variant"):
            family = f"{family}: {record['variant']}"
        for robot in (record["robot"], "all"):
            groups.setdefault((family, robot), []).append(record)
    for (family, robot), rows in sorted(groups.items()):
        cells = []
        depths = []
        for mode in modes:
            attempted = [
                r[mode] for r in rows if r[mode]["status"] != "skipped"
            ]
            verified = [e for e in attempted if e["verified"]]
            depths += [
                e["worst_penetration"]
                for e in verified
                if e["worst_penetration"] is not None
            ]
            cells.append(f"{len(verified)}/{len(attempted)}")
        depth = f"{1e3 * max(depths):.2f}" if depths else "-"
        lines.append(
            f"| {family} | {robot} | {len(rows)} | {' | '.join(cells)} "
            f"| {depth} |"
        )
    return "\n".join(lines)


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON to ``path`` atomically (see ``common.write_text_atomic``)."""
    write_text_atomic(path, json.dumps(data, indent=1))


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--count", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--robots", nargs="+", default=["talos", "g1", "romeo"]
    )
    parser.add_argument("--families", nargs="+", default=list(FAMILIES))
    parser.add_argument(
        "--modes",
        nargs="+",
        default=["static", "robust"],
        choices=["static", "robust"],
    )
    parser.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks/out/posture_suite.json"
    )
    parser.add_argument(
        "--quick", action="store_true", help="5 scenarios per robot"
    )
    parser.add_argument("--max-iter", type=int, default=None)
    parser.add_argument(
        "--report",
        type=Path,
        default=None,
        help="also write a markdown report (e.g. benchmarks/POSTURE_SUITE.md)",
    )
    parser.add_argument(
        "--collision-geometry",
        choices=["capsules", "polytopes"],
        default=DEFAULT_COLLISION_GEOMETRY,
        help="bodies standing for the link meshes in the NLP",
    )
    parser.add_argument("-v", "--verbose", action="store_true")
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    count = 5 * len(args.robots) if args.quick else args.count
    stats = GenerationStats()
    start = time.perf_counter()
    scenarios = generate_suite(
        args.robots, count, args.seed, families=args.families, stats=stats
    )
    generation_s = time.perf_counter() - start
    print(
        f"generated {len(scenarios)} scenarios in {generation_s:.1f} s: "
        f"{json.dumps(stats.to_dict())}"
    )
    options = {} if args.max_iter is None else {"max_iter": args.max_iter}
    records = run_suite(
        scenarios,
        modes=args.modes,
        collision_geometry=args.collision_geometry,
        **options,
    )
    table = summary_table(records, args.modes)
    print(table)
    print(family_table(records, args.modes))
    write_json_atomic(
        args.out,
        {
            "seed": args.seed,
            "count": count,
            "robots": args.robots,
            "collision_geometry": args.collision_geometry,
            "generation": stats.to_dict(),
            "generation_s": generation_s,
            "total_s": time.perf_counter() - start,
            "scenarios": [s.to_dict() for s in scenarios],
            "records": records,
            "summary": table,
        },
    )
    print(f"wrote {args.out}")
    if args.report is not None:
        write_text_atomic(
            args.report,
            markdown_report(
                args, stats, records, table, time.perf_counter() - start
            ),
        )
        print(f"wrote {args.report}")
    return 0


def markdown_report(
    args: argparse.Namespace,
    stats: GenerationStats,
    records: Sequence[dict[str, Any]],
    table: str,
    total_s: float,
) -> str:
    """The suite's results as a markdown page."""
    generation = stats.to_dict()
    lines = [
        "# Posture suite: witness scenarios",
        "",
        f"`python benchmarks/posture_suite.py --count {args.count} "
        f"--seed {args.seed} --robots {' '.join(args.robots)} "
        f"--collision-geometry {args.collision_geometry}` "
        f"({total_s / 60:.1f} min on this machine, 2 cores).",
        "",
        "Each scenario places the contact surfaces where a sampled, "
        "mesh-collision-free witness posture has them; it is kept only if "
        "the witness is inside the default environment (floor, support "
        "patches) and a force distribution with friction, torque and force "
        "limits exists at the witness (an LP); the robust G is the largest "
        "lozenge of 0.5, 1.0, 1.5 m/s^2 under which the witness CoM is "
        "robust. Kneeling witnesses are built by inverse kinematics "
        "(knees, toes, fists on the floor along an edge of their hull, "
        "soles and palms flat; every other link's NLP polytope above the "
        "floor; meshes and NLP polytopes apart) instead of being sampled. "
        "Solves start from the reference posture, never from the "
        "witness. A success is a posture solved and verified by "
        "`posegen.verify` (Pinocchio, coal on the meshes, a separate "
        "equilibrium SOCP).",
        "",
        table.replace("\nFailures by reason:", "\n**Failures by reason:**"),
        "",
        "By family (`kneeling` by variant, see `benchmarks/kneeling.py`):",
        "",
        family_table(records, args.modes),
        "",
        "Generation (attempts, kept, rejections by reason):",
        "",
        "```",
        json.dumps(generation, indent=1),
        "```",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
