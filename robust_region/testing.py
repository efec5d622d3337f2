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

Points still undecided after ``max_iter`` refinements lie on the boundary
(within the solver's accuracy) and are **rejected** (reported as not
robust), as in Algorithm 2. The CoM ball of the stance is applied exactly
to every point.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.spatial
from tqdm import tqdm

from ._validation import as_matrix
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
        rejected_at_max_iter: Points still undecided at ``max_iter``.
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


def _incremental(
    stance: Stance,
    gs: np.ndarray,
    points: np.ndarray,
    *,
    max_iter: int,
    batch: int,
    rng: np.random.Generator,
    outside_tol: float,
    solver_options: dict[str, Any],
    progress: bool = False,
) -> tuple[np.ndarray, int, list[tuple[int, int, int, int]], list[int]]:
    """Section VII-B with batched refinements.

    Only memberships are needed here, so the approximations are kept in
    their cheapest exact forms: the inner one as the qhull triangulation of
    the support points (its facet equations), the outer one as the list of
    supporting planes (redundant planes do not change membership). Each
    round solves up to ``batch`` SOCPs, one per distinct inner facet
    violated by a random pending point, then rebuilds the inner hull once.
    With ``progress``, a tqdm bar on stderr counts the decided points.
    """
    problem = build_support_problem(stance, gs)
    oracle = SupportOracle(problem, **fast_solver_options(solver_options))
    directions = np.vstack([np.eye(3), -np.eye(3)])
    try:
        support = [oracle(directions[0])]
    except InfeasibleError:  # no robust CoM at all: every point is out
        mask = np.zeros(len(points), dtype=bool)
        return mask, oracle.calls, [], [0, len(points), 0]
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
            mask = np.zeros(len(points), dtype=bool)
            return mask, oracle.calls, [], [0, len(points), 0]
    planes = [directions]
    offsets = [np.einsum("ij,ij->i", directions, np.array(support))]
    mask = np.zeros(len(points), dtype=bool)
    pending = np.flatnonzero(stance.in_com_ball(points))
    counts = [0, len(points) - len(pending)]
    stages = []
    refinements = 0
    outer_A = np.vstack(planes)
    outer_b = np.concatenate(offsets)
    bar = _decided_bar(len(points), progress, "incremental test")
    bar.update(counts[1])
    while True:
        hull = _inner_hull(np.array(support))
        inner_A, inner_b = hull[:, :3], -hull[:, 3]
        P = points[pending]
        inside = np.all(P @ inner_A.T <= inner_b, axis=1)
        outside = np.any(P @ outer_A.T - outer_b > outside_tol, axis=1)
        outside &= ~inside
        mask[pending[inside]] = True
        counts[0] += int(inside.sum())
        counts[1] += int(outside.sum())
        pending = pending[~(inside | outside)]
        bar.update(int((inside | outside).sum()))
        bar.set_postfix(SOCPs=oracle.calls, refresh=False)
        stages.append((oracle.calls, counts[0], counts[1], len(pending)))
        if len(pending) == 0 or refinements >= max_iter:
            break
        size = min(batch, len(pending), max_iter - refinements)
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
    **solver_options: Any,
) -> ClassificationResult:
    """Classify CoM points as robust or not for the polytope G.

    Args:
        stance: Contacts, mass and safeguards.
        accelerations: G (an AccelerationSet or (K, 3) vectors [m/s^2]).
        points: CoM positions, shape (N, 3) [m].
        method: ``"incremental"``, ``"prisms"`` or ``"naive"``.
        max_iter: Refinement SOCP budget after which undecided points are
            rejected (incremental: refinements; prisms: rounds).
        batch: Incremental: pending points used to pick the directions of
            one round.
        rng: Seed or generator of the random facet choices.
        outside_tol: A point is outside the outer approximation when it
            violates an inequality by more than this [m].
        progress: Show a tqdm progress bar on stderr (points decided,
            SOCPs solved).
        **solver_options: Clarabel settings.

    Returns:
        The mask and statistics.

    Raises:
        InvalidInputError: An unknown ``method`` or malformed points.
    """
    start = time.perf_counter()
    G = as_acceleration_set(accelerations)
    pts = as_matrix("points", points, 3, allow_empty=True)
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
            batch=batch,
            rng=generator,
            outside_tol=outside_tol,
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
