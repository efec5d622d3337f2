"""V <-> H conversions of polytopes, and the Chebyshev centre.

* :func:`polyhedron_from_vertices` (V -> H): qhull's convex hull
  (:class:`scipy.spatial.ConvexHull`), whose triangles are merged into
  facets (:func:`merge_coplanar_triangles`);
* :func:`polyhedron_from_halfspaces` (H -> V): qhull's
  :class:`scipy.spatial.HalfspaceIntersection` around a strictly interior
  point, by default the Chebyshev centre (:func:`chebyshev_center`).

qhull is 10-60x faster than cddlib in 3D; cddlib
(:mod:`robust_region.cdd_backend`) is the fallback when qhull fails or
returns an inconsistent result. Every conversion is checked (vertices
satisfy the H-rep, no facet cuts through the set) so that a wrong
polyhedron is never returned silently: an inconsistency that survives the
fallback raises :class:`~robust_region.exceptions.GeometryError`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from . import cdd_backend
from .exceptions import EmptyRegionError, GeometryError, InvalidInputError
from .polytope import (
    DEFAULT_TOL,
    HALFSPACE_TOL,
    Polyhedron,
    check_halfspaces,
    check_points,
    facet_volume,
)

__all__ = [
    "MergedHull",
    "chebyshev_center",
    "merge_coplanar_triangles",
    "polyhedron_from_halfspaces",
    "polyhedron_from_vertices",
    "thickness",
]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class MergedHull:
    """A qhull hull with its coplanar triangles merged into facets.

    Attributes:
        normals: Unit outward normals of the merged facets, shape
            ``(f, d)``.
        offsets: Their offsets [m], shape ``(f,)``: the largest
            :math:`n^T v` over the hull vertices near the facet.
        vertices: Extreme points [m], shape ``(n, d)``, in the original
            frame.
        vertex_index: Rows of ``vertices`` in the hull's points, ``(n,)``.
        group: Merged facet of each qhull triangle, shape ``(t,)``.
        volume: Volume of the hull [m^d].
    """

    normals: np.ndarray
    offsets: np.ndarray
    vertices: np.ndarray
    vertex_index: np.ndarray
    group: np.ndarray
    volume: float


def thickness(V: np.ndarray) -> tuple[float, np.ndarray]:
    """Smallest width of a point set and the direction achieving it.

    The width is measured along the least principal direction of the
    centred points, which is a cheap upper bound of the minimal width and
    is zero exactly when the points are not affinely spanning.

    Args:
        V: Points [m], shape ``(n, d)``.

    Returns:
        ``(width [m], unit direction)``.
    """
    centered = V - V.mean(axis=0)
    if V.shape[0] < V.shape[1] + 1:
        _, _, Vt = np.linalg.svd(
            np.vstack([centered, np.zeros((V.shape[1], V.shape[1]))])
        )
        return 0.0, Vt[-1]
    _, _, Vt = np.linalg.svd(centered, full_matrices=False)
    direction = Vt[-1]
    projection = centered @ direction
    return float(projection.max() - projection.min()), direction


def _merged_hull(
    V: np.ndarray, tol: float = DEFAULT_TOL, flat_tol: float = DEFAULT_TOL
) -> MergedHull:
    """Convex hull of points with coplanar triangles merged into facets.

    See :func:`merge_coplanar_triangles`.

    Raises:
        EmptyRegionError: If the points are flat (width below
            ``flat_tol``).
        QhullError: If qhull fails (the caller falls back to cddlib).
    """
    width, _ = thickness(V)
    if width <= flat_tol:
        raise EmptyRegionError(
            f"the {V.shape[0]} points are flat: their width {width:.3g} m "
            f"is at most {flat_tol:.3g} m, so their hull has no interior"
        )
    center = V.mean(axis=0)
    return merge_coplanar_triangles(ConvexHull(V - center), center, tol)


def _group_normals(
    normals: np.ndarray, labels: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Groups of triangles from component labels, with their unit normals.

    Returns:
        ``(group, merged)``: the group of each triangle (groups in the
        order of their first triangle) and the normalised sum of each
        group's triangle normals.
    """
    # A label is the smallest triangle of its group, which labels itself:
    # the groups in label order without np.unique's sort.
    is_first = labels == np.arange(labels.size)
    group = (np.cumsum(is_first) - 1)[labels]
    merged = np.empty((int(is_first.sum()), normals.shape[1]))
    for axis in range(normals.shape[1]):
        merged[:, axis] = np.bincount(group, weights=normals[:, axis])
    merged /= np.sqrt((merged * merged).sum(axis=1))[:, None]
    return group, merged


def coplanar_groups(
    hull: ConvexHull, tol: float
) -> tuple[np.ndarray, np.ndarray]:
    """Facet of each triangle of a qhull hull, and the facet normals.

    Two adjacent triangles belong to the same facet when their normals
    point the same way and every vertex of one is within ``tol`` of the
    plane of the other; groups are the connected components of that
    relation, ordered by their first triangle. A group whose vertices are
    not all within ``tol`` of its merged plane (the normalised sum of its
    triangle normals) is split back into its triangles: coplanarity is
    tested between neighbours only, so a component can drift along a
    finely tessellated curved surface, and merging too much would drop
    extreme vertices.

    Args:
        hull: A qhull hull (any frame).
        tol: Coplanarity tolerance [m].

    Returns:
        ``(group, normals)``: shape ``(t,)`` and ``(f, d)``.
    """
    points = hull.points
    d = points.shape[1]
    equations = hull.equations
    normals = equations[:, :d]
    simplices = hull.simplices
    neighbors = hull.neighbors
    f = equations.shape[0]
    # dist[i, k, l]: distance of vertex l of the k-th neighbour of i to the
    # plane of triangle i.
    dist = np.abs(
        np.einsum("fx,fklx->fkl", normals, points[simplices[neighbors]])
        + equations[:, d, None, None]
    )
    coplanar = (dist <= tol).all(axis=2) & (
        np.einsum("fx,fkx->fk", normals, normals[neighbors]) > 0.0
    )
    labels = np.arange(f)
    if not coplanar.any():
        return labels, normals.copy()
    # Min-label propagation = connected components of the relation.
    candidates = np.where(coplanar, neighbors, labels[:, None])
    while True:
        relabel = np.minimum(labels, labels[candidates].min(axis=1))
        relabel = relabel[relabel]
        if np.array_equal(relabel, labels):
            break
        labels = relabel
    group, merged = _group_normals(normals, labels)
    heights = np.einsum("fkx,fx->fk", points[simplices], merged[group])
    high = np.full(merged.shape[0], -np.inf)
    low = np.full(merged.shape[0], np.inf)
    np.maximum.at(high, group, heights.max(axis=1))
    np.minimum.at(low, group, heights.min(axis=1))
    drifted = (high - low > tol)[group]
    if drifted.any():
        labels = np.where(drifted, np.arange(f), labels)
        group, merged = _group_normals(normals, labels)
    return group, merged


def merge_coplanar_triangles(
    hull: ConvexHull, center: np.ndarray, tol: float
) -> MergedHull:
    """Group the triangles of a qhull hull into facets.

    Groups as in :func:`coplanar_groups`. A merged facet gets the offset
    :math:`\\max_v n^T v` over the vertices of its triangles and of their
    neighbours, so that it supports the hull. Hull vertices lying on fewer
    than ``d`` merged facets (within ``tol`` of the offset: points inside
    a facet or an edge) are not extreme and are dropped. Every step looks
    at a triangle and its neighbours only (linear in the number of
    triangles).

    Args:
        hull: qhull hull of ``points - center``.
        center: Translation of the hull's points [m].
        tol: Coplanarity tolerance [m].

    Returns:
        The merged facets and extreme vertices, in the original frame.
    """
    points = hull.points
    d = points.shape[1]
    simplices = hull.simplices
    group, merged = coplanar_groups(hull, tol)
    t = simplices.shape[0]
    # Candidates of each facet: the vertices of its triangles and of their
    # neighbours (a vertex of the hull nearly on the facet is one).
    near = np.concatenate(
        [simplices, simplices[hull.neighbors].reshape(t, d * d)], axis=1
    )
    owner = np.repeat(group, near.shape[1])
    vertex = near.reshape(-1)
    heights = np.einsum("kx,kx->k", points[vertex], merged[owner])
    top = np.full(merged.shape[0], -np.inf)
    np.maximum.at(top, owner, heights)
    on = heights >= top[owner] - tol
    count = points.shape[0]
    code = np.unique(owner[on] * count + vertex[on])
    extreme = np.bincount(code % count, minlength=count) >= d
    vertex_index = np.flatnonzero(extreme)
    return MergedHull(
        normals=merged,
        offsets=top + merged @ center,
        vertices=points[vertex_index] + center,
        vertex_index=vertex_index,
        group=group,
        volume=float(hull.volume),
    )


def polyhedron_from_vertices(
    points: npt.ArrayLike,
    *,
    tol: float = DEFAULT_TOL,
    flat_tol: float = DEFAULT_TOL,
) -> Polyhedron:
    """Convex hull of points, with coplanar triangles merged into facets.

    .. math::

        P = \\operatorname{conv}\\{p_1, \\dots, p_N\\}
          = \\{x \\mid A x \\le b\\}

    qhull (:class:`scipy.spatial.ConvexHull`) computes the hull; its
    triangles are grouped into facets (a cube gets 6 facets). If qhull fails
    after the flatness check, cddlib's V->H conversion (row order
    ``MIN_INDEX``, see DEPENDENCIES.md) is used instead. The result is
    checked: every input point must satisfy the H-rep within ``tol``.

    Args:
        points: Points [m], shape ``(N, d)``; duplicates and interior
            points are allowed.
        tol: Coplanarity and incidence tolerance [m].
        flat_tol: Width [m] below which the point set is flat.

    Returns:
        The polytope.

    Raises:
        InvalidInputError: If ``points`` is not a finite ``(N, d)`` array.
        EmptyRegionError: If the points are flat (fewer than ``d + 1``
            affinely independent points, or width below ``flat_tol``).
        GeometryError: If qhull and cddlib both fail or are inconsistent.
    """
    V = check_points(points, "points")
    try:
        merged = _merged_hull(V, tol=tol, flat_tol=flat_tol)
        A, b, vertices = merged.normals, merged.offsets, merged.vertices
        hull_volume = merged.volume
    except QhullError as exn:
        logger.warning(
            "qhull failed on %d points (%s); trying cddlib",
            V.shape[0],
            str(exn).strip().splitlines()[0] if str(exn) else "QhullError",
        )
        A, b, vertices = cdd_backend.vertices_to_halfspaces(V, tol)
        hull_volume = facet_volume(A, b, vertices, tol)
    excess = float(np.max(V @ A.T - b))
    if excess > tol or vertices.shape[0] < V.shape[1] + 1:
        raise GeometryError(
            f"inconsistent convex hull: {vertices.shape[0]} vertices, an "
            f"input point is {excess:.3g} m outside (tolerance {tol:.3g} m)"
        )
    return Polyhedron.with_volume(A, b, vertices, hull_volume)


def chebyshev_center(
    A: npt.ArrayLike, b: npt.ArrayLike
) -> tuple[np.ndarray, float]:
    """Centre and radius of the largest ball inside :math:`Ax \\le b`.

    Solves the linear program (HiGHS)

    .. math::

        \\max_{x, r} r \\quad \\text{s.t.} \\quad
        A_i x + \\|A_i\\| r \\le b_i, \\quad r \\ge 0.

    Args:
        A: Normals, shape ``(m, d)`` (need not be normalised).
        b: Offsets, shape ``(m,)``.

    Returns:
        ``(center [m], radius [m])``; the radius is 0 for a flat set.

    Raises:
        InvalidInputError: On malformed input.
        EmptyRegionError: If the inequalities are infeasible.
        GeometryError: If the set contains arbitrarily large balls
            (unbounded) or the LP fails.
    """
    G, h = check_halfspaces(A, b)
    d = G.shape[1]
    norms = np.linalg.norm(G, axis=1)
    cost = np.zeros(d + 1)
    cost[-1] = -1.0
    from scipy.optimize import linprog  # lazy: 0.3 s to import

    result = linprog(
        cost,
        A_ub=np.hstack([G, norms[:, None]]),
        b_ub=h,
        bounds=[(None, None)] * d + [(0.0, None)],
        method="highs",
    )
    if result.status == 2:
        raise EmptyRegionError(
            f"the {G.shape[0]} inequalities are infeasible (empty set)"
        )
    if result.status == 3:
        raise GeometryError(
            "the inequalities define an unbounded set (the Chebyshev "
            "radius is unbounded)"
        )
    if result.status != 0:
        raise GeometryError(f"Chebyshev LP failed: {result.message}")
    return np.asarray(result.x[:d]), float(result.x[d])


def polyhedron_from_halfspaces(
    A: npt.ArrayLike,
    b: npt.ArrayLike,
    *,
    interior_point: npt.ArrayLike | None = None,
    tol: float = HALFSPACE_TOL,
    interior_tol: float = DEFAULT_TOL,
) -> Polyhedron:
    """Vertex enumeration of :math:`\\{x \\mid A x \\le b\\}`.

    qhull's :class:`~scipy.spatial.HalfspaceIntersection` needs a strictly
    interior point; without one, the Chebyshev centre
    (:func:`chebyshev_center`) is used. The vertices are then hulled
    (:func:`polyhedron_from_vertices`) to get an irredundant, merged H-rep.
    The result is checked: all vertices satisfy the input inequalities and
    every facet lies on one input plane (so no vertex is missing). On a
    qhull failure or a failed check, cddlib's H->V is used; if that fails
    too, :class:`GeometryError` is raised.

    Args:
        A: Normals, shape ``(m, d)`` (need not be normalised).
        b: Offsets [m], shape ``(m,)``.
        interior_point: Strictly interior point [m], optional.
        tol: Incidence and consistency tolerance [m]; vertices of nearly
            parallel planes are only accurate to about 1e-8 m, hence a
            default above ``DEFAULT_TOL``.
        interior_tol: Chebyshev radius [m] at or below which the set is
            considered flat or empty.

    Returns:
        The polytope.

    Raises:
        InvalidInputError: On malformed input or an interior point that is
            not strictly inside.
        EmptyRegionError: If the set is empty or has no interior.
        GeometryError: If the set is unbounded or both backends fail.
    """
    A_in, b_in = check_halfspaces(A, b)
    norms = np.linalg.norm(A_in, axis=1)
    zero = norms <= 0.0
    if np.any(b_in[zero] < 0.0):
        raise EmptyRegionError("an inequality 0 <= b with b < 0 is violated")
    normals = A_in[~zero] / norms[~zero, None]
    offsets = b_in[~zero] / norms[~zero]
    d = normals.shape[1]
    if interior_point is None:
        center, radius = chebyshev_center(normals, offsets)
        if radius <= interior_tol:
            raise EmptyRegionError(
                f"the inequalities define a set without interior "
                f"(Chebyshev radius {radius:.3g} m <= {interior_tol:.3g} m)"
            )
    else:
        center = np.asarray(interior_point, dtype=float).reshape(-1)
        if center.shape != (d,):
            raise InvalidInputError(
                "interior_point", center, f"expected shape ({d},)"
            )
        margin = float(np.min(offsets - normals @ center))
        if margin <= 0.0:
            raise InvalidInputError(
                "interior_point",
                center,
                f"not strictly inside (margin {margin:.3g} m)",
            )
    try:
        vertices = _qhull_halfspaces(normals, offsets, center)
        result = polyhedron_from_vertices(vertices, tol=tol, flat_tol=tol)
        _check_against_halfspaces(result, normals, offsets, tol)
        return result
    except (QhullError, GeometryError, EmptyRegionError) as exn:
        if isinstance(exn, _UnboundedError):
            raise
        logger.warning("qhull H->V failed (%s); trying cddlib", exn)
    try:
        vertices = cdd_backend.halfspaces_to_vertices(normals, offsets)
        result = polyhedron_from_vertices(vertices, tol=tol, flat_tol=tol)
    except EmptyRegionError as exn:
        # The set has an interior (Chebyshev ball or the given point), so
        # an empty or flat answer is a numerical failure, not emptiness.
        raise GeometryError(
            f"cddlib H->V inconsistent with a set that has an interior: {exn}"
        ) from exn
    _check_against_halfspaces(result, normals, offsets, tol)
    return result


class _UnboundedError(GeometryError):
    """Internal marker: unbounded set (do not fall back)."""


def _qhull_halfspaces(
    A: np.ndarray, b: np.ndarray, center: np.ndarray
) -> np.ndarray:
    """H->V with qhull around a strictly interior point."""
    # Shift to the interior point for conditioning: A (y + c) <= b.
    shifted = b - A @ center
    with np.errstate(divide="ignore", invalid="ignore"):
        hs = HalfspaceIntersection(
            np.hstack([A, -shifted[:, None]]), np.zeros(A.shape[1])
        )
    # Bounded iff the origin is strictly inside the hull of the dual
    # points; a dual facet through the origin is a vertex at infinity.
    if not (
        np.all(np.isfinite(hs.intersections))
        and np.all(hs.dual_equations[:, -1] < 0.0)
    ):
        raise _UnboundedError(
            "the inequalities define an unbounded set (a vertex is at "
            "infinity)"
        )
    return hs.intersections + center


def _check_against_halfspaces(
    P: Polyhedron, A: np.ndarray, b: np.ndarray, tol: float
) -> None:
    """Check that ``P`` equals :math:`\\{Ax \\le b\\}`.

    ``P`` is inside the set when its vertices satisfy the inequalities. It
    contains the set when no facet of ``P`` cuts through the set's
    interior (which a missing vertex would cause): just beyond the centre
    of each facet, some input inequality must be violated. Probing beyond
    the facet, rather than asking every facet to lie on one input plane,
    stays correct when nearly coincident input planes share a facet.

    Raises:
        GeometryError: If either check fails.
    """
    excess = float(np.max(P.vertices @ A.T - b))
    if excess > tol:
        raise GeometryError(
            f"a vertex violates the inequalities by {excess:.3g} m"
        )
    on_facet = np.abs(P.vertices @ P.A.T - P.b) <= tol  # (n, m)
    counts = on_facet.sum(axis=0)
    centers = (on_facet.T.astype(float) @ P.vertices) / np.maximum(counts, 1)[
        :, None
    ]
    probes = centers + 10.0 * tol * P.A
    beyond = np.max(probes @ A.T - b, axis=1)
    open_facets = (beyond <= 0.0) | (counts < P.dimension)
    if np.any(open_facets):
        raise GeometryError(
            f"{int(np.sum(open_facets))} facet(s) of the computed hull cut "
            "through the set: vertices are missing"
        )
