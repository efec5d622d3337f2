r"""Building blocks of a posture NLP: rows, the build context, blocks.

A posture problem (:class:`~posegen.problem.PostureProblem`) is composed
of **constraint blocks** (:mod:`posegen.constraints`) and **cost blocks**
(:mod:`posegen.costs`), in the manner of pink's tasks and limits or
mink's ``Constraint(G, h)``. Each block reads the symbols of a
:class:`BuildContext` and returns

* a constraint block: :class:`Rows`, ``lower <= expr(x, p) <= upper``,
  one label per row (used in diagnostics, e.g. ``"left_foot position
  z"``), under a group name (:attr:`Constraint.name`);
* a cost block: a scalar SX expression (:meth:`Cost.expression`).

The decision vector is :math:`x = (q, \phi_0, \ldots, \phi_K, v)`: the
configuration, the scaled force sets and the blocks' own variables
:math:`v` (:meth:`BuildContext.variable`, e.g. separating planes).
Everything that may change from one posture to the next without changing
the NLP's structure is an **NLP parameter** :math:`p`
(:meth:`BuildContext.parameter` and the named accessors: contact
placements and frictions, the reference posture, the CoM region's
:math:`H, b`, the obstacles, the accelerations of G), so that one
compiled IPOPT solver serves every posture with the same structure
(:meth:`~posegen.problem.PostureProblem.with_parameters`).

Writing a block::

    @dataclass(frozen=True)
    class HeadHeight(Cost):
        height: float = 1.5
        weight: float = 1.0
        name: str = "head height"

        def expression(self, ctx):
            _, p = ctx.kin.frame_placement("head_2_link")
            return self.weight * (p[2] - self.height) ** 2

Blocks are immutable value objects; changing one means composing a new
problem, whose solver is new too (never a stale cache).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
import numpy.typing as npt

from .exceptions import InvalidInputError

if TYPE_CHECKING:
    from robots import RobotModel
    from robust_region.accelerations import AccelerationSet

    from .contacts import ContactTarget
    from .environment import Environment
    from .kinematics import SymbolicKinematics
    from .problem import PostureProblem
    from .regions import ComRegion

#: A parameter's key: a hashable tuple naming where its value comes from.
ParameterKey = tuple[Hashable, ...]


@dataclass(frozen=True)
class Rows:
    """Constraint rows ``lower <= expr <= upper`` of one group.

    Attributes:
        group: Group name (diagnostics and violations are per group).
        expr: Column expression (m, 1) of ``(x, p)``.
        lower: Lower bounds (m,), may be ``-inf``.
        upper: Upper bounds (m,), may be ``inf``.
        labels: One label per row (what and where).
    """

    group: str
    expr: ca.SX
    lower: np.ndarray
    upper: np.ndarray
    labels: tuple[str, ...]

    @staticmethod
    def make(
        group: str,
        expr: ca.SX,
        lower: npt.ArrayLike,
        upper: npt.ArrayLike,
        labels: Sequence[str],
    ) -> Rows:
        """Rows with bounds broadcast to the expression's size.

        Raises:
            InvalidInputError: If the labels do not match the rows.
        """
        size = int(expr.numel())
        if len(labels) != size:
            raise InvalidInputError(
                f"{group} labels", len(labels), f"expected {size} labels"
            )
        return Rows(
            group,
            expr,
            np.broadcast_to(np.asarray(lower, float), (size,)).copy(),
            np.broadcast_to(np.asarray(upper, float), (size,)).copy(),
            tuple(labels),
        )

    @property
    def size(self) -> int:
        """Number of rows."""
        return int(self.expr.numel())


@dataclass(frozen=True)
class ProblemData:
    """The numeric inputs of a posture problem (the NLP's parameters).

    Attributes:
        robot: The robot.
        targets: Contact targets.
        environment: The obstacles.
        reference: Reference configuration (nq,) of the cost.
        gravity: Gravity (3,) [m/s^2].
        com_region: The CoM region of the ``"region"`` formulation.
        accelerations: The set G (robust postures), else None.
        region_capacity: Rows reserved for the region's :math:`H, b`
            (facets beyond the region's are padded with ``0 c <= 1``).
        user_parameters: Values of the blocks' own parameters, by name.
    """

    robot: RobotModel
    targets: tuple[ContactTarget, ...]
    environment: Environment
    reference: np.ndarray
    gravity: np.ndarray
    com_region: ComRegion | None = None
    accelerations: AccelerationSet | None = None
    region_capacity: int = 0
    user_parameters: Mapping[str, np.ndarray] = field(default_factory=dict)


def finite_vector(value: npt.ArrayLike, key: str, size: int = 3) -> np.ndarray:
    """A block's vector argument, checked and read-only.

    Raises:
        InvalidInputError: Unless ``value`` is ``size`` finite numbers.
    """
    array = np.array(value, dtype=float)
    if array.shape != (size,) or not np.all(np.isfinite(array)):
        raise InvalidInputError(key, value, f"expected {size} finite numbers")
    array.setflags(write=False)
    return array


def _obstacle_fields(obstacle: Any) -> dict[str, np.ndarray]:
    """Numeric parameters of an obstacle, by field name."""
    from .environment import Bar, Box, HalfSpace

    if isinstance(obstacle, HalfSpace):
        return {
            "normal": np.asarray(obstacle.normal, float).reshape(3),
            "offset": np.array([float(obstacle.offset)]),
        }
    if isinstance(obstacle, Box):
        return {"vertices": np.asarray(obstacle.vertices, float)}
    if isinstance(obstacle, Bar):
        return {
            "ends": np.array([obstacle.a, obstacle.b], dtype=float),
            "radius": np.array([float(obstacle.radius)]),
        }
    raise InvalidInputError("obstacle", obstacle, "unknown obstacle type")


def parameter_value(key: ParameterKey, data: ProblemData) -> np.ndarray:
    """The value of a parameter for some problem data.

    Args:
        key: The parameter's key (see :class:`BuildContext`).
        data: The problem data.

    Returns:
        The value, flattened column-major (CasADi's order).

    Raises:
        InvalidInputError: If the data has no such value (e.g. fewer
            targets or obstacles than the key's index).
    """
    kind = key[0]
    try:
        if kind == "target":
            index, what = int(key[1]), key[2]  # type: ignore[call-overload]
            target = data.targets[index]
            if what == "position":
                return np.asarray(target.placement.translation, float)
            if what == "rotation":
                return np.asarray(target.placement.rotation, float).ravel("F")
            if what == "friction":
                return np.array([float(target.friction)])
        elif kind == "reference":
            return np.asarray(data.reference, float).reshape(-1)
        elif kind == "region":
            region = data.com_region
            if region is None:
                raise InvalidInputError("com_region", None, "no region")
            H, b = np.asarray(region.H, float), np.asarray(region.b, float)
            capacity = int(key[2])  # type: ignore[call-overload]
            if len(b) > capacity:
                raise InvalidInputError(
                    "com_region",
                    len(b),
                    f"more facets than the {capacity} rows reserved",
                )
            H_pad = np.zeros((capacity, 3))
            b_pad = np.ones(capacity)
            H_pad[: len(b)] = H
            b_pad[: len(b)] = b
            return H_pad.ravel("F") if key[1] == "H" else b_pad
        elif kind == "obstacle":
            index = int(key[1])  # type: ignore[call-overload]
            return _obstacle_fields(data.environment.obstacles[index])[
                str(key[2])
            ].ravel("F")
        elif kind == "accelerations":
            if data.accelerations is None:
                raise InvalidInputError("accelerations", None, "no set G")
            return np.asarray(data.accelerations.accelerations, float).ravel(
                "F"
            )
        elif kind == "user":
            return np.asarray(data.user_parameters[str(key[1])], float).ravel(
                "F"
            )
    except (IndexError, KeyError) as exn:
        raise InvalidInputError(
            "parameter", key, "not provided by the problem data"
        ) from exn
    raise InvalidInputError("parameter", key, "unknown parameter key")


class BuildContext:
    """Symbols shared by the blocks while a problem is composed.

    Attributes:
        data: The numeric inputs.
        robot: The robot.
        kin: Symbolic kinematics of the robot (:mod:`posegen.kinematics`).
        q: Configuration symbol (nq, 1), Pinocchio order.
        mass: Robot mass [kg].
        weight: :math:`m \\|g\\|` [N].
        force_scale: :math:`s` [N]: a force is :math:`f = s \\phi`.
        point_frames: ``(frame, local point (3,))`` of each contact point.
        point_names: ``<surface>_<k>`` of each contact point.
        forces: Scaled force sets :math:`\\phi_0, \\ldots, \\phi_K`, each
            (3 n_points, 1); set 0 is the nominal (static) one.
        q_lower: Lower bounds of ``q`` (set by the joint-limit block).
        q_upper: Upper bounds of ``q``.
    """

    def __init__(self, data: ProblemData, n_force_sets: int) -> None:
        from .kinematics import symbolic_kinematics

        self.data = data
        self.robot = data.robot
        self.kin: SymbolicKinematics = symbolic_kinematics(data.robot.model)
        self.q: ca.SX = self.kin.q
        self.mass = float(self.kin.mass)
        self.weight = self.mass * float(np.linalg.norm(data.gravity))
        self.point_frames: list[tuple[str, np.ndarray]] = []
        self.point_names: list[str] = []
        for target in data.targets:
            for k, local in enumerate(target.local_points):
                self.point_frames.append((target.surface.frame, local))
                self.point_names.append(f"{target.surface.name}_{k}")
        self.n_points = len(self.point_frames)
        self.force_scale = self.weight / max(self.n_points, 1)
        self.forces: tuple[ca.SX, ...] = tuple(
            ca.SX.sym("phi" if k == 0 else f"phi_{k - 1}", 3 * self.n_points)
            for k in range(1 + n_force_sets)
        )
        nq = int(data.robot.model.nq)
        self.q_lower = np.full(nq, -np.inf)
        self.q_upper = np.full(nq, np.inf)
        self._parameters: dict[ParameterKey, ca.SX] = {}
        self._variables: list[
            tuple[ParameterKey, ca.SX, np.ndarray, np.ndarray, int]
        ] = []
        self.owner = -1
        self._torques: ca.SX | None = None

    # Parameters -----------------------------------------------------------
    def _parameter(self, key: ParameterKey, shape: tuple[int, int]) -> ca.SX:
        """The symbol of a parameter (created on first use)."""
        if key not in self._parameters:
            value = parameter_value(key, self.data)
            if value.size != shape[0] * shape[1]:
                raise InvalidInputError(
                    "parameter", key, f"expected {shape}, got {value.size}"
                )
            name = "p_" + "_".join(str(k) for k in key)
            self._parameters[key] = ca.SX.sym(name, value.size)
        symbol = self._parameters[key]
        return ca.reshape(symbol, shape[0], shape[1])

    def target_position(self, index: int) -> ca.SX:
        """Target position (3, 1) [m] of contact ``index``."""
        return self._parameter(("target", index, "position"), (3, 1))

    def target_rotation(self, index: int) -> ca.SX:
        """Target rotation (3, 3) of contact ``index`` (z: its normal)."""
        return self._parameter(("target", index, "rotation"), (3, 3))

    def target_friction(self, index: int) -> ca.SX:
        """Friction coefficient of contact ``index`` [-]."""
        return self._parameter(("target", index, "friction"), (1, 1))

    def reference(self) -> ca.SX:
        """Reference configuration (nq, 1)."""
        return self._parameter(("reference",), (int(self.q.numel()), 1))

    def region(self) -> tuple[ca.SX, ca.SX]:
        """The CoM region's ``H`` (c, 3) and ``b`` (c, 1), padded.

        ``c`` is :attr:`ProblemData.region_capacity`.
        """
        capacity = int(self.data.region_capacity)
        return (
            self._parameter(("region", "H", capacity), (capacity, 3)),
            self._parameter(("region", "b", capacity), (capacity, 1)),
        )

    def obstacle(self, index: int) -> dict[str, ca.SX]:
        """Parameters of obstacle ``index``, by field.

        Half-space: ``normal`` (3, 1), ``offset`` (1, 1) [m]; box:
        ``vertices`` (8, 3) [m]; bar: ``ends`` (2, 3), ``radius`` [m].
        """
        fields = _obstacle_fields(self.data.environment.obstacles[index])
        return {
            name: self._parameter(
                ("obstacle", index, name),
                value.shape if value.ndim == 2 else (value.size, 1),
            )
            for name, value in fields.items()
        }

    def accelerations(self) -> ca.SX:
        """The accelerations of G (K, 3) [m/s^2]."""
        assert self.data.accelerations is not None
        K = len(self.data.accelerations.accelerations)
        return self._parameter(("accelerations",), (K, 3))

    def parameter(self, name: str) -> ca.SX:
        """A block's own parameter (see :meth:`Constraint.parameters`).

        Args:
            name: Its name, a key of ``data.user_parameters``.

        Returns:
            The symbol, shaped like the value (vectors as columns).

        Raises:
            InvalidInputError: If no block declared it.
        """
        if name not in self.data.user_parameters:
            raise InvalidInputError(
                "parameter", name, "not declared by any block's parameters()"
            )
        array = np.asarray(self.data.user_parameters[name], dtype=float)
        shape = array.shape if array.ndim == 2 else (array.size, 1)
        return self._parameter(("user", name), shape)

    # Variables ------------------------------------------------------------
    def variable(
        self,
        key: ParameterKey,
        size: int,
        lower: npt.ArrayLike = -np.inf,
        upper: npt.ArrayLike = np.inf,
    ) -> ca.SX:
        """A new decision variable of the current block.

        Args:
            key: Unique key (warm starts map variables by key).
            size: Number of entries.
            lower: Lower bounds.
            upper: Upper bounds.

        Returns:
            The symbol (size, 1).
        """
        symbol = ca.SX.sym("v_" + "_".join(str(k) for k in key), size)
        self._variables.append(
            (
                key,
                symbol,
                np.broadcast_to(np.asarray(lower, float), (size,)).copy(),
                np.broadcast_to(np.asarray(upper, float), (size,)).copy(),
                self.owner,
            )
        )
        return symbol

    def static_torques(self) -> ca.SX:
        r"""Joint torques (nv, 1) [N m] holding the nominal forces (cached).

        :math:`\tau = g(q) - \sum_i J_i^T f_i` with :math:`f = s
        \phi_0` (:meth:`posegen.kinematics.SymbolicKinematics.
        static_torques`); the 6 free-flyer rows vanish at equilibrium.
        """
        if self._torques is None:
            self._torques = self.kin.static_torques(
                self.point_frames,
                self.force_scale * self.forces[0],
                self.data.gravity,
            )
        return self._torques

    def forces_newtons(self, index: int = 0) -> ca.SX:
        """Force set ``index`` in newtons, (3, n_points), world frame."""
        return ca.reshape(
            self.force_scale * self.forces[index], 3, self.n_points
        )


class Constraint:
    """A constraint block (subclasses are frozen dataclasses).

    Attributes:
        name: Group name of the rows (diagnostics).
    """

    name: str = "constraint"

    def force_sets(self) -> int:
        """Extra force sets this block needs (direct robust: K)."""
        return 0

    def parameters(self) -> Mapping[str, np.ndarray]:
        """The block's own parameters and their values, by name.

        Read in :meth:`rows` with :meth:`BuildContext.parameter`; changed
        without a new solver by
        :meth:`~posegen.problem.PostureProblem.with_parameters`.
        """
        return {}

    def rows(self, ctx: BuildContext) -> list[Rows]:
        """The block's rows (may add variables and parameters)."""
        raise NotImplementedError

    def initial_values(
        self, problem: PostureProblem, q: np.ndarray
    ) -> np.ndarray:
        """Start values of the block's variables at ``q``, stacked."""
        return np.zeros(0)


class Cost:
    """A cost block (subclasses are frozen dataclasses).

    Attributes:
        name: Name (diagnostics: each block's value is reported).
    """

    name: str = "cost"

    def parameters(self) -> Mapping[str, np.ndarray]:
        """The block's own parameters (see :meth:`Constraint.parameters`)."""
        return {}

    def expression(self, ctx: BuildContext) -> ca.SX:
        """The block's scalar cost."""
        raise NotImplementedError


@dataclass(frozen=True)
class ExpressionConstraint(Constraint):
    """Any user CasADi expression of ``(q, forces)`` as constraint rows.

    Attributes:
        function: ``function(ctx) -> SX`` column expression, built from the
            context's symbols (``ctx.q``, ``ctx.forces``, ``ctx.kin``).
        lower: Lower bounds (broadcast).
        upper: Upper bounds (broadcast).
        name: Group name.
        labels: Row labels (default ``"<name> <k>"``).
    """

    function: Callable[[BuildContext], ca.SX]
    lower: float | tuple[float, ...] = 0.0
    upper: float | tuple[float, ...] = 0.0
    name: str = "user constraint"
    labels: tuple[str, ...] | None = None

    def rows(self, ctx: BuildContext) -> list[Rows]:  # noqa: D102
        expr = ca.SX(self.function(ctx))
        expr = ca.reshape(expr, int(expr.numel()), 1)
        labels = self.labels or tuple(
            f"{self.name} {k}" for k in range(int(expr.numel()))
        )
        return [Rows.make(self.name, expr, self.lower, self.upper, labels)]


@dataclass(frozen=True)
class ExpressionCost(Cost):
    """Any user CasADi scalar expression of ``(q, forces)`` as a cost.

    Attributes:
        function: ``function(ctx) -> SX`` scalar, built from the context's
            symbols (``ctx.q``, ``ctx.forces``, ``ctx.kin``).
        name: Name.
    """

    function: Callable[[BuildContext], ca.SX]
    name: str = "user cost"

    def expression(self, ctx: BuildContext) -> ca.SX:  # noqa: D102
        value = ca.SX(self.function(ctx))
        if value.numel() != 1:
            raise InvalidInputError(
                self.name, value.shape, "a cost must be a scalar"
            )
        return value
