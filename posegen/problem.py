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
    Each surface frame at its target, by the target's kind: position of
    the surface origin (3 rows, [m]) for all; ``"fixed"``: orientation,
    the vee of the antisymmetric part of :math:`R_t^T R(q)` (3 rows,
    [-]) and :math:`\operatorname{tr}(R_t^T R(q)) \ge 1` (the vee also
    vanishes at a half-turn); ``"normal"``: the surface z axis
    :math:`z(q)` along the target normal, :math:`t_1^T z = t_2^T z = 0`
    and :math:`n^T z \ge 0` (the yaw about the normal is free);
    ``"point"``: nothing more.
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
``environment``
    Every capsule at least ``environment_margin`` from every obstacle of
    the :class:`~posegen.environment.Environment` (default: a floor under
    the lowest contact point and a support patch under each contact),
    except a contact link from the obstacles supporting its contact. A
    half-space gives the two end-sphere clearances (exact); a box or a bar
    gives a separating plane :math:`(w, \beta)`, four more variables
    (see :func:`posegen.collision.separating_plane_rows_sx`). Only pairs
    closer than ``environment_activation`` at the start are constrained;
    the others are checked at the solution and added if needed.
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

from robots import ContactSurface, RobotModel
from robust_region.accelerations import AccelerationSet
from robust_region.contacts import Contact
from robust_region.stance import ComBall, Stance

from .bodies import (
    COLLISION_GEOMETRIES,
    BodySet,
    CollisionGeometry,
    body_set,
)
from .environment import (
    Bar,
    Box,
    Environment,
    HalfSpace,
    Obstacle,
    default_environment,
    supporting_obstacles,
)
from .exceptions import InvalidInputError
from .kinematics import (
    STANDARD_GRAVITY,
    SymbolicKinematics,
    configuration_names,
    symbolic_kinematics,
    velocity_names,
)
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
    "environment",
    "com region",
    "robust equilibrium",
)

#: Default minimum distance between capsules [m].
DEFAULT_COLLISION_MARGIN: float = 0.01

#: Default activation distance of capsule pairs [m]: only pairs closer
#: than this at the reference posture enter the NLP at first; the others
#: are checked at the solution and added if needed (see
#: :func:`posegen.solve.solve_posture`).
DEFAULT_COLLISION_ACTIVATION: float = 0.04

#: Default activation distance of capsule-obstacle pairs [m] (see
#: :data:`DEFAULT_COLLISION_ACTIVATION`).
DEFAULT_ENVIRONMENT_ACTIVATION: float = 0.1

#: Pairs closer than the margin plus this at the reference posture [m]
#: are relaxed (see :func:`_collision_pairs`).
RELAXED_BAND: float = 0.002

#: Polytope pairs closer than this at the reference posture [m] are not
#: constrained (a separating plane would be active there); the mesh check
#: of the returned posture still covers them.
PLANE_RELAX_MIN: float = 0.004

#: Smallest distance [m] a separating plane certifies (see
#: :func:`pair_rows`).
PLANE_MIN_MARGIN: float = 1e-3

#: Links below a contact link within this distance [m] of the contact
#: (all of their hull at the reference posture), e.g. a gripper's
#: fingers beyond its palm, share the contact link's exemption from the
#: obstacles supporting the contact; farther ones (a foot below a knee
#: contact) do not.
CONTACT_NEIGHBOURHOOD: float = 0.15

#: Default collision bodies of the NLP (see :mod:`posegen.bodies`).
#: Chosen by measurement on the witness suite (30 scenarios, seed 1, 2
#: cores, all fixes of this version): polytopes solved and verified 30/30
#: static and 25/25 robust postures (median IPOPT time 0.27 s / 0.36 s);
#: capsules 24/30 and 19/25 (0.11 s / 0.16 s), failing where their
#: 20-60 mm excess over flat link faces (talos shin, thigh, pelvis) made
#: witness postures infeasible.
DEFAULT_COLLISION_GEOMETRY: CollisionGeometry = "polytopes"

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

    The base orientation weighs about 30 times a joint: a posture
    generator is expected to keep the torso upright and move the limbs
    (talos with a foot on a 20 cm step: torso 0.06-0.10 rad from upright
    with these weights, 0.39 rad with equal weights; lighter joints, 0.1,
    made g1's robust step scenario hit IPOPT's iteration limit).

    Attributes:
        base_position: On the squared base position error, [1] / [m]^2.
        base_orientation: On the squared quaternion error, [1] / [-].
        joints: On the squared joint errors, [1] / [rad]^2.
        forces: On the mean squared scaled force, [1] / [-].
    """

    base_position: float = 0.1
    base_orientation: float = 10.0
    joints: float = 0.3
    forces: float = 1e-3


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
            ``"fixed"`` for planar surfaces, ``"point"`` for point
            surfaces.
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
        One point contact per contact point, at its target.
    """
    contacts = []
    for target in targets:
        for k, point in enumerate(target.region_points):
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
        labels: One label per constraint row (what and where, e.g.
            ``"left_foot position z"`` or ``"leg_left_4_link_0#1 / floor
            end a"``).
        point_frames: ``(frame, local point (3,))`` of each contact point.
        n_points: Number of contact points.
        n_force_sets: Extra force sets (K in direct mode, else 0).
        collision_pairs: Capsule index pairs constrained in the NLP.
        collision_candidates: All capsule pairs that must stay apart
            (constrained or only checked at the solution).
        dropped_pairs: Relaxed pairs (closer than the margin at the
            reference posture, kept no closer than there).
        collision_margin: Minimum capsule distance [m].
        environment: The obstacles every link avoids.
        environment_margin: Minimum capsule-obstacle distance [m].
        environment_pairs: ``(capsule, obstacle)`` index pairs constrained
            in the NLP.
        environment_candidates: All ``(capsule, obstacle)`` pairs that
            must stay apart (a contact link is exempt from the obstacles
            that support its contact).
        separating: The pairs with a separating plane :math:`(w, \\beta)`,
            in the order of their variables at the end of ``x``:
            ``("environment", body, obstacle)`` (box and bar obstacles)
            and ``("collision", body, body)`` (polytope bodies).
        collision_geometry: ``"capsules"`` or ``"polytopes"`` (see
            :mod:`posegen.bodies`).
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
    labels: tuple[str, ...]
    point_frames: tuple[tuple[str, np.ndarray], ...]
    n_points: int
    n_force_sets: int
    collision_pairs: tuple[tuple[int, int], ...]
    collision_candidates: tuple[tuple[int, int], ...]
    dropped_pairs: tuple[tuple[int, int], ...]
    collision_margin: float
    environment: Environment
    environment_margin: float
    environment_pairs: tuple[tuple[int, int], ...]
    environment_candidates: tuple[tuple[int, int], ...]
    separating: tuple[tuple[str, int, int], ...]
    collision_geometry: str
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

    @property
    def bodies(self) -> BodySet:
        """The collision bodies (capsules or polytopes)."""
        return body_set(self.robot, self.collision_geometry)

    @property
    def n_base_variables(self) -> int:
        """Size of ``(q, forces)``, before the separating planes."""
        return self.nq + 3 * self.n_points * (1 + self.n_force_sets)

    def _function(self, name: str) -> ca.Function:
        """Compiled ``ca.Function`` of ``x`` (cached)."""
        if name not in self._functions:
            if name == "com":
                kin = symbolic_kinematics(self.robot.model)
                self._functions[name] = ca.Function(
                    "com", [kin.q], [kin.com()]
                )
            else:
                expr = {"g": self.constraints, "f": self.cost}[name]
                self._functions[name] = ca.Function(name, [self.x], [expr])
        return self._functions[name]

    def initial_guess(
        self,
        q0: npt.ArrayLike | None = None,
        x_previous: npt.ArrayLike | None = None,
    ) -> np.ndarray:
        """Decision vector to warm-start from.

        Args:
            q0: Configuration (nq,); default :attr:`reference`.
            x_previous: A decision vector of this problem or of the
                problem it was extended from (its forces and separating
                planes are reused; new planes are initialised at ``q0``).

        Returns:
            ``x0``: forces along the normals, each point carrying an equal
            share of the weight (unless reused), and each separating plane
            through the obstacle's closest point to its capsule, normal to
            the segment between the closest points.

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
        planes = self._initial_planes(q)
        x0 = np.concatenate([q] + [phi] * (1 + self.n_force_sets) + [planes])
        if x_previous is not None:
            previous = np.asarray(x_previous, dtype=float).reshape(-1)
            start = self.nq
            stop = min(len(previous), len(x0))
            x0[start:stop] = previous[start:stop]
        return x0

    def _initial_planes(self, q: np.ndarray) -> np.ndarray:
        """Separating planes ``(w, beta)`` of :attr:`separating` at ``q``."""
        return initial_planes(
            self.bodies, self.environment, self.separating, q
        )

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
        extra = self.force_scale * x[self.nq + size : self.n_base_variables]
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
        """Body distances [m] of :attr:`collision_candidates` at ``q``.

        Numeric (:mod:`posegen.bodies`), independent of the NLP's
        expressions.
        """
        bodies = self.bodies
        world = bodies.world(np.asarray(q, dtype=float))
        return bodies.self_distances(world, self.collision_candidates)

    def environment_distances(self, q: npt.ArrayLike) -> np.ndarray:
        """Body-obstacle distances [m] of :attr:`environment_candidates`.

        Numeric (:mod:`posegen.bodies`), exact for the bodies.
        """
        bodies = self.bodies
        world = bodies.world(np.asarray(q, dtype=float))
        return bodies.obstacle_distances(
            world, self.environment.obstacles, self.environment_candidates
        )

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
        return self.with_active_pairs(pairs, ())

    def with_active_pairs(
        self,
        collision_pairs: Sequence[tuple[int, int]],
        environment_pairs: Sequence[tuple[int, int]],
    ) -> PostureProblem:
        """The same problem with more pairs constrained.

        Args:
            collision_pairs: Capsule index pairs to add.
            environment_pairs: ``(capsule, obstacle)`` pairs to add.
            Pairs already constrained are ignored.

        Returns:
            A new problem (the solver cache is not shared); new separating
            planes are appended to ``x``.
        """
        present = set(self.collision_pairs)
        new_self = [p for p in collision_pairs if p not in present]
        present_env = set(self.environment_pairs)
        new_env = [p for p in environment_pairs if p not in present_env]
        if not new_self and not new_env:
            return self
        kin = symbolic_kinematics(self.robot.model)
        block = _RowBlock()
        variables, separating = pair_rows(
            block,
            kin,
            self.bodies,
            [(a, b, self.collision_margin) for a, b in new_self],
            self.environment,
            new_env,
            self.environment_margin,
        )
        start = int(self.constraints.numel())
        expr, lbg, ubg, groups, labels = block.assemble(start)
        extra = ca.vertcat(*variables) if variables else ca.SX(0, 1)
        n_extra = int(extra.numel())
        return replace(
            self,
            x=ca.vertcat(self.x, extra),
            constraints=ca.vertcat(self.constraints, expr),
            lbg=_frozen(np.concatenate([self.lbg, lbg])),
            ubg=_frozen(np.concatenate([self.ubg, ubg])),
            lbx=_frozen(np.concatenate([self.lbx, _plane_lower(n_extra)])),
            ubx=_frozen(np.concatenate([self.ubx, -_plane_lower(n_extra)])),
            groups=self.groups + groups,
            labels=self.labels + labels,
            collision_pairs=self.collision_pairs + tuple(new_self),
            environment_pairs=self.environment_pairs + tuple(new_env),
            separating=self.separating + tuple(separating),
            _functions={},
        )

    def excess(self, x: npt.ArrayLike) -> np.ndarray:
        """Violation (>= 0) of each constraint row at ``x`` (NLP units)."""
        values = self.constraint_values(x)
        return np.maximum(
            np.maximum(self.lbg - values, values - self.ubg), 0.0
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
        excess = self.excess(x)
        result: dict[str, float] = {}
        for name, start, stop in self.groups:
            value = float(np.max(excess[start:stop], initial=0.0))
            result[name] = max(value, result.get(name, 0.0))
        bounds = np.maximum(np.maximum(self.lbx - x, x - self.ubx), 0.0)
        result["joint limit"] = float(np.max(bounds, initial=0.0))
        return result

    def violation_details(
        self, x: npt.ArrayLike, tol: float = 0.0
    ) -> list[tuple[str, float, str]]:
        """Every group violated at ``x``: its largest violation and where.

        Args:
            x: Decision vector (nx,).
            tol: Violations at or below this are ignored (NLP units).

        Returns:
            ``(group, largest violation, label of the worst row)``, worst
            group first.
        """
        x = np.asarray(x, dtype=float).reshape(-1)
        excess = self.excess(x)
        worst: dict[str, tuple[float, str]] = {}
        for name, start, stop in self.groups:
            if stop <= start:
                continue
            k = start + int(np.argmax(excess[start:stop]))
            if excess[k] > worst.get(name, (-1.0, ""))[0]:
                worst[name] = (float(excess[k]), self.labels[k])
        bounds = np.maximum(np.maximum(self.lbx - x, x - self.ubx), 0.0)
        if len(bounds):
            k = int(np.argmax(bounds))
            worst["joint limit"] = (float(bounds[k]), self._variable_label(k))
        details = [
            (name, value, where)
            for name, (value, where) in worst.items()
            if value > tol
        ]
        return sorted(details, key=lambda item: -item[1])

    def _variable_label(self, index: int) -> str:
        """Name of decision variable ``index`` (joint name for q)."""
        if index < self.nq:
            return configuration_names(self.robot.model)[index]
        return f"x[{index}]"


def _obstacle_centre(obstacle: Obstacle) -> np.ndarray:
    """A point inside an obstacle [m]."""
    if isinstance(obstacle, Box):
        return np.array(obstacle.center)
    if isinstance(obstacle, Bar):
        return 0.5 * (obstacle.a + obstacle.b)
    return np.array(obstacle.point) - obstacle.normal


def _plane_lower(size: int) -> np.ndarray:
    """Lower bounds of separating-plane variables (``w`` in [-1, 1])."""
    bounds = np.full(size, -1.0)
    bounds[3::4] = -np.inf
    return bounds


class _RowBlock:
    """Constraint rows ``lb <= expr <= ub`` by group, with row labels."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, ca.SX, np.ndarray, np.ndarray]] = []
        self.labels: list[str] = []

    def add(
        self,
        name: str,
        expr: ca.SX,
        lb: npt.ArrayLike,
        ub: npt.ArrayLike,
        labels: Sequence[str],
    ) -> None:
        """Append a block (empty blocks are skipped)."""
        size = int(expr.numel())
        if size == 0:
            return
        if len(labels) != size:
            raise AssertionError(f"{name}: {len(labels)} labels, {size} rows")
        self.rows.append(
            (
                name,
                expr,
                np.broadcast_to(np.asarray(lb, float), (size,)).copy(),
                np.broadcast_to(np.asarray(ub, float), (size,)).copy(),
            )
        )
        self.labels.extend(labels)

    def assemble(
        self, start: int = 0
    ) -> tuple[
        ca.SX,
        np.ndarray,
        np.ndarray,
        tuple[tuple[str, int, int], ...],
        tuple[str, ...],
    ]:
        """Stack the rows: expression, bounds, group slices, labels."""
        groups = []
        for name, expr, _, _ in self.rows:
            stop = start + int(expr.numel())
            groups.append((name, start, stop))
            start = stop
        if not self.rows:
            return (
                ca.SX(0, 1),
                np.zeros(0),
                np.zeros(0),
                (),
                (),
            )
        return (
            ca.vertcat(*[r[1] for r in self.rows]),
            np.concatenate([r[2] for r in self.rows]),
            np.concatenate([r[3] for r in self.rows]),
            tuple(groups),
            tuple(self.labels),
        )


def pair_rows(
    block: _RowBlock,
    kin: SymbolicKinematics,
    bodies: BodySet,
    self_pairs: Sequence[tuple[int, int, float]],
    environment: Environment,
    environment_pairs: Sequence[tuple[int, int]],
    environment_margin: float,
) -> tuple[list[ca.SX], list[tuple[str, int, int]]]:
    """Add the ``collision`` and ``environment`` rows of body pairs.

    Args:
        block: Rows to append to.
        kin: Symbolic kinematics.
        bodies: The collision bodies.
        self_pairs: ``(a, b, minimum distance [m])`` body pairs.
        environment: The obstacles.
        environment_pairs: ``(body, obstacle)`` pairs.
        environment_margin: Minimum body-obstacle distance [m].

    Returns:
        The new separating-plane variables (one (4, 1) SX each) and their
        ``(group, a, b)`` pairs.
    """
    variables: list[ca.SX] = []
    separating: list[tuple[str, int, int]] = []

    def plane(group: str, a: int, b: int) -> ca.SX:
        variable = ca.SX.sym(f"plane_{group[0]}{a}_{b}", 4)
        variables.append(variable)
        separating.append((group, a, b))
        return variable

    # A separating plane needs a positive margin: with 0, w = 0 would
    # satisfy its rows whatever the bodies do.
    plane_margin = max(environment_margin, PLANE_MIN_MARGIN)
    for a, b, margin in self_pairs:
        needs_plane = bodies.self_needs_plane()
        rows = bodies.self_rows(
            kin,
            a,
            b,
            max(margin, PLANE_MIN_MARGIN) if needs_plane else margin,
            plane("collision", a, b) if needs_plane else None,
        )
        block.add("collision", rows.expr, rows.lower, np.inf, rows.labels)
    for k, o in environment_pairs:
        obstacle = environment.obstacles[o]
        needs_plane = not isinstance(obstacle, HalfSpace)
        rows = bodies.obstacle_rows(
            kin,
            k,
            obstacle,
            plane_margin if needs_plane else environment_margin,
            plane("environment", k, o) if needs_plane else None,
        )
        block.add("environment", rows.expr, rows.lower, np.inf, rows.labels)
    return variables, separating


def initial_planes(
    bodies: BodySet,
    environment: Environment,
    separating: Sequence[tuple[str, int, int]],
    q: np.ndarray,
) -> np.ndarray:
    """Separating planes ``(w, beta)`` at ``q``, stacked (4 n,).

    Each plane is normal to the segment between the two closest points
    and passes through the second body's (or the obstacle's) closest
    point; for overlapping bodies, the normal points from the second
    body's centre to the first's.
    """
    if not separating:
        return np.zeros(0)
    world = bodies.world(q)
    planes = []
    for group, a, b in separating:
        if group == "environment":
            obstacle = environment.obstacles[b]
            p1, p2 = bodies.obstacle_closest(world, a, obstacle)
            centre2 = _obstacle_centre(obstacle)
        else:
            p1, p2 = bodies.self_closest(world, a, b)
            centre2 = p2
        w = p1 - p2
        norm = float(np.linalg.norm(w))
        if norm < 1e-6:  # touching or overlapping: any outward guess
            w = p1 - centre2
            norm = float(np.linalg.norm(w))
        w = w / max(norm, 1e-12)
        beta = (
            float(w @ p2)
            if group == "environment"
            else float(w @ (0.5 * (p1 + p2)))
        )
        planes.append(np.append(w, beta))
    return np.concatenate(planes)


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
    patch (its obstacle is unknown), but it bounds the floor.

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
        patches=[t.kind != "point" for t in targets],
    )


def _descendant_joints(model: pin.Model, root: int) -> set[int]:
    """Joint ``root`` and every joint below it."""
    joints = set()
    for joint in range(1, model.njoints):
        ancestor = joint
        while ancestor > 0 and ancestor != root:
            ancestor = model.parents[ancestor]
        if ancestor == root:
            joints.add(joint)
    return joints


def _contact_neighbourhood(
    robot: RobotModel, target: ContactTarget, root: int
) -> set[int]:
    """The contact link's joint and the nearby joints below it.

    A joint below ``root`` is included when every hull vertex of its
    collision geometry, at the reference posture, lies within
    :data:`CONTACT_NEIGHBOURHOOD` of the contact surface's origin.
    """
    from robots import surface_placement

    from .meshes import hull_world_points

    q = robot.reference_posture()
    origin = surface_placement(robot, target.surface, q).translation
    hulls = hull_world_points(robot, q)
    joints = {root}
    for joint in _descendant_joints(robot.model, root) - {root}:
        near = all(
            np.linalg.norm(points - origin, axis=1).max()
            <= CONTACT_NEIGHBOURHOOD
            for parent, points in hulls
            if parent == joint
        )
        if near:
            joints.add(joint)
    return joints


def environment_candidates(
    robot: RobotModel,
    targets: Sequence[ContactTarget],
    environment: Environment,
    bodies: BodySet | None = None,
) -> list[tuple[int, int]]:
    """``(body, obstacle)`` pairs that must stay apart.

    Every body avoids every obstacle, except that the bodies of a
    contact link (the surface frame's parent joint and the joints below
    it, e.g. the gripper fingers beyond a palm) may touch the obstacles
    that support that contact (:func:`posegen.environment.
    supporting_obstacles`). The returned posture's meshes are checked
    against every obstacle anyway (:mod:`posegen.verify`).

    Args:
        robot: The robot.
        targets: Contact targets.
        environment: The obstacles.
        bodies: The collision bodies (default:
            :data:`DEFAULT_COLLISION_GEOMETRY`).

    Returns:
        Index pairs into ``bodies`` and ``environment.obstacles``.
    """
    if bodies is None:
        bodies = body_set(robot, DEFAULT_COLLISION_GEOMETRY)
    model = robot.model
    exempt: set[tuple[int, int]] = set()
    for target in targets:
        supports = supporting_obstacles(
            environment, target.world_points, target.normal
        )
        root = model.frames[model.getFrameId(target.surface.frame)].parentJoint
        for joint in _contact_neighbourhood(robot, target, root):
            exempt.update((joint, o) for o in supports)
    return [
        (k, o)
        for k in range(len(bodies))
        for o in range(len(environment))
        if (bodies.parent_joint(k), o) not in exempt
    ]


def _collision_pairs(
    bodies: BodySet,
    q_reference: np.ndarray,
    margin: float,
    pairs: Sequence[tuple[int, int]] | None,
    activation: float | None,
) -> tuple[
    list[tuple[int, int]],
    list[tuple[int, int]],
    list[tuple[int, int, float]],
]:
    """Body pairs to constrain, measured numerically at the reference.

    Pairs on the same joint (constant distance) are skipped. Pairs closer
    than ``margin`` at the reference posture (conservative bodies overlap
    there although the real geometry does not: the robot's collision
    pairs exclude hulls that touch at the reference), or within
    :data:`RELAXED_BAND` of it, are *relaxed*: capsules may not get closer
    than there less :data:`RELAXED_SLACK`; polytopes, which need a
    separating plane, keep half the distance they have if it exceeds
    :data:`PLANE_RELAX_MIN` and are otherwise left to the mesh check of
    the result. No constraint is thus active at the reference posture.

    Args:
        bodies: The collision bodies.
        q_reference: Reference configuration (nq,).
        margin: Minimum distance [m].
        pairs: Candidate pairs; default all of ``bodies.self_pairs()``.
        activation: Only pairs closer than this at the reference [m] are
            constrained (None: all kept pairs).

    Returns:
        Kept pairs (candidates), relaxed pairs, and the constrained pairs
        with their minimum distances [m].
    """
    listed = bodies.self_pairs() if pairs is None else pairs
    candidates = [
        (a, b)
        for a, b in listed
        if bodies.parent_joint(a) != bodies.parent_joint(b)
    ]
    values = bodies.self_distances(bodies.world(q_reference), candidates)
    limit = np.inf if activation is None else max(activation, margin)
    # Pairs within RELAXED_BAND of the margin would be (nearly) active
    # at the robot's own reference posture: relax them too.
    near = margin + RELAXED_BAND
    kept = [p for p, d in zip(candidates, values) if d >= near]
    relaxed = [i for i, d in enumerate(values) if d < near]
    constrained = [
        (*candidates[i], margin)
        for i, d in enumerate(values)
        if near <= d < limit
    ]
    for i in relaxed:
        bound = float(values[i]) - RELAXED_SLACK
        if bodies.self_needs_plane():
            if values[i] <= PLANE_RELAX_MIN:
                continue  # left to the mesh check of the result
            bound = 0.5 * float(values[i])
        constrained.append((*candidates[i], bound))
    logger.info(
        "collision pairs (%s): %d kept (%d constrained at first), %d "
        "relaxed (closer than %.3f m at the reference posture), %d on a "
        "single joint skipped",
        bodies.kind,
        len(kept),
        len(constrained),
        len(relaxed),
        margin,
        len(listed) - len(candidates),
    )
    return kept, [candidates[i] for i in relaxed], constrained


def _contact_rows(
    block: _RowBlock, kin: SymbolicKinematics, targets: Sequence[ContactTarget]
) -> None:
    """Add the ``contact`` rows of every target (see the module doc)."""
    for target in targets:
        name = target.surface.name
        R, p = kin.frame_placement(target.surface.frame, target.surface.offset)
        block.add(
            "contact",
            p - ca.DM(target.placement.translation),
            0.0,
            0.0,
            [f"{name} position {axis}" for axis in "xyz"],
        )
        rotation = np.asarray(target.placement.rotation)
        if target.kind == "fixed":
            E = ca.DM(rotation).T @ R
            block.add(
                "contact",
                _vee_antisymmetric(E),
                0.0,
                0.0,
                [f"{name} orientation {axis}" for axis in "xyz"],
            )
            # The vee of the antisymmetric part also vanishes at a
            # half-turn (E symmetric, trace -1): keep the angle below
            # 90 degrees (trace(E) = 1 + 2 cos(angle) >= 1).
            block.add(
                "contact",
                ca.trace(E) - 1.0,
                0.0,
                np.inf,
                [f"{name} orientation sign"],
            )
        elif target.kind == "normal":
            z = R[:, 2]
            block.add(
                "contact",
                ca.vertcat(
                    ca.dot(ca.DM(rotation[:, 0]), z),
                    ca.dot(ca.DM(rotation[:, 1]), z),
                ),
                0.0,
                0.0,
                [f"{name} normal t1", f"{name} normal t2"],
            )
            block.add(
                "contact",
                ca.dot(ca.DM(rotation[:, 2]), z),
                0.0,
                np.inf,
                [f"{name} normal sign"],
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
    environment: Environment | None = None,
    ground: bool = True,
    environment_margin: float = 0.0,
    environment_activation: float | None = DEFAULT_ENVIRONMENT_ACTIVATION,
    collision_geometry: CollisionGeometry = DEFAULT_COLLISION_GEOMETRY,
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
        environment: The obstacles every link avoids; default
            :func:`posegen.environment.default_environment` of the
            targets (a floor under the lowest contact point and a support
            patch under each contact).
        ground: With the default environment, include its floor.
        environment_margin: Minimum capsule-obstacle distance [m].
        environment_activation: Like ``collision_activation``, for
            body-obstacle pairs [m].
        collision_geometry: The conservative bodies standing for the
            links' meshes: ``"polytopes"`` or ``"capsules"`` (see
            :mod:`posegen.bodies`).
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
    for key, value in (
        ("collision_margin", collision_margin),
        ("environment_margin", environment_margin),
    ):
        if not (math.isfinite(value) and value >= 0):
            raise InvalidInputError(key, value, "expected a finite value >= 0")
    weights = CostWeights() if weights is None else weights
    targets = tuple(targets)
    model = robot.model
    kin = symbolic_kinematics(model)
    g = np.asarray(gravity, dtype=float).reshape(3)
    g_norm = float(np.linalg.norm(g))
    if not (math.isfinite(g_norm) and g_norm > 0):
        raise InvalidInputError(
            "gravity", gravity, "expected a non-zero vector"
        )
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
    if environment is None:
        environment = targets_environment(targets, g, ground=ground)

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
    point_names: list[str] = []
    for target in targets:
        for k, local in enumerate(target.local_points):
            point_frames.append((target.surface.frame, local))
            point_names.append(f"{target.surface.name}_{k}")
    n_points = len(point_frames)
    force_scale = weight / n_points
    phi = ca.SX.sym("phi", 3 * n_points)
    n_sets = (
        len(accelerations.accelerations)
        if robust and formulation == "direct" and accelerations is not None
        else 0
    )
    phis = [ca.SX.sym(f"phi_{k}", 3 * n_points) for k in range(n_sets)]

    block = _RowBlock()
    # Built from kin.q, an SX symbol, so the result is SX.
    config = cast(ca.SX, kin.configuration_constraints())
    block.add(
        "configuration",
        config,
        0.0,
        0.0,
        [f"configuration {k}" for k in range(int(config.numel()))],
    )
    _contact_rows(block, kin, targets)

    tau = kin.static_torques(point_frames, force_scale * phi, g)
    block.add(
        "equilibrium",
        tau[:6] / weight,
        0.0,
        0.0,
        [
            f"free-flyer {kind} {axis}"
            for kind in ("force", "moment")
            for axis in "xyz"
        ],
    )
    effort = np.asarray(robot.effort_limits, dtype=float)
    rows_torque = [
        j
        for j in range(6, model.nv)
        if robot.actuated[j] and np.isfinite(effort[j]) and effort[j] > 0
    ]
    joint_names = velocity_names(model)
    if rows_torque:
        block.add(
            "torque",
            ca.vertcat(*[tau[j] / effort[j] for j in rows_torque]),
            -torque_ratio,
            torque_ratio,
            [f"torque {joint_names[j]}" for j in rows_torque],
        )

    friction_rows = []
    friction_labels: list[str] = []
    for set_index, force_set in enumerate([phi, *phis]):
        index = 0
        prefix = "" if set_index == 0 else f"g_{set_index - 1} "
        for target in targets:
            for _ in range(len(target.surface.points)):
                rows = _friction_rows(
                    force_set[3 * index : 3 * index + 3],
                    target.placement.rotation,
                    target.friction,
                    friction_cone,
                    cone_sides,
                )
                friction_rows.append(rows)
                friction_labels.extend(
                    [f"{prefix}{point_names[index]} unilateral"]
                    + [
                        f"{prefix}{point_names[index]} cone {k}"
                        for k in range(int(rows.numel()) - 1)
                    ]
                )
                index += 1
    block.add(
        "friction", ca.vertcat(*friction_rows), 0.0, np.inf, friction_labels
    )

    if collision_geometry not in COLLISION_GEOMETRIES:
        raise InvalidInputError(
            "collision_geometry",
            collision_geometry,
            f"expected one of {', '.join(COLLISION_GEOMETRIES)}",
        )
    bodies = body_set(robot, collision_geometry)
    kept: list[tuple[int, int]] = []
    dropped: list[tuple[int, int]] = []
    constrained: list[tuple[int, int, float]] = []
    if collisions:
        kept, dropped, constrained = _collision_pairs(
            bodies,
            q_ref,
            collision_margin,
            collision_pairs,
            collision_activation,
        )
    env_candidates = environment_candidates(
        robot, targets, environment, bodies
    )
    env_values = bodies.obstacle_distances(
        bodies.world(q_ref), environment.obstacles, env_candidates
    )
    env_limit = (
        np.inf
        if environment_activation is None
        else max(environment_activation, environment_margin)
    )
    env_active = [
        p for p, d in zip(env_candidates, env_values) if d < env_limit
    ]
    plane_variables, separating = pair_rows(
        block,
        kin,
        bodies,
        constrained,
        environment,
        env_active,
        environment_margin,
    )
    logger.info(
        "environment: %d obstacles, %d body-obstacle pairs (%d "
        "constrained at first); %d separating planes",
        len(environment),
        len(env_candidates),
        len(env_active),
        len(separating),
    )

    com = kin.com()
    if com_region is not None:
        H = ca.DM(com_region.H)
        block.add(
            "com region",
            H @ com - ca.DM(com_region.b),
            -np.inf,
            0.0,
            [f"facet {i}" for i in range(com_region.H.shape[0])],
        )
    if n_sets:
        assert accelerations is not None
        # Actual contact points: a normal-aligned contact's points turn
        # with its free yaw.
        world_points = [
            kin.point_position(frame, local) for frame, local in point_frames
        ]
        robust_rows = []
        robust_labels: list[str] = []
        for k, g_k in enumerate(np.asarray(accelerations.accelerations)):
            forces = ca.reshape(force_scale * phis[k], 3, n_points)
            total = ca.sum2(forces) + mass * ca.DM(g_k)
            moment = mass * ca.cross(com, ca.DM(g_k))
            for i in range(n_points):
                moment += ca.cross(world_points[i], forces[:, i])
            robust_rows.append(ca.vertcat(total, moment) / weight)
            robust_labels.extend(
                f"g_{k} {kind} {axis}"
                for kind in ("force", "moment")
                for axis in "xyz"
            )
        block.add(
            "robust equilibrium",
            ca.vertcat(*robust_rows),
            0.0,
            0.0,
            robust_labels,
        )

    # Cost -----------------------------------------------------------------
    q_ref_dm = ca.DM(q_ref)
    error = q - q_ref_dm
    cost = (
        weights.base_position * ca.sumsqr(error[:3])
        + weights.base_orientation * ca.sumsqr(error[3:7])
        + weights.joints * ca.sumsqr(error[7:])
        + weights.forces / n_points * ca.sumsqr(ca.vertcat(phi, *phis))
    )

    constraints, lbg, ubg, groups, labels = block.assemble()
    x = ca.vertcat(q, phi, *phis, *plane_variables)
    nx = int(x.numel())
    n_planes = 4 * len(plane_variables)
    lbx = np.full(nx, -np.inf)
    ubx = np.full(nx, np.inf)
    lbx[nx - n_planes :] = _plane_lower(n_planes)
    ubx[nx - n_planes :] = -_plane_lower(n_planes)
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
        groups=groups,
        labels=labels,
        point_frames=tuple(point_frames),
        n_points=n_points,
        n_force_sets=n_sets,
        collision_pairs=tuple((a, b) for a, b, _ in constrained),
        collision_candidates=tuple(kept),
        dropped_pairs=tuple(dropped),
        collision_margin=float(collision_margin),
        environment=environment,
        environment_margin=float(environment_margin),
        environment_pairs=tuple(env_active),
        environment_candidates=tuple(env_candidates),
        separating=tuple(separating),
        collision_geometry=collision_geometry,
        friction_cone=friction_cone,
        cone_sides=int(cone_sides),
    )
