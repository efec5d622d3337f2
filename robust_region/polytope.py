"""The :class:`Polyhedron` value: a bounded convex polytope, H and V.

A :class:`Polyhedron` is a frozen value holding an irredundant
H-representation with unit normals and the list of its extreme points:

.. math::

    P = \\{x \\in \\mathbb{R}^d \\mid A x \\le b\\}
      = \\operatorname{conv}\\{v_1, \\dots, v_n\\},
    \\qquad \\|A_i\\| = 1.

The dimension ``d`` is 3 for the robust stability polyhedron of the paper
(Audren & Kheddar, T-RO 2018) and 2 for stability polygons; everything here
is written for a generic ``d`` but only ``d in (2, 3)`` is tested.

This module holds the value and what needs no conversion: membership,
facet listing, volumes from a known H/V pair, and the validation of the
arrays given to the conversions (:mod:`robust_region.conversions`), the
cddlib backend (:mod:`robust_region.cdd_backend`) and the set operations
(:mod:`robust_region.set_operations`). :mod:`robust_region.polyhedron`
re-exports all of them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import numpy.typing as npt
from scipy.spatial import ConvexHull, QhullError

from .exceptions import GeometryError, InvalidInputError

__all__ = [
    "DEFAULT_TOL",
    "HALFSPACE_TOL",
    "Polyhedron",
    "check_halfspaces",
    "check_points",
    "facet_volume",
    "hull_volume",
    "plane_heights",
]

#: Default geometric tolerance [m]: a point within this distance of a plane
#: is on it; two triangles whose vertices are within it of each other's
#: plane are coplanar.
DEFAULT_TOL = 1e-9

#: Consistency tolerance of vertex enumeration from half-spaces [m].
HALFSPACE_TOL = 1e-7

#: Largest product (points x planes x coordinates) that
#: :func:`plane_heights` hands to one matrix product: OpenBLAS computes
#: smaller ones on one thread (its threshold is 4 x 65536).
_SINGLE_THREAD_PRODUCT = 1 << 17


@dataclass(frozen=True, eq=False)
class Polyhedron:
    """Bounded, full-dimensional convex polytope in :math:`\\mathbb{R}^d`.

    .. math::

        P = \\{x \\mid A x \\le b\\} = \\operatorname{conv}(\\text{vertices})

    Build it with :func:`~robust_region.conversions.polyhedron_from_vertices`
    or :func:`~robust_region.conversions.polyhedron_from_halfspaces`, which
    guarantee the invariants below; the constructor only normalises the
    rows of ``A`` and freezes the arrays. The arrays are stored read-only.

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
            object.__setattr__(self, "_volume", hull_volume(vertices))

    @classmethod
    def with_volume(
        cls,
        A: npt.ArrayLike,
        b: npt.ArrayLike,
        vertices: npt.ArrayLike,
        volume: float,
    ) -> Polyhedron:
        """The polytope when its volume is already known (no qhull call).

        Args:
            A: Facet normals, shape ``(m, d)``.
            b: Facet offsets [m], shape ``(m,)``.
            vertices: Extreme points [m], shape ``(n, d)``.
            volume: Its volume [m^3] (area [m^2] in 2D).

        Returns:
            The polytope.
        """
        return cls(
            np.asarray(A), np.asarray(b), np.asarray(vertices), float(volume)
        )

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
                index = index[polygon_order(self.vertices[index], self.A[i])]
            result.append(index)
        return result


def check_points(points: npt.ArrayLike, name: str) -> np.ndarray:
    """A finite ``(n, d)`` float array of points, ``d >= 2``.

    Args:
        points: Points [m].
        name: Argument name for the error message.

    Returns:
        The points as a float array.

    Raises:
        InvalidInputError: On a wrong shape or non-finite values.
    """
    V = np.asarray(points, dtype=float)
    if V.ndim != 2 or V.shape[1] < 2:
        raise InvalidInputError(name, V, "expected shape (n, d) with d >= 2")
    if not np.all(np.isfinite(V)):
        raise InvalidInputError(name, V, "must be finite")
    return V


def check_halfspaces(
    A: npt.ArrayLike, b: npt.ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """Finite float arrays ``A`` of shape ``(m, d)`` and ``b`` ``(m,)``.

    Args:
        A: Normals, shape ``(m, d)``, ``d >= 2``.
        b: Offsets [m], shape ``(m,)``.

    Returns:
        ``(A, b)`` as float arrays.

    Raises:
        InvalidInputError: On wrong shapes or non-finite values.
    """
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    if A.ndim != 2 or A.shape[1] < 2:
        raise InvalidInputError("A", A, "expected shape (m, d) with d >= 2")
    if b.shape != (A.shape[0],):
        raise InvalidInputError("b", b, f"expected shape ({A.shape[0]},)")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        raise InvalidInputError("A, b", np.hstack([A, b[:, None]]), "NaN/inf")
    return A, b


def hull_volume(V: np.ndarray) -> float:
    """Volume [m^d] of the convex hull of points, 0 for flat sets."""
    if V.shape[0] < V.shape[1] + 1:
        return 0.0
    try:
        return float(ConvexHull(V - V.mean(axis=0)).volume)
    except QhullError:
        return 0.0


def polygon_order(points: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Order of coplanar 3D points counter-clockwise around ``normal``.

    Args:
        points: Points [m] of one plane, shape ``(k, 3)``.
        normal: The plane's unit normal, shape ``(3,)``.

    Returns:
        The permutation sorting them by angle around their mean.
    """
    center = points.mean(axis=0)
    u = points[0] - center
    u /= np.linalg.norm(u)
    w = np.cross(normal, u)
    rel = points - center
    angle = np.arctan2(rel @ w, rel @ u)
    return np.argsort(angle)


def facet_volume(
    A: np.ndarray, b: np.ndarray, vertices: np.ndarray, tol: float
) -> float:
    """Volume from facets, :math:`V = \\frac{1}{d}\\sum_f h_f S_f`.

    :math:`h_f` is the distance of facet ``f`` from the centroid and
    :math:`S_f` its (d-1)-volume. Used on the cddlib path, where no qhull
    triangulation is available. Only ``d in (2, 3)``.

    Args:
        A: Unit facet normals, shape ``(m, d)``.
        b: Facet offsets [m], shape ``(m,)``.
        vertices: Extreme points [m], shape ``(n, d)``.
        tol: Distance [m] below which a vertex is on a facet.

    Returns:
        The volume [m^d].

    Raises:
        GeometryError: For ``d`` other than 2 or 3.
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
            pts = pts[polygon_order(pts, A[i])]
            cross = np.cross(pts[1:-1] - pts[0], pts[2:] - pts[0])
            size = 0.5 * float(np.abs(cross @ A[i]).sum())
        else:
            raise GeometryError(
                f"volume from facets is implemented for d = 2, 3 (got {d})"
            )
        total += (b[i] - A[i] @ center) * size / d
    return float(total)


def plane_heights(points: np.ndarray, planes: np.ndarray) -> np.ndarray:
    """Heights of points above planes, one row per plane.

    .. math::

        H_{ji} = p_j^T x_i

    with homogeneous rows :math:`p_j = (n_j, -o_j)` and points
    :math:`x_i = (c_i, 1)`, the signed distance [m] of :math:`c_i` above
    the plane :math:`n_j^T c = o_j` when :math:`\\|n_j\\| = 1`.

    A large product with a 4-wide inner dimension is computed as one
    matrix-vector product per plane: OpenBLAS runs such a matrix product
    on all its threads, which on a busy 2-core machine was up to 50x
    slower (7 ms instead of 0.15 ms for 20 000 points and 8 planes).

    Args:
        points: Points, shape ``(n, k)`` (C-contiguous for speed).
        planes: Planes, shape ``(q, k)``.

    Returns:
        Heights, shape ``(q, n)``.
    """
    q, n = planes.shape[0], points.shape[0]
    if q * n * points.shape[1] <= _SINGLE_THREAD_PRODUCT:
        return planes @ points.T
    heights = np.empty((q, n))
    for j in range(q):
        np.dot(points, planes[j], out=heights[j])
    return heights
