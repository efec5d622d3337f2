r"""Whole-body posture generation problem (CasADi SX NLP).

The decision vector is :math:`x = (q, \phi, \phi_1, \ldots, \phi_K)`: the
configuration :math:`q` (Pinocchio order, free-flyer quaternion kept unit
by an equality), and one scaled force :math:`\phi_i` per contact point,

.. math::

    f_i = s \, \phi_i, \qquad s = \frac{m \|g\|}{n_p},

so that each :math:`\phi_i` is about 1 when the weight is shared equally
by the :math:`n_p` points (well conditioned next to angles in [rad]). In
the ``"direct"`` robust formulation, one more force set
:math:`\phi_k` per vertex :math:`g_k` of G follows.

Constraints, by group (see :data:`GROUPS`):

``configuration``
    :math:`\|q_{quat}\|^2 - 1 = 0`.
``contact``
    Each surface frame at its target: position (3 rows, [m]) and, for
    ``"surface"`` contacts, orientation, the vee of the antisymmetric part
    of :math:`R_t^T R(q)` (3 rows, [-]). ``"point"`` contacts constrain the
    position only.
``equilibrium``
    The 6 free-flyer rows of :math:`\tau = g(q) - \sum_i J_i^T f_i` vanish
    (divided by :math:`m\|g\|`).
``torque``
    :math:`|\tau_j| \le \rho\, \tau^{max}_j` on the actuated rows with a
    finite effort limit (divided by :math:`\tau^{max}_j`).
``friction``
    ``"pyramid"`` (default): :math:`n^T\phi \ge 0` and the
    :math:`n_s`-sided pyramid inscribed in the circular cone,
    :math:`a_k^T \phi \le \mu \cos(\pi / n_s)\, n^T \phi` with
    :math:`a_k` unit tangent directions; the CoM regions are then
    computed with the friction :math:`\mu \cos(\pi/n_s)` of the circle
    inscribed in the pyramid, so that the region constraint and the cone
    are consistent (and conservative for the true circular cone). Linear
    cones are what made IPOPT converge fast (DEPENDENCIES.md).
    ``"circular"``: the smooth quadratic cone
    :math:`\mu^2 (n^T\phi)^2 - \|\phi_t\|^2 \ge 0`, :math:`n^T\phi \ge 0`.
``collision``
    Capsule distances :math:`d_{ab}(q) \ge \delta` (optional).
``ground``
    Both end spheres of every capsule not attached to a contact link
    above the plane :math:`z = 0` (optional).
``com region``
    :math:`H c(q) \le b` (``"region"`` formulation).
``robust equilibrium``
    For every :math:`g_k` (``"direct"`` formulation, paper eq. 38):
    :math:`\sum_i f_{k,i} + m g_k = 0` and
    :math:`\sum_i p_i \times f_{k,i} + c(q) \times m g_k = 0`, with the
    contact points :math:`p_i` at their targets; friction of each set is
    in the ``friction`` group.

Joint limits are variable bounds (group ``joint limit``).

The cost is

.. math::

    w_p \|p_b - p_b^{ref}\|^2 + w_o \|\mathbf{q}_b - \mathbf{q}_b^{ref}\|^2
    + w_j \|q_j - q_j^{ref}\|^2 + \frac{w_f}{n_p} \sum \|\phi\|^2 .
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal, cast

import casadi as ca
import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robots import ContactSurface, RobotModel, capsule_pairs, fit_capsules
from robust_region.accelerations import AccelerationSet
from robust_region.contacts import Contact
from robust_region.stance import ComBall, Stance

from .collision import capsule_distance_sx, capsule_ground_clearances_sx
from .exceptions import InvalidInputError
from .kinematics import STANDARD_GRAVITY, symbolic_kinematics
from .regions import ComRegion, robust_com_region, static_com_region

logger = logging.getLogger(__name__)

#: Constraint groups, in the order of the constraint vector.
GROUPS: tuple[str, ...] = (
    "configuration",
    "contact",
    "equilibrium",
    "torque",
    "friction",
    "collision",
    "ground",
    "com region",
    "robust equilibrium",
)

#: Default minimum distance between capsules [m].
DEFAULT_COLLISION_MARGIN: float = 0.01

#: Default activation distance of capsule pairs [m]: only pairs closer
#: than this at the reference posture enter the NLP at first; the others
#: are checked at the solution and added if needed (see
#: :func:`posegen.solve.solve_posture`).
DEFAULT_COLLISION_ACTIVATION: float = 0.2

#: How much closer than at the reference posture a pair of capsules that
#: already overlap there may get [m].
RELAXED_SLACK: float = 0.01

#: Default number of sides of the friction pyramid.
DEFAULT_CONE_SIDES: int = 8

Formulation = Literal["region", "direct"]
FrictionCone = Literal["pyramid", "circular"]


@dataclass(frozen=True)
class CostWeights:
    """Weights of the posture cost.

    Attributes:
        base_position: On the squared base position error, [1] / [m]^2.
        base_orientation: On the squared quaternion error, [1] / [-].
        joints: On the squared joint errors, [1] / [rad]^2.
        forces: On the mean squared scaled force, [1] / [-].
    """

    base_position: float = 0.1
    base_orientation: float = 1.0
    joints: float = 1.0
    forces: float = 1e-3


@dataclass(frozen=True)
class ContactTarget:
    """A robot contact surface placed in the world.

    Attributes:
        surface: The robot's contact surface.
        placement: Target world placement of the surface frame (z axis:
            normal from the environment into the robot).
        friction: Friction coefficient :math:`\\mu > 0` [-].
    """

    surface: ContactSurface
    placement: pin.SE3
    friction: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.friction) and self.friction > 0):
            raise InvalidInputError(
                "friction", self.friction, "expected a finite value > 0"
            )
        object.__setattr__(self, "placement", pin.SE3(self.placement))

    @property
    def normal(self) -> np.ndarray:
        """Contact normal (3,) in the world frame [-]."""
        return np.array(self.placement.rotation[:, 2])

    @property
    def world_points(self) -> np.ndarray:
        """Target contact points (k, 3) in the world frame [m]."""
        return self.surface.world_points(self.placement)

    @property
    def local_points(self) -> np.ndarray:
        """Contact points (k, 3) in the surface's Pinocchio frame [m]."""
        offset = self.surface.offset
        return self.surface.points @ offset.rotation.T + offset.translation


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
        One point contact per contact point, at its target.
    """
    contacts = []
    for target in targets:
        for k, point in enumerate(target.world_points):
            contacts.append(
                Contact(
                    point,
                    target.normal,
                    target.friction * friction_scale,
                    name=f"{target.surface.name}_{k}",
                )
            )
    return Stance(mass, gravity, contacts, com_ball, force_limit)


@dataclass(frozen=True)
class PostureProblem:
    """A posture NLP, ready for :func:`posegen.solve.solve_posture`.

    Attributes:
        robot: The robot.
        targets: Contact targets.
        formulation: ``"region"`` or ``"direct"``.
        robust: Whether G constraints are present (robust posture).
        accelerations: The set G (None for a static posture).
        com_region: The CoM constraint's region (None in direct mode).
        stance: Stance of the targets with the friction used in the
            constraints.
        gravity: Gravity (3,) [m/s^2].
        mass: Robot mass [kg].
        force_scale: :math:`s` [N] with :math:`f = s \\phi`.
        reference: Reference configuration of the cost (nq,).
        x: Decision variables (SX).
        cost: Cost expression (SX).
        constraints: Constraint expression (SX).
        lbg: Lower bounds of the constraints.
        ubg: Upper bounds of the constraints.
        lbx: Lower bounds of ``x``.
        ubx: Upper bounds of ``x``.
        groups: ``(group, start, stop)`` slices of the constraints.
        point_frames: ``(frame, local point (3,))`` of each contact point.
        n_points: Number of contact points.
        n_force_sets: Extra force sets (K in direct mode, else 0).
        collision_pairs: Capsule index pairs constrained in the NLP.
        collision_candidates: All capsule pairs that must stay apart
            (constrained or only checked at the solution).
        dropped_pairs: Relaxed pairs (closer than the margin at the
            reference posture, kept no closer than there).
        collision_margin: Minimum capsule distance [m].
        friction_cone: ``"pyramid"`` or ``"circular"``.
        cone_sides: Number of sides of the pyramid.
    """

    robot: RobotModel
    targets: tuple[ContactTarget, ...]
    formulation: str
    robust: bool
    accelerations: AccelerationSet | None
    com_region: ComRegion | None
    stance: Stance
    gravity: np.ndarray
    mass: float
    force_scale: float
    reference: np.ndarray
    x: ca.SX
    cost: ca.SX
    constraints: ca.SX
    lbg: np.ndarray
    ubg: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    groups: tuple[tuple[str, int, int], ...]
    point_frames: tuple[tuple[str, np.ndarray], ...]
    n_points: int
    n_force_sets: int
    collision_pairs: tuple[tuple[int, int], ...]
    collision_candidates: tuple[tuple[int, int], ...]
    dropped_pairs: tuple[tuple[int, int], ...]
    collision_margin: float
    friction_cone: str
    cone_sides: int
    _functions: dict[str, Any] = field(
        default_factory=dict, repr=False, compare=False
    )

    @property
    def nq(self) -> int:
        """Configuration size."""
        return int(self.robot.model.nq)

    @property
    def nx(self) -> int:
        """Number of decision variables."""
        return int(self.x.numel())

    def _function(self, name: str) -> ca.Function:
        """Compiled ``ca.Function`` of ``x`` (cached)."""
        if name not in self._functions:
            outputs = {
                "g": self.constraints,
                "f": self.cost,
                "com": symbolic_kinematics(self.robot.model).com(),
            }
            expr = outputs[name]
            if name == "com":
                q = self.x[: self.nq]
                self._functions[name] = ca.Function("com", [q], [expr])
            else:
                self._functions[name] = ca.Function(name, [self.x], [expr])
        return self._functions[name]

    def initial_guess(self, q0: npt.ArrayLike | None = None) -> np.ndarray:
        """Decision vector to warm-start from.

        Args:
            q0: Configuration (nq,); default :attr:`reference`.

        Returns:
            ``x0`` with the forces along the normals, each point carrying
            an equal share of the weight.

        Raises:
            InvalidInputError: If ``q0`` has the wrong size.
        """
        q = self.reference if q0 is None else np.asarray(q0, dtype=float)
        if q.shape != (self.nq,):
            raise InvalidInputError("q0", q0, f"expected {self.nq} entries")
        phi = np.concatenate(
            [
                np.tile(t.normal, (len(t.surface.points), 1))
                for t in self.targets
            ]
        ).reshape(-1)
        return np.concatenate([q] + [phi] * (1 + self.n_force_sets))

    def unpack(
        self, x: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Split a decision vector.

        Args:
            x: Decision vector (nx,).

        Returns:
            ``q`` (nq,), nominal forces (n_points, 3) [N] in the world
            frame (applied on the robot), and the extra force sets
            (K, n_points, 3) [N].
        """
        x = np.asarray(x, dtype=float).reshape(-1)
        q = x[: self.nq].copy()
        size = 3 * self.n_points
        forces = self.force_scale * x[self.nq : self.nq + size]
        extra = self.force_scale * x[self.nq + size :]
        return (
            q,
            forces.reshape(self.n_points, 3),
            extra.reshape(self.n_force_sets, self.n_points, 3),
        )

    def constraint_values(self, x: npt.ArrayLike) -> np.ndarray:
        """Constraint vector at ``x`` (scaled as in the NLP)."""
        x_ = np.asarray(x, dtype=float)
        return np.asarray(self._function("g")(x_)).reshape(-1)

    def cost_value(self, x: npt.ArrayLike) -> float:
        """Cost at ``x``."""
        return float(self._function("f")(np.asarray(x, dtype=float)))

    def com(self, q: npt.ArrayLike) -> np.ndarray:
        """CoM (3,) [m] at configuration ``q``."""
        q_ = np.asarray(q, dtype=float)
        return np.asarray(self._function("com")(q_)).reshape(3)

    def candidate_distances(self, q: npt.ArrayLike) -> np.ndarray:
        """Capsule distances [m] of :attr:`collision_candidates` at ``q``."""
        if not self.collision_candidates:
            return np.zeros(0)
        if "candidates" not in self._functions:
            kin = symbolic_kinematics(self.robot.model)
            capsules = fit_capsules(self.robot)
            expr = ca.vertcat(
                *[
                    capsule_distance_sx(kin, capsules[a], capsules[b])
                    for a, b in self.collision_candidates
                ]
            )
            self._functions["candidates"] = ca.Function(
                "candidates", [kin.q], [expr]
            )
        return np.asarray(self._functions["candidates"](q)).reshape(-1)

    def with_collision_pairs(
        self, pairs: Sequence[tuple[int, int]]
    ) -> PostureProblem:
        """The same problem with more capsule pairs constrained.

        Args:
            pairs: Capsule index pairs to add (already constrained ones are
                ignored).

        Returns:
            A new problem (the solver cache is not shared).
        """
        present = set(self.collision_pairs)
        new = [p for p in pairs if p not in present]
        if not new:
            return self
        kin = symbolic_kinematics(self.robot.model)
        capsules = fit_capsules(self.robot)
        expr = ca.vertcat(
            *[
                capsule_distance_sx(kin, capsules[a], capsules[b])
                for a, b in new
            ]
        )
        start = int(self.constraints.numel())
        return replace(
            self,
            constraints=ca.vertcat(self.constraints, expr),
            lbg=_frozen(
                np.concatenate(
                    [self.lbg, np.full(len(new), self.collision_margin)]
                )
            ),
            ubg=_frozen(np.concatenate([self.ubg, np.full(len(new), np.inf)])),
            groups=self.groups + (("collision", start, start + len(new)),),
            collision_pairs=self.collision_pairs + tuple(new),
            _functions={},
        )

    def violations(self, x: npt.ArrayLike) -> dict[str, float]:
        """Largest violation of each constraint group at ``x``.

        Values are in the NLP's scaled units (see the module docstring).
        ``joint limit`` is the largest bound violation of ``q``.

        Args:
            x: Decision vector (nx,).

        Returns:
            Group name to its largest violation (>= 0).
        """
        x = np.asarray(x, dtype=float).reshape(-1)
        values = self.constraint_values(x)
        excess = np.maximum(
            np.maximum(self.lbg - values, values - self.ubg), 0.0
        )
        result: dict[str, float] = {}
        for name, start, stop in self.groups:
            value = float(np.max(excess[start:stop], initial=0.0))
            result[name] = max(value, result.get(name, 0.0))
        bounds = np.maximum(np.maximum(self.lbx - x, x - self.ubx), 0.0)
        result["joint limit"] = float(np.max(bounds, initial=0.0))
        return result


def _frozen(array: np.ndarray) -> np.ndarray:
    """Mark an array read-only and return it."""
    array.setflags(write=False)
    return array


def _vee_antisymmetric(E: ca.SX) -> ca.SX:
    """Vee of :math:`(E - E^T)/2` (zero iff E is symmetric)."""
    return 0.5 * ca.vertcat(
        E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]
    )


def _friction_rows(
    phi: ca.SX,
    rotation: np.ndarray,
    friction: float,
    cone: str,
    sides: int,
) -> ca.SX:
    """Friction constraints (all >= 0) of one scaled force.

    Args:
        phi: Scaled force (3, 1).
        rotation: Target rotation; its columns are (t1, t2, n).
        friction: Coefficient :math:`\\mu` [-].
        cone: ``"pyramid"`` or ``"circular"``.
        sides: Number of pyramid sides.

    Returns:
        Column of expressions that must be >= 0.
    """
    t1, t2, n = (ca.DM(rotation[:, k]) for k in range(3))
    normal = ca.dot(n, phi)
    if cone == "circular":
        tangential = ca.vertcat(ca.dot(t1, phi), ca.dot(t2, phi))
        return ca.vertcat(
            normal, friction**2 * normal**2 - ca.sumsqr(tangential)
        )
    radius = friction * math.cos(math.pi / sides)
    rows = [normal]
    for k in range(sides):
        angle = 2 * math.pi * k / sides
        a = math.cos(angle) * t1 + math.sin(angle) * t2
        rows.append(radius * normal - ca.dot(a, phi))
    return ca.vertcat(*rows)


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


def _ground_capsules(
    robot: RobotModel, targets: Sequence[ContactTarget]
) -> list[int]:
    """Capsules subject to the ground constraint.

    Excludes capsules on contact links and their descendants (the
    gripper fingers beyond a hand contact, the sole beyond the ankle).

    Args:
        robot: The robot.
        targets: Contact targets.

    Returns:
        Indices into ``fit_capsules(robot)``.
    """
    model = robot.model
    excluded: set[int] = set()
    for target in targets:
        frame_id = model.getFrameId(target.surface.frame)
        root = model.frames[frame_id].parentJoint
        for joint in range(1, model.njoints):
            ancestor = joint
            while ancestor > 0 and ancestor != root:
                ancestor = model.parents[ancestor]
            if ancestor == root:
                excluded.add(joint)
    return [
        k
        for k, capsule in enumerate(fit_capsules(robot))
        if capsule.parent_joint not in excluded
    ]


def _collision_pairs(
    robot: RobotModel,
    q_reference: np.ndarray,
    margin: float,
    pairs: Sequence[tuple[int, int]] | None,
    activation: float | None,
) -> tuple[
    list[tuple[int, int]],
    list[tuple[int, int]],
    list[tuple[int, int]],
    ca.SX,
    np.ndarray,
]:
    """Capsule pairs to constrain, and their distance expressions.

    Pairs on the same joint (constant distance) are skipped. Pairs closer
    than ``margin`` at the reference posture (conservative capsules
    overlap there although the real geometry does not) are *relaxed*:
    constrained not to get closer than at the reference.

    Args:
        robot: The robot.
        q_reference: Reference configuration (nq,).
        margin: Minimum distance [m].
        pairs: Candidate pairs; default all of ``capsule_pairs(robot)``.
        activation: Only pairs closer than this at the reference [m] are
            constrained (None: all kept pairs).

    Returns:
        Kept pairs (candidates), relaxed pairs, constrained pairs, the
        constrained distances (SX column) and their lower bounds [m]
        (``margin``, or the reference distance for relaxed pairs).
    """
    kin = symbolic_kinematics(robot.model)
    capsules = fit_capsules(robot)
    candidates = [
        (a, b)
        for a, b in (capsule_pairs(robot) if pairs is None else pairs)
        if capsules[a].parent_joint != capsules[b].parent_joint
    ]
    expressions = [
        capsule_distance_sx(kin, capsules[a], capsules[b])
        for a, b in candidates
    ]
    if not expressions:
        return [], [], [], ca.SX(0, 1), np.zeros(0)
    distances = ca.vertcat(*expressions)
    values = np.asarray(
        ca.Function("d", [kin.q], [distances])(q_reference)
    ).reshape(-1)
    kept = [p for p, d in zip(candidates, values) if d >= margin]
    dropped = [p for p, d in zip(candidates, values) if d < margin]
    limit = np.inf if activation is None else activation
    active = [
        i for i, d in enumerate(values) if margin <= d < max(limit, margin)
    ]
    # Conservative capsules of some neighbouring links (thighs, hips)
    # already overlap at the reference posture although the real geometry
    # does not: these pairs may not get closer than they are there.
    relaxed = [i for i, d in enumerate(values) if d < margin]
    rows = [expressions[i] for i in active + relaxed]
    constrained = [candidates[i] for i in active + relaxed]
    bounds = np.concatenate(
        [np.full(len(active), margin), values[relaxed] - RELAXED_SLACK]
    )
    logger.info(
        "collision pairs: %d kept (%d constrained at first), %d relaxed "
        "(capsules closer than %.3f m at the reference posture: kept no "
        "closer than there), %d on a single joint skipped",
        len(kept),
        len(constrained),
        len(dropped),
        margin,
        len(capsule_pairs(robot) if pairs is None else pairs)
        - len(candidates),
    )
    return (
        kept,
        dropped,
        constrained,
        ca.vertcat(*rows) if rows else ca.SX(0, 1),
        bounds,
    )


def build_posture_problem(
    robot: RobotModel,
    targets: Sequence[ContactTarget],
    *,
    accelerations: AccelerationSet | None = None,
    formulation: Formulation = "region",
    com_region: ComRegion | None = None,
    reference: npt.ArrayLike | str = "half_sitting",
    gravity: npt.ArrayLike = STANDARD_GRAVITY,
    collisions: bool = False,
    collision_margin: float = DEFAULT_COLLISION_MARGIN,
    collision_pairs: Sequence[tuple[int, int]] | None = None,
    collision_activation: float | None = DEFAULT_COLLISION_ACTIVATION,
    ground: bool = True,
    ground_height: float = 0.0,
    ground_margin: float = 0.0,
    weights: CostWeights | None = None,
    friction_cone: FrictionCone = "pyramid",
    cone_sides: int = DEFAULT_CONE_SIDES,
    torque_ratio: float = 1.0,
    region_tol: float | None = None,
    com_ball: ComBall | None = None,
    force_limit: float | None = None,
) -> PostureProblem:
    """Build the posture NLP (no solver is created here).

    Args:
        robot: The robot (``robots.load_robot``).
        targets: Contact targets (at least one).
        accelerations: The set G for a robust posture; None for a static
            posture.
        formulation: ``"region"`` (:math:`H c(q) \\le b` from
            :mod:`robust_region`) or ``"direct"`` (one force set per
            :math:`g_k`, paper eq. 38; static postures then have no CoM
            constraint beyond whole-body equilibrium).
        com_region: Precomputed region for ``"region"`` (else computed
            from the targets: the static polygon's prism, or the robust
            polyhedron of ``accelerations``).
        reference: Reference configuration (nq,) or posture name; it is
            translated horizontally under the contacts (see
            :func:`shifted_reference`).
        gravity: Gravity (3,) [m/s^2].
        collisions: Add capsule self-collision constraints.
        collision_margin: Minimum capsule distance [m].
        collision_pairs: Candidate capsule index pairs (default: the
            robot's SRDF-filtered pairs).
        collision_activation: Pairs farther than this at the reference
            posture [m] are only checked at the solution (and added by
            :func:`~posegen.solve.solve_posture` if violated); None
            constrains all pairs from the start.
        ground: Keep non-contact capsules above the ground plane.
        ground_height: Height of the ground plane [m].
        ground_margin: Clearance above the ground [m].
        weights: Cost weights.
        friction_cone: ``"pyramid"`` or ``"circular"``.
        cone_sides: Number of pyramid sides (>= 4).
        torque_ratio: Fraction of the effort limits allowed [-].
        region_tol: Relative gap of the region projection (default: 1e-3
            for polygons, 1e-2 for polyhedra).
        com_ball: CoM bounding ball of the region's stance (section II-B
            safeguard; needed by bilateral contacts without a force
            limit). Kept by the problem for the metrics.
        force_limit: Per-component force bound [N] of the region's
            stance (section II-B safeguard).

    Returns:
        The problem.

    Raises:
        InvalidInputError: On malformed arguments.
    """
    if not targets:
        raise InvalidInputError("targets", targets, "at least one contact")
    if formulation not in ("region", "direct"):
        raise InvalidInputError(
            "formulation", formulation, "expected 'region' or 'direct'"
        )
    if friction_cone not in ("pyramid", "circular"):
        raise InvalidInputError(
            "friction_cone", friction_cone, "expected 'pyramid' or 'circular'"
        )
    if int(cone_sides) != cone_sides or cone_sides < 4:
        raise InvalidInputError("cone_sides", cone_sides, "expected >= 4")
    if not 0 < torque_ratio <= 1:
        raise InvalidInputError("torque_ratio", torque_ratio, "in (0, 1]")
    if collision_margin < 0:
        raise InvalidInputError("collision_margin", collision_margin, ">= 0")
    weights = CostWeights() if weights is None else weights
    targets = tuple(targets)
    model = robot.model
    kin = symbolic_kinematics(model)
    g = np.asarray(gravity, dtype=float).reshape(3)
    g_norm = float(np.linalg.norm(g))
    mass = kin.mass
    weight = mass * g_norm
    if isinstance(reference, str):
        q_reference = robot.reference_posture(reference)
    else:
        q_reference = np.asarray(reference, dtype=float).reshape(-1)
        if q_reference.shape != (model.nq,):
            raise InvalidInputError(
                "reference", reference, f"expected {model.nq} entries"
            )
    q_ref = shifted_reference(robot, targets, q_reference)

    friction_scale = (
        math.cos(math.pi / cone_sides) if friction_cone == "pyramid" else 1.0
    )
    stance = contact_stance(
        targets,
        mass,
        g,
        friction_scale,
        com_ball=com_ball,
        force_limit=force_limit,
    )
    robust = accelerations is not None
    if formulation == "region" and com_region is None:
        if robust:
            assert accelerations is not None
            com_region = robust_com_region(
                stance,
                accelerations,
                **({} if region_tol is None else {"tol": region_tol}),
            )
        else:
            com_region = static_com_region(
                stance, **({} if region_tol is None else {"tol": region_tol})
            )
    if formulation == "direct":
        com_region = None

    # Variables ------------------------------------------------------------
    q = kin.q
    point_frames: list[tuple[str, np.ndarray]] = []
    for target in targets:
        for local in target.local_points:
            point_frames.append((target.surface.frame, local))
    n_points = len(point_frames)
    force_scale = weight / n_points
    phi = ca.SX.sym("phi", 3 * n_points)
    n_sets = (
        len(accelerations.accelerations)
        if robust and formulation == "direct" and accelerations is not None
        else 0
    )
    phis = [ca.SX.sym(f"phi_{k}", 3 * n_points) for k in range(n_sets)]
    x = ca.vertcat(q, phi, *phis)

    rows: list[tuple[str, ca.SX, np.ndarray, np.ndarray]] = []

    def add(name: str, expr: ca.SX, lb: npt.ArrayLike, ub: npt.ArrayLike):
        """Append a block of constraints ``lb <= expr <= ub``."""
        size = int(expr.numel())
        if size == 0:
            return
        rows.append(
            (
                name,
                expr,
                np.broadcast_to(np.asarray(lb, float), (size,)).copy(),
                np.broadcast_to(np.asarray(ub, float), (size,)).copy(),
            )
        )

    # Built from kin.q, an SX symbol, so the result is SX.
    config = cast(ca.SX, kin.configuration_constraints())
    add("configuration", config, 0.0, 0.0)

    contact_rows = []
    for target in targets:
        R, p = kin.frame_placement(target.surface.frame, target.surface.offset)
        contact_rows.append(p - ca.DM(target.placement.translation))
        if target.surface.kind == "surface":
            E = ca.DM(target.placement.rotation).T @ R
            contact_rows.append(_vee_antisymmetric(E))
    add("contact", ca.vertcat(*contact_rows), 0.0, 0.0)

    tau = kin.static_torques(point_frames, force_scale * phi, g)
    add("equilibrium", tau[:6] / weight, 0.0, 0.0)
    effort = np.asarray(robot.effort_limits, dtype=float)
    rows_torque = [
        j
        for j in range(6, model.nv)
        if robot.actuated[j] and np.isfinite(effort[j]) and effort[j] > 0
    ]
    if rows_torque:
        torque = ca.vertcat(*[tau[j] / effort[j] for j in rows_torque])
        add("torque", torque, -torque_ratio, torque_ratio)

    friction_rows = []
    for force_set in [phi, *phis]:
        index = 0
        for target in targets:
            for _ in range(len(target.surface.points)):
                friction_rows.append(
                    _friction_rows(
                        force_set[3 * index : 3 * index + 3],
                        target.placement.rotation,
                        target.friction,
                        friction_cone,
                        cone_sides,
                    )
                )
                index += 1
    add("friction", ca.vertcat(*friction_rows), 0.0, np.inf)

    kept: list[tuple[int, int]] = []
    dropped: list[tuple[int, int]] = []
    constrained: list[tuple[int, int]] = []
    if collisions:
        kept, dropped, constrained, distances, bounds = _collision_pairs(
            robot,
            q_ref,
            collision_margin,
            collision_pairs,
            collision_activation,
        )
        add("collision", distances, bounds, np.inf)
    if ground:
        capsules = fit_capsules(robot)
        clearances = [
            capsule_ground_clearances_sx(kin, capsules[k], ground_height)
            for k in _ground_capsules(robot, targets)
        ]
        if clearances:
            add("ground", ca.vertcat(*clearances), ground_margin, np.inf)

    com = kin.com()
    if com_region is not None:
        H = ca.DM(com_region.H)
        add("com region", H @ com - ca.DM(com_region.b), -np.inf, 0.0)
    if n_sets:
        assert accelerations is not None
        world_points = np.concatenate([t.world_points for t in targets])
        robust_rows = []
        for k, g_k in enumerate(np.asarray(accelerations.accelerations)):
            forces = ca.reshape(force_scale * phis[k], 3, n_points)
            total = ca.sum2(forces) + mass * ca.DM(g_k)
            moment = mass * ca.cross(com, ca.DM(g_k))
            for i in range(n_points):
                moment += ca.cross(ca.DM(world_points[i]), forces[:, i])
            robust_rows.append(ca.vertcat(total, moment) / weight)
        add("robust equilibrium", ca.vertcat(*robust_rows), 0.0, 0.0)

    # Cost -----------------------------------------------------------------
    q_ref_dm = ca.DM(q_ref)
    error = q - q_ref_dm
    cost = (
        weights.base_position * ca.sumsqr(error[:3])
        + weights.base_orientation * ca.sumsqr(error[3:7])
        + weights.joints * ca.sumsqr(error[7:])
        + weights.forces / n_points * ca.sumsqr(ca.vertcat(phi, *phis))
    )

    groups = []
    start = 0
    for name, expr, _, _ in rows:
        stop = start + int(expr.numel())
        groups.append((name, start, stop))
        start = stop
    constraints = ca.vertcat(*[r[1] for r in rows])
    lbg = np.concatenate([r[2] for r in rows])
    ubg = np.concatenate([r[3] for r in rows])
    nx = int(x.numel())
    lbx = np.full(nx, -np.inf)
    ubx = np.full(nx, np.inf)
    lower = np.asarray(robot.lower_limits, dtype=float)
    upper = np.asarray(robot.upper_limits, dtype=float)
    # The free-flyer's limits are meaningless (infinite or huge): bound the
    # joints only; the quaternion is held by its norm constraint.
    lbx[7 : model.nq] = lower[7:]
    ubx[7 : model.nq] = upper[7:]
    for array in (lbg, ubg, lbx, ubx, q_ref):
        array.setflags(write=False)
    return PostureProblem(
        robot=robot,
        targets=targets,
        formulation=formulation,
        robust=robust,
        accelerations=accelerations,
        com_region=com_region,
        stance=stance,
        gravity=g,
        mass=mass,
        force_scale=force_scale,
        reference=q_ref,
        x=x,
        cost=cost,
        constraints=constraints,
        lbg=lbg,
        ubg=ubg,
        lbx=lbx,
        ubx=ubx,
        groups=tuple(groups),
        point_frames=tuple(point_frames),
        n_points=n_points,
        n_force_sets=n_sets,
        collision_pairs=tuple(constrained),
        collision_candidates=tuple(kept),
        dropped_pairs=tuple(dropped),
        collision_margin=float(collision_margin),
        friction_cone=friction_cone,
        cone_sides=int(cone_sides),
    )
