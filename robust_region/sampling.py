"""Validation of robust polyhedra by naive sampling (paper section VI, Fig. 8).

The paper checks its construction against brute force: CoM positions
:math:`c_t` are drawn uniformly in the bounding box of the computed
polyhedron :math:`P`, each one is tested for robust static equilibrium by
solving the fixed-CoM problem (eq. 19 at :math:`c = c_t`, one SOCP per
point) for an 18-vertex approximation of a spherical G, and the convex
hull :math:`H` of the robust samples is compared with :math:`P` by the
normalised symmetric difference (eq. 31)

.. math::

    \\delta(P_1, P_2) = \\frac{V(P_1) + V(P_2) - 2 V(P_1 \\cap P_2)}
                              {V(P_1) + V(P_2)}.

:func:`naive_classify` is the point test; :func:`sample_validation` draws
the samples and reports :math:`\\delta(H, P_{inner})` and
:math:`\\delta(H, P_{outer})`, together with the two certificates a correct
region must pass when the test G is the G of the region: no robust sample
outside :math:`P_{outer}` and no non-robust sample inside
:math:`P_{inner}` (up to the tolerances).

The fixed-CoM problem is built once: its right-hand side is affine in the
CoM, :math:`b(c) = b_0 + M c`, so only ``b`` is updated between points
(about 2.5x faster than building a problem per point with 18
accelerations).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from ._validation import as_matrix
from .exceptions import (
    EmptyRegionError,
    GeometryError,
    InfeasibleError,
    InvalidInputError,
    SolverError,
    TooFewSamplesError,
)
from .feasibility import BALL_TOL, SLACK_TOL, equilibrium_slack
from .polyhedron import (
    Polyhedron,
    polyhedron_from_vertices,
    symmetric_difference,
)
from .region import Region, as_acceleration_set
from .socp import build_feasibility_problem
from .solver import ConicSolver
from .stance import Stance

__all__ = [
    "SamplingResult",
    "naive_classify",
    "naive_slacks",
    "sample_validation",
]

logger = logging.getLogger(__name__)


#: Default distance [m] within which a robust sample counts as inside the
#: outer approximation (and a sample as inside the inner one).
CONTAINMENT_TOL = 1e-6


@dataclass(frozen=True)
class SamplingResult:
    """Outcome of :func:`sample_validation`.

    Attributes:
        points: Sampled CoM positions, shape (N, 3) [m].
        mask: Which samples are robust, shape (N,).
        hull: Convex hull of the robust samples.
        delta: :math:`\\delta(H, P_{inner})` of eq. (31) [-].
        delta_outer: :math:`\\delta(H, P_{outer})` [-].
        n_solved: SOCPs solved (naive: samples outside the CoM ball are
            rejected without a solve; incremental: the tester's SOCPs).
        time_s: Wall time [s].
        n_robust_outside_outer: Robust samples outside
            :math:`P_{outer}` (0 for a correct region tested with its own
            G).
        n_inner_not_robust: Non-robust samples inside :math:`P_{inner}`
            (0 for a correct region tested with its own G).
        box: Sampling box ``(lower, upper)``, each shape (3,) [m].
        n_undecided: Samples the incremental tester left undecided at its
            budget and counted as not robust (0 for the naive test).
    """

    points: np.ndarray
    mask: np.ndarray
    hull: Polyhedron
    delta: float
    delta_outer: float
    n_solved: int
    time_s: float
    n_robust_outside_outer: int
    n_inner_not_robust: int
    box: tuple[np.ndarray, np.ndarray]
    n_undecided: int = 0

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.points.shape[0])

    @property
    def n_robust(self) -> int:
        """Number of robust samples."""
        return int(np.count_nonzero(self.mask))


def naive_slacks(
    stance: Stance,
    points: npt.ArrayLike,
    accelerations: Any = None,
    *,
    ball_tol: float = BALL_TOL,
    progress: bool = False,
    **solver_options: Any,
) -> np.ndarray:
    """Friction slack :math:`t^*` of the robust equilibrium at each point.

    The same quantity as
    :func:`~robust_region.feasibility.equilibrium_slack`, with one problem
    built for all points: the equalities
    :math:`A_1 f_k = (T(g_k) - A_2(g_k)\\, c) / s_f` have a right-hand side
    affine in :math:`c`, :math:`b(c) = b_0 + M c`, with :math:`M` read off
    the problems at :math:`c = 0` and :math:`c = e_i`.

    Args:
        stance: The stance; its CoM ball rejects points outside it.
        points: CoM positions, shape (N, 3) [m].
        accelerations: Vertices :math:`g_k` [m/s^2] (K, 3) or an
            :class:`~robust_region.accelerations.AccelerationSet`
            (default: the stance's gravity).
        ball_tol: Accepted distance outside the CoM ball [m], as in
            :func:`~robust_region.feasibility.is_in_equilibrium`.
        progress: Show a tqdm progress bar.
        **solver_options: Clarabel settings.

    Returns:
        :math:`t^*` per point in units of the weight, shape (N,):
        ``-inf`` outside the CoM ball or when no forces satisfy the
        equalities and force limits.

    Raises:
        SolverError: The solver fails at a point, also on a fresh problem.
    """
    X = as_matrix("points", points, 3, allow_empty=True)
    gs = (
        None
        if accelerations is None
        else as_acceleration_set(accelerations).accelerations
    )
    slacks = np.full(X.shape[0], -np.inf)
    inside = stance.in_com_ball(X, ball_tol)
    base = build_feasibility_problem(stance, np.zeros(3), gs)
    b0 = np.asarray(base.conic.b, dtype=float)
    M = np.column_stack(
        [
            np.asarray(build_feasibility_problem(stance, e, gs).conic.b) - b0
            for e in np.eye(3)
        ]
    )
    solver = ConicSolver(base.conic, **solver_options)
    index = np.flatnonzero(inside)
    for i in tqdm(index, disable=not progress, desc="naive test"):
        b = b0 + M @ X[i]
        solver.update_rhs(b)
        try:
            slacks[i] = -solver.solve().objective
        except InfeasibleError:
            slacks[i] = -np.inf
        except SolverError as exn:
            logger.warning(
                "naive test at %s failed (%s); retrying on a fresh problem",
                X[i],
                exn,
            )
            slacks[i] = equilibrium_slack(stance, X[i], gs, **solver_options)
    return slacks


def naive_classify(
    stance: Stance,
    points: npt.ArrayLike,
    accelerations: Any = None,
    *,
    tol: float = SLACK_TOL,
    ball_tol: float = BALL_TOL,
    progress: bool = False,
    **solver_options: Any,
) -> np.ndarray:
    """Naive robust-equilibrium test, one SOCP per point (section VII).

    Equivalent to calling
    :func:`~robust_region.feasibility.is_in_equilibrium` on each point,
    but faster (the problem is built once, see :func:`naive_slacks`).

    Args:
        stance: The stance (its CoM ball is part of the test).
        points: CoM positions, shape (N, 3) [m].
        accelerations: Vertices :math:`g_k` [m/s^2] or an
            :class:`~robust_region.accelerations.AccelerationSet`.
        tol: Accept slacks :math:`t^* \\ge -tol` [-] (units of weight).
        ball_tol: Accepted distance outside the CoM ball [m], as in
            :func:`~robust_region.feasibility.is_in_equilibrium`.
        progress: Show a tqdm progress bar.
        **solver_options: Clarabel settings.

    Returns:
        Boolean mask of the robust points, shape (N,).
    """
    slacks = naive_slacks(
        stance,
        points,
        accelerations,
        ball_tol=ball_tol,
        progress=progress,
        **solver_options,
    )
    return slacks >= -tol


def _approximations(
    region_or_polyhedron: Region | Polyhedron,
) -> tuple[Polyhedron, Polyhedron]:
    if isinstance(region_or_polyhedron, Polyhedron):
        return region_or_polyhedron, region_or_polyhedron
    inner = getattr(region_or_polyhedron, "inner", None)
    outer = getattr(region_or_polyhedron, "outer", None)
    if not (isinstance(inner, Polyhedron) and isinstance(outer, Polyhedron)):
        raise InvalidInputError(
            "region_or_polyhedron",
            type(region_or_polyhedron).__name__,
            "expected a 3D Region or a Polyhedron",
        )
    return inner, outer


def sample_validation(
    stance: Stance,
    region_or_polyhedron: Region | Polyhedron,
    accelerations_for_test: Any,
    n_samples: int,
    *,
    rng: np.random.Generator | int | None = None,
    progress: bool = False,
    box_margin: float = 0.0,
    tol: float = SLACK_TOL,
    containment_tol: float = CONTAINMENT_TOL,
    method: str = "naive",
    **solver_options: Any,
) -> SamplingResult:
    """Compare a computed polyhedron with the hull of robust samples (Fig. 8).

    Draws ``n_samples`` CoMs uniformly in the bounding box of the outer
    approximation's vertices (enlarged by ``box_margin``), classifies them
    for ``accelerations_for_test`` (the paper uses ``ball(r, 18)``) with
    :func:`naive_classify` (one SOCP per sample, as the paper) or the
    certified incremental tester
    :func:`robust_region.testing.classify_points` (each decision backed by
    a support point or a plane; a few hundred SOCPs for 10^5 samples), and
    computes the hull :math:`H` of the robust ones and
    :math:`\\delta(H, P_{inner})`, :math:`\\delta(H, P_{outer})` (eq. 31).

    Args:
        stance: The stance the region was computed for.
        region_or_polyhedron: A 3D
            :class:`~robust_region.region.Region` or a single
            :class:`~robust_region.polyhedron.Polyhedron` (then inner =
            outer).
        accelerations_for_test: G of the naive test, vertices (K, 3)
            [m/s^2] or an AccelerationSet.
        n_samples: Number of samples N.
        rng: Generator or seed (default: fresh entropy; pass one to
            reproduce).
        progress: Show a tqdm progress bar.
        box_margin: Enlarge the sampling box by this much on each side
            [m].
        tol: Slack tolerance of the naive test [-] (units of weight).
        containment_tol: Distance [m] used for the two containment
            counts of the result.
        method: ``"naive"`` or ``"incremental"`` (see above).
        **solver_options: Clarabel settings.

    Returns:
        The samples, their classification, the hull and the metrics.

    Raises:
        InvalidInputError: Bad ``n_samples``, ``box_margin`` or region.
        TooFewSamplesError: Fewer than 4 robust samples, or robust samples
            without interior: no hull to compare.
    """
    if isinstance(n_samples, bool) or int(n_samples) != n_samples:
        raise InvalidInputError("n_samples", n_samples, "must be an integer")
    if n_samples < 4:
        raise InvalidInputError("n_samples", n_samples, "must be >= 4")
    if not np.isfinite(box_margin) or box_margin < 0:
        raise InvalidInputError(
            "box_margin", box_margin, "must be finite and >= 0"
        )
    inner, outer = _approximations(region_or_polyhedron)
    start = time.perf_counter()
    generator = np.random.default_rng(rng)
    lower = np.min(outer.vertices, axis=0) - box_margin
    upper = np.max(outer.vertices, axis=0) + box_margin
    points = generator.uniform(lower, upper, size=(int(n_samples), 3))
    if method == "naive":
        mask = naive_classify(
            stance,
            points,
            accelerations_for_test,
            tol=tol,
            progress=progress,
            **solver_options,
        )
        n_solved = int(np.count_nonzero(stance.in_com_ball(points, BALL_TOL)))
        undecided = 0
    elif method == "incremental":
        from .testing import classify_points

        tested = classify_points(
            stance,
            accelerations_for_test,
            points,
            method="incremental",
            progress=progress,
            **solver_options,
        )
        mask = np.asarray(tested.mask, dtype=bool)
        n_solved = int(tested.solver_calls)
        undecided = int(tested.rejected_at_max_iter)
    else:
        raise InvalidInputError(
            "method", method, "expected 'naive' or 'incremental'"
        )
    robust = points[mask]
    if robust.shape[0] < 4:
        raise TooFewSamplesError(robust.shape[0], int(n_samples))
    try:
        hull = polyhedron_from_vertices(robust)
    except (EmptyRegionError, GeometryError) as exn:  # flat samples
        raise TooFewSamplesError(robust.shape[0], int(n_samples)) from exn
    outside = ~outer.contains(robust, containment_tol)
    in_inner = inner.contains(points, -containment_tol)
    result = SamplingResult(
        points=points,
        mask=mask,
        hull=hull,
        delta=symmetric_difference(hull, inner),
        delta_outer=symmetric_difference(hull, outer),
        n_solved=n_solved,
        time_s=time.perf_counter() - start,
        n_robust_outside_outer=int(np.count_nonzero(outside)),
        n_inner_not_robust=int(np.count_nonzero(in_inner & ~mask)),
        box=(lower, upper),
        n_undecided=undecided,
    )
    for array in (result.points, result.mask, lower, upper):
        array.setflags(write=False)
    logger.info(
        "sampling: %d/%d robust, delta inner %.4f outer %.4f, %.2f s",
        result.n_robust,
        result.n_samples,
        result.delta,
        result.delta_outer,
        result.time_s,
    )
    return result
