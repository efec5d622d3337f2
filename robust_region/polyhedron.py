"""Bounded convex polytopes with both representations (H and V).

A :class:`Polyhedron` is a frozen value holding an irredundant
H-representation with unit normals and the list of its extreme points:

.. math::

    P = \\{x \\in \\mathbb{R}^d \\mid A x \\le b\\}
      = \\operatorname{conv}\\{v_1, \\dots, v_n\\},
    \\qquad \\|A_i\\| = 1.

The dimension ``d`` is 3 for the robust stability polyhedron of the paper
(Audren & Kheddar, T-RO 2018) and 2 for stability polygons; everything here
is written for a generic ``d`` but only ``d in (2, 3)`` is tested.

Conversions use qhull (:class:`scipy.spatial.ConvexHull` and
:class:`scipy.spatial.HalfspaceIntersection`), which is 10-60x faster than
cddlib in 3D; cddlib (:mod:`cdd`, pycddlib 3) is the fallback when qhull
fails or returns an inconsistent result. Every conversion is checked
(vertices satisfy the H-rep, every facet lies on an input plane) so that a
wrong polyhedron is never returned silently: an inconsistency that
survives the fallback raises :class:`~robust_region.exceptions.GeometryError`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from functools import cached_property

import cdd
import numpy as np
import numpy.typing as npt
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from .exceptions import EmptyRegionError, GeometryError, InvalidInputError

__all__ = [
    "Polyhedron",
    "chebyshev_center",
    "from_cdd_inequalities",
    "intersection",
    "polyhedron_from_halfspaces",
    "polyhedron_from_vertices",
    "remove_redundancy",
    "symmetric_difference",
    "to_cdd_generators",
    "to_cdd_inequalities",
    "volume",
]

logger = logging.getLogger(__name__)

#: Default geometric tolerance [m]: a point within this distance of a plane
#: is on it; two triangles whose vertices are within it of each other's
#: plane are coplanar.
DEFAULT_TOL = 1e-9

#: Consistency tolerance of vertex enumeration from half-spaces [m].
HALFSPACE_TOL = 1e-7


@dataclass(frozen=True, eq=False)
class Polyhedron:
    """Bounded, full-dimensional convex polytope in :math:`\\mathbb{R}^d`.

    .. math::

        P = \\{x \\mid A x \\le b\\} = \\operatorname{conv}(\\text{vertices})

    Build it with :func:`polyhedron_from_vertices` or
    :func:`polyhedron_from_halfspaces`, which guarantee the invariants below;
    the constructor only normalises the rows of ``A`` and freezes the
    arrays. The arrays are stored read-only.

    Attributes:
        A: Irredundant facet normals, shape ``(m, d)``, unit rows
            (dimensionless).
        b: Facet offsets, shape ``(m,)`` [m]: signed distance of each facet
            plane from the origin.
        vertices: Extreme points, shape ``(n, d)`` [m].
    """

    A: np.ndarray
    b: np.ndarray
    vertices: np.ndarray
    _volume: float = field(default=float("nan"), repr=False)

    def __post_init__(self) -> None:
        A = np.array(self.A, dtype=float, ndmin=2)
        b = np.array(self.b, dtype=float).reshape(-1)
        vertices = np.array(self.vertices, dtype=float, ndmin=2)
        if A.shape[0] != b.shape[0]:
            raise InvalidInputError(
                "b", b, f"expected shape ({A.shape[0]},) to match A"
            )
        if vertices.shape[1] != A.shape[1]:
            raise InvalidInputError(
                "vertices",
                vertices,
                f"expected {A.shape[1]} columns to match A",
            )
        norms = np.linalg.norm(A, axis=1)
        if np.any(norms <= 0.0) or not np.all(np.isfinite(norms)):
            raise InvalidInputError("A", A, "rows must be finite, non-zero")
        A = A / norms[:, None]
        b = b / norms
        for name, array in (("A", A), ("b", b), ("vertices", vertices)):
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        if np.isnan(self._volume):
            object.__setattr__(self, "_volume", _hull_volume(vertices))

    @property
    def dimension(self) -> int:
        """Dimension ``d`` of the ambient space."""
        return int(self.A.shape[1])

    @property
    def volume(self) -> float:
        """Volume [m^3] (area [m^2] in 2D)."""
        return float(self._volume)

    @cached_property
    def centroid(self) -> np.ndarray:
        """Mean of the vertices [m]; a strictly interior point."""
        center = self.vertices.mean(axis=0)
        center.setflags(write=False)
        return center

    def contains(
        self, points: npt.ArrayLike, tol: float = DEFAULT_TOL
    ) -> np.ndarray:
        """Test which points lie in the polytope (one matrix product).

        .. math::

            x \\in P \\iff \\max_i (A_i x - b_i) \\le \\text{tol}

        Args:
            points: Points [m], shape ``(N, d)`` or ``(d,)``.
            tol: Tolerance [m]; positive values accept points slightly
                outside, negative values require a margin inside.

        Returns:
            Boolean mask of shape ``(N,)`` (``(1,)`` for a single point).

        Raises:
            InvalidInputError: If the points do not have ``d`` columns.
        """
        X = np.atleast_2d(np.asarray(points, dtype=float))
        if X.ndim != 2 or X.shape[1] != self.dimension:
            raise InvalidInputError(
                "points", X, f"expected shape (N, {self.dimension})"
            )
        return np.all(X @ self.A.T <= self.b + tol, axis=1)

    def facets(self, tol: float = DEFAULT_TOL) -> list[np.ndarray]:
        """Vertex indices of each facet, in the order of the rows of ``A``.

        In 3D the indices of each facet are sorted counter-clockwise seen
        from outside (around the outward normal :math:`A_i`), so that they
        describe the facet polygon; in 2D each edge has its two endpoints.

        Args:
            tol: Distance [m] below which a vertex is on a facet plane.

        Returns:
            One integer array per facet.
        """
        incidence = np.abs(self.vertices @ self.A.T - self.b) <= tol
        result = []
        for i in range(self.A.shape[0]):
            index = np.flatnonzero(incidence[:, i])
            if self.dimension == 3 and index.size > 2:
                index = _sort_polygon(self.vertices[index], self.A[i], index)
            result.append(index)
        return result


# ---------------------------------------------------------------------------
# Construction.


@dataclass(frozen=True)
class _MergedHull:
    """Convex hull with coplanar triangles merged (internal).

    ``state`` lets :func:`_merge_triangles` update the result of the same
    (incremental) hull after new points were added, touching only the
    facets whose normal or vertex set changed.
    """

    normals: np.ndarray  # (f, d) unit outward normals of merged facets
    offsets: np.ndarray  # (f,) [m]
    vertices: np.ndarray  # (n, d) extreme points [m]
    vertex_index: np.ndarray  # (n,) indices of the vertices in the input
    volume: float  # [m^d]
    state: _MergeState | None = field(default=None, repr=False)


@dataclass(frozen=True)
class _MergeState:
    """What :func:`_merge_triangles` reuses on the next call (internal).

    Heights are in the hull's (centred) frame. ``pair_facet`` and
    ``pair_point`` list the hull vertices within ``tol`` of the top of
    each merged facet.
    """

    keys: np.ndarray  # (t,) sorted-vertex keys of the triangles
    group: np.ndarray  # (t,) merged facet of each triangle
    normals: np.ndarray  # (f, d)
    top: np.ndarray  # (f,) max height of a hull vertex
    top_point: np.ndarray  # (f,) a hull vertex achieving it
    pair_facet: np.ndarray  # (p,)
    pair_point: np.ndarray  # (p,)
    is_vertex: np.ndarray  # (N,) bool, hull vertices
    tol: float


def _check_points(points: npt.ArrayLike, name: str) -> np.ndarray:
    V = np.asarray(points, dtype=float)
    if V.ndim != 2 or V.shape[1] < 2:
        raise InvalidInputError(name, V, "expected shape (n, d) with d >= 2")
    if not np.all(np.isfinite(V)):
        raise InvalidInputError(name, V, "must be finite")
    return V


def _thickness(V: np.ndarray) -> tuple[float, np.ndarray]:
    """Smallest width of a point set and the direction achieving it.

    The width is measured along the least principal direction of the
    centred points, which is a cheap upper bound of the minimal width and
    is zero exactly when the points are not affinely spanning.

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
) -> _MergedHull:
    """Convex hull of points with coplanar triangles merged into facets.

    See :func:`_merge_triangles`.

    Raises:
        EmptyRegionError: If the points are flat (width below
            ``flat_tol``).
        QhullError: If qhull fails (the caller falls back to cddlib).
    """
    width, _ = _thickness(V)
    if width <= flat_tol:
        raise EmptyRegionError(
            f"the {V.shape[0]} points are flat: their width {width:.3g} m "
            f"is at most {flat_tol:.3g} m, so their hull has no interior"
        )
    center = V.mean(axis=0)
    return _merge_triangles(ConvexHull(V - center), center, tol)


#: Base of the integer keys of hull triangles (sorted vertex indices): the
#: incremental merge is used only for fewer points than this.
_KEY_BASE = 1 << 20


def _triangle_keys(simplices: np.ndarray) -> np.ndarray:
    """One integer per triangle (its sorted vertex indices), ``(t,)``."""
    ordered = np.sort(simplices, axis=1).astype(np.int64)
    keys = ordered[:, 0]
    for axis in range(1, ordered.shape[1]):
        keys = keys * _KEY_BASE + ordered[:, axis]
    return keys


def _group_normals(
    normals: np.ndarray, labels: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Groups of triangles from component labels, with their unit normals.

    Returns:
        ``(first, group, merged)``: the label of each group (its first
        triangle), the group of each triangle, and the normalised sum of
        each group's triangle normals.
    """
    # A label is the smallest triangle of its group, which labels itself:
    # the groups in label order without np.unique's sort.
    is_first = labels == np.arange(labels.size)
    first = np.flatnonzero(is_first)
    group = (np.cumsum(is_first) - 1)[labels]
    merged = np.empty((first.size, normals.shape[1]))
    for axis in range(normals.shape[1]):
        merged[:, axis] = np.bincount(group, weights=normals[:, axis])
    merged /= np.sqrt((merged * merged).sum(axis=1))[:, None]
    return first, group, merged


def _merge_triangles(
    hull: ConvexHull,
    center: np.ndarray,
    tol: float,
    state: _MergeState | None = None,
) -> _MergedHull:
    """Group the triangles of a qhull hull into facets.

    Two adjacent triangles belong to the same facet when their normals
    point the same way and every vertex of one is within ``tol`` of the
    plane of the other; groups are the connected components of that
    relation, ordered by their first triangle. A merged facet gets the
    normalised sum of its triangle normals and the offset
    :math:`\\max_v n^T v` over the hull vertices, so that it supports the
    hull exactly. Hull vertices lying on fewer than ``d`` merged facets
    (within ``tol`` of the offset: points inside a facet or an edge) are
    not extreme and are dropped.

    The relation only looks at neighbouring triangles (linear in the
    number of triangles). With ``state`` (from the previous call on the
    same incremental hull, points only added), the offset and the
    vertices on the facet are recomputed only for facets whose normal
    changed, whose highest vertex left the hull, or that a new vertex
    rises above; the others only compare with the new vertices. The
    result is the same as from scratch.

    Args:
        hull: qhull hull of ``points - center`` (possibly incremental).
        center: Translation of the hull's points [m].
        tol: Coplanarity tolerance [m].
        state: ``state`` of the previous result on this hull, or ``None``.

    Returns:
        The merged facets and extreme vertices, in the original frame.
    """
    points = hull.points
    count = points.shape[0]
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
    if coplanar.any():
        # Min-label propagation = connected components of the relation.
        candidates = np.where(coplanar, neighbors, labels[:, None])
        while True:
            relabel = np.minimum(labels, labels[candidates].min(axis=1))
            relabel = relabel[relabel]
            if np.array_equal(relabel, labels):
                break
            labels = relabel
        first, group, merged = _group_normals(normals, labels)
        # Coplanarity is tested between neighbours only, so a component
        # can drift along a finely tessellated curved surface: a group
        # whose triangles' vertices are not all within tol of its merged
        # plane is split back into its triangles (never merge too much:
        # vertices would then be dropped as "on fewer than d facets").
        heights = np.einsum("fkx,fx->fk", points[simplices], merged[group])
        high = np.full(first.size, -np.inf)
        low = np.full(first.size, np.inf)
        np.maximum.at(high, group, heights.max(axis=1))
        np.minimum.at(low, group, heights.min(axis=1))
        drifted = (high - low > tol)[group]
        if drifted.any():
            labels = np.where(drifted, np.arange(f), labels)
            first, group, merged = _group_normals(normals, labels)
    else:
        first = group = labels
        merged = normals
    g = merged.shape[0]
    hull_index = hull.vertices  # sorted
    is_vertex = np.zeros(count, dtype=bool)
    is_vertex[hull_index] = True
    keys = _triangle_keys(simplices) if count < _KEY_BASE else None
    top = np.empty(g)
    top_point = np.empty(g, dtype=np.int64)
    redo = np.ones(g, dtype=bool)
    pairs_facet: list[np.ndarray] = []
    pairs_point: list[np.ndarray] = []
    if (
        state is not None
        and keys is not None
        and state.tol == tol
        and state.is_vertex.size <= count
        and state.keys.size
    ):
        # Facets with the same normal as before (found through their first
        # triangle) keep their top unless it left or a new vertex passes.
        order = np.argsort(state.keys)
        sorted_keys = state.keys[order]
        pos = np.minimum(
            np.searchsorted(sorted_keys, keys[first]), sorted_keys.size - 1
        )
        found = sorted_keys[pos] == keys[first]
        old = np.where(found, state.group[order[pos]], 0)
        was_vertex = np.zeros(count, dtype=bool)
        was_vertex[: state.is_vertex.size] = state.is_vertex
        same = (
            found
            & np.all(merged == state.normals[old], axis=1)
            & is_vertex[state.top_point[old]]
        )
        # An old facet inherited by two facets (a split) is redone.
        reuse = np.bincount(old[same], minlength=state.top.size)
        same &= reuse[old] == 1
        keep = np.flatnonzero(same)
        source = old[keep]
        top[keep] = state.top[source]
        top_point[keep] = state.top_point[source]
        fresh = np.flatnonzero(is_vertex & ~was_vertex)
        fresh_heights = points[fresh] @ merged[keep].T  # (new, kept)
        if fresh.size:
            passed = np.any(fresh_heights > top[keep], axis=0)
            same[keep[passed]] = False
        redo = ~same
        # Vertices on the reused facets: the old ones still on the hull,
        # and the new ones within tol of the (unchanged) top.
        renumber = np.full(state.top.size, -1)
        renumber[source[same[keep]]] = keep[same[keep]]
        facet = renumber[state.pair_facet]
        alive = (facet >= 0) & is_vertex[state.pair_point]
        pairs_facet.append(facet[alive])
        pairs_point.append(state.pair_point[alive])
        if fresh.size:
            row, col = np.nonzero(
                (fresh_heights >= top[keep] - tol) & same[keep]
            )
            pairs_facet.append(keep[col])
            pairs_point.append(fresh[row])
    index = np.flatnonzero(redo)
    if index.size:
        heights = points[hull_index] @ merged[index].T  # (n, redo)
        best = np.argmax(heights, axis=0)
        top[index] = heights[best, np.arange(index.size)]
        top_point[index] = hull_index[best]
        row, col = np.nonzero(heights >= top[index] - tol)
        pairs_facet.append(index[col])
        pairs_point.append(hull_index[row])
    pair_facet = np.concatenate(pairs_facet)
    pair_point = np.concatenate(pairs_point)
    extreme = np.bincount(pair_point, minlength=count) >= d
    vertex_index = np.flatnonzero(extreme)
    new_state = None
    if keys is not None:
        new_state = _MergeState(
            keys=keys,
            group=group,
            normals=merged,
            top=top,
            top_point=top_point,
            pair_facet=pair_facet,
            pair_point=pair_point,
            is_vertex=is_vertex,
            tol=tol,
        )
    return _MergedHull(
        normals=merged,
        offsets=top + merged @ center,
        vertices=points[vertex_index] + center,
        vertex_index=vertex_index,
        volume=float(hull.volume),
        state=new_state,
    )


def _hull_volume(V: np.ndarray) -> float:
    """Volume [m^d] of the convex hull of points, 0 for flat sets."""
    if V.shape[0] < V.shape[1] + 1:
        return 0.0
    try:
        return float(ConvexHull(V - V.mean(axis=0)).volume)
    except QhullError:
        return 0.0


def _sort_polygon(
    points: np.ndarray, normal: np.ndarray, index: np.ndarray
) -> np.ndarray:
    """Sort coplanar 3D points counter-clockwise around ``normal``."""
    center = points.mean(axis=0)
    u = points[0] - center
    u /= np.linalg.norm(u)
    w = np.cross(normal, u)
    rel = points - center
    angle = np.arctan2(rel @ w, rel @ u)
    return index[np.argsort(angle)]


def _facet_volume(
    A: np.ndarray, b: np.ndarray, vertices: np.ndarray, tol: float
) -> float:
    """Volume from facets, :math:`V = \\frac{1}{d}\\sum_f h_f S_f`.

    :math:`h_f` is the distance of facet ``f`` from the centroid and
    :math:`S_f` its (d-1)-volume. Used on the cddlib path, where no qhull
    triangulation is available. Only ``d in (2, 3)``.
    """
    d = A.shape[1]
    center = vertices.mean(axis=0)
    total = 0.0
    incidence = np.abs(vertices @ A.T - b) <= tol
    for i in range(A.shape[0]):
        index = np.flatnonzero(incidence[:, i])
        pts = vertices[index]
        if d == 2:
            if index.size < 2:
                continue
            along = pts @ np.array([-A[i, 1], A[i, 0]])
            size = float(along.max() - along.min())
        elif d == 3:
            if index.size < 3:
                continue
            pts = vertices[_sort_polygon(pts, A[i], index)]
            cross = np.cross(pts[1:-1] - pts[0], pts[2:] - pts[0])
            size = 0.5 * float(np.abs(cross @ A[i]).sum())
        else:
            raise GeometryError(
                f"volume from facets is implemented for d = 2, 3 (got {d})"
            )
        total += (b[i] - A[i] @ center) * size / d
    return float(total)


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
    V = _check_points(points, "points")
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
        A, b, vertices = _cdd_vertices_to_halfspaces(V, tol)
        hull_volume = _facet_volume(A, b, vertices, tol)
    excess = float(np.max(V @ A.T - b))
    if excess > tol or vertices.shape[0] < V.shape[1] + 1:
        raise GeometryError(
            f"inconsistent convex hull: {vertices.shape[0]} vertices, an "
            f"input point is {excess:.3g} m outside (tolerance {tol:.3g} m)"
        )
    return Polyhedron(A, b, vertices, _volume=hull_volume)


def _cdd_vertices_to_halfspaces(
    V: np.ndarray, tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """V->H with cddlib (``MIN_INDEX`` row order), returns (A, b, V)."""
    d = V.shape[1]
    matrix = to_cdd_generators(V)
    try:
        poly = cdd.polyhedron_from_matrix(
            matrix, row_order=cdd.RowOrderType.MIN_INDEX
        )
    except RuntimeError as exn:
        raise GeometryError(f"cddlib V->H failed: {exn}") from exn
    A, b, linear = from_cdd_inequalities(cdd.copy_inequalities(poly))
    if linear:
        raise EmptyRegionError(
            "the points are flat: cddlib found equality constraints"
        )
    heights = V @ A.T - b
    extreme = (np.abs(heights) <= tol).sum(axis=1) >= d
    vertices = np.unique(V[extreme], axis=0)
    return A, b, vertices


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
    G, h = _check_halfspaces(A, b)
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


def _check_halfspaces(
    A: npt.ArrayLike, b: npt.ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    if A.ndim != 2 or A.shape[1] < 2:
        raise InvalidInputError("A", A, "expected shape (m, d) with d >= 2")
    if b.shape != (A.shape[0],):
        raise InvalidInputError("b", b, f"expected shape ({A.shape[0]},)")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        raise InvalidInputError("A, b", np.hstack([A, b[:, None]]), "NaN/inf")
    return A, b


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
    A_in, b_in = _check_halfspaces(A, b)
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
        vertices = _cdd_halfspaces_to_vertices(normals, offsets)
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


def _cdd_halfspaces_to_vertices(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """H->V with cddlib; raises on rays or lines (unbounded)."""
    try:
        poly = cdd.polyhedron_from_matrix(
            to_cdd_inequalities(A, b), row_order=cdd.RowOrderType.MIN_INDEX
        )
    except RuntimeError as exn:
        raise GeometryError(f"cddlib H->V failed: {exn}") from exn
    generators = cdd.copy_generators(poly)
    array = np.array(generators.array, dtype=float).reshape(-1, A.shape[1] + 1)
    if generators.lin_set or np.any(array[:, 0] == 0.0):
        raise GeometryError(
            "the inequalities define an unbounded set (cddlib found rays)"
        )
    if array.shape[0] == 0:
        raise EmptyRegionError("cddlib found no vertex (empty set)")
    return array[:, 1:]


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


# ---------------------------------------------------------------------------
# cddlib helpers.


def to_cdd_inequalities(A: npt.ArrayLike, b: npt.ArrayLike) -> cdd.Matrix:
    """Cddlib H-representation matrix ``[b | -A]`` of :math:`Ax \\le b`.

    Args:
        A: Normals, shape ``(m, d)``.
        b: Offsets, shape ``(m,)``.

    Returns:
        A :class:`cdd.Matrix` of inequalities.
    """
    G, h = _check_halfspaces(A, b)
    return cdd.matrix_from_array(
        np.hstack([h[:, None], -G]).tolist(), rep_type=cdd.RepType.INEQUALITY
    )


def to_cdd_generators(points: npt.ArrayLike) -> cdd.Matrix:
    """Cddlib V-representation matrix ``[1 | V]`` of points.

    Args:
        points: Points, shape ``(N, d)``.

    Returns:
        A :class:`cdd.Matrix` of generators (all vertices, no rays).
    """
    V = _check_points(points, "points")
    return cdd.matrix_from_array(
        np.hstack([np.ones((V.shape[0], 1)), V]).tolist(),
        rep_type=cdd.RepType.GENERATOR,
    )


def from_cdd_inequalities(
    matrix: cdd.Matrix,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Convert a cddlib inequality matrix back to unit-normal ``(A, b)``.

    Args:
        matrix: Rows ``[b_i | -A_i]`` meaning :math:`A_i x \\le b_i`.

    Returns:
        ``(A, b, has_equalities)``; ``has_equalities`` is true when
        ``lin_set`` is non-empty (the set is flat).
    """
    array = np.array(matrix.array, dtype=float)
    if array.size == 0:
        return np.zeros((0, 0)), np.zeros(0), bool(matrix.lin_set)
    A = -array[:, 1:]
    b = array[:, 0]
    norms = np.linalg.norm(A, axis=1)
    keep = norms > 0.0  # drop the trivial row 0 <= 1 cddlib may add
    return (
        A[keep] / norms[keep, None],
        b[keep] / norms[keep],
        bool(matrix.lin_set),
    )


def remove_redundancy(
    A: npt.ArrayLike, b: npt.ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """Remove redundant inequalities with cddlib (``matrix_canonicalize``).

    Args:
        A: Normals, shape ``(m, d)``.
        b: Offsets, shape ``(m,)``.

    Returns:
        The irredundant rows ``(A, b)``, normalised.

    Raises:
        EmptyRegionError: If the set is flat (implicit equalities).
    """
    matrix = to_cdd_inequalities(A, b)
    cdd.matrix_canonicalize(matrix)
    A_out, b_out, linear = from_cdd_inequalities(matrix)
    if linear:
        raise EmptyRegionError(
            "the inequalities imply equalities: the set is flat"
        )
    return A_out, b_out


# ---------------------------------------------------------------------------
# Set operations.


def volume(P: Polyhedron) -> float:
    """Volume of a polytope [m^3] (area [m^2] in 2D)."""
    return P.volume


def intersection(
    P1: Polyhedron, P2: Polyhedron, *, tol: float = HALFSPACE_TOL
) -> Polyhedron:
    """Intersection :math:`P_1 \\cap P_2` of two polytopes.

    Args:
        P1: First polytope.
        P2: Second polytope, same dimension.
        tol: Incidence tolerance [m].

    Returns:
        The intersection.

    Raises:
        InvalidInputError: If the dimensions differ.
        EmptyRegionError: If the intersection has no interior.
    """
    if P1.dimension != P2.dimension:
        raise InvalidInputError(
            "P2", P2.dimension, f"dimension must be {P1.dimension}"
        )
    return polyhedron_from_halfspaces(
        np.vstack([P1.A, P2.A]), np.concatenate([P1.b, P2.b]), tol=tol
    )


def symmetric_difference(
    P1: Polyhedron,
    P2: Polyhedron,
    *,
    tol: float = HALFSPACE_TOL,
    interior_tol: float = DEFAULT_TOL,
) -> float:
    """Normalised symmetric difference, eq. (31) of the paper.

    .. math::

        \\delta(P_1, P_2) = \\frac{V(P_1) + V(P_2) - 2 V(P_1 \\cap P_2)}
                                  {V(P_1) + V(P_2)} \\in [0, 1]

    Args:
        P1: First polytope.
        P2: Second polytope, same dimension.
        tol: Incidence tolerance [m].
        interior_tol: Chebyshev radius [m] of the intersection at or below
            which it has no interior (then :math:`\\delta = 1`).

    Returns:
        0 for identical polytopes, 1 for an intersection without interior.

    Raises:
        InvalidInputError: If the dimensions differ.
        GeometryError: If the intersection cannot be computed reliably
            (never reported as an empty intersection).
    """
    if P1.dimension != P2.dimension:
        raise InvalidInputError(
            "P2", P2.dimension, f"dimension must be {P1.dimension}"
        )
    total = P1.volume + P2.volume
    A = np.vstack([P1.A, P2.A])
    b = np.concatenate([P1.b, P2.b])
    try:
        center, radius = chebyshev_center(A, b)
    except EmptyRegionError:  # the LP is infeasible: disjoint polytopes
        return 1.0
    if radius <= interior_tol:
        return 1.0
    common = polyhedron_from_halfspaces(
        A, b, interior_point=center, tol=tol
    ).volume
    return float(np.clip((total - 2.0 * common) / total, 0.0, 1.0))
