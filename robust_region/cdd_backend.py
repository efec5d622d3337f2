"""The cddlib backend (pycddlib 3, :mod:`cdd`): exact-combinatorics fallback.

cddlib is 10-60x slower than qhull in 3D, so the conversions
(:mod:`robust_region.conversions`) use it only when qhull fails or is
inconsistent. Its matrices hold rows ``[b | -A]`` for :math:`A x \\le b`
(inequalities) and ``[1 | v]`` for points (generators). The V->H
conversion uses the ``MIN_INDEX`` row order: the default order returned
wrong facet lists, without error, on point sets with many coplanar
points (see DEPENDENCIES.md).
"""

from __future__ import annotations

import cdd
import numpy as np
import numpy.typing as npt

from .exceptions import EmptyRegionError, GeometryError
from .polytope import check_halfspaces, check_points

__all__ = [
    "from_cdd_inequalities",
    "halfspaces_to_vertices",
    "remove_redundancy",
    "to_cdd_generators",
    "to_cdd_inequalities",
    "vertices_to_halfspaces",
]


def to_cdd_inequalities(A: npt.ArrayLike, b: npt.ArrayLike) -> cdd.Matrix:
    """Cddlib H-representation matrix ``[b | -A]`` of :math:`Ax \\le b`.

    Args:
        A: Normals, shape ``(m, d)``.
        b: Offsets, shape ``(m,)``.

    Returns:
        A :class:`cdd.Matrix` of inequalities.
    """
    G, h = check_halfspaces(A, b)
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
    V = check_points(points, "points")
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


def vertices_to_halfspaces(
    V: np.ndarray, tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """V->H with cddlib (``MIN_INDEX`` row order).

    Args:
        V: Points [m], shape ``(N, d)``.
        tol: Distance [m] below which a point is on a facet.

    Returns:
        ``(A, b, vertices)``: unit normals, offsets [m] and the extreme
        points (the input points on at least ``d`` facets).

    Raises:
        GeometryError: If cddlib fails.
        EmptyRegionError: If the points are flat.
    """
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


def halfspaces_to_vertices(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """H->V with cddlib.

    Args:
        A: Unit normals, shape ``(m, d)``.
        b: Offsets [m], shape ``(m,)``.

    Returns:
        The vertices [m], shape ``(n, d)``.

    Raises:
        GeometryError: If cddlib fails or finds rays or lines (unbounded).
        EmptyRegionError: If there is no vertex (empty set).
    """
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
