"""Convex polygons in the plane: a frozen value type with both representations.

A :class:`Polygon` stores its vertices in counter-clockwise order and its
irredundant H-representation :math:`A x \\le b` (unit-norm rows), so that
membership of many points is one matrix product.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.spatial

from ._validation import frozen
from .exceptions import EmptyRegionError, InvalidInputError

#: Default tolerance for merging vertices and dropping collinear ones [m].
VERTEX_TOL = 1e-10


def convex_hull_2d(
    points: npt.ArrayLike, *, tol: float = VERTEX_TOL
) -> np.ndarray:
    """Counter-clockwise convex hull of planar points (qhull).

    Args:
        points: Points, shape (N, 2) [m].
        tol: Points closer than ``tol`` are merged, and a point set whose
            width is below ``tol`` is degenerate [m].

    Returns:
        Hull vertices, shape (k, 2), counter-clockwise and without
        collinear vertices; k < 3 for degenerate input (collinear or
        coincident points).
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) < 3:
        return np.unique(pts, axis=0)
    centered = pts - pts.mean(axis=0)
    singular = np.linalg.svd(centered, compute_uv=False)
    if singular[-1] <= tol * max(1.0, np.sqrt(len(pts))):
        return np.unique(np.round(pts / max(tol, 1e-300)) * tol, axis=0)[:2]
    try:
        hull = scipy.spatial.ConvexHull(pts)
    except scipy.spatial.QhullError:
        return pts[:2]
    return pts[hull.vertices]  # qhull orders 2D hulls counter-clockwise


@dataclass(frozen=True)
class Polygon:
    """A bounded convex polygon with non-empty interior.

    Attributes:
        vertices: Counter-clockwise vertices, shape (k, 2), k >= 3 [m].
        A: Outward unit normals of the edges, shape (k, 2).
        b: Offsets, shape (k,) [m]: the polygon is :math:`A x \\le b`.
    """

    vertices: np.ndarray
    A: np.ndarray
    b: np.ndarray

    @classmethod
    def from_vertices(
        cls, points: npt.ArrayLike, *, tol: float = VERTEX_TOL
    ) -> Polygon:
        """Convex hull of ``points`` with its irredundant H-representation.

        Args:
            points: Points, shape (N, 2) [m].
            tol: Collinearity tolerance [m].

        Raises:
            EmptyRegionError: Fewer than three non-collinear points.
        """
        hull = convex_hull_2d(points, tol=tol)
        if len(hull) < 3:
            raise EmptyRegionError(
                f"the polygon is degenerate: its points span {len(hull)} "
                "hull vertices (collinear or coincident)"
            )
        edges = np.roll(hull, -1, axis=0) - hull
        normals = np.column_stack([edges[:, 1], -edges[:, 0]])
        normals /= np.linalg.norm(normals, axis=1)[:, None]
        offsets = np.einsum("ij,ij->i", normals, hull)
        return cls(frozen(hull), frozen(normals), frozen(offsets))

    @classmethod
    def from_halfplanes(
        cls, A: npt.ArrayLike, b: npt.ArrayLike, *, tol: float = VERTEX_TOL
    ) -> Polygon:
        """Polygon :math:`\\{x : A x \\le b\\}` (redundant rows are dropped).

        Args:
            A: Normals, shape (m, 2) (any non-zero length).
            b: Offsets, shape (m,) [m].
            tol: Feasibility tolerance for vertex enumeration [m].

        Raises:
            InvalidInputError: Malformed input.
            EmptyRegionError: Empty, unbounded or flat intersection.
        """
        A_ = np.asarray(A, dtype=float)
        b_ = np.asarray(b, dtype=float)
        if A_.ndim != 2 or A_.shape[1] != 2 or b_.shape != (A_.shape[0],):
            raise InvalidInputError("A, b", (A_.shape, b_.shape), "bad shapes")
        norms = np.linalg.norm(A_, axis=1)
        if np.any(norms <= 0) or not np.all(np.isfinite(A_)):
            raise InvalidInputError("A", A_, "zero or non-finite rows")
        A_ = A_ / norms[:, None]
        b_ = b_ / norms
        angles = np.sort(np.arctan2(A_[:, 1], A_[:, 0]))
        gaps = np.diff(np.concatenate([angles, [angles[0] + 2 * np.pi]]))
        if np.max(gaps) >= np.pi - 1e-12:
            raise EmptyRegionError(
                "the half-planes are unbounded: their normals do not "
                "positively span the plane"
            )
        vertices = []
        m = len(b_)
        for i in range(m):
            for j in range(i + 1, m):
                M = np.array([A_[i], A_[j]])
                if abs(np.linalg.det(M)) < 1e-14:
                    continue
                x = np.linalg.solve(M, [b_[i], b_[j]])
                scale = max(1.0, float(np.max(np.abs(x))))
                if np.all(A_ @ x <= b_ + tol * scale):
                    vertices.append(x)
        if len(vertices) < 3:
            raise EmptyRegionError(
                "the half-planes bound no polygon with an interior"
            )
        return cls.from_vertices(np.array(vertices), tol=tol)

    @property
    def area(self) -> float:
        """Area [m^2] (shoelace formula).

        The vertices are taken relative to their mean first, so that a
        small polygon far from the origin keeps its relative precision.
        """
        local = self.vertices - self.vertices.mean(axis=0)
        x, y = local[:, 0], local[:, 1]
        return 0.5 * float(
            np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)
        )

    @property
    def measure(self) -> float:
        """Area [m^2]; the volume-like measure of a 2D region."""
        return self.area

    @property
    def dimension(self) -> int:
        """Ambient dimension, 2."""
        return 2

    @property
    def centroid(self) -> np.ndarray:
        """Area centroid [m] (computed relative to the vertices' mean)."""
        origin = self.vertices.mean(axis=0)
        v = self.vertices - origin
        w = np.roll(v, -1, axis=0)
        cross = v[:, 0] * w[:, 1] - w[:, 0] * v[:, 1]
        area = 0.5 * cross.sum()
        return origin + ((v + w) * cross[:, None]).sum(axis=0) / (6.0 * area)

    def contains(self, points: npt.ArrayLike, tol: float = 0.0) -> np.ndarray:
        """Vectorized membership :math:`A x \\le b + tol`.

        Args:
            points: Shape (N, 2) or (2,) [m].
            tol: Slack on each inequality [m].

        Returns:
            Boolean mask of shape (N,) (or a 0-d array for one point).
        """
        pts = np.asarray(points, dtype=float)
        single = pts.ndim == 1
        pts = np.atleast_2d(pts)
        if pts.shape[-1] != 2:
            raise InvalidInputError("points", pts.shape, "expected (N, 2)")
        inside = np.all(pts @ self.A.T <= self.b + tol, axis=1)
        return inside[0] if single else inside

    def distance_to_boundary(self, points: npt.ArrayLike) -> np.ndarray:
        """Signed distance to the boundary [m], positive inside.

        For a convex polygon the distance of an interior point to the
        boundary is :math:`\\min_i (b_i - a_i^T x)`; outside, this is a
        lower bound (in absolute value) of the true distance.
        """
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        return np.min(self.b - pts @ self.A.T, axis=1)
