"""Testing many CoM points for robust equilibrium (paper section VII).

Three classifiers with one result type:

* ``"incremental"`` (section VII-B): start from a coarse polyhedral
  approximation; points inside the inner approximation are robust, points
  outside the outer one are not, and the others are decided by refining
  toward them: each refinement queries the normal of an inner facet that a
  pending point violates (chosen at random, as the paper advocates), and
  one SOCP usually decides many points. Classifying a batch is two matrix
  products.
* ``"prisms"`` (section VII-C, Algorithm 2): the same on the K base
  polygons of the prism intersection; a point is projected along each
  prism axis (eq. 34) and the polygons it falls between are refined.
* ``"naive"``: one feasibility SOCP per point (eq. 33 stacked over G).

The incremental classifier grows its SOCP budget with the number of
points still undecided (``budget_per_point``) and works chunk by chunk in
bounded memory; points still undecided at the end lie on the boundary
(within the solver's accuracy) and are **rejected** (reported as not
robust), as in Algorithm 2. The CoM ball of the stance is applied exactly
to every point.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.spatial
from tqdm import tqdm

from .exceptions import EmptyRegionError, InfeasibleError, InvalidInputError
from .projection2d import RecursiveProjection2D
from .region import as_acceleration_set
from .socp import build_support_problem
from .solver import SupportOracle, fast_solver_options
from .stance import Stance

#: Default slack [m] with which a point is outside the outer approximation.
OUTSIDE_TOL = 1e-9

#: Width [m] below which the initial support points are flat.
FLAT_TOL = 1e-9


@dataclass(frozen=True)
class ClassificationResult:
    """Outcome of :func:`classify_points`.

    Attributes:
        mask: ``True`` for robust points, shape (N,).
        method: ``"incremental"``, ``"prisms"`` or ``"naive"``.
        solver_calls: SOCPs solved.
        robust_by_inner: Points decided robust by the inner approximation.
        rejected_by_outer: Points decided non-robust by the outer one (or
            by the CoM ball).
        rejected_at_max_iter: Points still undecided when the budget ran
            out (rejected).
        stages: Per refinement round, ``(solver_calls, decided_robust,
            decided_not_robust, pending)``.
        time_s: Wall time [s].
    """

    mask: np.ndarray
    method: str
    solver_calls: int
    robust_by_inner: int
    rejected_by_outer: int
    rejected_at_max_iter: int
    stages: list[tuple[int, int, int, int]] = field(default_factory=list)
    time_s: float = 0.0

    def summary(self) -> str:
        """One-paragraph human-readable statistics."""
        n = len(self.mask)
        return (
            f"{self.method}: {int(self.mask.sum())} of {n} points robust; "
            f"{self.solver_calls} SOCPs; decided inside the inner "
            f"approximation: {self.robust_by_inner}, outside the outer: "
            f"{self.rejected_by_outer}, rejected at max_iter: "
            f"{self.rejected_at_max_iter}; {len(self.stages)} rounds; "
            f"{self.time_s:.3f} s"
        )


#: Default number of points classified at once [-]: the temporaries of
#: one chunk (its coordinates and one block of facet products) take
#: about ``chunk_size * (24 + 9 * FACET_BLOCK)`` bytes, 20 MB.
DEFAULT_CHUNK_SIZE = 1 << 15

#: Facets tested at once in a chunk [-].
FACET_BLOCK = 64

#: Default SOCPs granted per point still undecided when the base budget
#: ``max_iter`` is spent [-] (see :func:`classify_points`).
DEFAULT_BUDGET_PER_POINT = 1.0


def _chunks(n: int, size: int) -> list[tuple[int, int]]:
    """``[start, stop)`` ranges covering ``range(n)`` in steps of ``size``."""
    return [(a, min(a + size, n)) for a in range(0, n, size)]


def _all_below(P: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rows of ``P`` with :math:`A p \\le b` (facets in blocks)."""
    out = np.ones(len(P), dtype=bool)
    for start in range(0, len(b), FACET_BLOCK):
        block = slice(start, start + FACET_BLOCK)
        out &= np.all(P @ A[block].T <= b[block], axis=1)
    return out


def _any_above(P: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rows of ``P`` with some :math:`a_j^T p > b_j` (facets in blocks)."""
    out = np.zeros(len(P), dtype=bool)
    for start in range(0, len(b), FACET_BLOCK):
        block = slice(start, start + FACET_BLOCK)
        out |= np.any(P @ A[block].T > b[block], axis=1)
    return out


def _incremental(
    stance: Stance,
    gs: np.ndarray,
    points: np.ndarray,
    *,
    max_iter: int,
    budget_per_point: float,
    batch: int,
    rng: np.random.Generator,
    outside_tol: float,
    chunk_size: int,
    solver_options: dict[str, Any],
    progress: bool = False,
) -> tuple[np.ndarray, int, list[tuple[int, int, int, int]], list[int]]:
    """Section VII-B with batched refinements, in bounded memory.

    Only memberships are needed here, so the approximations are kept in
    their cheapest exact forms: the inner one as the qhull triangulation of
    the support points (its facet equations), the outer one as the list of
    supporting planes (redundant planes do not change membership). Each
    round solves up to ``batch`` SOCPs, one per distinct inner facet
    violated by a random pending point, then rebuilds the inner hull once.

    The points are never copied whole: the pending ones are a list of
    indices (4 bytes each below 2^31 points), filtered chunk by chunk
    (``chunk_size`` points, facets in blocks of :data:`FACET_BLOCK`), so
    the memory beyond the caller's array is at most about 10 bytes per
    point (the mask, the pending indices and their filter while they are
    compacted) plus one chunk's temporaries. The random choices, hence
    the result, do not depend on ``chunk_size``.

    Budget: ``max_iter`` refinements; if points are still pending then,
    the budget grows by ``budget_per_point`` SOCPs per pending point,
    again each time an extension decided some of them, so that every
    point is decided with a certificate (inside the hull of certified
    support points, or beyond a support plane or the CoM ball) unless it
    lies on the boundary within the solver's accuracy.
    With ``progress``, a tqdm bar on stderr counts the decided points.
    """
    N = len(points)
    problem = build_support_problem(stance, gs)
    oracle = SupportOracle(problem, **fast_solver_options(solver_options))
    directions = np.vstack([np.eye(3), -np.eye(3)])
    try:
        support = [oracle(directions[0])]
    except InfeasibleError:  # no robust CoM at all: every point is out
        mask = np.zeros(N, dtype=bool)
        return mask, oracle.calls, [], [0, N, 0]
    support += [oracle(d) for d in directions[1:]]
    spread = np.array(support) - np.mean(support, axis=0)
    if np.linalg.matrix_rank(spread, tol=FLAT_TOL) < 3:
        # Axis directions can share support points: query the normals of
        # their plane before concluding that the region is flat.
        normal = np.linalg.svd(spread)[2][-1]
        directions = np.vstack([directions, normal, -normal])
        support += [oracle(normal), oracle(-normal)]
        spread = np.array(support) - np.mean(support, axis=0)
        if np.linalg.matrix_rank(spread, tol=FLAT_TOL) < 3:
            # A flat region has no volume: no random point is robust.
            mask = np.zeros(N, dtype=bool)
            return mask, oracle.calls, [], [0, N, 0]
    outer_A = directions
    outer_b = np.einsum("ij,ij->i", directions, np.array(support))
    # Pending point indices (4 bytes each below 2^31 points), built and
    # then filtered chunk by chunk.
    index_type = np.int32 if N < 2**31 else np.int64
    pending = np.concatenate(
        [np.zeros(0, dtype=index_type)]
        + [
            (a + np.flatnonzero(stance.in_com_ball(points[a:b]))).astype(
                index_type
            )
            for a, b in _chunks(N, chunk_size)
        ]
    )
    mask = np.zeros(N, dtype=bool)
    counts = [0, N - len(pending)]
    stages = []
    refinements = 0
    budget = max_iter
    extension_pending: int | None = None
    bar = _decided_bar(N, progress, "incremental test")
    bar.update(counts[1])
    while True:
        hull = _inner_hull(np.array(support))
        inner_A, inner_b = hull[:, :3], -hull[:, 3]
        keep = np.ones(len(pending), dtype=bool)
        for a, b in _chunks(len(pending), chunk_size):
            P = points[pending[a:b]]
            inside = _all_below(P, inner_A, inner_b)
            outside = _any_above(P, outer_A, outer_b + outside_tol)
            outside &= ~inside
            mask[pending[a:b][inside]] = True
            keep[a:b] = ~(inside | outside)
            decided = int(inside.sum()), int(outside.sum())
            counts[0] += decided[0]
            counts[1] += decided[1]
            bar.update(decided[0] + decided[1])
        pending = pending[keep]
        del keep
        bar.set_postfix(SOCPs=oracle.calls, refresh=False)
        stages.append((oracle.calls, counts[0], counts[1], len(pending)))
        if len(pending) == 0:
            break
        if refinements >= budget:
            # Grow the budget with the undecided points, as long as the
            # last extension decided some.
            if budget_per_point <= 0 or (
                extension_pending is not None
                and len(pending) >= extension_pending
            ):
                break
            extension_pending = len(pending)
            budget = refinements + max(
                1, math.ceil(budget_per_point * len(pending))
            )
        size = min(batch, len(pending), budget - refinements)
        chosen = rng.choice(len(pending), size=size, replace=False)
        facets: set[int] = set()
        for index in chosen:
            p = points[pending[index]]
            violated = np.flatnonzero(inner_A @ p > inner_b)
            if violated.size:
                facets.add(int(rng.choice(violated)))
        new_dirs = inner_A[sorted(facets)]
        new_points = [oracle(d) for d in new_dirs]
        refinements += len(new_dirs)
        support.extend(new_points)
        outer_A = np.vstack([outer_A, new_dirs])
        outer_b = np.concatenate(
            [outer_b, np.einsum("ij,ij->i", new_dirs, np.array(new_points))]
        )
    bar.close()
    return mask, oracle.calls, stages, [counts[0], counts[1], len(pending)]


def _as_points(points: npt.ArrayLike) -> np.ndarray:
    """Validate CoM points (N, 3) [m] without copying a float64 array.

    Raises:
        InvalidInputError: Not numeric, wrong shape or non-finite.
    """
    try:
        array = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as exn:
        raise InvalidInputError(
            "points", points, "not a numeric array"
        ) from exn
    if array.ndim == 1 and array.shape == (3,):
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != 3:
        raise InvalidInputError("points", points, "expected shape (n, 3)")
    for a, b in _chunks(len(array), DEFAULT_CHUNK_SIZE):
        if not np.isfinite(array[a:b]).all():
            raise InvalidInputError("points", points, "non-finite entries")
    return array


def _decided_bar(total: int, progress: bool, desc: str) -> Any:
    """A tqdm bar on stderr counting decided points.

    Args:
        total: Number of points.
        progress: Show the bar (else a disabled bar, which costs nothing).
        desc: Label of the bar.

    Returns:
        The ``tqdm`` bar (to close).
    """
    return tqdm(
        total=total,
        desc=desc,
        unit="pt",
        disable=not progress,
        file=sys.stderr,
        leave=False,
    )


def _inner_hull(points: np.ndarray) -> np.ndarray:
    """Facet equations ``[n, -o]`` of the hull (unit outward normals)."""
    try:
        return scipy.spatial.ConvexHull(points).equations
    except scipy.spatial.QhullError as exn:
        raise EmptyRegionError(
            "the support points of the robust region are flat: it has no "
            "interior"
        ) from exn


def _prisms(
    stance: Stance,
    G: Any,
    points: np.ndarray,
    *,
    max_iter: int,
    outside_tol: float,
    solver_options: dict[str, Any],
    progress: bool = False,
) -> tuple[np.ndarray, int, list[tuple[int, int, int, int]], list[int]]:
    """Section VII-C (Algorithm 2) on the K base polygons.

    With ``progress``, a tqdm bar on stderr counts the decided points.
    """
    axes = G.prism_axes()
    oracles, engines = [], []
    for g, axis in zip(G.accelerations, axes):
        problem = build_support_problem(stance, g[None, :], prism_axis=axis)
        oracle = SupportOracle(problem, **fast_solver_options(solver_options))
        oracles.append(oracle)
        try:
            engines.append(RecursiveProjection2D(oracle))
        except InfeasibleError:  # an empty base: no point is robust
            calls = sum(o.calls for o in oracles)
            mask = np.zeros(len(points), dtype=bool)
            return mask, calls, [], [0, len(points), 0]
    mask = np.zeros(len(points), dtype=bool)
    pending = np.flatnonzero(stance.in_com_ball(points))
    counts = [0, len(points) - len(pending)]
    stages = []
    projected = [points[:, :2] - np.outer(points[:, 2], a[:2]) for a in axes]
    rounds = 0
    bar = _decided_bar(len(points), progress, "prisms test")
    bar.update(counts[1])
    while True:
        polygons = [(e.inner(), e.outer()) for e in engines]
        inside_all = np.ones(len(pending), dtype=bool)
        outside_any = np.zeros(len(pending), dtype=bool)
        between = []
        for (inner, outer), c2 in zip(polygons, projected):
            P = c2[pending]
            inside = np.all(P @ inner.A.T <= inner.b, axis=1)
            outside = np.any(P @ outer.A.T - outer.b > outside_tol, axis=1)
            inside_all &= inside
            outside_any |= outside
            between.append(~inside & ~outside)
        robust = inside_all & ~outside_any
        mask[pending[robust]] = True
        counts[0] += int(robust.sum())
        counts[1] += int(outside_any.sum())
        keep = ~(robust | outside_any)
        pending = pending[keep]
        calls = sum(o.calls for o in oracles)
        bar.update(int((~keep).sum()))
        bar.set_postfix(SOCPs=calls, refresh=False)
        stages.append((calls, counts[0], counts[1], len(pending)))
        if len(pending) == 0 or rounds >= max_iter:
            break
        # Algorithm 2 on the first pending point: refine every polygon it
        # falls between (one SOCP each).
        point = pending[0]
        first = np.flatnonzero(keep)[0]
        for k, engine in enumerate(engines):
            if not between[k][first]:
                continue
            inner = polygons[k][0]
            c2 = projected[k][point]
            violated = np.flatnonzero(inner.A @ c2 > inner.b)
            edge = violated[
                np.argmax(inner.A[violated] @ c2 - inner.b[violated])
            ]
            engine.step(inner.A[edge])
        rounds += 1
    bar.close()
    calls = sum(o.calls for o in oracles)
    return mask, calls, stages, [counts[0], counts[1], len(pending)]


def classify_points(
    stance: Stance,
    accelerations: Any,
    points: npt.ArrayLike,
    *,
    method: str = "incremental",
    max_iter: int = 2000,
    batch: int = 16,
    rng: np.random.Generator | int | None = 0,
    outside_tol: float = OUTSIDE_TOL,
    progress: bool = False,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    budget_per_point: float = DEFAULT_BUDGET_PER_POINT,
    **solver_options: Any,
) -> ClassificationResult:
    """Classify CoM points as robust or not for the polytope G.

    Every decision of the incremental method is certified: a robust point
    lies in the convex hull of support points with force certificates (the
    solver's), a rejected one beyond a support plane (by more than
    ``outside_tol``) or outside the CoM ball. It runs in bounded memory:
    the points are not copied (a float64 C-ordered array is used as is),
    their state takes one byte each and they are processed in chunks of
    ``chunk_size``, so 10^7 points need their own 240 MB plus about 20 MB
    and one chunk's temporaries (``benchmarks/bench_testing.py``
    measures the peak).

    Args:
        stance: Contacts, mass and safeguards.
        accelerations: G (an AccelerationSet or (K, 3) vectors [m/s^2]).
        points: CoM positions, shape (N, 3) [m].
        method: ``"incremental"``, ``"prisms"`` or ``"naive"``.
        max_iter: Base refinement budget (incremental: SOCPs; prisms:
            rounds, after which undecided points are rejected).
        batch: Incremental: pending points used to pick the directions of
            one round.
        rng: Seed or generator of the random facet choices.
        outside_tol: A point is outside the outer approximation when it
            violates an inequality by more than this [m].
        progress: Show a tqdm progress bar on stderr (points decided,
            SOCPs solved).
        chunk_size: Incremental: points classified at once [-]; the
            result does not depend on it.
        budget_per_point: Incremental: when ``max_iter`` SOCPs are spent
            with points still undecided, the budget grows by this many
            SOCPs per undecided point, again after every extension that
            decided some; points still undecided then (on the boundary
            within the solver's accuracy) are rejected. 0 for a fixed
            budget of ``max_iter``.
        **solver_options: Clarabel settings.

    Returns:
        The mask and statistics.

    Raises:
        InvalidInputError: An unknown ``method``, malformed points, a
            ``chunk_size`` below 1 or a negative ``budget_per_point``.
    """
    start = time.perf_counter()
    G = as_acceleration_set(accelerations)
    pts = _as_points(points)
    if (
        isinstance(chunk_size, bool)
        or int(chunk_size) != chunk_size
        or (chunk_size < 1)
    ):
        raise InvalidInputError(
            "chunk_size", chunk_size, "must be an integer >= 1"
        )
    if not (math.isfinite(budget_per_point) and budget_per_point >= 0):
        raise InvalidInputError(
            "budget_per_point", budget_per_point, "must be finite and >= 0"
        )
    generator = np.random.default_rng(rng)
    if method == "naive":
        from .sampling import naive_classify

        mask = naive_classify(
            stance, pts, G, progress=progress, **solver_options
        )
        n_ball = int((~stance.in_com_ball(pts)).sum())
        return ClassificationResult(
            mask=mask,
            method="naive",
            solver_calls=len(pts) - n_ball,
            robust_by_inner=0,
            rejected_by_outer=0,
            rejected_at_max_iter=0,
            time_s=time.perf_counter() - start,
        )
    if method == "incremental":
        mask, calls, stages, counts = _incremental(
            stance,
            G.accelerations,
            pts,
            max_iter=max_iter,
            budget_per_point=budget_per_point,
            batch=batch,
            rng=generator,
            outside_tol=outside_tol,
            chunk_size=int(chunk_size),
            solver_options=solver_options,
            progress=progress,
        )
    elif method == "prisms":
        mask, calls, stages, counts = _prisms(
            stance,
            G,
            pts,
            max_iter=max_iter,
            outside_tol=outside_tol,
            solver_options=solver_options,
            progress=progress,
        )
    else:
        raise InvalidInputError(
            "method", method, "expected 'incremental', 'prisms' or 'naive'"
        )
    return ClassificationResult(
        mask=mask,
        method=method,
        solver_calls=calls,
        robust_by_inner=counts[0],
        rejected_by_outer=counts[1],
        rejected_at_max_iter=counts[2],
        stages=stages,
        time_s=time.perf_counter() - start,
    )
