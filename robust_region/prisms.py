"""Robust polyhedron as an intersection of oblique prisms (section V-B).

For one acceleration :math:`g_k`, the CoM set in equilibrium is invariant
by translation along :math:`g_k` (only :math:`g_k \\times c` enters eq. 2):
it is an infinite prism of axis :math:`\\rho_k = g_k / g_{kz}` (eq. 30)
over a base polygon in the plane :math:`c_z = 0` (eq. 28), computed by
the 2D recursive projection. With the oblique projection
:math:`\\psi_k(c) = (c_x - \\rho_{kx} c_z,\\; c_y - \\rho_{ky} c_z)` (eq. 34),
a base :math:`a^T c_2 \\le b` becomes the 3D half-space

.. math::

    [a_x,\\; a_y,\\; -a^T \\rho_{k,xy}]\\, c \\le b,

and P is the intersection of the K prisms.

Safeguards (section II-B):

* the **force limit** applies to each force set separately, so it is part
  of each base problem and the intersection is exact;
* the **CoM ball** is not a prism. Each base is computed for the ball's
  part of its prism (the oblique projection of
  :math:`\\{c \\in \\text{ball}: \\text{equilibrium under } g_k\\}`), which
  keeps the base bounded for bilateral stances and does not change
  :math:`\\text{prism}_k \\cap \\text{ball}`; the intersection is then cut
  by a polytope inscribed in the ball for the inner approximation and by
  one circumscribing it for the outer approximation.

Precision (``tol``) is that of the result: the relative volume gap
:math:`(V_{out} - V_{in}) / V_{in}` of the two intersections. The paper
notes that the prism method cannot target a precision, since the size of
the intersection is unknown before computing it (section VI). Here the
bases are first refined uniformly (to half of ``tol`` as relative area
gap); then, as long as the 3D gap is above ``tol``, the intersection is
refined where it is uncertain, in the manner of Algorithm 1: every facet
:math:`F` of the inner intersection lies on the prism of one base edge
(or on the inner ball polytope), and its uncertainty volume
:math:`\\nu(F) = \\{c \\in P_\\text{outer} \\mid n^T c \\ge o\\}` (eq. 20,
computed like the recursive method's) bounds the part of the gap that
refining that edge can remove, since :math:`\\nu(F)` lies in the prism
over the edge's uncertainty triangle. The edges (and ball facets) of the
largest :math:`\\nu` are refined, one support query per edge, and the
intersection is recomputed. Parts of a base that the other prisms or the
ball cut away are never refined.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import scipy.spatial

from .accelerations import AccelerationSet, sphere_points
from .exceptions import (
    EmptyRegionError,
    InvalidInputError,
    UnboundedRegionError,
)
from .polygon import Polygon
from .polyhedron import HALFSPACE_TOL, Polyhedron, polyhedron_from_halfspaces
from .projection2d import RecursiveProjection2D
from .socp import build_support_problem
from .solver import SupportOracle, fast_solver_options
from .stance import Stance
from .uncertainty import uncertainty_volumes

#: Initial points of the polytopes inscribed in / circumscribing the CoM
#: ball, refined where the ball bounds the region. With 320 their volume
#: gap is 2.9 % (162: 5.7 %), so that coarse requests take one
#: intersection; on random stances 320 took less time than 162 or 642.
BALL_POINTS = 320

#: Relative area gap of the bases before the first intersection, as a
#: share of ``tol`` [-]: support queries (~0.1 ms) are cheap next to an
#: intersection round (10-200 ms), so the bases start finer than ``tol``
#: (0.5 took less time than 1 or 1/3 on random stances).
INITIAL_BASE_SHARE = 0.5

#: Finest relative area gap [-] the bases are refined to uniformly before
#: the first intersection; finer requests are met by targeted refinement.
INITIAL_BASE_TOL = 1e-3

#: Share of its uncertainty volume one refinement is assumed to remove;
#: sizes the batches of refinements between two intersections. Splitting
#: a triangle of a smooth boundary removes about 3/4 of its area, but a
#: support query costs ~0.1 ms and an intersection 10-200 ms, so batches
#: are sized generously (0.5 took the fewest rounds and the least time on
#: random stances, against 0.75).
REFINED_SHARE = 0.5

#: Predicted duration of an intersection round relative to the last one
#: (the intersections grow with the refinements), to stop before the time
#: limit rather than after.
ROUND_TIME_GROWTH = 2.0

#: Largest cosine between a new ball direction and a known one [-]:
#: closer directions add no information.
BALL_DIRECTION_COS = 1.0 - 1e-12

#: Facets of the inner intersection are matched to the stacked half-spaces
#: they lie on when their ``(unit normal, offset [m])`` differ by less.
MATCH_TOL = 1e-6


class _BallPolytopes:
    """Polytopes inscribed in and circumscribing the CoM ball.

    For unit directions :math:`u_i`, the inner polytope is the hull of the
    points :math:`c_0 + R u_i` of the sphere and the outer one the
    intersection of the tangent half-spaces
    :math:`u_i^T c \\le u_i^T c_0 + R`. It is the recursive projection of
    the ball with an exact support function: adding the normal of an inner
    facet splits that facet and cuts the outer polytope there.

    Args:
        center: Ball centre :math:`c_0` [m].
        radius: Ball radius :math:`R` [m].
        points: Initial number of directions (:func:`sphere_points`).
    """

    def __init__(self, center: np.ndarray, radius: float, points: int):
        self.center = np.asarray(center, dtype=float)
        self.radius = float(radius)
        self.directions = sphere_points(points)
        self.added = 0

    def halfspaces(self, *, outer: bool) -> tuple[np.ndarray, np.ndarray]:
        """``(normals, offsets)`` of the outer or inner polytope."""
        d = self.directions
        if outer:  # tangent planes at the points: contains the ball
            return d, d @ self.center + self.radius
        hull = scipy.spatial.ConvexHull(self.center + self.radius * d)
        return hull.equations[:, :3], -hull.equations[:, 3]

    def add(self, direction: np.ndarray) -> bool:
        """Add a unit direction unless a known one is the same.

        Returns:
            True when the direction was added.
        """
        if float(np.max(self.directions @ direction)) > BALL_DIRECTION_COS:
            return False
        self.directions = np.vstack([self.directions, direction])
        self.added += 1
        return True


def prism_halfspaces(
    A: np.ndarray, b: np.ndarray, axis: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """3D half-spaces of the prism of axis ``axis`` over ``A c2 <= b``.

    Args:
        A: Base normals, shape (m, 2).
        b: Base offsets, shape (m,) [m].
        axis: :math:`\\rho = (\\rho_x, \\rho_y, 1)`.

    Returns:
        ``(A3, b)`` with ``A3 = [A, -A rho_xy]``.
    """
    return np.column_stack([A, -A @ axis[:2]]), b


class _Stack:
    """Stacked half-spaces of one side (inner or outer) with their origin.

    Attributes:
        normals: Unit normals, shape (m, 3).
        offsets: Offsets [m], shape (m,).
        family: Base index ``k`` of each row, or ``K`` for the ball.
        base_normals: For base rows, the 2D normal of the base edge (the
            direction that refines it), shape (m, 2); zero for the ball.
    """

    def __init__(
        self,
        rows: list[tuple[np.ndarray, np.ndarray, np.ndarray | None]],
    ) -> None:
        normals, offsets, family, base = [], [], [], []
        for k, (A, b, A2) in enumerate(rows):
            norms = np.linalg.norm(A, axis=1)
            normals.append(A / norms[:, None])
            offsets.append(b / norms)
            family.append(np.full(len(b), k))
            base.append(np.zeros((len(b), 2)) if A2 is None else A2)
        self.normals = np.vstack(normals)
        self.offsets = np.concatenate(offsets)
        self.family = np.concatenate(family)
        self.base_normals = np.vstack(base)

    def match(self, polyhedron: Polyhedron) -> np.ndarray:
        """Row of each facet of ``polyhedron`` (-1 when none matches).

        A facet matches the row whose ``(normal, offset)`` is nearest to
        its own (a k-d tree query), if within :data:`MATCH_TOL`.
        """
        tree = scipy.spatial.cKDTree(
            np.column_stack([self.normals, self.offsets])
        )
        distance, row = tree.query(
            np.column_stack([polyhedron.A, polyhedron.b]),
            distance_upper_bound=MATCH_TOL,
        )
        return np.where(np.isfinite(distance), row, -1)


def _uncertainty_volumes(inner: Polyhedron, outer: Polyhedron) -> np.ndarray:
    """:math:`V(\\nu(F))` [m^3] of each inner facet F within ``outer``.

    :func:`~robust_region.uncertainty.uncertainty_volumes`, with vertices
    within :data:`~robust_region.polyhedron.HALFSPACE_TOL` of a plane (the
    accuracy of vertex enumeration) on it.
    """
    return uncertainty_volumes(inner, outer, eps=HALFSPACE_TOL)


def _select(volumes: np.ndarray, gap: float, allowed: float) -> int:
    """How many of the largest uncertainty volumes to refine.

    The uncertainty volumes overlap (their sum is at least the gap
    :math:`V_{out} - V_{in}`): in units of their sum, the excess to remove
    is ``(gap - allowed) / gap``, and each refinement is assumed to remove
    :data:`REFINED_SHARE` of its volume.

    Args:
        volumes: :math:`V(\\nu(F))` of the facets [m^3], sorted
            decreasingly.
        gap: :math:`V_{out} - V_{in}` [m^3].
        allowed: The gap that meets the request [m^3].

    Returns:
        The number of facets, at least 1.
    """
    total = float(volumes.sum())
    excess = total * max(gap - allowed, 0.0) / max(gap, 1e-300)
    cumulative = np.cumsum(volumes)
    return int(np.searchsorted(cumulative, excess / REFINED_SHARE)) + 1


class _CoarseInnerError(EmptyRegionError):
    """Internal: the inner intersection is empty but the outer one is not."""


def _intersect(
    stacks: tuple[_Stack, _Stack], interior: np.ndarray | None
) -> tuple[Polyhedron, Polyhedron]:
    """Inner and outer intersections of the stacked half-spaces.

    Args:
        stacks: The inner and outer half-spaces.
        interior: A point strictly inside the inner intersection [m] (the
            centroid of a previous, smaller inner intersection), or None
            to find one (Chebyshev LP).

    Raises:
        EmptyRegionError: Both intersections are empty or flat.
        _CoarseInnerError: Only the inner intersection is.
    """
    inner_stack, outer_stack = stacks
    inner = None
    if interior is not None:
        try:
            inner = polyhedron_from_halfspaces(
                inner_stack.normals,
                inner_stack.offsets,
                interior_point=interior,
            )
        except InvalidInputError:  # not strictly inside after all
            inner = None
    if inner is None:
        try:
            inner = polyhedron_from_halfspaces(
                inner_stack.normals, inner_stack.offsets
            )
        except EmptyRegionError as exn:
            try:
                polyhedron_from_halfspaces(
                    outer_stack.normals, outer_stack.offsets
                )
            except EmptyRegionError:
                raise exn from None
            raise _CoarseInnerError(str(exn)) from exn
    # The inner polytope's centroid is strictly inside the outer one (which
    # contains it): no second Chebyshev LP.
    outer = polyhedron_from_halfspaces(
        outer_stack.normals,
        outer_stack.offsets,
        interior_point=inner.centroid,
    )
    return inner, outer


class _Prisms:
    """The K base polygons and the ball polytopes, refined on demand.

    Args:
        stance: Contacts, mass and safeguards.
        accelerations: The set G.
        axes: Prism axes :math:`\\rho_k`, shape (K, 3).
        solver_options: Clarabel settings.
        ball_points: Initial directions of the ball polytopes.
    """

    def __init__(
        self,
        stance: Stance,
        accelerations: AccelerationSet,
        axes: np.ndarray,
        solver_options: Mapping[str, Any],
        ball_points: int,
    ) -> None:
        self.axes = axes
        self.engines: list[RecursiveProjection2D] = []
        self.oracles: list[SupportOracle] = []
        for g, axis in zip(accelerations.accelerations, axes):
            problem = build_support_problem(
                stance, g[None, :], prism_axis=axis
            )
            oracle = SupportOracle(
                problem, **fast_solver_options(solver_options)
            )
            self.engines.append(RecursiveProjection2D(oracle))
            self.oracles.append(oracle)
        ball = stance.com_ball
        self.ball = (
            None
            if ball is None
            else _BallPolytopes(ball.center, ball.radius, ball_points)
        )
        # Half-spaces of each family and side, with the refinement count
        # they were computed at.
        self._rows: dict[tuple[int, bool], tuple[int, Any]] = {}

    @property
    def iterations(self) -> int:
        """Refinement steps so far (base queries and ball directions)."""
        added = 0 if self.ball is None else self.ball.added
        return sum(e.iterations for e in self.engines) + added

    @property
    def solver_calls(self) -> int:
        """SOCPs solved so far."""
        return sum(o.calls for o in self.oracles)

    @property
    def socp_time(self) -> float:
        """Time spent in clarabel so far [s]."""
        return sum(o.time for o in self.oracles)

    def _family_rows(
        self, k: int, outer: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Half-spaces of family ``k`` (a base, or ``K`` for the ball)."""
        if k < len(self.engines):
            count = self.engines[k].iterations
        else:
            assert self.ball is not None
            count = self.ball.added
        cached = self._rows.get((k, outer))
        if cached is not None and cached[0] == count:
            return cached[1]
        if k < len(self.engines):
            engine = self.engines[k]
            polygon = engine.outer() if outer else engine.inner()
            A3, b = prism_halfspaces(polygon.A, polygon.b, self.axes[k])
            rows: Any = (A3, b, polygon.A)
        else:
            assert self.ball is not None
            rows = (*self.ball.halfspaces(outer=outer), None)
        self._rows[(k, outer)] = (count, rows)
        return rows

    def stacks(self) -> tuple[_Stack, _Stack]:
        """The stacked inner and outer half-spaces."""
        families = len(self.engines) + (self.ball is not None)
        inner, outer = (
            _Stack([self._family_rows(k, side) for k in range(families)])
            for side in (False, True)
        )
        return inner, outer

    def refine(self, stack: _Stack, row: int, normal: np.ndarray) -> bool:
        """Refine the family of a stacked inner row where it lies.

        Args:
            stack: The inner stack.
            row: Row of the inner facet.
            normal: Its unit normal (3D).

        Returns:
            True when a step was made (False when that part is exact).
        """
        k = int(stack.family[row])
        if k < len(self.engines):
            return self.engines[k].refine(stack.base_normals[row])
        assert self.ball is not None
        return self.ball.add(normal)

    def bases(self) -> list[tuple[Polygon, Polygon]]:
        """The ``(inner, outer)`` base polygons."""
        return [(e.inner(), e.outer()) for e in self.engines]


def prism_intersection(
    stance: Stance,
    accelerations: AccelerationSet,
    *,
    tol: float,
    max_iter: int,
    solver_options: Mapping[str, Any],
    abs_tol: float = 0.0,
    time_limit: float | None = None,
    on_step: Callable[[float], None] | None = None,
    ball_points: int = BALL_POINTS,
) -> dict[str, Any]:
    """Inner/outer polyhedra of P by intersecting the K prisms.

    Refines until :math:`(V_{out} - V_{in}) / V_{in} \\le` ``tol`` or
    :math:`V_{out} - V_{in} \\le` ``abs_tol`` for the intersections (see
    the module docstring), or the budget is spent.

    Args:
        stance: Contacts, mass and safeguards.
        accelerations: The set G (every :math:`g_{kz} \\ne 0`).
        tol: Relative volume gap of the intersections [-] (the bases are
            first refined to the relative area gap
            :data:`INITIAL_BASE_SHARE` ``* tol``, at least
            :data:`INITIAL_BASE_TOL`).
        max_iter: Refinement steps in total: support queries on the bases
            after their initial three, plus directions added to the ball
            polytopes.
        solver_options: Clarabel settings.
        abs_tol: Absolute volume gap [m^3].
        time_limit: Wall-time budget [s]; checked before each step, the
            first intersection is always computed.
        on_step: Called after each step with the last known relative
            volume gap [-] (``inf`` before the first intersection).
        ball_points: Initial vertices of the ball polytopes.

    Returns:
        A dict with ``inner``, ``outer`` (Polyhedra), ``bases`` (list of
        ``(inner, outer)`` polygons), ``axes``, ``iterations``,
        ``solver_calls``, ``rounds`` (intersections computed),
        ``stop_reason`` (``"tol"``, ``"abs_tol"``, ``"exact"``,
        ``"max_iter"`` or ``"time_limit"``) and ``timings``.

    Raises:
        InvalidInputError: A horizontal :math:`g_k`.
        UnboundedRegionError: No CoM ball and all prism axes parallel.
        EmptyRegionError: The intersection is empty or flat (for the inner
            one: after spending the budget on refining the bases).
    """
    start = time.perf_counter()
    deadline = None if time_limit is None else start + time_limit
    axes = accelerations.prism_axes()
    spread = np.linalg.matrix_rank(axes[:, :2] - axes[0, :2], tol=1e-9)
    if stance.com_ball is None and spread == 0:
        raise UnboundedRegionError(None)
    gap = math.inf

    def step_done(_: float = math.nan) -> None:
        if on_step is not None:
            on_step(gap)

    def remaining() -> float | None:
        return None if deadline is None else deadline - time.perf_counter()

    def late() -> bool:
        return deadline is not None and time.perf_counter() >= deadline

    prisms = _Prisms(stance, accelerations, axes, solver_options, ball_points)
    # Uniform start: each base to a share of ``tol`` as its area gap, with
    # an equal share of the budget and of the time left each.
    for index, engine in enumerate(prisms.engines):
        left = remaining()
        engine.run(
            tol=max(INITIAL_BASE_SHARE * tol, INITIAL_BASE_TOL),
            max_iter=max_iter // len(axes),
            time_limit=None if left is None else left / (len(axes) - index),
            on_step=None if on_step is None else step_done,
        )
    intersection_time = 0.0
    rounds = 0
    interior: np.ndarray | None = None
    round_time = 0.0  # of the last intersection [s]
    while True:
        clock = time.perf_counter()
        if (
            interior is not None
            and deadline is not None
            and clock + ROUND_TIME_GROWTH * round_time > deadline
        ):
            # No time for another intersection: return the last one, which
            # is certified (later refinements only make it tighter).
            reason = "time_limit"
            break
        inner_stack, outer_stack = prisms.stacks()
        rounds += 1
        try:
            inner, outer = _intersect((inner_stack, outer_stack), interior)
        except _CoarseInnerError:
            # Empty inner, non-empty outer: P may be small. Refine every
            # base uniformly and retry, within the budget.
            intersection_time += time.perf_counter() - clock
            budget = max_iter - prisms.iterations
            before = prisms.iterations
            if budget > 0 and not late():
                for engine in prisms.engines:
                    engine.run(
                        tol=0.5 * engine.relative_gap,
                        max_iter=engine.iterations
                        + max(1, budget // len(axes)),
                        time_limit=remaining(),
                    )
            if prisms.iterations == before:
                raise
            continue
        interior = np.asarray(inner.centroid)
        volume_gap = outer.volume - inner.volume
        gap = volume_gap / inner.volume
        round_time = time.perf_counter() - clock
        if gap <= tol:
            reason = "tol"
        elif volume_gap <= abs_tol:
            reason = "abs_tol"
        elif prisms.iterations >= max_iter:
            reason = "max_iter"
        elif late():
            reason = "time_limit"
        else:
            reason = ""
        if reason:
            intersection_time += round_time
            break
        row = inner_stack.match(inner)
        volumes = np.where(row >= 0, _uncertainty_volumes(inner, outer), 0.0)
        order = np.argsort(-volumes)
        order = order[volumes[order] > 0.0]
        wanted = _select(volumes[order], volume_gap, tol * inner.volume)
        round_time = time.perf_counter() - clock
        intersection_time += round_time
        refined = 0
        for facet in order:
            if refined >= wanted or prisms.iterations >= max_iter or late():
                break
            if prisms.refine(inner_stack, int(row[facet]), inner.A[facet]):
                refined += 1
                step_done()
        if late():
            reason = "time_limit"
            break
        if refined == 0:
            # No facet to refine (unmatched facets): refine every base on
            # its largest uncertainty triangle instead.
            for engine in prisms.engines:
                if engine.relative_gap > 0.0 and prisms.iterations < max_iter:
                    engine.step()
                    refined += 1
                    step_done()
        if refined == 0:  # nothing left to refine: the gap is numerical
            reason = "exact"
            break
    end = time.perf_counter()
    socp_time = prisms.socp_time
    return {
        "inner": inner,
        "outer": outer,
        "bases": prisms.bases(),
        "axes": axes,
        "iterations": prisms.iterations,
        "solver_calls": prisms.solver_calls,
        "rounds": rounds,
        "stop_reason": reason,
        "timings": {
            "socp": socp_time,
            "polygons": end - start - intersection_time - socp_time,
            "intersection": intersection_time,
        },
    }
