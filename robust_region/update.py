r"""Recompute a robust polyhedron after its contacts move (paper, sec. IX).

The paper's conclusion asks "to recompute, in a few milliseconds, a new
polyhedron based on the contact shifts". A region computed by
:func:`track_polyhedron` keeps, for every direction :math:`d_j` of its
recursive projection, the support SOCP's primal-dual solution
:math:`(x_j, s_j, z_j)`: the extremal CoM with its force certificate,
and the dual multipliers that prove the support value. After a change
of the stance that keeps its structure (the same number of contacts and
accelerations, the same safeguards: contacts moved or turned, other
frictions or force limit), :func:`update_polyhedron`

1. **checks the old certificates against the new stance**
   (:func:`robust_region.certificates.certify`), without solving: the
   forces are corrected by a small weighted least-squares step onto the
   new equilibrium equations :math:`A_1 f + A_2(g_k) c = T(g_k)`
   (appendix A) and must meet the friction cones, force limits and CoM
   ball (inner certificate); the old multipliers, by weak duality, bound
   the new support function from above (outer certificate). A direction
   whose bounds are within a small share of ``tol`` is reused as is;
2. **re-solves the others** with clarabel, warm in the sense of
   :class:`~robust_region.solver.ConicSolver`: one problem object for
   the new stance, its symbolic factorization done once, only the cost
   vector changing between directions; every solution is checked the
   same way;
3. rebuilds :math:`P_{inner} = \operatorname{conv}\{c_j\}` and
   :math:`P_{outer} = \bigcap_j \{d_j^T c \le \bar h_j\}` and, if their
   volume gap is above ``tol``, **refines** them with new support SOCPs
   in the normals of the inner facets with the largest uncertainty,
   down to ``refine_to * tol``.

Tracked regions need a stance with both safeguards of section II-B, a
CoM ball and a force limit: the outer certificates charge the dual
residual to the bounds they give every variable (without them, every
plane's bound would be infinite); other stances raise
:class:`~robust_region.exceptions.InvalidInputError` and are computed
with :func:`~robust_region.region.robust_polyhedron`.

It falls back to a computation from scratch (:func:`track_polyhedron`,
started from the old region's directions, which saves most of the
geometry of Algorithm 1) when the structure changed (a contact added or
removed, a safeguard added or dropped, another mass) or when the
refinement needs more than ``max_refine`` new directions per old one (a
large shift); the result says which path it took
(:attr:`TrackedRegion.update`).

**What is certified.** Up to floating-point rounding of the checks:

* every vertex of the inner approximation is a CoM with a checked force
  certificate for the new stance and every :math:`g_k` (equilibrium
  rows exact, cones, limits and ball within
  :data:`~robust_region.certificates.FEASIBILITY_TOL` of the weight or
  the stance's length): :math:`P_{inner} \subseteq P'`;
* every plane :math:`d_j^T c \le \bar h_j` of the outer approximation
  holds on the whole new region by weak duality: :math:`\bar h_j` is
  the objective of a dual-feasible point of the new support SOCP (its
  residual charged to the bounds of the feasible set given by the force
  limit and the CoM ball), not merely the value at a feasible point,
  which only bounds the support function from below. So
  :math:`P' \subseteq P_{outer}`. A plane is a support plane of
  :math:`P'` up to its certified slack :math:`\bar h_j - d_j^T c_j`:
  at most :data:`GAP_SHARE` of ``tol`` (times the old region's volume
  over its area) for reused directions, clarabel's accuracy (about
  1e-8 m) for re-solved ones;
* the gap :math:`(V_{out} - V_{in}) / V_{in}` is measured on these two
  polyhedra, so the result agrees with any correct computation of
  :math:`P'`, from scratch or not, within that gap.

The planes of regions from :func:`track_polyhedron` carry the same dual
bounds (clarabel's multipliers, checked the same way).

**Cost** (``benchmarks/bench_update.py``, paper's case, 1 % gap, 206
directions, a shared 2-core machine): after a shift of 1 mm to 1 cm of
one contact, 34 old certificates still pass the check (directions whose
support does not load the moved contact) and 172 are re-solved, about
73 ms of CPU against 190 ms for a computation from scratch in the same
run (410 ms with the engine before its incremental geometry); from 2 cm
on, a few refinement steps are added (140-220 ms). The
re-solves dominate: the old force certificates of the directions that
load the moved contact are first-order wrong (their CoM was on the old
boundary), so that the check certifies them only loosely; a batched
warm-started interior-point re-solve in numpy was measured slower per
iteration than clarabel and is not used.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from .certificates import (
    Certificates,
    SupportLayout,
    certify,
    convert_state,
    support_layout,
)
from .equilibrium import StanceUnits, stance_units
from .exceptions import (
    GeometryError,
    InfeasibleError,
    InvalidInputError,
    NoEquilibriumError,
)
from .polyhedron import Polyhedron
from .projection3d import RecursiveProjection3D
from .region import (
    CONVERGED_REASONS,
    DEFAULT_MAX_ITER_3D,
    Region,
    as_acceleration_set,
    start_directions,
)
from .socp import SupportProblem, build_support_problem
from .solver import ConicSolver, fast_solver_options
from .stance import Stance

__all__ = [
    "SupportRecord",
    "TrackedRegion",
    "UpdateReport",
    "track_polyhedron",
    "update_polyhedron",
]

#: Share of ``tol`` that the certified slack of the reused planes may
#: cost [-]: a reused direction is accepted when its dual bound is within
#: ``GAP_SHARE * tol * V / S`` of its certified point (V and S the
#: volume and area of the old inner approximation), so that all the
#: slacks together add at most about this share of ``tol`` to the gap.
GAP_SHARE = 0.05

#: Default fraction of ``tol`` that a refinement aims at [-]: updates
#: that refine leave some room for the next small shift, whose reused
#: directions then usually meet ``tol`` without a new SOCP.
DEFAULT_REFINE_TO = 0.8

#: Default largest number of new directions of a refinement, per old
#: direction [-]: beyond it (a large shift, whose old directions fit the
#: new region badly) the update gives up and computes from scratch.
DEFAULT_MAX_REFINE = 0.5

#: Distance [m] within which an outer vertex lies on a plane.
INCIDENCE_TOL = 1e-9

#: Why an update took the path it did (:attr:`UpdateReport.path`).
PATHS = frozenset({"scratch", "reuse", "refine", "full"})


@dataclass(frozen=True)
class SupportRecord:
    """The certified support data of a tracked region.

    Row j is the support query in direction :math:`d_j`; the scaled
    vectors are those of the SOCP (:mod:`robust_region.socp`) in the
    units ``units``, kept to warm-start the next update.

    Attributes:
        directions: Unit directions :math:`d_j`, shape (N, 3).
        points: Certified CoMs :math:`c_j` [m], shape (N, 3) (the inner
            approximation is their convex hull).
        lower: :math:`d_j^T c_j` [m], shape (N,).
        upper: Certified upper bounds :math:`\\bar h_j` of the support
            function [m], shape (N,) (the outer planes' offsets).
        forces: Force certificates :math:`f_{j,k,i}` [N] of ``points``,
            shape (N, K, n, 3): contact i, acceleration k.
        x: SOCP primal solutions, shape (N, n_vars).
        s: SOCP slacks, shape (N, n_rows).
        z: SOCP duals, shape (N, n_rows).
        units: Units of ``x``, ``s`` and ``z``.
    """

    directions: np.ndarray
    points: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    forces: np.ndarray
    x: np.ndarray
    s: np.ndarray
    z: np.ndarray
    units: StanceUnits

    def __post_init__(self) -> None:
        """Freeze the arrays."""
        for value in vars(self).values():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)

    def __len__(self) -> int:
        """Number of directions."""
        return int(self.directions.shape[0])


@dataclass(frozen=True)
class UpdateReport:
    """How a tracked region was obtained.

    Attributes:
        path: ``"scratch"`` (:func:`track_polyhedron`), ``"reuse"`` (the
            reused directions met ``tol``), ``"refine"`` (reused, then
            refined with new SOCPs) or ``"full"`` (an update that fell
            back to a computation from scratch).
        reused: Old directions whose certificates passed the check for
            the new stance (no SOCP).
        resolved: Old directions re-solved with clarabel.
        refined: New directions added by the refinement.
        reason: Why a ``"full"`` update fell back (None otherwise).
    """

    path: str
    reused: int = 0
    resolved: int = 0
    refined: int = 0
    reason: str | None = None

    def __post_init__(self) -> None:
        """Check the path.

        Raises:
            InvalidInputError: A path not in :data:`PATHS`.
        """
        if self.path not in PATHS:
            raise InvalidInputError("path", self.path, f"not in {PATHS}")


@dataclass(frozen=True, kw_only=True)
class TrackedRegion(Region):
    """A 3D robust region with the certificates needed to update it.

    A :class:`~robust_region.region.Region` (``method == "recursive"``)
    whose inner approximation is the convex hull of ``record.points`` and
    whose outer approximation is the intersection of the planes
    :math:`d_j^T c \\le \\bar h_j` of ``record`` (see the module
    docstring for what they certify).

    Attributes:
        stance: The stance it is the region of.
        record: The certified support data.
        update: How it was obtained.
    """

    stance: Stance
    record: SupportRecord
    update: UpdateReport


# -- SOCPs with their duals --------------------------------------------------


class _RecordingSolver(ConicSolver):
    """A :class:`~robust_region.solver.ConicSolver` keeping its duals.

    The accepted solution of :meth:`solve` is the last one clarabel
    returned, whose slacks ``s`` and duals ``z`` are kept here: they
    are the outer certificates and the warm starts of the updates.
    """

    last_s: np.ndarray
    last_z: np.ndarray

    def _run(self, direction: np.ndarray | None) -> Any:
        """Solve, and keep the slacks and duals of the solution."""
        solution = super()._run(direction)
        self.last_s = np.asarray(solution.s, dtype=float)
        self.last_z = np.asarray(solution.z, dtype=float)
        return solution


class _Support:
    """Support queries of one problem, recording :math:`(d, x, s, z)`.

    Args:
        problem: The support problem.
        options: Clarabel settings.
    """

    def __init__(
        self, problem: SupportProblem, options: Mapping[str, Any]
    ) -> None:
        self.problem = problem
        self.solver = _RecordingSolver(
            problem.conic, **fast_solver_options(options)
        )
        self.directions: list[np.ndarray] = []
        self.x: list[np.ndarray] = []
        self.s: list[np.ndarray] = []
        self.z: list[np.ndarray] = []

    @property
    def calls(self) -> int:
        """SOCPs solved."""
        return self.solver.calls

    def solve(self, direction: np.ndarray) -> np.ndarray:
        """Solve in ``direction`` and record; returns :math:`x`.

        Raises:
            InfeasibleError: No CoM is robust (from the solver).
            SolverError: Other solver failures.
        """
        d = np.asarray(direction, dtype=float)
        solution = self.solver.solve(self.problem.cost(d), direction=d)
        self.directions.append(d.copy())
        self.x.append(solution.x)
        self.s.append(self.solver.last_s)
        self.z.append(self.solver.last_z)
        return solution.x

    def __call__(self, direction: np.ndarray) -> np.ndarray:
        """The oracle of :class:`RecursiveProjection3D`: the CoM [m]."""
        return self.problem.point(self.solve(direction))

    def arrays(
        self, start: int = 0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(directions, x, s, z)`` recorded from query ``start`` on."""
        return (
            np.array(self.directions[start:]),
            np.array(self.x[start:]),
            np.array(self.s[start:]),
            np.array(self.z[start:]),
        )


# -- geometry of the certified sets -------------------------------------------


@dataclass(frozen=True)
class _Geometry:
    """The two approximations of a set of certified support data.

    Kept as qhull's output (cheap to rebuild at every refinement step);
    :meth:`inner` and :meth:`outer` build the polyhedra once at the end.
    """

    points: np.ndarray  # (N, 3) certified CoMs [m]
    hull: ConvexHull  # of the points
    directions: np.ndarray  # (N, 3) plane normals
    offsets: np.ndarray  # (N,) plane offsets [m]
    corners: np.ndarray  # (V, 3) vertices of the outer intersection [m]
    outer_volume: float  # [m^3]

    @property
    def relative_gap(self) -> float:
        """:math:`(V_{out} - V_{in}) / V_{in}` [-]."""
        inner = float(self.hull.volume)
        return (self.outer_volume - inner) / inner

    def inner(self) -> Polyhedron:
        """:math:`\\operatorname{conv}\\{c_j\\}`, coplanar triangles merged."""
        equations = self.hull.equations
        keys = np.round(equations / INCIDENCE_TOL)
        _, first = np.unique(keys, axis=0, return_index=True)
        facets = equations[np.sort(first)]
        vertices = self.points[self.hull.vertices]
        return Polyhedron(facets[:, :3], -facets[:, 3], vertices)

    def outer(self) -> Polyhedron:
        """:math:`\\bigcap_j \\{d_j^T c \\le \\bar h_j\\}`, facet planes."""
        corners = self.corners
        scale = 1.0 + float(np.max(np.abs(corners)))
        residual = corners @ self.directions.T - self.offsets
        on = (np.abs(residual) <= INCIDENCE_TOL * scale).sum(axis=0) >= 3
        planes = np.hstack([self.directions, self.offsets[:, None]])[on]
        _, first = np.unique(
            np.round(planes * 1e12), axis=0, return_index=True
        )
        index = np.flatnonzero(on)[np.sort(first)]
        return Polyhedron(self.directions[index], self.offsets[index], corners)


def _geometry(
    points: np.ndarray, directions: np.ndarray, offsets: np.ndarray
) -> _Geometry:
    """Inner hull of ``points`` and outer intersection of the planes.

    The plane offsets are raised to the largest :math:`d_j^T c` over the
    points (certified points within the feasibility tolerance can be a
    hair beyond a certified plane), so that inner is inside outer.

    Raises:
        GeometryError: The points are flat or the planes do not bound a
            polytope around them (qhull failures).
    """
    if points.shape[0] < 4:
        raise GeometryError(
            f"inner hull failed: {points.shape[0]} certified support "
            "points, at least 4 needed"
        )
    try:
        hull = ConvexHull(points)
    except QhullError as exn:
        raise GeometryError(f"inner hull failed: {exn}") from exn
    offsets = np.maximum(offsets, np.max(directions @ points.T, axis=1))
    interior = points[hull.vertices].mean(axis=0)
    halfspaces = np.hstack([directions, -offsets[:, None]])
    try:
        cut = HalfspaceIntersection(halfspaces, interior)
        corners = cut.intersections
        if not np.isfinite(corners).all():
            raise GeometryError("the planes do not bound the region")
        outer_hull = ConvexHull(corners)
    except QhullError as exn:
        raise GeometryError(f"outer intersection failed: {exn}") from exn
    return _Geometry(
        points=points,
        hull=hull,
        directions=directions,
        offsets=offsets,
        corners=corners[outer_hull.vertices],
        outer_volume=float(outer_hull.volume),
    )


# -- regions from certified data ----------------------------------------------


def _region(
    stance: Stance,
    problem: SupportProblem,
    record: SupportRecord,
    geometry: _Geometry,
    *,
    tol: float,
    report: UpdateReport,
    iterations: int,
    solver_calls: int,
    start: float,
    timings: dict[str, float],
    stop_reason: str | None = None,
) -> TrackedRegion:
    """Assemble a :class:`TrackedRegion`."""
    gap = geometry.relative_gap
    if stop_reason is None:
        stop_reason = "tol" if gap <= tol else "max_iter"
    return TrackedRegion(
        dimension=3,
        method="recursive",
        inner=geometry.inner(),
        outer=geometry.outer(),
        iterations=iterations,
        solver_calls=solver_calls,
        time_s=time.perf_counter() - start,
        timings=timings,
        accelerations=problem.accelerations,
        converged=stop_reason in CONVERGED_REASONS,
        tol=float(tol),
        abs_tol=0.0,
        stop_reason=stop_reason,
        directions=np.array(record.directions),
        stance=stance,
        record=record,
        update=report,
    )


def _record(
    problem: SupportProblem,
    layout: SupportLayout,
    directions: np.ndarray,
    x: np.ndarray,
    s: np.ndarray,
    z: np.ndarray,
    certificates: Certificates | None = None,
) -> SupportRecord:
    """Certify solutions and keep them as a record.

    Directions whose force certificate fails the check, or without a
    finite dual bound, are dropped (clarabel's solutions are about 1e-9
    off the cones and pass; none failed in the tests).
    """
    if certificates is None:
        certificates = certify(problem, layout, directions, x, z)
    keep = certificates.feasible & np.isfinite(certificates.upper)
    return SupportRecord(
        directions=np.array(directions[keep]),
        points=np.array(certificates.points[keep]),
        lower=np.array(certificates.lower[keep]),
        upper=np.array(certificates.upper[keep]),
        forces=np.array(certificates.forces[keep]),
        x=np.array(x[keep]),
        s=np.array(s[keep]),
        z=np.array(z[keep]),
        units=stance_units(problem.stance),
    )


def _check_request(tol: float, refine_to: float, max_refine: float) -> None:
    """Validate the requests of :func:`update_polyhedron`.

    Raises:
        InvalidInputError: ``tol`` not > 0, ``refine_to`` outside
            (0, 1] or a negative ``max_refine``.
    """
    if not (math.isfinite(tol) and tol > 0):
        raise InvalidInputError("tol", tol, "must be finite and > 0")
    if not 0 < refine_to <= 1:
        raise InvalidInputError("refine_to", refine_to, "must be in (0, 1]")
    if not (math.isfinite(max_refine) and max_refine >= 0):
        raise InvalidInputError(
            "max_refine", max_refine, "must be finite and >= 0"
        )


def track_polyhedron(
    stance: Stance,
    accelerations: Any,
    *,
    tol: float = 1e-2,
    refine_to: float = DEFAULT_REFINE_TO,
    max_iter: int | None = None,
    directions: npt.ArrayLike | None = None,
    **solver_options: Any,
) -> TrackedRegion:
    """Robust polyhedron P from scratch, with its update certificates.

    Algorithm 1 (:class:`~robust_region.projection3d.RecursiveProjection3D`
    on the stacked SOCP 19, as ``robust_polyhedron(method="recursive")``)
    to ``refine_to * tol``, keeping every support query's primal-dual
    solution; the approximations are then rebuilt from the checked
    certificates (see the module docstring), so that they certify the
    same things as those of :func:`update_polyhedron`.

    Args:
        stance: Contacts, mass and safeguards.
        accelerations: G as an
            :class:`~robust_region.accelerations.AccelerationSet` or
            vectors :math:`g_k` (K, 3) [m/s^2].
        tol: Requested relative volume gap [-].
        refine_to: Fraction of ``tol`` the projection refines to [-]
            (room for the next updates).
        max_iter: Iteration budget; None for
            :data:`~robust_region.region.DEFAULT_MAX_ITER_3D`.
        directions: Start directions of Algorithm 1, shape ``(m, 3)``
            (another region's, see
            :func:`~robust_region.region.robust_polyhedron`); None for the
            six axes.
        **solver_options: Clarabel settings.

    Returns:
        The tracked region (``update.path == "scratch"``).

    Raises:
        NoEquilibriumError: No CoM is robust for this G.
        EmptyRegionError: P is flat.
        InvalidInputError: Bad ``tol`` or ``refine_to``, or a stance
            without a CoM ball or a force limit (the outer certificates
            need both).
        SolverError, GeometryError: Numerical failures.
    """
    start = time.perf_counter()
    _check_request(tol, refine_to, DEFAULT_MAX_REFINE)
    init = start_directions(directions)
    G = as_acceleration_set(accelerations)
    budget = DEFAULT_MAX_ITER_3D if max_iter is None else int(max_iter)
    problem = build_support_problem(stance, G.accelerations)
    layout = support_layout(problem)
    _require_bounded(stance, layout)
    support = _Support(problem, solver_options)
    try:
        engine = RecursiveProjection3D(support, init_directions=init)
    except InfeasibleError as exn:
        raise NoEquilibriumError(problem.accelerations) from exn
    reason = engine.run(tol=refine_to * tol, max_iter=budget)
    solve_time = support.solver.time
    directions, x, s, z = support.arrays()
    record = _record(problem, layout, directions, x, s, z)
    geometry = _geometry(record.points, record.directions, record.upper)
    stop = reason if reason in CONVERGED_REASONS else None
    if geometry.relative_gap > tol and stop is not None:
        stop = None  # the certified pair is coarser than the engine's
    return _region(
        stance,
        problem,
        record,
        geometry,
        tol=tol,
        report=UpdateReport(path="scratch"),
        iterations=engine.iterations,
        solver_calls=support.calls,
        start=start,
        timings={"socp": solve_time},
        stop_reason=stop,
    )


def _require_bounded(stance: Stance, layout: SupportLayout) -> None:
    """Check that the dual bounds of the support SOCPs can be finite.

    The outer certificate charges the dual residual to bounds of every
    variable: the forces need the force limit, the CoM the CoM ball
    (:meth:`~robust_region.certificates.SupportLayout.bounds`); an
    unbounded column makes every plane's bound infinite.

    Raises:
        InvalidInputError: If the stance lacks a force limit or a CoM
            ball (or its force limit is too large to enter the SOCP).
    """
    bounds = layout.bounds()
    missing = [
        name
        for name, block in (
            ("com_ball", bounds[:3]),
            ("force_limit", bounds[3:]),
        )
        if not np.all(np.isfinite(block))
    ]
    if missing:
        raise InvalidInputError(
            "stance",
            {name: getattr(stance, name) for name in missing},
            "a stance with both a CoM ball and a force limit (at most "
            "1e6 m|g|): the outer certificates of tracked regions bound "
            "the dual residual by them; use robust_polyhedron for "
            "stances without",
        )


def _same_structure(old: SupportRecord, layout: SupportLayout) -> bool:
    """Whether the old solutions live in the new problem's spaces."""
    return (
        old.x.shape[1] == layout.n_vars
        and old.z.shape[1] == layout.n_rows
        and old.forces.shape[1:3] == (layout.n_sets, layout.n_contacts)
    )


def update_polyhedron(
    P: TrackedRegion,
    new_stance: Stance,
    accelerations: Any = None,
    *,
    tol: float | None = None,
    refine_to: float = DEFAULT_REFINE_TO,
    max_refine: float = DEFAULT_MAX_REFINE,
    max_iter: int | None = None,
    **solver_options: Any,
) -> TrackedRegion:
    """The robust polyhedron of a changed stance, from the old one's.

    See the module docstring for the steps and for exactly what the
    result certifies.

    Args:
        P: The previous region (:func:`track_polyhedron` or an earlier
            update).
        new_stance: The stance after the change (contacts moved or
            turned, frictions or force limit changed).
        accelerations: G for the new region (the same number of
            vertices); defaults to P's.
        tol: Requested relative volume gap [-]; defaults to P's.
        refine_to: Fraction of ``tol`` a refinement aims at [-].
        max_refine: Largest number of new directions of the refinement
            per old direction [-]; beyond it the region is computed from
            scratch.
        max_iter: Iteration budget of a computation from scratch; None
            for :data:`~robust_region.region.DEFAULT_MAX_ITER_3D`.
        **solver_options: Clarabel settings.

    Returns:
        The new tracked region; ``update`` says which path it took.

    Raises:
        InvalidInputError: ``P`` is not a tracked region, bad ``tol``,
            ``refine_to`` or ``max_refine``, or the new stance lacks a
            CoM ball or a force limit.
        NoEquilibriumError: The new stance has no robust CoM.
        SolverError, GeometryError: Numerical failures.
    """
    start = time.perf_counter()
    if not isinstance(P, TrackedRegion):
        raise InvalidInputError(
            "P",
            type(P).__name__,
            "expected a TrackedRegion (from track_polyhedron or "
            "update_polyhedron)",
        )
    if tol is not None:
        tol_ = float(tol)
    else:
        tol_ = 1e-2 if P.tol is None else float(P.tol)
    _check_request(tol_, refine_to, max_refine)
    G = as_acceleration_set(
        P.accelerations if accelerations is None else accelerations
    )

    def full(reason: str) -> TrackedRegion:
        # From the old directions: the new region is another one, but
        # usually close (a contact added, a large shift).
        region = track_polyhedron(
            new_stance,
            G,
            tol=tol_,
            refine_to=refine_to,
            max_iter=max_iter,
            directions=P.record.directions if len(P.record) else None,
            **solver_options,
        )
        return _with(region, start, UpdateReport(path="full", reason=reason))

    problem = build_support_problem(new_stance, G.accelerations)
    try:
        layout = support_layout(problem)
    except InvalidInputError:
        return full("unsupported problem structure")
    _require_bounded(new_stance, layout)
    old = P.record
    if len(old) == 0 or not _same_structure(old, layout):
        return full("the contact set, G or the safeguards changed")
    units = stance_units(new_stance)
    try:
        x0, s0, z0 = convert_state(
            layout, old.units, units, old.x, old.s, old.z
        )
    except InvalidInputError:
        return full("the weight changed")
    timings: dict[str, float] = {}

    # 1. The old certificates, checked for the new stance.
    tic = time.perf_counter()
    directions = np.array(old.directions)
    N = directions.shape[0]
    accept_gap = (
        GAP_SHARE * tol_ * float(P.inner.volume) / max(_area(P.inner), 1e-300)
    )
    found = certify(problem, layout, directions, x0, z0)
    reused = found.feasible & (found.upper - found.lower <= accept_gap)
    timings["check"] = time.perf_counter() - tic

    # 2. Clarabel for the others (one solver: only the cost changes).
    tic = time.perf_counter()
    pending = np.flatnonzero(~reused)
    support = _Support(problem, solver_options)
    try:
        for j in pending:
            support.solve(directions[j])
    except InfeasibleError as exn:
        raise NoEquilibriumError(problem.accelerations) from exn
    kept = _record(
        problem,
        layout,
        directions[reused],
        x0[reused],
        s0[reused],
        z0[reused],
        _select(found, reused),
    )
    if pending.size:
        kept = _concat(kept, _record(problem, layout, *support.arrays()))
    timings["resolve"] = time.perf_counter() - tic

    # 3. Geometry, then refinement.
    tic = time.perf_counter()
    try:
        geometry = _geometry(kept.points, kept.directions, kept.upper)
    except GeometryError as exn:
        return full(f"the certificates give no region ({exn})")
    timings["geometry"] = time.perf_counter() - tic
    path = "reuse"
    first = len(support.directions)
    record = kept
    if geometry.relative_gap > tol_:
        tic = time.perf_counter()
        path = "refine"
        limit = math.ceil(max_refine * N)
        # Seed Algorithm 1 with SOCP solutions only (see _seeded_engine):
        # the reused directions are re-solved first.
        for j in np.flatnonzero(reused):
            support.solve(directions[j])
        first = len(support.directions)
        engine = _seeded_engine(problem, support, first)
        reason = engine.run(tol=refine_to * tol_, max_iter=limit)
        while True:
            if reason not in CONVERGED_REASONS:
                return full(
                    f"the refinement needed more than {limit} new "
                    f"directions (max_refine = {max_refine:g} per old one)"
                )
            record = _record(problem, layout, *support.arrays())
            geometry = _geometry(
                record.points, record.directions, record.upper
            )
            if geometry.relative_gap <= tol_:
                break
            # The reused planes' slack: a few more steps.
            reason = engine.run(
                tol=0.5 * engine.relative_gap,
                max_iter=max(limit - engine.iterations, 0),
            )
        timings["refine"] = time.perf_counter() - tic
    timings["socp"] = support.solver.time
    report = UpdateReport(
        path=path,
        reused=int(reused.sum()),
        resolved=int(pending.size),
        refined=len(support.directions) - first,
    )
    return _region(
        new_stance,
        problem,
        record,
        geometry,
        tol=tol_,
        report=report,
        iterations=report.refined,
        solver_calls=support.calls,
        start=start,
        timings=timings,
    )


def _seeded_engine(
    problem: SupportProblem, support: _Support, count: int
) -> RecursiveProjection3D:
    """Algorithm 1 seeded with the first ``count`` queries of ``support``.

    The engine queries its initial directions in order; those are
    answered from the recorded clarabel solutions (no new SOCP), every
    later query by ``support`` (a new SOCP, recorded). Only SOCP
    solutions seed it: the engine places each plane at the support
    point's value, which for a re-solved direction is optimal to
    clarabel's accuracy.
    """
    directions = np.array(support.directions[:count])
    answers = [problem.point(x) for x in support.x[:count]]
    seeded = 0

    def oracle(direction: np.ndarray) -> np.ndarray:
        nonlocal seeded
        if seeded < count and np.allclose(
            direction, directions[seeded], rtol=0.0, atol=1e-12
        ):
            seeded += 1
            return answers[seeded - 1]
        seeded = count
        return support(direction)

    if count < 4:
        return RecursiveProjection3D(oracle)
    return RecursiveProjection3D(oracle, init_directions=directions)


def _select(found: Certificates, mask: np.ndarray) -> Certificates:
    """The rows ``mask`` of certificates."""
    return Certificates(
        found.points[mask],
        found.forces[mask],
        found.lower[mask],
        found.upper[mask],
        found.feasible[mask],
    )


def _area(polyhedron: Polyhedron) -> float:
    """Surface area [m^2] of a polyhedron (qhull on its vertices)."""
    return float(ConvexHull(np.asarray(polyhedron.vertices)).area)


def _concat(a: SupportRecord, b: SupportRecord) -> SupportRecord:
    """Two records of the same problem, one after the other."""
    return SupportRecord(
        directions=np.concatenate([a.directions, b.directions]),
        points=np.concatenate([a.points, b.points]),
        lower=np.concatenate([a.lower, b.lower]),
        upper=np.concatenate([a.upper, b.upper]),
        forces=np.concatenate([a.forces, b.forces]),
        x=np.concatenate([a.x, b.x]),
        s=np.concatenate([a.s, b.s]),
        z=np.concatenate([a.z, b.z]),
        units=a.units,
    )


def _with(
    region: TrackedRegion, start: float, report: UpdateReport
) -> TrackedRegion:
    """``region`` with another report and the time since ``start``."""
    return dataclasses.replace(
        region, update=report, time_s=time.perf_counter() - start
    )
