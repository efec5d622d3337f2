"""Recursive projection in 3D (Algorithm 1 of Audren & Kheddar, 2018).

The region :math:`P \\subset \\mathbb{R}^3` is known only through a support
oracle: for a unit direction :math:`d`, it returns a point

.. math::

    c^* \\in \\arg\\max_{c \\in P} d^T c .

Each query adds :math:`c^*` to the inner approximation
:math:`P_\\text{inner} = \\operatorname{conv}\\{c^*_k\\}` and the half-space
:math:`\\{c \\mid d^T c \\le d^T c^*\\}` to the outer approximation
:math:`P_\\text{outer}`, so that
:math:`P_\\text{inner} \\subseteq P \\subseteq P_\\text{outer}` at every
step. The next direction is the outward normal :math:`n` of the inner
facet with the largest uncertainty volume, eq. (20):

.. math::

    \\nu(F) = \\{c \\in P_\\text{outer} \\mid n^T c \\ge o\\}
            = \\operatorname{CUT}(P_\\text{outer}, F),

where :math:`o` is the offset of the facet plane :math:`n^T c = o`.

The class is generic over the oracle (any callable), so it is tested with
analytic support functions; the robust-equilibrium SOCP is one oracle. The
code works in 2D as well (stability polygons): pass 2D directions.

Implementation notes (one module per concept):

* :mod:`robust_region.inner_hull`: the inner approximation, updated in
  place by each support point (beneath-beyond; only the faces the point
  sees are replaced, coplanar triangles share a face);
* :mod:`robust_region.outer_approximation`: the outer approximation,
  clipped in place by each new plane (only the facets with a vertex beyond
  it are touched);
* :mod:`robust_region.uncertainty`: :math:`V(\\nu(F))`, eq. (20), from the
  outer facets beyond the facet plane.

Caching, Algorithm 1 lines 11-19: :math:`\\nu` is computed only for the
new or moved inner faces and for cached :math:`\\nu` that the new plane
cuts. With :math:`R = P_\\text{outer}^\\text{old} \\cap \\{d^T c \\ge
d^T c^*\\}` the part cut off, :math:`\\nu(F)` is cut iff a vertex of ``R``
(known from the clipping) is beyond the facet plane; a face with
:math:`V(\\nu(F)) = 0` is never tested (cuts only shrink it). Forgetting
this invalidation makes the loop repeat a direction forever (the bug of
the authors' implementation). Faces keep their id while they exist, so the
cache is indexed by face id.

Lazy evaluation: a value that a cut made stale is an upper bound of the
true one (cuts only shrink :math:`\\nu(F)`), so a stale face is computed
again only when its bound reaches the largest up-to-date value; the facet
selected is the one an eager recomputation would select.

Every step costs time proportional to what it changes, plus a few
vectorised products over all faces or vertices (a few ns per element):
the support point against the previous planes and points (certificates),
the visibility of the inner faces, the outer vertices against the new
plane, against the new facet planes (their uncertainty volumes) and
against the other planes (the new vertices), and the inner faces against
the part cut off (invalidation).

Consistency is checked at each step (the new outer vertices against every
plane and on theirs, the outer volume non-increasing, the new inner faces
against their neighbours) and again at iterations :math:`32 \\cdot 2^k`
(every outer vertex on its planes, every polygon area and the outer
volume recomputed, the local convexity of the whole inner surface and its
volume against qhull's; every vertex and point against every plane while
that product is small): linear time overall. An incremental
inner update that meets a nearly degenerate configuration is replaced by
a hull from scratch (qhull); an inconsistent outer clip by a rebuild from
all planes (qhull, then cddlib) with a warning, and
:class:`~robust_region.exceptions.GeometryError` is raised if it is still
inconsistent. An inexact oracle is tolerated: a plane is never placed
below a known point of :math:`P`.

**Clipping ball** (``ball=``, :mod:`robust_region.curved`): when the
region of interest is the oracle's set cut by a ball,
:math:`P = S \\cap B`, the approximations stay those of :math:`S` but the
gap is that of their intersections with :math:`B`, computed exactly from
deficits kept per inner face and outer facet (recomputed only for what a
step changed, when a volume is asked for: every
:data:`BALL_CHECK_PERIOD` steps in :meth:`RecursiveProjection3D.run`),
and the facet queried next maximises
:math:`\\min(V(\\nu(F)), V(B \\cap \\{n^T c \\ge o\\}))`, an upper bound of
:math:`V(\\nu(F) \\cap B)` (lazy evaluation keeps working: a stale
value is still an upper bound). The full checks compare the kept
deficits with a recomputation from scratch.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from .conversions import polyhedron_from_halfspaces, thickness
from .curved import Ball, ball_deficits, cap_volumes_bound
from .exceptions import EmptyRegionError, GeometryError, InvalidInputError
from .inner_hull import (
    DegenerateUpdate,
    HullChange,
    IncrementalHull,
    PlanarHull,
)
from .outer_approximation import OuterApproximation, PlanarOuter
from .polytope import Polyhedron, plane_heights
from .uncertainty import cap_volumes

__all__ = [
    "BALL_CHECK_PERIOD",
    "ProjectionRecord",
    "RecursiveProjection3D",
    "SupportFunction",
    "UncertaintyVolumes",
]

logger = logging.getLogger(__name__)

#: First iteration with a full consistency check; the next ones are at
#: every power of two after it (the checks in between look at what the
#: step changed), so that the full checks cost linear time overall.
_FULL_CHECK_START = 32

#: :math:`1 - \\cos` of the angle under which two query directions are
#: the same [-]: an inner face on the plane of a queried direction has
#: its support point on it already (see :meth:`RecursiveProjection3D.step`).
_SAME_DIRECTION = 1e-12

#: Steps between two evaluations of the exact gap when a ball clips the
#: region (:meth:`RecursiveProjection3D.run`): an evaluation costs about
#: as much as a step's geometry, whatever the number of steps it covers,
#: and the refinement overruns its target by at most this many steps.
BALL_CHECK_PERIOD = 8

#: Support oracle: unit direction ``d`` (shape ``(3,)``) to a point of
#: :math:`\arg\max_{c \in P} d^T c` [m]. Exceptions propagate.
SupportFunction = Callable[[np.ndarray], np.ndarray]


def _distinct_planes(
    directions: np.ndarray, offsets: np.ndarray, cosine: float = 1.0 - 1e-9
) -> np.ndarray:
    """Rows of the tightest plane of each group of nearly parallel ones.

    Args:
        directions: Unit normals, shape ``(n, d)``.
        offsets: Offsets [m], shape ``(n,)``.
        cosine: Two directions are the same above this cosine [-].

    Returns:
        Sorted row indices.
    """
    order = np.argsort(offsets, kind="stable")
    taken = np.zeros(directions.shape[0], dtype=bool)
    keep = []
    for i in order.tolist():
        if taken[i]:
            continue
        keep.append(i)
        taken |= directions @ directions[i] > cosine
    return np.array(sorted(keep), dtype=np.int64)


class ProjectionRecord(NamedTuple):
    """State after one iteration (one entry of ``history``).

    Attributes:
        iterations: Number of steps done so far.
        support_calls: Number of oracle calls so far (including init).
        inner_volume: :math:`V(P_\\text{inner})` [m^3] (with a clipping
            ball, of the approximation before the cut).
        outer_volume: :math:`V(P_\\text{outer})` [m^3] (idem).
    """

    iterations: int
    support_calls: int
    inner_volume: float
    outer_volume: float


class UncertaintyVolumes(NamedTuple):
    """Uncertainty volume of each inner facet, rows aligned.

    Attributes:
        normals: Outward unit normals :math:`n` of the inner facets,
            shape ``(f, d)``; same order as ``inner.A``.
        offsets: Facet offsets :math:`o` [m], shape ``(f,)``.
        volumes: :math:`V(\\nu(F))` [m^3], shape ``(f,)``.
    """

    normals: np.ndarray
    offsets: np.ndarray
    volumes: np.ndarray


class RecursiveProjection3D:
    """Inner and outer polyhedral approximations of a convex region.

    The same object is refined by :meth:`run` (Algorithm 1) and by explicit
    :meth:`step` calls toward given directions (the point tester of section
    VII-B).

    Args:
        support: Support oracle (:data:`SupportFunction`). Its exceptions
            propagate unchanged.
        init_directions: Initial query directions, shape ``(k, d)``; their
            half-spaces must bound the region. Default: the ``2 d`` axis
            directions :math:`\\pm e_i` (the outer approximation is then a
            box).
        dimension: Space dimension when ``init_directions`` is not given.
        coplanar_tol: Distance [m] below which a point is on a plane:
            merges near-coplanar inner triangles, and a vertex within it of
            a cutting plane is on the plane.
        normal_tol: Kept for compatibility (dimensionless, unused): inner
            facets used to be matched across iterations by their planes;
            they now keep an id while they exist.
        flat_tol: Width [m] under which the support points are flat.
        support_tol: Inconsistency [m] of the oracle above which a warning
            is logged (a returned point beyond an earlier plane, or below a
            known point).
        volume_rtol: Relative growth of the outer volume (dimensionless)
            tolerated before it is treated as a numerical failure.
        ball: A ball :math:`B` (3D only) when the region of interest is
            the oracle's set cut by it, :math:`P = S \\cap B` (a CoM ball,
            with the oracle solving a relaxation whose set satisfies
            :math:`S \\cap B = P`; see :mod:`robust_region.curved`). The
            approximations stay those of :math:`S`, but the volumes, the
            gap and the selection are those of their intersections with
            :math:`B`: :meth:`clipped_volumes` (exact), and the facet
            queried next maximises
            :math:`\\min(V(\\nu(F)), V(B \\cap \\{n^T c \\ge o\\}))`, an
            upper bound of :math:`V(\\nu(F) \\cap B)`.

    Raises:
        InvalidInputError: If ``init_directions`` is malformed, or a ball
            is given in 2D.
        EmptyRegionError: If the region is flat (the support points have no
            interior even after querying the normals of their plane).
        GeometryError: If the initial planes do not bound the region.
    """

    def __init__(
        self,
        support: SupportFunction,
        *,
        init_directions: npt.ArrayLike | None = None,
        dimension: int = 3,
        coplanar_tol: float = 1e-9,
        normal_tol: float = 1e-9,
        flat_tol: float = 1e-6,
        support_tol: float = 1e-6,
        volume_rtol: float = 1e-7,
        ball: Ball | None = None,
    ) -> None:
        start = time.perf_counter()
        if init_directions is None:
            if dimension not in (2, 3):
                raise InvalidInputError(
                    "dimension", dimension, "must be 2 or 3"
                )
            eye = np.eye(dimension)
            directions = np.vstack([eye, -eye])
        else:
            directions = np.asarray(init_directions, dtype=float)
            if (
                directions.ndim != 2
                or directions.shape[1] not in (2, 3)
                or directions.shape[0] < directions.shape[1] + 1
            ):
                raise InvalidInputError(
                    "init_directions",
                    directions,
                    "expected shape (k, d), d in (2, 3), k >= d + 1",
                )
        self._support = support
        self._d = int(directions.shape[1])
        if ball is not None and self._d != 3:
            raise InvalidInputError(
                "ball", ball, "a clipping ball needs 3D directions"
            )
        self._ball = ball
        self.coplanar_tol = coplanar_tol
        self.normal_tol = normal_tol
        self.flat_tol = flat_tol
        self.support_tol = support_tol
        self.volume_rtol = volume_rtol
        self.timings: dict[str, float] = {
            "init": 0.0,
            "support": 0.0,
            "volume": 0.0,
            "invalidate": 0.0,
            "hull": 0.0,
        }
        self.history: list[ProjectionRecord] = []
        self.iterations = 0
        self.support_calls = 0
        # Rows [point (d) | direction (d) | offset], grown by doubling.
        self._store = np.zeros((64, 2 * self._d + 1))
        self._count = 0
        for direction in directions:
            self._query(self._unit(direction, "init_directions"))
        self._ensure_full_dimension()
        #: Rebuilds from scratch after an incremental update failed.
        self.fallbacks: dict[str, int] = {"inner": 0, "outer": 0}
        # The face with the largest uncertainty volume and that volume
        # [m^3], kept by _refresh.
        self._best_face = 0
        self._best_value = 0.0
        self._hull: IncrementalHull | PlanarHull = self._new_hull()
        self._inner_cache: Polyhedron | None = None
        self._outer_cache: Polyhedron | None = None
        self._outer: OuterApproximation | PlanarOuter = self._rebuild_outer()
        self._nu = np.full(self._hull.capacity, -1.0)
        # With a ball: V(nu(F) cap B) <= _cap[F], deficits of the inner
        # faces and of the outer facets (volume of their cones outside B).
        self._cap = np.full(self._hull.capacity, np.inf)
        self._inner_deficit = np.zeros(self._hull.capacity)
        self._outer_deficit = np.zeros(0)
        # Faces and facets whose deficit is not up to date.
        self._dirty_inner: set[int] = set()
        self._dirty_outer: set[int] = set()
        if ball is not None:
            self._all_inner_deficits()
            self._all_outer_deficits()
        self._recompute_all_caps()
        self.timings["init"] = time.perf_counter() - start

    # -- public state -------------------------------------------------------

    @property
    def dimension(self) -> int:
        """Dimension of the space (3, or 2 for polygons)."""
        return self._d

    @property
    def points(self) -> np.ndarray:
        """All support points found so far [m], shape ``(n, d)``."""
        return self._pts.copy()

    @property
    def directions(self) -> np.ndarray:
        """All query directions (unit), shape ``(n, d)``, same order."""
        return self._dirs.copy()

    @property
    def offsets(self) -> np.ndarray:
        """Plane offsets [m], shape ``(n,)``, same order as ``directions``.

        :math:`d_k^T c^*_k` for an exact oracle; in general the largest
        :math:`d_k^T c` over all known points (see :meth:`step`).
        """
        return self._offs.copy()

    def supporting_directions(self) -> np.ndarray:
        """The query directions that shape the approximations, ``(m, d)``.

        Those whose support point is a vertex of the inner approximation
        or whose plane is a facet of the outer one, in query order; the
        others (points inside the hull, redundant planes) no longer matter.
        These are the directions to start the region of a nearby stance
        from (``init_directions``). Usually every query qualifies (on the
        paper's and talos's stances all did), so a chain of regions, each
        started from the last, still gains the directions its refinements
        add.
        """
        vertices = self.inner.vertices
        keep = (self._pts[:, None, :] == vertices[None]).all(axis=2).any(1)
        normals = self.outer.A
        keep |= (self._dirs @ normals.T).max(axis=1) > 1.0 - _SAME_DIRECTION
        return self._dirs[keep].copy()

    @property
    def inner(self) -> Polyhedron:
        """Inner approximation :math:`\\operatorname{conv}\\{c^*\\}`.

        Its facets (rows of ``A``) are in the order of
        :meth:`uncertainty_volumes`.
        """
        if self._inner_cache is None:
            self._inner_cache = self._hull.polyhedron()
        return self._inner_cache

    @property
    def outer(self) -> Polyhedron:
        """Outer approximation :math:`\\bigcap_k\\{d_k^T c \\le o_k\\}`."""
        if self._outer_cache is None:
            self._outer_cache = self._outer.polyhedron()
        return self._outer_cache

    @property
    def inner_volume(self) -> float:
        """:math:`V(P_\\text{inner})` [m^3]."""
        return self._hull.volume

    @property
    def outer_volume(self) -> float:
        """:math:`V(P_\\text{outer})` [m^3]."""
        return self._outer.volume

    @property
    def ball(self) -> Ball | None:
        """The clipping ball (``None``: the oracle's set is the region)."""
        return self._ball

    def clipped_volumes(self) -> tuple[float, float]:
        """The volumes of the approximations cut by the ball [m^3].

        :math:`V(P_\\text{inner} \\cap B)` and
        :math:`V(P_\\text{outer} \\cap B)`, exact
        (:func:`~robust_region.curved.ball_deficits`, kept per face and
        facet); the polytope volumes when there is no ball.
        """
        if self._ball is None:
            return self._hull.volume, self._outer.volume
        self._flush_deficits()
        return (
            self._hull.volume - float(self._inner_deficit.sum()),
            self._outer.volume - float(self._outer_deficit.sum()),
        )

    @property
    def gap(self) -> float:
        """:math:`V(P_\\text{outer}) - V(P_\\text{inner})` [m^3].

        Of the intersections with the ball when there is one.
        """
        inner, outer = self.clipped_volumes()
        return outer - inner

    @property
    def relative_gap(self) -> float:
        """Gap relative to the inner volume (dimensionless).

        Of the intersections with the ball when there is one; infinite
        while the inner approximation misses the ball.
        """
        inner, outer = self.clipped_volumes()
        if not inner > 0.0:
            return math.inf
        return (outer - inner) / inner

    @property
    def converged(self) -> bool:
        """True when no inner facet has a positive uncertainty volume."""
        return not self._best_value > 0.0

    def inner_triangles(self) -> np.ndarray:
        """Triangles of the inner approximation's surface [m], ``(t, 3, 3)``.

        Counter-clockwise seen from outside (3D only); each lies on a
        supporting plane of :math:`\\operatorname{conv}\\{c^*_k\\}` (the
        merged facets of :attr:`inner` lie within ``coplanar_tol`` of
        them).
        """
        hull = self._hull
        if not isinstance(hull, IncrementalHull):
            raise InvalidInputError("dimension", self._d, "triangles need 3D")
        return hull.face_triangles(hull.face_ids())[0]

    def outer_edges(self) -> np.ndarray:
        """Edges of the outer approximation [m], shape ``(e, 2, 3)``."""
        outer = self._outer
        if not isinstance(outer, OuterApproximation):
            raise InvalidInputError("dimension", self._d, "edges need 3D")
        return outer.points[outer.edges(), :3]

    def uncertainty_volumes(self) -> UncertaintyVolumes:
        """Cached :math:`V(\\nu(F))` of each inner facet (read-only copy)."""
        self._refresh(np.flatnonzero(self._stale))
        ids = self._hull.face_ids()
        return UncertaintyVolumes(
            self._hull.normals[ids].copy(),
            self._hull.offsets[ids].copy(),
            self._nu[ids].copy(),
        )

    def recompute_uncertainty_volumes(self) -> UncertaintyVolumes:
        """:math:`V(\\nu(F))` recomputed from scratch, cache untouched.

        Independent of the incremental machinery: each :math:`\\nu(F)` is
        enumerated from the H-rep of :math:`P_\\text{outer}` plus
        :math:`-n^T c \\le -o` with :func:`polyhedron_from_halfspaces`
        (Chebyshev centre, qhull, cddlib fallback); a set without interior
        has volume 0. Meant for testing.
        """
        inner = self.inner
        outer = self.outer
        volumes = np.zeros(inner.b.shape[0])
        for i, (n, o) in enumerate(zip(inner.A, inner.b, strict=True)):
            try:
                cap = polyhedron_from_halfspaces(
                    np.vstack([outer.A, -n]),
                    np.append(outer.b, -o),
                    interior_tol=self.coplanar_tol,
                )
            except EmptyRegionError:
                continue
            volumes[i] = cap.volume
        return UncertaintyVolumes(inner.A.copy(), inner.b.copy(), volumes)

    # -- iteration ------------------------------------------------------------

    def step(self, direction: npt.ArrayLike | None = None) -> None:
        """One iteration of Algorithm 1.

        Args:
            direction: Query direction (normalised here). ``None`` selects
                the normal of the inner facet with the largest uncertainty
                volume (a facet whose normal was queried already has its
                support point on it: its volume is set to zero instead); if
                every uncertainty volume is zero (the approximations
                coincide), nothing is done.

        Raises:
            InvalidInputError: If the direction is zero or not finite, or
                the oracle returns a malformed point.
            GeometryError: If the approximations become inconsistent even
                after a rebuild from scratch.
        """
        if direction is None:
            while True:
                if self.converged:
                    logger.debug("step(): all uncertainty volumes are zero")
                    return
                unit = self._hull.planes[self._best_face, : self._d].copy()
                if not self._queried(unit):
                    break
                # The face is on a plane already queried: its support point
                # is on the face (within coplanar_tol), and querying again
                # would only add a duplicate plane. Nothing is left there.
                self._nu[self._best_face] = 0.0
                self._refresh(np.zeros(0, dtype=np.int64))
        else:
            unit = self._unit(direction, "direction")
        point, offset, relaxed = self._query(unit)

        start = time.perf_counter()
        full = self._full_check()
        change = self._add_to_hull(point)
        rebuilt = change is None
        removed: np.ndarray | None = None
        if relaxed:
            self._outer = self._rebuild_outer()
            rebuilt = True
        else:
            old_volume = self._outer.volume
            try:
                removed = self._outer.clip(unit, offset, self.coplanar_tol)
                if removed is not None or full:
                    self._outer.check(
                        self._pts,
                        self.support_tol,
                        old_volume,
                        self.volume_rtol,
                        full=full,
                    )
            except GeometryError as exn:
                # Recovered by the rebuild (counted in ``fallbacks``): not
                # the user's concern, and dozens per batch as a warning.
                logger.info(
                    "incremental outer update inconsistent (%s); "
                    "rebuilding from all %d planes",
                    exn,
                    self._count,
                )
                self.fallbacks["outer"] += 1
                self._outer = self._rebuild_outer()
                removed = None
                rebuilt = True  # every cached volume is stale
        if removed is not None or rebuilt:
            self._outer_cache = None
        if full and isinstance(self._hull, IncrementalHull):
            self._hull.check(self.support_tol)
        if self._ball is not None:
            self._update_deficits(change, rebuilt, removed is not None, full)
        self.timings["hull"] += time.perf_counter() - start

        start = time.perf_counter()
        if self._d == 2 or rebuilt or change is None:
            self._nu = np.full(self._hull.capacity, -1.0)
            self._stale = np.zeros(self._hull.capacity, dtype=bool)
            new = self._hull.face_ids()
        else:
            self._fit_cache()
            nu, stale = self._nu, self._stale
            nu[change.removed] = -1.0
            stale[change.removed] = False
            new = change.changed
            nu[new] = -1.0
            stale[new] = False
            if removed is not None:
                # nu(F) is cut iff the removed part R = P_outer_old beyond
                # the new plane reaches beyond F's plane: a vertex of R
                # beyond it. A face with nu(F) = 0 stays at 0.
                end = self._hull.face_end
                homogeneous = np.ones((removed.shape[0], self._d + 1))
                homogeneous[:, :-1] = removed
                reach = plane_heights(self._hull.planes[:end], homogeneous)
                stale[:end] |= (reach.max(axis=0) > self.coplanar_tol) & (
                    nu[:end] > 0.0
                )
        self.timings["invalidate"] += time.perf_counter() - start

        start = time.perf_counter()
        self._refresh(new)
        self.timings["volume"] += time.perf_counter() - start

        self.iterations += 1
        self.history.append(
            ProjectionRecord(
                self.iterations,
                self.support_calls,
                self._hull.volume,
                self._outer.volume,
            )
        )

    def run(
        self,
        *,
        tol: float = 1e-2,
        abs_tol: float = 0.0,
        max_iter: int = 1000,
        time_limit: float | None = None,
        on_step: Callable[[float], None] | None = None,
    ) -> str:
        """Iterate :meth:`step` until the approximations are close.

        Stops as soon as one holds, checked before each step:

        .. math::

            \\frac{V_\\text{out} - V_\\text{in}}{V_\\text{in}} \\le
            \\text{tol}, \\qquad
            V_\\text{out} - V_\\text{in} \\le \\text{abs\\_tol},

        or every uncertainty volume is zero, or ``max_iter`` steps were
        done in this call, or ``time_limit`` seconds have passed since the
        call. A step is one support query and its bookkeeping, so the time
        limit is overrun by at most one step; the approximations are valid
        (inner inside outer, both certified) whenever it stops.

        Args:
            tol: Relative volume gap (dimensionless).
            abs_tol: Absolute volume gap [m^3].
            max_iter: Maximum number of steps in this call.
            time_limit: Wall-time budget of this call [s]; ``None`` for no
                limit, a value <= 0 stops before the first step.
            on_step: Called after each step with the relative gap [-].

        Returns:
            Why it stopped: ``"tol"``, ``"abs_tol"``, ``"exact"`` (no
            uncertainty volume left), ``"max_iter"`` or ``"time_limit"``.
        """
        deadline = (
            None if time_limit is None else time.perf_counter() + time_limit
        )
        steps = 0
        # With a ball, the exact gap is evaluated every few steps (see
        # BALL_CHECK_PERIOD); the progress callback gets the last value.
        period = 1 if self._ball is None else BALL_CHECK_PERIOD
        relative, gap = self.relative_gap, self.gap
        while True:
            if steps % period == 0:
                relative, gap = self.relative_gap, self.gap
            if steps % period == 0 and relative <= tol:
                reason = "tol"
            elif steps % period == 0 and gap <= abs_tol:
                reason = "abs_tol"
            elif self.converged:
                reason = "exact"
            elif steps >= max_iter:
                reason = "max_iter"
            elif deadline is not None and time.perf_counter() >= deadline:
                reason = "time_limit"
            else:
                self.step()
                steps += 1
                if on_step is not None:
                    if period == 1:
                        relative = self.relative_gap
                    on_step(relative)
                continue
            break
        logger.debug(
            "recursive projection: %d iterations, gap %.3g m^3 (%.3g), "
            "stopped by %s",
            self.iterations,
            self.gap,
            self.relative_gap,
            reason,
        )
        return reason

    # -- internals ------------------------------------------------------------

    @property
    def _pts(self) -> np.ndarray:
        return self._store[: self._count, : self._d]

    @property
    def _dirs(self) -> np.ndarray:
        return self._store[: self._count, self._d : 2 * self._d]

    @property
    def _offs(self) -> np.ndarray:
        return self._store[: self._count, 2 * self._d]

    def _unit(self, direction: npt.ArrayLike, name: str) -> np.ndarray:
        vector = np.asarray(direction, dtype=float).reshape(-1)
        norm = float(np.linalg.norm(vector))
        if vector.shape != (self._d,) or not np.isfinite(norm) or norm <= 0:
            raise InvalidInputError(
                name, vector, f"expected a finite non-zero ({self._d},) vector"
            )
        return vector / norm

    def _query(self, unit: np.ndarray) -> tuple[np.ndarray, float, bool]:
        """Call the oracle and record the point and its plane.

        The plane offset is :math:`\\max(d^T c^*, \\max_k d^T c^*_k)`: every
        known point is in :math:`P`, so the true support value is at least
        that. If :math:`c^*` lies beyond an earlier plane, that plane is
        relaxed the same way.

        Returns:
            ``(point, offset, relaxed)``; ``relaxed`` is true when an
            earlier plane had to be moved out (the outer approximation must
            be rebuilt).
        """
        start = time.perf_counter()
        raw = self._support(unit.copy())
        self.timings["support"] += time.perf_counter() - start
        self.support_calls += 1
        point = np.asarray(raw, dtype=float).reshape(-1)
        if point.shape != (self._d,) or not np.isfinite(point).all():
            raise InvalidInputError(
                "support(direction)",
                point,
                f"the oracle must return a finite ({self._d},) point",
            )
        relaxed = False
        if self._count:
            value = float(point @ unit)
            best = float((self._pts @ unit).max())
            if best > value + self.support_tol:
                logger.warning(
                    "support oracle: returned point is %.3g m below a "
                    "known point in its direction",
                    best - value,
                )
            offset = max(value, best)
            heights = self._dirs @ point
            excess = float((heights - self._offs).max())
            if excess > self.coplanar_tol:
                if excess > self.support_tol:
                    logger.warning(
                        "support oracle: point %.3g m beyond an earlier "
                        "plane; relaxing it",
                        excess,
                    )
                np.maximum(self._offs, heights, out=self._offs)
                relaxed = True
        else:
            offset = float(point @ unit)
        if self._count == self._store.shape[0]:
            self._store = np.vstack([self._store, np.zeros_like(self._store)])
        d = self._d
        row = self._store[self._count]
        row[:d], row[d : 2 * d], row[2 * d] = point, unit, offset
        self._count += 1
        return point, offset, relaxed

    def _queried(self, unit: np.ndarray) -> bool:
        """Whether a direction was already queried (to rounding)."""
        return bool(np.max(self._dirs @ unit) > 1.0 - _SAME_DIRECTION)

    def _ensure_full_dimension(self) -> None:
        """Query the normals of a flat point set until it has interior.

        Raises:
            EmptyRegionError: If the support points stay flat.
        """
        for _ in range(self._d):
            width, normal = thickness(self._pts)
            if width > self.flat_tol:
                return
            self._query(normal)
            self._query(-normal)
            new_width, _ = thickness(self._pts)
            if new_width <= width + self.flat_tol:
                break
        points = self._pts
        width, normal = thickness(points)
        if width <= self.flat_tol:
            raise EmptyRegionError(
                f"the region is flat or degenerate: the {points.shape[0]} "
                f"support points have width {width:.3g} m <= "
                f"{self.flat_tol:.3g} m along "
                f"{np.array2string(normal, precision=3)}; it has no "
                f"{self._d}D interior"
            )

    def _full_check(self) -> bool:
        """Whether this step checks everything (iterations ``32 * 2^k``)."""
        i = self.iterations
        return i >= _FULL_CHECK_START and i & (i - 1) == 0

    def _new_hull(self) -> IncrementalHull | PlanarHull:
        """Inner hull of all support points from scratch (qhull)."""
        if self._d == 2:
            return PlanarHull.from_points(self._pts.copy(), self.coplanar_tol)
        return IncrementalHull.from_points(self._pts.copy(), self.coplanar_tol)

    def _add_to_hull(self, point: np.ndarray) -> HullChange | None:
        """Add the newest support point to the inner hull.

        Returns:
            The faces removed and changed (both empty when the point is
            within ``coplanar_tol`` of the hull), or ``None`` when the
            incremental update met a degenerate configuration and the hull
            was rebuilt from scratch (every face is new).
        """
        self._inner_cache = None
        try:
            change = self._hull.add(self._count - 1, point)
        except DegenerateUpdate as exn:
            logger.debug(
                "incremental inner hull: %s; rebuilding from %d points",
                exn,
                self._count,
            )
            self.fallbacks["inner"] += 1
            self._hull = self._new_hull()
            return None
        if change is None:
            empty = np.zeros(0, dtype=np.int64)
            return HullChange(removed=empty, changed=empty)
        return change

    def _recompute_all_caps(self) -> None:
        """:math:`V(\\nu(F))` of every inner face."""
        self._nu = np.full(self._hull.capacity, -1.0)
        self._stale = np.zeros(self._hull.capacity, dtype=bool)
        self._refresh(self._hull.face_ids())

    def _fit_cache(self) -> None:
        """Grow the cache arrays to the hull's face capacity."""
        size = self._hull.capacity
        if self._nu.shape[0] < size:
            nu = np.full(size, -1.0)
            nu[: self._nu.shape[0]] = self._nu
            stale = np.zeros(size, dtype=bool)
            stale[: self._stale.shape[0]] = self._stale
            self._nu, self._stale = nu, stale
        self._fit_ball_cache()

    def _refresh(self, faces: np.ndarray) -> None:
        """Compute :math:`V(\\nu)` of ``faces`` and of stale faces that matter.

        A stale value (of a face whose uncertainty volume a cut changed)
        is an upper bound of the true one: cuts only shrink
        :math:`\\nu(F)`. Computing the stale faces whose bound is at least
        the largest up-to-date value (before ``faces``) is then enough for
        the largest value to be up to date, so that :meth:`step` selects
        the same facet as with every value recomputed (lazy evaluation).

        Args:
            faces: Face ids without a value (new or moved), which are
                computed whatever their size.
        """
        nu, stale = self._nu, self._stale
        weight = nu if self._ball is None else np.minimum(nu, self._cap)
        if stale.any():
            # The faces in ``faces`` are not stale: the two sets are
            # disjoint. With a ball, a stale weight min(nu, cap) is an
            # upper bound too.
            best = float(np.max(weight, where=~stale, initial=-1.0))
            faces = np.concatenate(
                [faces, np.flatnonzero(stale & (weight >= best))]
            )
        if faces.size:
            nu[faces] = cap_volumes(
                self._outer,
                self._hull.planes[faces],
                self._hull.anchors(faces),
                self.coplanar_tol,
            )
            stale[faces] = False
            if self._ball is not None:
                weight = np.minimum(nu, self._cap)
        # The facet Algorithm 1 queries next: its value is up to date.
        self._best_face = int(np.argmax(weight))
        self._best_value = float(weight[self._best_face])

    # -- the clipping ball ----------------------------------------------------

    def _fit_ball_cache(self) -> None:
        """Grow the per-face and per-facet ball arrays to the capacities."""
        size = self._hull.capacity
        if self._cap.shape[0] < size:
            cap = np.full(size, np.inf)
            cap[: self._cap.shape[0]] = self._cap
            deficit = np.zeros(size)
            deficit[: self._inner_deficit.shape[0]] = self._inner_deficit
            self._cap, self._inner_deficit = cap, deficit
        if isinstance(self._outer, OuterApproximation):
            size = self._outer.facet_capacity
            if self._outer_deficit.shape[0] < size:
                deficit = np.zeros(size)
                deficit[: self._outer_deficit.shape[0]] = self._outer_deficit
                self._outer_deficit = deficit

    def _flush_deficits(self) -> None:
        """Compute the deficits of the dirty faces and facets (one call).

        The deficit of a face is the volume of the cones from the ball's
        centre over its triangles that lies outside the ball
        (:func:`~robust_region.curved.ball_deficits`); they are computed
        only when a volume is asked for, for everything that changed
        since.
        """
        if not (self._dirty_inner or self._dirty_outer):
            return
        assert self._ball is not None
        hull, outer = self._hull, self._outer
        assert isinstance(hull, IncrementalHull)
        assert isinstance(outer, OuterApproximation)
        faces = np.array(sorted(self._dirty_inner), dtype=np.int64)
        facets = np.array(sorted(self._dirty_outer), dtype=np.int64)
        self._dirty_inner.clear()
        self._dirty_outer.clear()
        inner_tri, inner_owner = hull.face_triangles(faces)
        outer_tri, outer_owner = outer.facet_triangles(facets)
        planes = np.vstack(
            [hull.planes[inner_owner], outer.planes4[outer_owner]]
        )
        deficit = ball_deficits(
            np.concatenate([inner_tri, outer_tri]),
            planes[:, :3],
            -planes[:, 3],
            self._ball,
        )
        split = inner_owner.shape[0]
        self._inner_deficit[faces] = 0.0
        np.add.at(self._inner_deficit, inner_owner, deficit[:split])
        self._outer_deficit[facets] = 0.0
        np.add.at(self._outer_deficit, outer_owner, deficit[split:])

    def _all_inner_deficits(self) -> None:
        """Mark every inner face dirty; every cap bound from scratch."""
        assert self._ball is not None
        faces = self._hull.face_ids()
        self._cap = np.full(self._hull.capacity, np.inf)
        self._cap[faces] = cap_volumes_bound(
            self._hull.planes[faces], self._ball
        )
        self._inner_deficit = np.zeros(self._hull.capacity)
        self._dirty_inner = set(faces.tolist())

    def _all_outer_deficits(self) -> None:
        """Mark every outer facet dirty."""
        assert isinstance(self._outer, OuterApproximation)
        self._outer_deficit = np.zeros(self._outer.facet_capacity)
        self._dirty_outer = set(self._outer.facet_ids().tolist())

    def _update_deficits(
        self,
        change: HullChange | None,
        rebuilt: bool,
        clipped: bool,
        full: bool,
    ) -> None:
        """Track what a step changed for the ball deficits.

        The cap bounds of new faces are computed at once (the selection
        needs them); deficits are marked dirty (:meth:`_flush_deficits`).
        With ``full``, the kept deficits are compared with a recomputation
        from scratch (the consistency checks of :meth:`step`).

        Raises:
            GeometryError: If a kept deficit differs from its
                recomputation.
        """
        assert self._ball is not None
        self._fit_ball_cache()
        if change is None:
            self._all_inner_deficits()
        else:
            self._inner_deficit[change.removed] = 0.0
            self._cap[change.removed] = np.inf
            self._dirty_inner.difference_update(change.removed.tolist())
            moved = change.changed
            self._cap[moved] = cap_volumes_bound(
                self._hull.planes[moved], self._ball
            )
            self._dirty_inner.update(moved.tolist())
            self._dirty_inner.update(change.extended.tolist())
        outer = self._outer
        assert isinstance(outer, OuterApproximation)
        if rebuilt:
            self._all_outer_deficits()
        elif clipped:
            self._outer_deficit[outer.last_dropped] = 0.0
            self._dirty_outer.difference_update(outer.last_dropped.tolist())
            self._dirty_outer.update(outer.last_changed.tolist())
        if full:
            self._flush_deficits()
            kept = (self._inner_deficit.copy(), self._outer_deficit.copy())
            self._all_inner_deficits()
            self._all_outer_deficits()
            self._flush_deficits()
            scale = self._outer.volume
            for name, a, b in zip(
                ("inner", "outer"),
                kept,
                (self._inner_deficit, self._outer_deficit),
                strict=True,
            ):
                drift = float(np.max(np.abs(a - b), initial=0.0))
                if not drift <= 1e-9 * scale:
                    raise GeometryError(
                        f"the {name} volume outside the ball drifted by "
                        f"{drift:.3g} m^3 from its recomputation"
                    )

    def _rebuild_outer(self) -> OuterApproximation | PlanarOuter:
        """Outer approximation from all planes (qhull, cddlib fallback).

        Nearly parallel planes (directions within about 4.5e-5 rad, which
        repeated queries of nearly coplanar faces give) make the facet
        polygons of the rebuilt polytope ambiguous; if its consistency
        check fails, it is rebuilt once from the tightest plane of each
        such group (every plane holds on the region, so any subset bounds
        it), before :class:`GeometryError` is raised.

        Raises:
            GeometryError: If the planes are unbounded or the result is
                inconsistent with the support points.
        """
        kind = PlanarOuter if self._d == 2 else OuterApproximation
        directions, offsets = self._dirs.copy(), self._offs.copy()
        try:
            try:
                outer = kind.from_halfspaces(
                    directions, offsets, self._pts.mean(axis=0)
                )
            except GeometryError:
                keep = _distinct_planes(directions, offsets)
                if keep.size == directions.shape[0]:
                    raise
                outer = kind.from_halfspaces(
                    directions[keep], offsets[keep], self._pts.mean(axis=0)
                )
        except GeometryError as exn:
            raise GeometryError(
                "the query directions do not bound the region (or vertex "
                f"enumeration failed): {exn}"
            ) from exn
        outer.check(
            self._pts, self.support_tol, np.inf, self.volume_rtol, full=True
        )
        self._outer_cache = None
        return outer
