"""Public entry points: CoM regions of (robust) static equilibrium.

* :func:`static_polygon`: the 2D static stability polygon (section II-A);
* :func:`robust_polygon`: the robust 2D polygon at a fixed CoM height
  (eq. 35-36, section VIII-C);
* :func:`robust_polyhedron`: the 3D robust polyhedron P for a polytope G,
  by recursive projection (Algorithm 1 over the stacked SOCP 19) or by
  intersecting oblique prisms (section V-B);
* :func:`bounds_polyhedron`: the conservative bounds formulation (eq. 8,
  solved as the SOCP 18) for a ball G of radius r.

Each returns a :class:`Region` holding an inner approximation (every point
of it is certified to be in equilibrium, up to the solver's tolerance) and
an outer approximation (every point outside is certified not to be).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from .accelerations import AccelerationSet, explicit
from .equilibrium import contact_rank
from .exceptions import (
    EmptyRegionError,
    InfeasibleError,
    InvalidInputError,
    NoEquilibriumError,
)
from .projection2d import RecursiveProjection2D
from .projection3d import RecursiveProjection3D
from .socp import build_support_problem
from .solver import SupportOracle, fast_solver_options
from .stance import Stance


class ConvexSet(Protocol):
    """What a region's inner and outer approximations provide."""

    A: np.ndarray
    b: np.ndarray
    vertices: np.ndarray

    def contains(self, points: npt.ArrayLike, tol: float = 0.0) -> np.ndarray:
        """Vectorized membership."""
        ...  # pragma: no cover


def _measure(convex: Any) -> float:
    """Area of a polygon or volume of a polyhedron."""
    if hasattr(convex, "area"):
        return float(convex.area)
    return float(convex.volume)


@dataclass(frozen=True)
class Region:
    """A CoM region with its inner and outer approximations.

    Attributes:
        dimension: 2 for polygons (CoM :math:`(x, y)`), 3 for polyhedra.
        method: ``"recursive"``, ``"bounds"`` or ``"prisms"``.
        inner: Inner approximation (conservative: certified points).
        outer: Outer approximation.
        iterations: Refinement iterations after initialization.
        solver_calls: SOCPs solved.
        time_s: Wall time [s].
        timings: Split of the wall time [s] (e.g. ``"socp"``,
            ``"geometry"``).
        height: CoM height of a polygon [m] (None for 3D regions).
        accelerations: Gravito-inertial vectors the region is robust to,
            (K, 3) [m/s^2]; for the bounds method, the ball's centre.
        radius: Radius of the ball G for the bounds method [m/s^2].
    """

    dimension: int
    method: str
    inner: Any
    outer: Any
    iterations: int
    solver_calls: int
    time_s: float
    timings: Mapping[str, float] = field(default_factory=dict)
    height: float | None = None
    accelerations: np.ndarray | None = None
    radius: float | None = None

    @property
    def measure_inner(self) -> float:
        """Area [m^2] or volume [m^3] of the inner approximation."""
        return _measure(self.inner)

    @property
    def measure_outer(self) -> float:
        """Area [m^2] or volume [m^3] of the outer approximation."""
        return _measure(self.outer)

    @property
    def relative_gap(self) -> float:
        """:math:`(M_{out} - M_{in}) / M_{in}` [-]."""
        return (self.measure_outer - self.measure_inner) / self.measure_inner

    @property
    def A(self) -> np.ndarray:
        """H-rep rows of the inner approximation (``A x <= b``)."""
        return np.asarray(self.inner.A)

    @property
    def b(self) -> np.ndarray:
        """H-rep offsets of the inner approximation [m]."""
        return np.asarray(self.inner.b)

    def contains(
        self,
        points: npt.ArrayLike,
        tol: float = 0.0,
        *,
        approximation: str = "inner",
    ) -> np.ndarray:
        """Vectorized membership in one of the approximations.

        Args:
            points: Shape (N, dimension) [m].
            tol: Slack on each inequality [m].
            approximation: ``"inner"`` (conservative, default) or
                ``"outer"``.

        Returns:
            Boolean mask of shape (N,).
        """
        if approximation == "inner":
            return self.inner.contains(points, tol)
        if approximation == "outer":
            return self.outer.contains(points, tol)
        raise InvalidInputError(
            "approximation", approximation, "expected 'inner' or 'outer'"
        )


def as_acceleration_set(accelerations: Any) -> AccelerationSet:
    """Accept an :class:`AccelerationSet` or an array of vectors (K, 3)."""
    if isinstance(accelerations, AccelerationSet):
        return accelerations
    return explicit(accelerations)


def _check_tolerances(tol: float, abs_tol: float, max_iter: int) -> None:
    if not np.isfinite(tol) or tol < 0:
        raise InvalidInputError("tol", tol, "must be finite and >= 0")
    if not np.isfinite(abs_tol) or abs_tol < 0:
        raise InvalidInputError("abs_tol", abs_tol, "must be finite and >= 0")
    if isinstance(max_iter, bool) or int(max_iter) != max_iter or max_iter < 0:
        raise InvalidInputError(
            "max_iter", max_iter, "must be an integer >= 0"
        )


def _default_height(stance: Stance) -> float:
    return 0.0 if stance.com_ball is None else float(stance.com_ball.center[2])


def _check_stance_rank(stance: Stance) -> None:
    rank = contact_rank(stance)
    if rank < 6:
        raise EmptyRegionError(
            f"degenerate stance: the contact matrix A1 has rank {rank} < 6 "
            "(all contacts collinear or a single contact), so the CoM "
            "region has no interior"
        )


def _polygon_region(
    stance: Stance,
    accelerations: np.ndarray | None,
    height: float | None,
    *,
    tol: float,
    max_iter: int,
    solver_options: Mapping[str, Any],
) -> Region:
    _check_tolerances(tol, 0.0, max_iter)
    start = time.perf_counter()
    _check_stance_rank(stance)
    h = _default_height(stance) if height is None else float(height)
    problem = build_support_problem(stance, accelerations, height=h)
    oracle = SupportOracle(problem, **fast_solver_options(solver_options))
    try:
        engine = RecursiveProjection2D(oracle)
    except InfeasibleError as exn:
        raise NoEquilibriumError(
            problem.accelerations, f"at CoM height {h:g} m"
        ) from exn
    engine.run(tol=tol, max_iter=max_iter)
    inner, outer = engine.inner(), engine.outer()
    elapsed = time.perf_counter() - start
    return Region(
        dimension=2,
        method="recursive",
        inner=inner,
        outer=outer,
        iterations=engine.iterations,
        solver_calls=oracle.calls,
        time_s=elapsed,
        timings={
            "socp": oracle.time,
            "geometry": elapsed - oracle.time,
        },
        height=h,
        accelerations=problem.accelerations,
    )


def static_polygon(
    stance: Stance,
    *,
    tol: float = 1e-3,
    max_iter: int = 500,
    height: float | None = None,
    **solver_options: Any,
) -> Region:
    """Static stability polygon by recursive projection (section II-A).

    The set of CoM positions :math:`c` for which forces satisfy eq. (1),
    projected on the horizontal plane: with a vertical gravity the
    equilibrium does not depend on :math:`c_z`, so the polygon is the
    cross-section at any height. With a CoM ball the projection of the
    ball is a disc of the ball's radius: the cross-section is taken at the
    ball's centre height, where it is exactly that disc.

    Args:
        stance: Contacts, mass, gravity and safeguards.
        tol: Stop when :math:`(A_{out} - A_{in}) / A_{in} \\le tol` [-].
        max_iter: Maximum refinement iterations.
        height: Cross-section height [m]; defaults to the CoM ball's centre
            height, else 0. Only matters for a non-vertical gravity or a
            CoM ball.
        **solver_options: Clarabel settings (e.g. ``tol_feas=1e-9``).

    Returns:
        The polygon region (``dimension == 2``).

    Raises:
        EmptyRegionError: Collinear contacts or a flat region.
        NoEquilibriumError: The stance admits no static equilibrium.
        UnboundedRegionError: The region is unbounded (bilateral contacts
            without a CoM ball or force limit).
        SolverError: Other solver failures.
    """
    return _polygon_region(
        stance,
        None,
        height,
        tol=tol,
        max_iter=max_iter,
        solver_options=solver_options,
    )


def robust_polygon(
    stance: Stance,
    accelerations: npt.ArrayLike,
    height: float,
    *,
    tol: float = 1e-3,
    max_iter: int = 500,
    **solver_options: Any,
) -> Region:
    """Robust 2D polygon at a fixed CoM height (eq. 35-36).

    The CoM positions :math:`c = (x, y, h)` such that a force set exists
    for every :math:`g_k`: the cross-section at :math:`c_z = h` of the
    robust polyhedron.

    Args:
        stance: Contacts, mass and safeguards.
        accelerations: Vertices :math:`g_k` of G, shape (K, 3) [m/s^2], or
            an object with an ``accelerations`` attribute.
        height: CoM height :math:`h` [m].
        tol: Relative area gap [-].
        max_iter: Maximum refinement iterations.
        **solver_options: Clarabel settings.

    Returns:
        The polygon region at that height.
    """
    gs = getattr(accelerations, "accelerations", accelerations)
    return _polygon_region(
        stance,
        np.asarray(gs, dtype=float),
        height,
        tol=tol,
        max_iter=max_iter,
        solver_options=solver_options,
    )


def _recursive_region(
    problem: Any,
    *,
    method: str,
    tol: float,
    abs_tol: float,
    max_iter: int,
    solver_options: Mapping[str, Any],
    start: float,
    radius: float | None = None,
) -> Region:
    oracle = SupportOracle(problem, **fast_solver_options(solver_options))
    try:
        engine = RecursiveProjection3D(oracle)
    except InfeasibleError as exn:
        raise NoEquilibriumError(problem.accelerations) from exn
    engine.run(tol=tol, abs_tol=abs_tol, max_iter=max_iter)
    elapsed = time.perf_counter() - start
    timings = {key: float(value) for key, value in engine.timings.items()}
    timings["socp"] = oracle.time
    timings["geometry"] = elapsed - oracle.time
    return Region(
        dimension=3,
        method=method,
        inner=engine.inner,
        outer=engine.outer,
        iterations=engine.iterations,
        solver_calls=oracle.calls,
        time_s=elapsed,
        timings=timings,
        accelerations=problem.accelerations,
        radius=radius,
    )


def robust_polyhedron(
    stance: Stance,
    accelerations: Any,
    *,
    method: str = "recursive",
    tol: float = 1e-2,
    abs_tol: float = 0.0,
    max_iter: int = 500,
    **solver_options: Any,
) -> Region:
    r"""Robust static stability polyhedron P for a polytope G (section V).

    P is the set of CoM positions :math:`c` such that for every vertex
    :math:`g_k` of G, forces :math:`f_k` satisfy eq. (2)-(3) (and the
    stance's safeguards); by convexity it is then robust to every
    acceleration of the polytope (Proposition 1).

    Args:
        stance: Contacts, mass and safeguards.
        accelerations: G as an
            :class:`~robust_region.accelerations.AccelerationSet` or an
            array of absolute vectors :math:`g_k` (K, 3) [m/s^2].
        method: ``"recursive"`` (Algorithm 1 on the stacked SOCP 19) or
            ``"prisms"`` (intersection of oblique prisms, section V-B).
        tol: Recursive: stop at :math:`(V_{out} - V_{in})/V_{in} \le tol`.
            Prisms: relative area gap of each base polygon [-].
        abs_tol: Recursive: stop at :math:`V_{out} - V_{in} \le`
            ``abs_tol`` [m^3].
        max_iter: Maximum iterations (per base polygon for prisms).
        **solver_options: Clarabel settings.

    Returns:
        The 3D region.

    Raises:
        NoEquilibriumError: No CoM is robust for this G.
        EmptyRegionError: P is flat (e.g. collinear contacts).
        UnboundedRegionError: P is unbounded (missing safeguard).
        InvalidInputError: Bad arguments (a horizontal :math:`g_k` for
            the prism method).
        SolverError, GeometryError: Numerical failures.
    """
    G = as_acceleration_set(accelerations)
    _check_tolerances(tol, abs_tol, max_iter)
    start = time.perf_counter()
    _check_stance_rank(stance)
    if method == "recursive":
        problem = build_support_problem(stance, G.accelerations)
        return _recursive_region(
            problem,
            method="recursive",
            tol=tol,
            abs_tol=abs_tol,
            max_iter=max_iter,
            solver_options=solver_options,
            start=start,
        )
    if method != "prisms":
        raise InvalidInputError(
            "method", method, "expected 'recursive' or 'prisms'"
        )
    from .prisms import prism_intersection

    try:
        result = prism_intersection(
            stance,
            G,
            tol=tol,
            max_iter=max_iter,
            solver_options=solver_options,
        )
    except InfeasibleError as exn:
        raise NoEquilibriumError(G.accelerations) from exn
    except EmptyRegionError as exn:
        if isinstance(exn, NoEquilibriumError):
            raise
        raise NoEquilibriumError(G.accelerations, str(exn)) from exn
    elapsed = time.perf_counter() - start
    timings = dict(result["timings"])
    timings["geometry"] = elapsed - timings["socp"]
    return Region(
        dimension=3,
        method="prisms",
        inner=result["inner"],
        outer=result["outer"],
        iterations=result["iterations"],
        solver_calls=result["solver_calls"],
        time_s=elapsed,
        timings=timings,
        accelerations=G.accelerations,
    )


def bounds_polyhedron(
    stance: Stance,
    radius: float,
    *,
    tol: float = 1e-2,
    abs_tol: float = 0.0,
    max_iter: int = 500,
    **solver_options: Any,
) -> Region:
    r"""Conservative robust polyhedron for a ball G (eq. 8 as the SOCP 18).

    Robust to every acceleration :math:`g + \delta` with
    :math:`\|\delta\| \le r` around the stance's gravity :math:`g`
    (Corollary 1), hence contained in the discretized polyhedron of any
    polytope inscribed in that ball. It is far from tight (section VI): use
    it when one small SOCP per direction matters more than volume.

    Args:
        stance: Contacts, mass, gravity (the ball's centre) and safeguards.
        radius: Ball radius :math:`r > 0` [m/s^2].
        tol: Relative volume gap [-].
        abs_tol: Absolute volume gap [m^3].
        max_iter: Maximum iterations.
        **solver_options: Clarabel settings.

    Returns:
        The 3D region with ``method == "bounds"``.
    """
    from ._validation import as_positive

    r = as_positive("radius", radius)
    _check_tolerances(tol, abs_tol, max_iter)
    start = time.perf_counter()
    _check_stance_rank(stance)
    problem = build_support_problem(stance, bounds_radius=r)
    return _recursive_region(
        problem,
        method="bounds",
        tol=tol,
        abs_tol=abs_tol,
        max_iter=max_iter,
        solver_options=solver_options,
        start=start,
        radius=r,
    )
