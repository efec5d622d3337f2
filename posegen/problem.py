r"""Whole-body posture problems: composed blocks, one CasADi SX NLP.

A :class:`PostureProblem` is composed (:func:`compose_problem`) from
constraint blocks (:mod:`posegen.constraints`) and cost blocks
(:mod:`posegen.costs`) over the numeric :class:`~posegen.blocks.
ProblemData` (robot, contact targets, environment, reference posture,
CoM region, G). :func:`build_posture_problem` composes the standard
posture problem of paper section IX:

==================  ====================================================
group               block
==================  ====================================================
configuration       :class:`~posegen.constraints.UnitQuaternion`
joint limit         :class:`~posegen.constraints.JointLimits` (bounds)
contact             :class:`~posegen.constraints.ContactPlacement`
equilibrium         :class:`~posegen.constraints.StaticEquilibrium`
torque              :class:`~posegen.constraints.TorqueLimits`
friction            :class:`~posegen.constraints.FrictionCones`
collision           :class:`~posegen.constraints.SelfCollision`
environment         :class:`~posegen.constraints.EnvironmentCollision`
com region          :class:`~posegen.constraints.ComInRegion` (eq. 37)
robust equilibrium  :class:`~posegen.constraints.RobustEquilibrium`
                    (eq. 38, ``"direct"``)
==================  ====================================================

and the costs :class:`~posegen.costs.PostureCost` and
:class:`~posegen.costs.ForceRegularization`.

The decision vector is :math:`x = (q, \phi_0, \ldots, \phi_K, v)`: the
configuration :math:`q` (Pinocchio order), one scaled force per contact
point and force set,

.. math::

    f_i = s \, \phi_i, \qquad s = \frac{m \|g\|}{n_p},

(about 1 when the weight is shared equally by the :math:`n_p` points),
and the blocks' variables :math:`v` (separating planes). The contact
placements, frictions, reference posture, region :math:`H, b`,
obstacles, accelerations of G and the blocks' targets are NLP
parameters :math:`p`: :meth:`PostureProblem.with_parameters` gives a
problem for new values that shares the compiled solver (no rebuild).
Problems are immutable: changing a block (:meth:`PostureProblem.
with_blocks`) composes a new problem, with a new solver.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import casadi as ca
import numpy as np
import numpy.typing as npt

from robots import RobotModel
from robust_region.accelerations import AccelerationSet
from robust_region.stance import ComBall, Stance

from .blocks import (
    BuildContext,
    Constraint,
    Cost,
    ParameterKey,
    ProblemData,
    Rows,
    parameter_value,
)
from .bodies import BodySet, CollisionGeometry, body_set
from .constraints import (
    ComInRegion,
    ContactPlacement,
    EnvironmentCollision,
    FrictionCones,
    JointLimits,
    RobustEquilibrium,
    SelfCollision,
    StaticEquilibrium,
    TorqueLimits,
    UnitQuaternion,
    environment_collision,
    self_collision,
)
from .constraints.collision import (
    CONTACT_NEIGHBOURHOOD,
    DEFAULT_COLLISION_ACTIVATION,
    DEFAULT_COLLISION_GEOMETRY,
    DEFAULT_COLLISION_MARGIN,
    DEFAULT_ENVIRONMENT_ACTIVATION,
    PLANE_MIN_MARGIN,
    PLANE_RELAX_MIN,
    RELAXED_BAND,
    RELAXED_SLACK,
    TouchPair,
    environment_candidates,
    initial_planes,
    touch_pairs,
)
from .constraints.friction import DEFAULT_CONE_SIDES
from .contacts import (
    CONTACT_KINDS,
    NORMAL_CONTACT_DISC_POINTS,
    ContactTarget,
    contact_stance,
    shifted_reference,
    targets_environment,
)
from .costs import ForceRegularization, PostureCost
from .environment import Environment
from .exceptions import InvalidInputError
from .kinematics import (
    STANDARD_GRAVITY,
    configuration_names,
    symbolic_kinematics,
)
from .regions import ComRegion, robust_com_region, static_com_region

__all__ = [
    "CONTACT_KINDS",
    "CONTACT_NEIGHBOURHOOD",
    "DEFAULT_COLLISION_ACTIVATION",
    "DEFAULT_COLLISION_GEOMETRY",
    "DEFAULT_COLLISION_MARGIN",
    "DEFAULT_CONE_SIDES",
    "DEFAULT_ENVIRONMENT_ACTIVATION",
    "GROUPS",
    "NORMAL_CONTACT_DISC_POINTS",
    "PLANE_MIN_MARGIN",
    "PLANE_RELAX_MIN",
    "RELAXED_BAND",
    "RELAXED_SLACK",
    "ContactTarget",
    "CostWeights",
    "PostureProblem",
    "RegionOptions",
    "StructureMismatchError",
    "build_posture_problem",
    "compose_problem",
    "contact_stance",
    "environment_candidates",
    "initial_planes",
    "shifted_reference",
    "targets_environment",
]

logger = logging.getLogger(__name__)

#: Constraint groups of :func:`build_posture_problem`, in row order.
GROUPS: tuple[str, ...] = (
    "configuration",
    "contact",
    "equilibrium",
    "torque",
    "friction",
    "collision",
    "environment",
    "support",
    "com region",
    "robust equilibrium",
)

Formulation = Literal["region", "direct"]
FrictionCone = Literal["pyramid", "circular"]

#: Smallest number of rows reserved for a region's ``H, b``.
MIN_REGION_CAPACITY: int = 32


class StructureMismatchError(InvalidInputError):
    """New parameter values need a different NLP structure.

    Raised by :meth:`PostureProblem.with_parameters` (e.g. another
    number of contacts, a region with more facets than rows reserved,
    other obstacle types); compose a new problem instead.
    """


@dataclass(frozen=True)
class CostWeights:
    """Weights of the standard posture cost (see :class:`PostureCost`).

    Attributes:
        base_position: On the squared base position error [1/m^2].
        base_orientation: On the squared quaternion error [-].
        joints: On the squared joint errors [1/rad^2].
        forces: On the mean squared scaled force [-].
    """

    base_position: float = 0.1
    base_orientation: float = 10.0
    joints: float = 0.3
    forces: float = 1e-3


@dataclass(frozen=True)
class RegionOptions:
    """How :func:`build_posture_problem` made the problem's data.

    Kept so that :meth:`PostureProblem.with_parameters` redoes the same
    for new contacts.

    Attributes:
        formulation: ``"region"`` or ``"direct"``.
        friction_scale: Factor on the frictions of the region's stance.
        region_tol: Relative gap of the region projection (None: default).
        com_ball: CoM bounding ball of the region's stance.
        force_limit: Per-component force bound [N] of the region's stance.
        reference: The unshifted reference configuration (nq,).
        default_environment: Whether the environment is the targets'
            default one (and so moves with them).
        ground: With the default environment, whether it has a floor.
        region_directions: Supporting directions of the region built with
            the problem (:attr:`robust_region.region.Region.directions`),
            from which the regions of moved contacts start; None for
            none (static polygons, direct formulation).
    """

    formulation: str = "region"
    friction_scale: float = 1.0
    region_tol: float | None = None
    com_ball: ComBall | None = None
    force_limit: float | None = None
    reference: np.ndarray | None = None
    default_environment: bool = True
    ground: bool = True
    region_directions: np.ndarray | None = None


def _frozen(array: np.ndarray) -> np.ndarray:
    """Mark an array read-only and return it."""
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class PostureProblem:
    """A composed posture NLP, ready for :func:`posegen.solve.solve_posture`.

    Attributes:
        data: The numeric inputs (parameter values come from it).
        constraint_blocks: Constraint blocks, in row order.
        cost_blocks: Cost blocks.
        options: How the data was made (:class:`RegionOptions`).
        stance: Stance of the targets with the frictions of the region.
        x: Decision variables (SX).
        p: Parameters (SX).
        p_value: Parameter values (read-only).
        parameter_keys: ``(key, start, stop)`` slices of ``p``.
        cost: Cost expression (SX), the sum of ``cost_terms``.
        cost_terms: ``(name, expression)`` of each cost block.
        constraints: Constraint expression (SX).
        lbg: Lower bounds of the constraints.
        ubg: Upper bounds of the constraints.
        lbx: Lower bounds of ``x``.
        ubx: Upper bounds of ``x``.
        groups: ``(group, start, stop)`` slices of the constraints.
        labels: One label per constraint row (what and where).
        variable_keys: ``(key, start, stop)`` of the blocks' variables.
        block_variables: ``(block index, start, stop)`` of each
            constraint block's variables in ``x``.
        point_frames: ``(frame, local point (3,))`` of each contact point.
        n_points: Number of contact points.
        n_force_sets: Extra force sets (K in direct mode, else 0).
        force_scale: :math:`s` [N] with :math:`f = s \\phi`.
        mass: Robot mass [kg].
        build_time_s: Wall time of the composition [s] (the solver is
            created at the first solve).
    """

    data: ProblemData
    constraint_blocks: tuple[Constraint, ...]
    cost_blocks: tuple[Cost, ...]
    options: RegionOptions
    stance: Stance
    x: ca.SX
    p: ca.SX
    p_value: np.ndarray
    parameter_keys: tuple[tuple[ParameterKey, int, int], ...]
    cost: ca.SX
    cost_terms: tuple[tuple[str, ca.SX], ...]
    constraints: ca.SX
    lbg: np.ndarray
    ubg: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    groups: tuple[tuple[str, int, int], ...]
    labels: tuple[str, ...]
    variable_keys: tuple[tuple[ParameterKey, int, int], ...]
    block_variables: tuple[tuple[int, int, int], ...]
    point_frames: tuple[tuple[str, np.ndarray], ...]
    n_points: int
    n_force_sets: int
    force_scale: float
    mass: float
    build_time_s: float = 0.0
    _functions: dict[str, Any] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    # Data -----------------------------------------------------------------
    @property
    def robot(self) -> RobotModel:
        """The robot."""
        return self.data.robot

    @property
    def targets(self) -> tuple[ContactTarget, ...]:
        """Contact targets."""
        return self.data.targets

    @property
    def environment(self) -> Environment:
        """The obstacles every link avoids."""
        return self.data.environment

    @property
    def reference(self) -> np.ndarray:
        """Reference configuration (nq,) of the posture cost."""
        return self.data.reference

    @property
    def gravity(self) -> np.ndarray:
        """Gravity (3,) [m/s^2]."""
        return self.data.gravity

    @property
    def com_region(self) -> ComRegion | None:
        """The CoM region (``"region"`` formulation), else None."""
        return self.data.com_region

    @property
    def accelerations(self) -> AccelerationSet | None:
        """The set G (robust posture), else None."""
        return self.data.accelerations

    @property
    def robust(self) -> bool:
        """Whether G constraints are present (robust posture)."""
        return self.data.accelerations is not None

    @property
    def formulation(self) -> str:
        """``"region"`` or ``"direct"``."""
        return self.options.formulation

    # Blocks ---------------------------------------------------------------
    def block(self, name: str) -> Constraint | Cost:
        """The constraint or cost block called ``name``.

        Raises:
            InvalidInputError: If there is none.
        """
        blocks: tuple[Constraint | Cost, ...] = (
            *self.constraint_blocks,
            *self.cost_blocks,
        )
        for block in blocks:
            if block.name == name:
                return block
        names = [b.name for b in blocks]
        raise InvalidInputError("block", name, f"expected one of {names}")

    def _find(self, kind: type) -> Any:
        """The first constraint block of a type, or None."""
        for block in self.constraint_blocks:
            if isinstance(block, kind):
                return block
        return None

    def with_blocks(
        self,
        constraints: Sequence[Constraint] | None = None,
        costs: Sequence[Cost] | None = None,
    ) -> PostureProblem:
        """A new problem with other blocks (a new solver).

        Args:
            constraints: The new constraint blocks (default: the same).
            costs: The new cost blocks (default: the same).
        """
        return compose_problem(
            self.data,
            self.constraint_blocks if constraints is None else constraints,
            self.cost_blocks if costs is None else costs,
            options=self.options,
            stance=self.stance,
        )

    def with_costs(self, *costs: Cost) -> PostureProblem:
        """A new problem with more cost blocks."""
        return self.with_blocks(costs=(*self.cost_blocks, *costs))

    def with_constraints(self, *constraints: Constraint) -> PostureProblem:
        """A new problem with more constraint blocks."""
        return self.with_blocks(
            constraints=(*self.constraint_blocks, *constraints)
        )

    def without(self, *names: str) -> PostureProblem:
        """A new problem without the blocks called ``names``.

        Raises:
            InvalidInputError: If a name is not a block's.
        """
        for name in names:
            self.block(name)
        return self.with_blocks(
            [b for b in self.constraint_blocks if b.name not in names],
            [b for b in self.cost_blocks if b.name not in names],
        )

    # Collision views ------------------------------------------------------
    @property
    def collision_geometry(self) -> str:
        """``"polytopes"`` or ``"capsules"`` (:mod:`posegen.bodies`)."""
        block = self._find(SelfCollision) or self._find(EnvironmentCollision)
        return DEFAULT_COLLISION_GEOMETRY if block is None else block.geometry

    @property
    def bodies(self) -> BodySet:
        """The collision bodies (capsules or polytopes)."""
        return body_set(self.robot, self.collision_geometry)  # type: ignore[arg-type]

    @property
    def collision_pairs(self) -> tuple[tuple[int, int], ...]:
        """Body pairs constrained in the NLP."""
        block = self._find(SelfCollision)
        return (
            () if block is None else tuple((a, b) for a, b, _ in block.pairs)
        )

    @property
    def collision_candidates(self) -> tuple[tuple[int, int], ...]:
        """Body pairs that must stay apart (constrained or checked)."""
        block = self._find(SelfCollision)
        return () if block is None else block.candidates

    @property
    def dropped_pairs(self) -> tuple[tuple[int, int], ...]:
        """Relaxed pairs (closer than the margin at the reference)."""
        block = self._find(SelfCollision)
        return () if block is None else block.relaxed

    @property
    def collision_margin(self) -> float:
        """Minimum body distance [m]."""
        block = self._find(SelfCollision)
        return DEFAULT_COLLISION_MARGIN if block is None else block.margin

    @property
    def environment_pairs(self) -> tuple[tuple[int, int], ...]:
        """``(body, obstacle)`` pairs constrained in the NLP."""
        block = self._find(EnvironmentCollision)
        return () if block is None else block.pairs

    @property
    def environment_candidates(self) -> tuple[tuple[int, int], ...]:
        """``(body, obstacle)`` pairs that must stay apart."""
        block = self._find(EnvironmentCollision)
        return () if block is None else block.candidates

    @property
    def environment_margin(self) -> float:
        """Minimum body-obstacle distance [m]."""
        block = self._find(EnvironmentCollision)
        return 0.0 if block is None else block.margin

    @property
    def separating(self) -> tuple[tuple[str, int, int], ...]:
        """``(group, a, b)`` of each separating plane, in ``x`` order."""
        return tuple(
            (str(key[1]), int(key[2]), int(key[3]))  # type: ignore[call-overload]
            for key, _, _ in self.variable_keys
            if key[0] == "plane"
        )

    @property
    def friction_cone(self) -> str:
        """``"pyramid"`` or ``"circular"``."""
        block = self._find(FrictionCones)
        return "pyramid" if block is None else block.cone

    @property
    def cone_sides(self) -> int:
        """Number of sides of the friction pyramid."""
        block = self._find(FrictionCones)
        return DEFAULT_CONE_SIDES if block is None else int(block.sides)

    # Sizes ----------------------------------------------------------------
    @property
    def nq(self) -> int:
        """Configuration size."""
        return int(self.robot.model.nq)

    @property
    def nx(self) -> int:
        """Number of decision variables."""
        return int(self.x.numel())

    @property
    def n_base_variables(self) -> int:
        """Size of ``(q, forces)``, before the blocks' variables."""
        return self.nq + 3 * self.n_points * (1 + self.n_force_sets)

    @property
    def structure(self) -> tuple[Any, ...]:
        """What a compiled solver depends on (equal: shareable)."""
        return (
            self.robot.name,
            self.labels,
            tuple(key for key, _, _ in self.variable_keys),
            tuple(
                (key, stop - start) for key, start, stop in self.parameter_keys
            ),
            tuple(name for name, _ in self.cost_terms),
        )

    # Functions ------------------------------------------------------------
    def _function(self, name: str) -> ca.Function:
        """Compiled ``ca.Function`` of ``(x, p)`` (cached)."""
        if name not in self._functions:
            if name == "com":
                kin = symbolic_kinematics(self.robot.model)
                self._functions[name] = ca.Function(
                    "com", [kin.q], [kin.com()]
                )
            elif name == "terms":
                terms = [expr for _, expr in self.cost_terms] or [ca.SX(0)]
                self._functions[name] = ca.Function(
                    name, [self.x, self.p], [ca.vertcat(*terms)]
                )
            else:
                expr = {"g": self.constraints, "f": self.cost}[name]
                self._functions[name] = ca.Function(
                    name, [self.x, self.p], [expr]
                )
        return self._functions[name]

    def constraint_values(self, x: npt.ArrayLike) -> np.ndarray:
        """Constraint vector at ``x`` (scaled as in the NLP)."""
        x_ = np.asarray(x, dtype=float)
        return np.asarray(self._function("g")(x_, self.p_value)).reshape(-1)

    def cost_value(self, x: npt.ArrayLike) -> float:
        """Cost at ``x``."""
        return float(
            self._function("f")(np.asarray(x, dtype=float), self.p_value)
        )

    def cost_breakdown(self, x: npt.ArrayLike) -> dict[str, float]:
        """Value of each cost block at ``x``."""
        values = np.asarray(
            self._function("terms")(np.asarray(x, dtype=float), self.p_value)
        ).reshape(-1)
        return {
            name: float(v) for (name, _), v in zip(self.cost_terms, values)
        }

    def com(self, q: npt.ArrayLike) -> np.ndarray:
        """CoM (3,) [m] at configuration ``q``."""
        q_ = np.asarray(q, dtype=float)
        return np.asarray(self._function("com")(q_)).reshape(3)

    # Start points ---------------------------------------------------------
    def initial_guess(
        self,
        q0: npt.ArrayLike | None = None,
        x_previous: npt.ArrayLike | None = None,
        previous: PostureProblem | None = None,
    ) -> np.ndarray:
        """Decision vector to start from.

        Args:
            q0: Configuration (nq,); default :attr:`reference`.
            x_previous: A decision vector whose forces and block variables
                are reused: of ``previous`` (variables matched by key; the
                forces when the contacts are the same surfaces), or,
                without ``previous``, of a problem whose variables are a
                prefix of these (e.g. before :meth:`with_active_pairs`).
            previous: The problem of ``x_previous``.

        Returns:
            ``x0``: forces along the point normals, each point carrying an
            equal share of the weight (unless reused), and the blocks' start
            values at ``q0`` (separating planes through the closest
            points, see :func:`initial_planes`).

        Raises:
            InvalidInputError: If ``q0`` has the wrong size.
        """
        q = self.reference if q0 is None else np.asarray(q0, dtype=float)
        if q.shape != (self.nq,):
            raise InvalidInputError("q0", q0, f"expected {self.nq} entries")
        old = (
            None
            if x_previous is None
            else np.asarray(x_previous, dtype=float).reshape(-1)
        )
        if old is not None and previous is None and len(old) >= self.nx:
            return np.concatenate([q, old[self.nq : self.nx]])
        # Variables the previous problem provides need no start values.
        provided: set[ParameterKey] = set()
        if old is not None and previous is not None:
            sizes = {key: b - a for key, a, b in previous.variable_keys}
            provided = {
                key
                for key, a, b in self.variable_keys
                if sizes.get(key) == b - a
            }
        phi = np.concatenate([t.point_normals for t in self.targets]).reshape(
            -1
        )
        x0 = np.concatenate([q] + [phi] * (1 + self.n_force_sets))
        extra = np.zeros(self.nx - self.n_base_variables)
        for index, start, stop in self.block_variables:
            keys = {
                key
                for key, a, b in self.variable_keys
                if start <= a and b <= stop
            }
            if keys and keys <= provided:
                continue  # all copied from the previous problem below
            values = self.constraint_blocks[index].initial_values(self, q)
            offset = start - self.n_base_variables
            extra[offset : offset + stop - start] = values
        x0 = np.concatenate([x0, extra])
        if old is None:
            return x0
        if previous is None:
            stop = min(len(old), len(x0))
            x0[self.nq : stop] = old[self.nq : stop]
            return x0
        same_contacts = [t.surface.name for t in previous.targets] == [
            t.surface.name for t in self.targets
        ]
        if (
            same_contacts
            and previous.n_base_variables == self.n_base_variables
        ):
            x0[self.nq : self.n_base_variables] = old[
                self.nq : self.n_base_variables
            ]
        slices = {key: (a, b) for key, a, b in previous.variable_keys}
        for key, start, stop in self.variable_keys:
            if (
                key in slices
                and slices[key][1] - slices[key][0] == stop - start
            ):
                a, b = slices[key]
                x0[start:stop] = old[a:b]
        return x0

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

    # Checks ---------------------------------------------------------------
    def candidate_distances(
        self, q: npt.ArrayLike, below: float | None = None
    ) -> np.ndarray:
        """Body distances [m] of :attr:`collision_candidates` at ``q``.

        Numeric (:mod:`posegen.bodies`), independent of the NLP's
        expressions. With ``below`` [m], a pair whose bounding spheres
        are at least that far apart gets that lower bound instead of its
        exact distance (see :meth:`posegen.bodies.BodySet.self_distances`).
        """
        bodies = self.bodies
        world = bodies.world(np.asarray(q, dtype=float))
        return bodies.self_distances(world, self.collision_candidates, below)

    def environment_distances(
        self, q: npt.ArrayLike, below: float | None = None
    ) -> np.ndarray:
        """Body-obstacle distances [m] of :attr:`environment_candidates`.

        Numeric (:mod:`posegen.bodies`), exact for the bodies (``below`` as
        in :meth:`candidate_distances`).
        """
        bodies = self.bodies
        world = bodies.world(np.asarray(q, dtype=float))
        return bodies.obstacle_distances(
            world,
            self.environment.obstacles,
            self.environment_candidates,
            below,
        )

    def excess(self, x: npt.ArrayLike) -> np.ndarray:
        """Violation (>= 0) of each constraint row at ``x`` (NLP units)."""
        values = self.constraint_values(x)
        return np.maximum(
            np.maximum(self.lbg - values, values - self.ubg), 0.0
        )

    def violations(self, x: npt.ArrayLike) -> dict[str, float]:
        """Largest violation of each constraint group at ``x``.

        Values are in the NLP's scaled units (see the blocks).
        ``joint limit`` is the largest bound violation of ``x``.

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

    def active_constraints(
        self, x: npt.ArrayLike, tol: float = 1e-6
    ) -> list[tuple[str, str]]:
        """Inequality rows and bounds at their limit at ``x``.

        Args:
            x: Decision vector (nx,).
            tol: Distance to a bound counted as active (NLP units).

        Returns:
            ``(group, label)`` of each active row, then ``("joint limit",
            joint)`` of each joint at a limit.
        """
        x = np.asarray(x, dtype=float).reshape(-1)
        values = self.constraint_values(x)
        inequality = self.lbg < self.ubg
        at_bound = inequality & (
            (values - self.lbg <= tol) | (self.ubg - values <= tol)
        )
        group_of = np.empty(len(values), dtype=object)
        for name, start, stop in self.groups:
            group_of[start:stop] = name
        active = [
            (str(group_of[i]), self.labels[i])
            for i in np.flatnonzero(at_bound)
        ]
        q = x[: self.nq]
        lower, upper = self.lbx[: self.nq], self.ubx[: self.nq]
        limited = (q - lower <= tol) | (upper - q <= tol)
        active += [
            ("joint limit", self._variable_label(int(i)))
            for i in np.flatnonzero(limited)
        ]
        return active

    def _variable_label(self, index: int) -> str:
        """Name of decision variable ``index`` (joint name for q)."""
        if index < self.nq:
            return configuration_names(self.robot.model)[index]
        for key, start, stop in self.variable_keys:
            if start <= index < stop:
                return f"{' '.join(str(k) for k in key)}[{index - start}]"
        return f"x[{index}]"

    # Derived problems -----------------------------------------------------
    def with_collision_pairs(
        self, pairs: Sequence[tuple[int, int]]
    ) -> PostureProblem:
        """The same problem with more body pairs constrained."""
        return self.with_active_pairs(pairs, ())

    def with_active_pairs(
        self,
        collision_pairs: Sequence[tuple[int, int]],
        environment_pairs: Sequence[tuple[int, int]],
    ) -> PostureProblem:
        """The same problem with more pairs constrained.

        Pairs already constrained are ignored.

        Args:
            collision_pairs: Body index pairs to add.
            environment_pairs: ``(body, obstacle)`` pairs to add.

        Returns:
            ``self`` if nothing is new, else a new problem (a new solver;
            warm-start it with ``initial_guess(..., previous=self)``).
        """
        blocks = []
        changed = False
        for block in self.constraint_blocks:
            new = block
            if isinstance(block, SelfCollision):
                new = block.with_pairs(collision_pairs)
            elif isinstance(block, EnvironmentCollision):
                new = block.with_pairs(environment_pairs)
            changed |= new is not block
            blocks.append(new)
        if not changed:
            return self
        return self.with_blocks(constraints=blocks)

    def with_parameters(
        self,
        *,
        targets: Sequence[ContactTarget] | None = None,
        reference: npt.ArrayLike | str | None = None,
        com_region: ComRegion | None = None,
        accelerations: AccelerationSet | None = None,
        environment: Environment | None = None,
        values: Mapping[str, npt.ArrayLike] | None = None,
    ) -> PostureProblem:
        """The same NLP for new parameter values: no rebuild, same solver.

        Contacts may move (same surfaces, kinds and count); by default the
        reference posture is shifted under them again, the default
        environment follows them and the CoM region is recomputed for the
        new stance (with the same G, tolerance and safeguards).

        Args:
            targets: New contact targets.
            reference: New (unshifted) reference posture or its name.
            com_region: A precomputed region for the new contacts.
            accelerations: A new set G with as many accelerations.
            environment: New obstacles (same types in the same order).
            values: New values of the blocks' own parameters, by name
                (e.g. ``{"gaze target": (2, 0, 1.5)}``).

        Returns:
            A problem sharing this one's compiled solvers.

        Raises:
            StructureMismatchError: If the new values need another NLP
                structure (then compose a new problem).
        """
        start = time.perf_counter()
        options = self.options
        old = self.data
        new_targets = old.targets if targets is None else tuple(targets)
        if len(new_targets) != len(old.targets) or any(
            (a.surface.name, a.kind, len(a.surface.points))
            != (b.surface.name, b.kind, len(b.surface.points))
            for a, b in zip(new_targets, old.targets)
        ):
            raise StructureMismatchError(
                "targets",
                [t.surface.name for t in new_targets],
                "expected the same surfaces and kinds as "
                f"{[t.surface.name for t in old.targets]}",
            )
        moved = targets is not None
        if reference is not None:
            base = (
                self.robot.reference_posture(reference)
                if isinstance(reference, str)
                else np.asarray(reference, dtype=float).reshape(-1)
            )
            options = replace(options, reference=base)
        assert options.reference is not None
        q_ref = old.reference
        if moved or reference is not None:
            q_ref = _frozen(
                shifted_reference(self.robot, new_targets, options.reference)
            )
        env = environment
        if env is None:
            env = old.environment
            if moved and options.default_environment:
                env = targets_environment(
                    new_targets, old.gravity, ground=options.ground
                )
        G = old.accelerations if accelerations is None else accelerations
        stance = self.stance
        if moved:
            stance = contact_stance(
                new_targets,
                self.mass,
                old.gravity,
                options.friction_scale,
                com_ball=options.com_ball,
                force_limit=options.force_limit,
            )
        region = old.com_region
        if com_region is not None:
            region = com_region
        elif options.formulation == "region" and (
            moved or accelerations is not None
        ):
            region = _region(
                stance, G, options.region_tol, options.region_directions
            )
            if (
                len(region.b) > old.region_capacity
                and options.region_directions is not None
            ):
                # The start directions add to the facets (a far move):
                # from the axes, as the built region, fewer facets.
                region = _region(stance, G, options.region_tol)
        users = dict(old.user_parameters)
        for name, value in (values or {}).items():
            if name not in users:
                raise StructureMismatchError(
                    "values", name, f"expected one of {sorted(users)}"
                )
            users[name] = np.asarray(value, dtype=float)
        data = replace(
            old,
            targets=new_targets,
            environment=env,
            reference=q_ref,
            com_region=region,
            accelerations=G,
            user_parameters=users,
        )
        block = self._find(EnvironmentCollision)
        if block is not None and (moved or environment is not None):
            candidates = environment_candidates(
                self.robot, new_targets, env, self.bodies
            )
            if tuple(candidates) != block.candidates:
                raise StructureMismatchError(
                    "environment",
                    env.names if hasattr(env, "names") else env,
                    "the contacts' supporting obstacles changed",
                )
            touches = touch_pairs(self.robot, new_targets, env, self.bodies)
            if _touch_structure(touches) != _touch_structure(block.touches):
                before = [
                    (t.contact, t.obstacle, t.face) for t in block.touches
                ]
                raise StructureMismatchError(
                    "environment",
                    [(t.contact, t.obstacle, t.face) for t in touches],
                    f"the same support faces under the contacts as {before} "
                    "(contact, obstacle, face): a contact moved to another "
                    "face or obstacle",
                )
        p_value = _parameter_vector(self.parameter_keys, data)
        problem = replace(
            self,
            data=data,
            options=options,
            stance=stance,
            p_value=p_value,
            build_time_s=time.perf_counter() - start,
        )
        object.__setattr__(problem, "_functions", self._functions)
        return problem

    def adopt(self, other: PostureProblem) -> PostureProblem:
        """This problem's structure with ``other``'s parameter values.

        ``other`` must share the parameter layout (e.g. this is
        ``other`` with more collision pairs, see :meth:`with_active_pairs`).
        """
        if tuple(k for k, _, _ in self.parameter_keys) != tuple(
            k for k, _, _ in other.parameter_keys
        ):
            raise StructureMismatchError(
                "parameters", len(other.parameter_keys), "another layout"
            )
        adopted = replace(
            self,
            data=other.data,
            options=other.options,
            stance=other.stance,
            p_value=other.p_value,
        )
        object.__setattr__(adopted, "_functions", self._functions)
        return adopted


def _touch_structure(
    touches: Sequence[TouchPair],
) -> tuple[tuple[int, int, int | None, int], ...]:
    """What the touch rows' structure depends on.

    Returns:
        ``(joint, obstacle, face, target)`` per pair.
    """
    return tuple((t.joint, t.obstacle, t.face, t.target) for t in touches)


def _parameter_vector(
    keys: Sequence[tuple[ParameterKey, int, int]], data: ProblemData
) -> np.ndarray:
    """The parameter values of ``data`` in the layout ``keys``.

    Raises:
        StructureMismatchError: If a value does not fit its slice.
    """
    size = keys[-1][2] if keys else 0
    p_value = np.zeros(size)
    for key, start, stop in keys:
        try:
            value = parameter_value(key, data)
        except InvalidInputError as exn:
            raise StructureMismatchError(
                str(key), exn.value, exn.reason
            ) from exn
        if value.size != stop - start:
            raise StructureMismatchError(
                str(key), value.size, f"expected {stop - start} values"
            )
        p_value[start:stop] = value
    return _frozen(p_value)


def compose_problem(
    data: ProblemData,
    constraints: Sequence[Constraint],
    costs: Sequence[Cost],
    *,
    options: RegionOptions | None = None,
    stance: Stance | None = None,
) -> PostureProblem:
    """Compose a posture NLP from blocks.

    Args:
        data: The numeric inputs.
        constraints: Constraint blocks, in row order.
        costs: Cost blocks (the cost is their sum).
        options: How the data was made (default: nothing to redo).
        stance: The targets' stance for the metrics (default: computed,
            unscaled frictions).

    Returns:
        The problem (no solver is created here).

    Raises:
        InvalidInputError: If two blocks declare the same parameter name
            with different shapes, or a block is malformed.
    """
    start_time = time.perf_counter()
    constraints = tuple(constraints)
    costs = tuple(costs)
    for block in (*constraints, *costs):
        if not isinstance(block, (Constraint, Cost)):
            raise InvalidInputError(
                "block", block, "expected a Constraint or Cost instance"
            )
    users = dict(data.user_parameters)
    all_blocks: tuple[Constraint | Cost, ...] = (*constraints, *costs)
    for block in all_blocks:
        for name, value in block.parameters().items():
            users.setdefault(name, np.asarray(value, dtype=float))
    data = replace(data, user_parameters=users)
    ctx = BuildContext(data, sum(b.force_sets() for b in constraints))
    rows: list[Rows] = []
    for index, block in enumerate(constraints):
        ctx.owner = index
        rows.extend(r for r in block.rows(ctx) if r.size)
    ctx.owner = -1
    cost_terms = tuple((c.name, ca.SX(c.expression(ctx))) for c in costs)

    groups = []
    row = 0
    for r in rows:
        groups.append((r.group, row, row + r.size))
        row += r.size
    if rows:
        g = ca.vertcat(*[r.expr for r in rows])
        lbg = np.concatenate([r.lower for r in rows])
        ubg = np.concatenate([r.upper for r in rows])
    else:
        g, lbg, ubg = ca.SX(0, 1), np.zeros(0), np.zeros(0)
    labels = tuple(label for r in rows for label in r.labels)

    n_base = int(ctx.q.numel()) + 3 * ctx.n_points * len(ctx.forces)
    variable_keys = []
    block_variables: dict[int, list[int]] = {}
    position = n_base
    for key, symbol, _, _, owner in ctx._variables:
        size = int(symbol.numel())
        variable_keys.append((key, position, position + size))
        span = block_variables.setdefault(owner, [position, position])
        span[1] = position + size
        position += size
    x = ca.vertcat(ctx.q, *ctx.forces, *[v[1] for v in ctx._variables])
    lbx = np.concatenate(
        [ctx.q_lower, np.full(n_base - len(ctx.q_lower), -np.inf)]
        + [v[2] for v in ctx._variables]
    )
    ubx = np.concatenate(
        [ctx.q_upper, np.full(n_base - len(ctx.q_upper), np.inf)]
        + [v[3] for v in ctx._variables]
    )
    parameter_keys = []
    position = 0
    for key, symbol in ctx._parameters.items():
        size = int(symbol.numel())
        parameter_keys.append((key, position, position + size))
        position += size
    p = (
        ca.vertcat(*ctx._parameters.values())
        if ctx._parameters
        else ca.SX(0, 1)
    )
    p_value = _parameter_vector(parameter_keys, data)
    cost = sum((expr for _, expr in cost_terms), ca.SX(0))
    if stance is None:
        stance = contact_stance(data.targets, ctx.mass, data.gravity)
    for array in (lbg, ubg, lbx, ubx):
        array.setflags(write=False)
    problem = PostureProblem(
        data=data,
        constraint_blocks=constraints,
        cost_blocks=costs,
        options=options or RegionOptions(reference=data.reference),
        stance=stance,
        x=x,
        p=p,
        p_value=p_value,
        parameter_keys=tuple(parameter_keys),
        cost=cost,
        cost_terms=cost_terms,
        constraints=g,
        lbg=lbg,
        ubg=ubg,
        lbx=lbx,
        ubx=ubx,
        groups=tuple(groups),
        labels=labels,
        variable_keys=tuple(variable_keys),
        block_variables=tuple(
            (owner, a, b) for owner, (a, b) in block_variables.items()
        ),
        point_frames=tuple(ctx.point_frames),
        n_points=ctx.n_points,
        n_force_sets=len(ctx.forces) - 1,
        force_scale=ctx.force_scale,
        mass=ctx.mass,
        build_time_s=time.perf_counter() - start_time,
    )
    return problem


def _region(
    stance: Stance,
    accelerations: AccelerationSet | None,
    tol: float | None,
    directions: np.ndarray | None = None,
) -> ComRegion:
    """The static polygon's prism or the robust polyhedron of a stance.

    A robust polyhedron starts from ``directions`` when given (those of
    the region of nearby contacts: the same certified result at its
    tolerance, with less geometry; :func:`robust_com_region`).
    """
    extra = {} if tol is None else {"tol": tol}
    if accelerations is not None:
        return robust_com_region(
            stance, accelerations, directions=directions, **extra
        )
    return static_com_region(stance, **extra)


def region_capacity(facets: int) -> int:
    """Rows reserved for a region of ``facets`` facets (about 1.5x)."""
    return max(MIN_REGION_CAPACITY, 16 * math.ceil(1.5 * facets / 16))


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
    costs: Sequence[Cost] = (),
    constraints: Sequence[Constraint] = (),
) -> PostureProblem:
    """Compose the standard posture problem (see the module docstring).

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
        collisions: Add self-collision constraints.
        collision_margin: Minimum body distance [m].
        collision_pairs: Candidate body index pairs (default: the
            robot's SRDF-filtered pairs).
        collision_activation: Pairs farther than this at the reference
            posture [m] are only checked at the solution (and added by
            :func:`~posegen.solve.solve_posture` if violated); None
            constrains all pairs from the start.
        environment: The obstacles every link avoids; default
            :func:`targets_environment` (a floor under the lowest contact
            point and a support patch under each contact).
        ground: With the default environment, include its floor.
        environment_margin: Minimum body-obstacle distance [m].
        environment_activation: Like ``collision_activation``, for
            body-obstacle pairs [m].
        collision_geometry: The conservative bodies standing for the
            links' meshes: ``"polytopes"`` or ``"capsules"`` (see
            :mod:`posegen.bodies`).
        weights: Weights of the standard costs.
        friction_cone: ``"pyramid"`` or ``"circular"``.
        cone_sides: Number of pyramid sides (>= 4).
        torque_ratio: Fraction of the effort limits allowed [-].
        region_tol: Relative gap of the region projection (default: 1e-3
            for polygons, 1e-2 for polyhedra).
        com_ball: CoM bounding ball of the region's stance (section II-B
            safeguard; needed by bilateral contacts without a force
            limit).
        force_limit: Per-component force bound [N] of the region's
            stance (section II-B safeguard).
        costs: More cost blocks (:mod:`posegen.costs`).
        constraints: More constraint blocks (:mod:`posegen.constraints`).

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
    friction = FrictionCones(friction_cone, cone_sides)
    torque = TorqueLimits(torque_ratio)
    for key, value in (
        ("collision_margin", collision_margin),
        ("environment_margin", environment_margin),
    ):
        if not (math.isfinite(value) and value >= 0):
            raise InvalidInputError(key, value, "expected a finite value >= 0")
    weights = CostWeights() if weights is None else weights
    targets = tuple(targets)
    model = robot.model
    g = np.asarray(gravity, dtype=float).reshape(3)
    g_norm = float(np.linalg.norm(g))
    if not (math.isfinite(g_norm) and g_norm > 0):
        raise InvalidInputError(
            "gravity", gravity, "expected a non-zero vector"
        )
    if isinstance(reference, str):
        q_base = robot.reference_posture(reference)
    else:
        q_base = np.asarray(reference, dtype=float).reshape(-1)
        if q_base.shape != (model.nq,):
            raise InvalidInputError(
                "reference", reference, f"expected {model.nq} entries"
            )
    q_ref = _frozen(shifted_reference(robot, targets, q_base))
    default_env = environment is None
    if environment is None:
        environment = targets_environment(targets, g, ground=ground)
    mass = symbolic_kinematics(model).mass
    stance = contact_stance(
        targets,
        mass,
        g,
        friction.friction_scale,
        com_ball=com_ball,
        force_limit=force_limit,
    )
    robust = accelerations is not None
    if formulation == "region" and com_region is None:
        com_region = _region(stance, accelerations, region_tol)
    if formulation == "direct":
        com_region = None
    data = ProblemData(
        robot=robot,
        targets=targets,
        environment=environment,
        reference=q_ref,
        gravity=_frozen(g.copy()),
        com_region=com_region,
        accelerations=accelerations,
        region_capacity=(
            0 if com_region is None else region_capacity(len(com_region.b))
        ),
    )
    blocks: list[Constraint] = [
        UnitQuaternion(),
        JointLimits(),
        ContactPlacement(),
        StaticEquilibrium(),
        torque,
        friction,
    ]
    if collisions:
        blocks.append(
            self_collision(
                robot,
                q_ref,
                geometry=collision_geometry,
                margin=collision_margin,
                pairs=collision_pairs,
                activation=collision_activation,
            )
        )
    blocks.append(
        environment_collision(
            robot,
            targets,
            environment,
            q_ref,
            geometry=collision_geometry,
            margin=environment_margin,
            activation=environment_activation,
        )
    )
    if com_region is not None:
        blocks.append(ComInRegion())
    if robust and formulation == "direct":
        assert accelerations is not None
        blocks.append(RobustEquilibrium(len(accelerations.accelerations)))
    blocks.extend(constraints)
    cost_blocks: list[Cost] = [
        PostureCost(
            weights.base_position, weights.base_orientation, weights.joints
        ),
        ForceRegularization(weights.forces),
        *costs,
    ]
    options = RegionOptions(
        formulation=formulation,
        friction_scale=friction.friction_scale,
        region_tol=region_tol,
        com_ball=com_ball,
        force_limit=force_limit,
        reference=_frozen(q_base.copy()),
        default_environment=default_env,
        ground=ground,
        region_directions=(
            None if com_region is None else com_region.region.directions
        ),
    )
    return compose_problem(
        data, blocks, cost_blocks, options=options, stance=stance
    )
