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

The refinement stops when the gap between the two meets ``tol`` (or
``abs_tol``), after ``max_iter`` iterations, or after ``time_limit``
seconds. The two approximations are certified whenever it stops; the
region says whether it met the request (:attr:`Region.converged`,
:attr:`Region.stop_reason`), and a region returned above ``tol`` logs one
warning on this module's logger. ``progress=True`` shows a tqdm bar on
stderr over the refinement.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from numbers import Real
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt
from scipy.spatial import ConvexHull, QhullError
from tqdm import tqdm

from .accelerations import AccelerationSet, explicit
from .curved import (
    MAX_BALL_POINTS,
    RELAXED_RADIUS_SCALE,
    Ball,
    ClippedPolytopes,
    ball_points_for,
    clip_to_ball,
    sphere_fraction,
)
from .equilibrium import contact_rank
from .exceptions import (
    EmptyRegionError,
    InfeasibleError,
    InvalidInputError,
    NoEquilibriumError,
)
from .projection2d import RecursiveProjection2D
from .projection3d import RecursiveProjection3D
from .socp import SupportProblem, build_support_problem
from .solver import SupportOracle, fast_solver_options
from .stance import ComBall, Stance

LOGGER = logging.getLogger(__name__)

#: Default iteration budget of the 2D recursive projection. Polygons
#: converge like :math:`1/n^2`: on 240 random static and robust polygons
#: (CoM-ball bounded stances and bilateral grasps) the default
#: ``tol = 1e-3`` took 42-79 iterations (median), 102 at worst.
DEFAULT_MAX_ITER_2D = 500

#: Default iteration budget of the recursive and bounds methods. Before
#: the CoM ball was cut exactly (:mod:`robust_region.curved`), regions
#: bounded by it converged like :math:`1/n` (eq. 32): on 231 random
#: stances (CoM-ball bounded ones and bilateral grasps, :math:`|G|` = 4 or
#: 8) the default ``tol = 1e-2`` took a median of 120-535 iterations and
#: 966 at worst (the ball itself needs about 1000), and a budget of 500
#: missed 18-57 % of them. With the ball cut exactly they take a median
#: of 28 (``examples.random_stance``, 136 at worst on 30) and 2 (random
#: bilateral grasps, 128 at worst on 20) iterations. The budget is kept at
#: 2000 for the regions the relaxation does not cover (no CoM ball: a
#: force limit alone bounds them), with no default time limit, so that
#: results do not depend on the machine's speed (pass ``time_limit`` to
#: bound the time).
DEFAULT_MAX_ITER_3D = 2000

#: Default iteration budget of the prism method, whose iterations include
#: the directions added to the CoM-ball polytopes (no SOCP): on 231 random
#: stances ``tol = 1e-2`` took a median of 214-584 and 1154 at worst.
DEFAULT_MAX_ITER_PRISMS = 3000

#: Share of ``tol`` left to the ball polytopes when a CoM ball bounds the
#: region [-]: Algorithm 1 stops at ``(1 - BALL_SHARE) tol`` on the
#: curved sets, and the inscribed and circumscribing polytopes of the
#: ball (no SOCP, two qhull calls) take the rest.
BALL_SHARE = 0.5

#: Smallest share of P's initial support points (the six axis
#: directions) on the CoM ball's sphere (where the ball binds) for which
#: the curved-boundary path is taken [-]. Where the ball binds on most of
#: the boundary (grasps, steps: 6 of 6) it pays (the paper's grasp: 4
#: iterations to 1 % instead of 965); where it only caps a region bounded
#: elsewhere (feet on the ground: the top and bottom, 2 of 6) Algorithm 1
#: on P itself is 2-3x faster and gives smaller polytopes (measured on
#: the paper's stance and on ``examples.random_stance``, 0-2 of 6). The
#: test runs on P's own first six SOCPs, which Algorithm 1 on P then
#: keeps: the relaxation is built only for the curved path.
CURVED_MIN_SHARE = 0.5

#: Relative distance to the sphere under which a support point is on it
#: (the ball binds there) [-]; clarabel's points are within about 1e-8.
BALL_ACTIVE_RTOL = 1e-6

#: Share of the remaining gap aimed at by the ball polytopes [-] (their
#: discretization constant varies by a few per cent).
BALL_MARGIN = 0.8

#: Why a refinement stopped (:attr:`Region.stop_reason`).
STOP_REASONS = frozenset({"tol", "abs_tol", "exact", "max_iter", "time_limit"})

#: The stop reasons of a refinement that met the request.
CONVERGED_REASONS = frozenset({"tol", "abs_tol", "exact"})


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
        iterations: Refinement iterations after initialization (support
            SOCPs; for prisms also the directions added to the CoM-ball
            polytopes).
        solver_calls: SOCPs solved.
        time_s: Wall time [s].
        timings: Split of the wall time [s] (e.g. ``"socp"``,
            ``"geometry"``).
        height: CoM height of a polygon [m] (None for 3D regions).
        accelerations: Gravito-inertial vectors the region is robust to,
            (K, 3) [m/s^2]; for the bounds method, the ball's centre.
        radius: Radius of the ball G for the bounds method [m/s^2].
        converged: True when the refinement met the request: the relative
            gap is at most ``tol``, the absolute gap at most ``abs_tol``,
            or no uncertainty is left. False when it stopped at
            ``max_iter`` or ``time_limit`` (the approximations are still
            certified, only coarser than requested), and for regions read
            from a file that does not say (see
            :func:`~robust_region.io.region_from_dict`).
        tol: Requested relative gap [-] (area for polygons, volume for
            polyhedra, of the final intersection for prisms); None when
            unknown (older files).
        abs_tol: Requested absolute gap [m^2] or [m^3] (0 for none).
        stop_reason: Why the refinement stopped: ``"tol"``, ``"abs_tol"``,
            ``"exact"`` (the approximations coincide), ``"max_iter"`` or
            ``"time_limit"``; None when unknown (older files).
        directions: Unit query directions of a 3D recursive projection
            (``"recursive"`` and ``"bounds"``) whose support point is a
            vertex of Algorithm 1's inner approximation or whose plane is
            a facet of its outer one (for a region cut by its CoM ball,
            those of the relaxation), shape ``(m, 3)``; for a tracked
            region (:mod:`robust_region.update`), every direction of its
            record. The ``directions`` to start the region of a nearby
            stance from (see :func:`robust_polyhedron`); None for other
            regions.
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
    converged: bool = False
    tol: float | None = None
    abs_tol: float = 0.0
    stop_reason: str | None = None
    directions: np.ndarray | None = None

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


def _check_tolerances(
    tol: float,
    abs_tol: float,
    max_iter: int,
    time_limit: float | None = None,
) -> None:
    """Validate the stopping criteria of a refinement.

    Raises:
        InvalidInputError: A negative or non-finite ``tol`` or ``abs_tol``,
            a ``max_iter`` that is not an integer >= 0, or a
            ``time_limit`` that is not a positive number of seconds.
    """
    if not np.isfinite(tol) or tol < 0:
        raise InvalidInputError("tol", tol, "must be finite and >= 0")
    if not np.isfinite(abs_tol) or abs_tol < 0:
        raise InvalidInputError("abs_tol", abs_tol, "must be finite and >= 0")
    if isinstance(max_iter, bool) or int(max_iter) != max_iter or max_iter < 0:
        raise InvalidInputError(
            "max_iter", max_iter, "must be an integer >= 0"
        )
    if time_limit is not None and (
        isinstance(time_limit, bool)
        or not isinstance(time_limit, Real)
        or math.isnan(time_limit)
        or time_limit <= 0
    ):
        raise InvalidInputError(
            "time_limit", time_limit, "must be None or a number > 0 [s]"
        )


#: The six axis directions, Algorithm 1's default start (3D).
_AXES = np.vstack([np.eye(3), -np.eye(3)])

#: How far inside the convex hull of start directions the origin must be
#: [-] for their planes to bound every region.
_SPAN_MARGIN = 1e-6


def start_directions(directions: npt.ArrayLike | None) -> np.ndarray | None:
    """Validated start directions of a 3D recursive projection.

    Rows are normalised and exact duplicates dropped. The planes of the
    start directions must bound the region: directions that do not
    positively span :math:`\\mathbb{R}^3` (the origin not strictly inside
    their convex hull) get the six axis directions added.

    Args:
        directions: Directions, shape ``(m, 3)``, or None (the axes).

    Returns:
        Unit directions ``(k, 3)`` (None for None).

    Raises:
        InvalidInputError: Not an ``(m, 3)`` array of finite non-zero rows.
    """
    if directions is None:
        return None
    d = np.asarray(directions, dtype=float)
    if d.ndim != 2 or d.shape[1] != 3 or d.shape[0] == 0:
        raise InvalidInputError(
            "directions", d.shape, "expected an (m, 3) array, m >= 1"
        )
    norms = np.linalg.norm(d, axis=1)
    if not np.isfinite(norms).all() or (norms <= 0.0).any():
        bad = int(np.flatnonzero(~(np.isfinite(norms) & (norms > 0)))[0])
        raise InvalidInputError(
            f"directions[{bad}]", d[bad], "expected a finite non-zero vector"
        )
    d = np.unique(d / norms[:, None], axis=0)
    try:
        hull = ConvexHull(d)
        spans = bool((hull.equations[:, 3] < -_SPAN_MARGIN).all())
    except QhullError:  # flat or too few directions
        spans = False
    if not spans:
        d = np.unique(np.vstack([d, _AXES]), axis=0)
    return d


def _remaining(time_limit: float | None, start: float) -> float | None:
    """Seconds left of ``time_limit`` counted from ``start`` (perf_counter).

    May be negative: the refinement then stops before its first step.
    """
    if time_limit is None:
        return None
    return float(time_limit) - (time.perf_counter() - start)


class _Progress:
    """A tqdm bar on stderr over a refinement, gap versus tol as postfix.

    Args:
        total: Iteration budget (the bar's length).
        tol: Requested relative gap [-].
        desc: Label of the bar.
    """

    #: Seconds between two postfix updates (formatting costs ~1 us).
    POSTFIX_PERIOD = 0.1

    def __init__(self, total: int, tol: float, desc: str) -> None:
        self._bar = tqdm(
            total=total,
            desc=desc,
            unit="it",
            file=sys.stderr,
            leave=False,
            dynamic_ncols=True,
        )
        self._tol = tol
        self._last = -math.inf

    def __call__(self, gap: float) -> None:
        """Count one iteration; ``gap`` is the relative gap [-] after it.

        A non-finite ``gap`` (not known yet) is shown as ``?``.
        """
        self._bar.update(1)
        now = time.perf_counter()
        if now - self._last >= self.POSTFIX_PERIOD:
            self._last = now
            shown = f"{100 * gap:.3g} %" if math.isfinite(gap) else "?"
            self._bar.set_postfix_str(
                f"gap {shown} (tol {100 * self._tol:.3g} %)", refresh=False
            )

    def close(self) -> None:
        """Remove the bar."""
        self._bar.close()


def _progress(
    enabled: bool, total: int, tol: float, desc: str
) -> _Progress | None:
    """A :class:`_Progress` bar when ``enabled``, else None (no cost)."""
    return _Progress(total, tol, desc) if enabled else None


def _report(
    function: str,
    region: Region,
    max_iter: int,
    time_limit: float | None,
) -> Region:
    """Log one warning line when ``region`` did not meet its request.

    Args:
        function: Name of the public function, for the message.
        region: The result.
        max_iter: The iteration budget, for the message.
        time_limit: The time budget [s], for the message.

    Returns:
        ``region``.
    """
    if not region.converged:
        if region.stop_reason == "time_limit":
            why = f"time_limit = {time_limit:g} s reached"
        else:
            why = f"max_iter = {max_iter} reached"
        tol = math.nan if region.tol is None else region.tol
        LOGGER.warning(
            "%s: not converged: relative gap %.3g %% > tol %.3g %% after %d "
            "iterations and %.3g s (%s); the inner and outer approximations "
            "are certified but coarser than requested",
            function,
            100 * region.relative_gap,
            100 * tol,
            region.iterations,
            region.time_s,
            why,
        )
    return region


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
    function: str,
    tol: float,
    max_iter: int | None,
    time_limit: float | None,
    progress: bool,
    solver_options: Mapping[str, Any],
) -> Region:
    """Shared body of :func:`static_polygon` and :func:`robust_polygon`."""
    if max_iter is None:
        max_iter = DEFAULT_MAX_ITER_2D
    _check_tolerances(tol, 0.0, max_iter, time_limit)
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
    bar = _progress(progress, max_iter, tol, function)
    try:
        reason = engine.run(
            tol=tol,
            max_iter=max_iter,
            time_limit=_remaining(time_limit, start),
            on_step=bar,
        )
    finally:
        if bar is not None:
            bar.close()
    inner, outer = engine.inner(), engine.outer()
    elapsed = time.perf_counter() - start
    region = Region(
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
        converged=reason in CONVERGED_REASONS,
        tol=float(tol),
        stop_reason=reason,
    )
    return _report(function, region, max_iter, time_limit)


def static_polygon(
    stance: Stance,
    *,
    tol: float = 1e-3,
    max_iter: int | None = None,
    height: float | None = None,
    time_limit: float | None = None,
    progress: bool = False,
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
        max_iter: Maximum refinement iterations (support SOCPs after the
            three initial ones); None for :data:`DEFAULT_MAX_ITER_2D`.
        height: Cross-section height [m]; defaults to the CoM ball's centre
            height, else 0. Only matters for a non-vertical gravity or a
            CoM ball.
        time_limit: Wall-time budget [s] from the call; the refinement
            stops at the first iteration past it with ``converged=False``
            (the initial queries always run). None for no limit.
        progress: Show a tqdm bar on stderr over the refinement.
        **solver_options: Clarabel settings (e.g. ``tol_feas=1e-9``).

    Returns:
        The polygon region (``dimension == 2``); ``converged`` says whether
        it met ``tol``, and a warning is logged when it did not.

    Raises:
        EmptyRegionError: Collinear contacts or a flat region.
        NoEquilibriumError: The stance admits no static equilibrium.
        UnboundedRegionError: The region is unbounded (bilateral contacts
            without a CoM ball or force limit).
        InvalidInputError: Bad ``tol``, ``max_iter`` or ``time_limit``.
        SolverError: Other solver failures.
    """
    return _polygon_region(
        stance,
        None,
        height,
        function="static_polygon",
        tol=tol,
        max_iter=max_iter,
        time_limit=time_limit,
        progress=progress,
        solver_options=solver_options,
    )


def robust_polygon(
    stance: Stance,
    accelerations: npt.ArrayLike,
    height: float,
    *,
    tol: float = 1e-3,
    max_iter: int | None = None,
    time_limit: float | None = None,
    progress: bool = False,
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
        max_iter: Maximum refinement iterations; None for
            :data:`DEFAULT_MAX_ITER_2D`.
        time_limit: Wall-time budget [s] (see :func:`static_polygon`).
        progress: Show a tqdm bar on stderr over the refinement.
        **solver_options: Clarabel settings.

    Returns:
        The polygon region at that height.
    """
    gs = getattr(accelerations, "accelerations", accelerations)
    return _polygon_region(
        stance,
        np.asarray(gs, dtype=float),
        height,
        function="robust_polygon",
        tol=tol,
        max_iter=max_iter,
        time_limit=time_limit,
        progress=progress,
        solver_options=solver_options,
    )


def _recursive_region(
    stance: Stance,
    build: Callable[[Stance], SupportProblem],
    *,
    function: str,
    method: str,
    tol: float,
    abs_tol: float,
    max_iter: int,
    time_limit: float | None,
    progress: bool,
    solver_options: Mapping[str, Any],
    start: float,
    radius: float | None = None,
    directions: np.ndarray | None = None,
) -> Region:
    """Algorithm 1 on a support problem (recursive and bounds methods).

    Without a CoM ball, Algorithm 1 runs on the support problem
    ``build(stance)``. With one, it runs on the relaxation
    :math:`Q_\\lambda` (``build`` of the stance with the ball's radius
    times :data:`~robust_region.curved.RELAXED_RADIUS_SCALE`) with the
    gap measured on the intersections with the ball, and the returned
    pair is cut by the ball polytopes (:func:`_ball_region`). It starts
    from ``directions`` (validated by :func:`start_directions`) when
    given, else from the six axes; with a ball, the six axes still decide
    whether the ball binds, as without a start.
    """

    def begin(
        of: Stance, clip: Ball | None, init: np.ndarray | None
    ) -> tuple[SupportProblem, SupportOracle, RecursiveProjection3D]:
        """The support problem of ``of``, its oracle, Algorithm 1 started."""
        problem = build(of)
        oracle = SupportOracle(problem, **fast_solver_options(solver_options))
        try:
            engine = RecursiveProjection3D(
                oracle, init_directions=init, ball=clip
            )
        except InfeasibleError as exn:
            raise NoEquilibriumError(problem.accelerations) from exn
        return problem, oracle, engine

    ball = stance.com_ball
    problem, oracle, engine = begin(
        stance, None, directions if ball is None else None
    )
    clip: Ball | None = None
    calls = 0
    if ball is not None:
        reach = np.linalg.norm(engine.points - ball.center, axis=1)
        on_sphere = reach >= ball.radius * (1.0 - BALL_ACTIVE_RTOL)
        if np.mean(on_sphere) >= CURVED_MIN_SHARE:
            # The ball binds on most of the boundary: Algorithm 1 on the
            # relaxation, cut by the ball (P itself is not empty: its
            # initial support points exist).
            calls = oracle.calls
            relaxed = stance.replace(
                com_ball=ComBall(
                    ball.center, RELAXED_RADIUS_SCALE * ball.radius
                )
            )
            clip = Ball.checked(ball.center, ball.radius)
            problem, oracle, engine = begin(relaxed, clip, directions)
        elif directions is not None:
            calls = oracle.calls
            problem, oracle, engine = begin(stance, None, directions)
    if clip is not None:
        engine_tol, engine_abs = (
            (1.0 - BALL_SHARE) * tol,
            (1.0 - BALL_SHARE) * abs_tol,
        )
    else:
        engine_tol, engine_abs = tol, abs_tol
    bar = _progress(progress, max_iter, tol, function)
    try:
        reason = engine.run(
            tol=engine_tol,
            abs_tol=engine_abs,
            max_iter=max_iter,
            time_limit=_remaining(time_limit, start),
            on_step=bar,
        )
    finally:
        if bar is not None:
            bar.close()
    inner, outer = engine.inner, engine.outer
    ball_time = 0.0
    if clip is not None:
        clock = time.perf_counter()
        inner, outer, reason = _ball_region(engine, clip, tol, abs_tol, reason)
        ball_time = time.perf_counter() - clock
    elapsed = time.perf_counter() - start
    timings = {key: float(value) for key, value in engine.timings.items()}
    timings["socp"] = oracle.time
    timings["geometry"] = elapsed - oracle.time
    if clip is not None:
        timings["ball"] = ball_time
    region = Region(
        dimension=3,
        method=method,
        inner=inner,
        outer=outer,
        iterations=engine.iterations,
        solver_calls=oracle.calls + calls,
        time_s=elapsed,
        timings=timings,
        accelerations=problem.accelerations,
        radius=radius,
        converged=reason in CONVERGED_REASONS,
        tol=float(tol),
        abs_tol=float(abs_tol),
        stop_reason=reason,
        directions=engine.supporting_directions(),
    )
    return _report(function, region, max_iter, time_limit)


def _ball_region(
    engine: RecursiveProjection3D,
    ball: Ball,
    tol: float,
    abs_tol: float,
    reason: str,
) -> tuple[Any, Any, str]:
    """The certified pair of a ball-clipped refinement, and why it stopped.

    Algorithm 1 stopped at ``(1 - BALL_SHARE) tol`` on the curved sets;
    the ball polytopes (:func:`~robust_region.curved.clip_to_ball`) get
    the rest of the gap: their number of directions follows from it
    (:func:`~robust_region.curved.ball_points_for`), and is corrected once
    from the measured discretization when the first pair misses ``tol``.

    Returns:
        ``(inner, outer, reason)``: ``"tol"`` or ``"abs_tol"`` when the
        pair meets the request (even if the refinement stopped at its
        budget first: the pair's gap decides); ``"max_iter"`` when the
        refinement met it but the pair does not (more than
        :data:`~robust_region.curved.MAX_BALL_POINTS` directions needed);
        otherwise the refinement's own reason.
    """
    inner_c, outer_c = engine.clipped_volumes()
    allowed = max(tol * inner_c, abs_tol)
    gap = outer_c - inner_c
    if reason in CONVERGED_REASONS and allowed > gap:
        budget = allowed - gap
    else:
        # Stopped short of the request (or an exact request): the ball
        # polytopes add about as much as the gap left.
        budget = max(gap, BALL_SHARE * allowed)
    fraction = sphere_fraction(engine.outer, ball)
    count = ball_points_for(BALL_MARGIN * budget, fraction, ball)
    inner, outer = engine.inner, engine.outer
    triangles, outer_edges = engine.inner_triangles(), engine.outer_edges()

    def clip(count: int) -> ClippedPolytopes:
        return clip_to_ball(inner, triangles, outer, outer_edges, ball, count)

    pair = clip(count)
    for _ in range(2):
        final = pair.outer.volume - pair.inner.volume
        if (
            final <= tol * pair.inner.volume
            or final <= abs_tol
            or reason not in CONVERGED_REASONS
            or pair.directions in (0, MAX_BALL_POINTS)
        ):
            break
        # What the ball polytopes added, per direction: C / M.
        added = (pair.outer.volume - outer_c) + (inner_c - pair.inner.volume)
        wanted = math.ceil(count * added / (BALL_MARGIN * budget))
        count = min(max(wanted, 2 * count), MAX_BALL_POINTS)
        pair = clip(count)
    final = pair.outer.volume - pair.inner.volume
    met = final <= tol * pair.inner.volume or final <= abs_tol
    if met:
        # Also after a budget stop: the pair returned meets the request
        # (``converged`` must mean exactly that).
        reason = "tol" if final <= tol * pair.inner.volume else "abs_tol"
    elif reason in CONVERGED_REASONS:
        reason = "max_iter"
    return pair.inner, pair.outer, reason


def robust_polyhedron(
    stance: Stance,
    accelerations: Any,
    *,
    method: str = "recursive",
    tol: float = 1e-2,
    abs_tol: float = 0.0,
    max_iter: int | None = None,
    time_limit: float | None = None,
    progress: bool = False,
    directions: npt.ArrayLike | None = None,
    **solver_options: Any,
) -> Region:
    r"""Robust static stability polyhedron P for a polytope G (section V).

    P is the set of CoM positions :math:`c` such that for every vertex
    :math:`g_k` of G, forces :math:`f_k` satisfy eq. (2)-(3) (and the
    stance's safeguards); by convexity it is then robust to every
    acceleration of the polytope (Proposition 1).

    Both methods stop when the relative volume gap of the returned pair,
    :math:`(V_{out} - V_{in})/V_{in}`, is at most ``tol``: for the prisms
    it is the gap of the final intersection, not of each base polygon.

    **With a CoM ball** :math:`B` (the recursive method; see
    :mod:`robust_region.curved`), :math:`P = Q \cap B` is curved where
    the ball binds. When it binds on most of the boundary (at least
    :data:`CURVED_MIN_SHARE` of P's six initial support points lie on
    the sphere of :math:`B`: grasps, steps), Algorithm 1 runs on the
    relaxation
    :math:`Q_\lambda = Q \cap \lambda B` (:math:`\lambda` =
    :data:`~robust_region.curved.RELAXED_RADIUS_SCALE`), stopping when the
    gap of its approximations *intersected with the ball* (exact volumes)
    is at most :math:`(1 - s)` ``tol`` (:math:`s` =
    :data:`BALL_SHARE`); the returned pair is then cut by polytopes
    inscribed in and circumscribing the ball on :math:`M` directions,
    :math:`M` chosen for the rest of ``tol``:

    * ``outer`` is an intersection of support planes of
      :math:`Q_\lambda` and of tangent planes of the ball. Each of them
      holds on :math:`P`, so ``outer`` is a true outer bound of the curved
      set; where the ball binds its facets are tangent planes, and it
      exceeds :math:`P` there by the thin caps between them and the
      sphere. ``outer`` cut by the ball itself is a tighter (curved) outer
      bound;
    * ``inner`` is a polytope inside :math:`P`: its vertices where the
      ball binds lie on the sphere or on its chords, the others on the
      boundary of :math:`Q`; each is a convex combination of support
      points of :math:`Q_\lambda`, hence in equilibrium with the same
      combination of their force certificates, and in the ball;
    * the relative gap of this returned pair (not of the curved sets) is
      at most ``tol`` when ``converged``, so both bound :math:`V(P)` within
      ``tol``. ``timings["ball"]`` is the time of the cut [s], which comes
      after ``time_limit`` is checked.

    Otherwise (the ball only caps a region bounded elsewhere, e.g. feet on
    the ground) Algorithm 1 runs on :math:`P` itself, the ball a
    constraint of each SOCP, as without a ball; where the ball binds, the
    returned polytopes then have support points on the sphere as vertices
    and planes through them as facets (the ``inner`` polytope is inside the
    curved set, ``outer`` outside it).

    **Starting from known directions** (a planner in a loop): Algorithm 1
    starts from the six axes; ``directions=previous.directions``, the
    region of a nearby stance (contacts moved a few centimetres), starts
    it from that region's supporting directions instead. They are all
    queried first, and the approximations built once from their support
    points and planes (one hull and one vertex enumeration instead of one
    incremental update per query); the refinement then goes on as usual.
    The result is certified and meets ``tol`` exactly as without them (the
    same stopping rule; it is another pair, not the same one). It saves
    geometry, not SOCPs: each start direction costs one, usually a few
    more than the refinement from the axes needs, and a chain of such
    calls (each from the previous result) keeps adding the few directions
    its refinements add (about 1.3x the count of a region from the axes
    before it levels off), so restart from one reference region's
    directions to keep the count fixed. For a few millimetres with both
    safeguards, :func:`~robust_region.update.update_polyhedron` also
    reuses the force certificates.

    Args:
        stance: Contacts, mass and safeguards.
        accelerations: G as an
            :class:`~robust_region.accelerations.AccelerationSet` or an
            array of absolute vectors :math:`g_k` (K, 3) [m/s^2].
        method: ``"recursive"`` (Algorithm 1 on the stacked SOCP 19) or
            ``"prisms"`` (intersection of oblique prisms, section V-B).
        tol: Stop at :math:`(V_{out} - V_{in})/V_{in} \le tol` [-].
        abs_tol: Stop at :math:`V_{out} - V_{in} \le` ``abs_tol`` [m^3].
        max_iter: Maximum iterations: support SOCPs after the initial
            ones for the recursive method; for prisms, refinement steps
            over all base polygons and the CoM-ball polytopes together
            (a support SOCP on a base, or a direction added to the ball
            polytopes). None for the method's default,
            :data:`DEFAULT_MAX_ITER_3D` or :data:`DEFAULT_MAX_ITER_PRISMS`.
        time_limit: Wall-time budget [s] from the call: the refinement
            stops at the first iteration past it, with certified inner and
            outer approximations and ``converged=False`` (the
            initialization always runs). None for no limit.
        progress: Show a tqdm bar on stderr over the refinement.
        directions: Start directions of the recursive method, shape
            ``(m, 3)`` (e.g. another region's :attr:`Region.directions`);
            completed with the six axes if their planes might not bound
            the region (:func:`start_directions`). None for the axes.
        **solver_options: Clarabel settings.

    Returns:
        The 3D region; ``converged`` says whether it met ``tol`` (or
        ``abs_tol``), and a warning is logged when it did not.

    Raises:
        NoEquilibriumError: No CoM is robust for this G.
        EmptyRegionError: P is flat (e.g. collinear contacts).
        UnboundedRegionError: P is unbounded (missing safeguard).
        InvalidInputError: Bad arguments (a horizontal :math:`g_k` for
            the prism method, a bad ``tol``, ``max_iter`` or
            ``time_limit``).
        SolverError, GeometryError: Numerical failures.
    """
    G = as_acceleration_set(accelerations)
    if max_iter is None:
        max_iter = (
            DEFAULT_MAX_ITER_PRISMS
            if method == "prisms"
            else DEFAULT_MAX_ITER_3D
        )
    _check_tolerances(tol, abs_tol, max_iter, time_limit)
    init = start_directions(directions)
    start = time.perf_counter()
    _check_stance_rank(stance)
    if method == "recursive":
        return _recursive_region(
            stance,
            lambda s: build_support_problem(s, G.accelerations),
            function="robust_polyhedron",
            method="recursive",
            tol=tol,
            abs_tol=abs_tol,
            max_iter=max_iter,
            time_limit=time_limit,
            progress=progress,
            solver_options=solver_options,
            start=start,
            directions=init,
        )
    if method != "prisms":
        raise InvalidInputError(
            "method", method, "expected 'recursive' or 'prisms'"
        )
    if init is not None:
        raise InvalidInputError(
            "directions",
            init.shape,
            "start directions are for the recursive method only",
        )
    from .prisms import prism_intersection

    bar = _progress(progress, max_iter, tol, "robust_polyhedron (prisms)")
    try:
        result = prism_intersection(
            stance,
            G,
            tol=tol,
            abs_tol=abs_tol,
            max_iter=max_iter,
            time_limit=_remaining(time_limit, start),
            on_step=bar,
            solver_options=solver_options,
        )
    except InfeasibleError as exn:
        raise NoEquilibriumError(G.accelerations) from exn
    except EmptyRegionError as exn:
        if isinstance(exn, NoEquilibriumError):
            raise
        raise NoEquilibriumError(G.accelerations, str(exn)) from exn
    finally:
        if bar is not None:
            bar.close()
    elapsed = time.perf_counter() - start
    timings = dict(result["timings"])
    timings["geometry"] = elapsed - timings["socp"]
    region = Region(
        dimension=3,
        method="prisms",
        inner=result["inner"],
        outer=result["outer"],
        iterations=result["iterations"],
        solver_calls=result["solver_calls"],
        time_s=elapsed,
        timings=timings,
        accelerations=G.accelerations,
        converged=result["stop_reason"] in CONVERGED_REASONS,
        tol=float(tol),
        abs_tol=float(abs_tol),
        stop_reason=result["stop_reason"],
    )
    return _report("robust_polyhedron", region, max_iter, time_limit)


def bounds_polyhedron(
    stance: Stance,
    radius: float,
    *,
    tol: float = 1e-2,
    abs_tol: float = 0.0,
    max_iter: int | None = None,
    time_limit: float | None = None,
    progress: bool = False,
    directions: npt.ArrayLike | None = None,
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
        max_iter: Maximum iterations; None for :data:`DEFAULT_MAX_ITER_3D`.
        time_limit: Wall-time budget [s] (see :func:`robust_polyhedron`).
        progress: Show a tqdm bar on stderr over the refinement.
        directions: Start directions (see :func:`robust_polyhedron`).
        **solver_options: Clarabel settings.

    Returns:
        The 3D region with ``method == "bounds"``.
    """
    from ._validation import as_positive

    r = as_positive("radius", radius)
    if max_iter is None:
        max_iter = DEFAULT_MAX_ITER_3D
    _check_tolerances(tol, abs_tol, max_iter, time_limit)
    init = start_directions(directions)
    start = time.perf_counter()
    _check_stance_rank(stance)
    return _recursive_region(
        stance,
        lambda s: build_support_problem(s, bounds_radius=r),
        function="bounds_polyhedron",
        method="bounds",
        tol=tol,
        abs_tol=abs_tol,
        max_iter=max_iter,
        time_limit=time_limit,
        progress=progress,
        solver_options=solver_options,
        start=start,
        radius=r,
        directions=init,
    )
