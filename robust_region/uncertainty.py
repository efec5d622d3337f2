"""Uncertainty volumes of Algorithm 1, eq. (20).

For an inner facet :math:`F` on the plane :math:`n^T c = o`, the
uncertainty volume is the part of the outer approximation beyond it,

.. math::

    \\nu(F) = \\{c \\in P_\\text{outer} \\mid n^T c \\ge o\\}
            = \\operatorname{CUT}(P_\\text{outer}, F),

and Algorithm 1 queries the normal of the facet with the largest
:math:`V(\\nu(F))`.

:func:`cap_volumes` computes :math:`V(\\nu)` from the facets of
:math:`P_\\text{outer}` that have a vertex beyond the plane, with the
divergence theorem about a point :math:`q` of the plane (the cut face
then contributes nothing):

.. math::

    V(\\nu) = \\frac{1}{3} \\sum_{g} (o_g - n_g^T q)
              \\, S(g \\cap \\{n^T c \\ge o\\}),

where the area of each clipped facet polygon is the sum over its fan
triangles of the triangle area times the fraction beyond the plane. With
:math:`s_i = n^T v_i - o` at the triangle's vertices sorted decreasingly
(those within ``eps`` of the plane clamped to :math:`\\le 0`) and
:math:`t_{ij} = s_i / (s_i - s_j)` the position of the crossing on edge
:math:`ij`, the fraction is :math:`t_{01} t_{02}` with one vertex beyond,
:math:`1 - t_{20} t_{21}` with two, 1 with three. Every denominator is at
least ``eps``: no cancellation, and every term is non-negative when
:math:`q \\in P_\\text{outer}`. The facets are found from the vertices
beyond the plane (one product :math:`V n - o` over all vertices), so the
work is proportional to the size of the cap.

:func:`uncertainty_volumes` does the same for two :class:`Polyhedron`
values (the prism method of section V-B).
"""

from __future__ import annotations

import numpy as np

from .outer_approximation import OuterApproximation, PlanarOuter
from .polytope import HALFSPACE_TOL, Polyhedron, plane_heights

__all__ = ["cap_volumes", "uncertainty_volumes"]


def cap_volumes(
    outer: OuterApproximation | PlanarOuter,
    planes: np.ndarray,
    anchors: np.ndarray,
    eps: float,
) -> np.ndarray:
    """:math:`V(P_\\text{outer} \\cap \\{n_j^T c \\ge o_j\\})` for each plane.

    Args:
        outer: The outer approximation.
        planes: The planes as rows :math:`(n_j, -o_j)`, unit :math:`n_j`,
            shape ``(q, d + 1)`` [-, m].
        anchors: A point of each plane [m], shape ``(q, d)``, inside (or
            within ``eps`` of) the outer approximation.
        eps: Distance [m] under which a vertex is on a plane.

    Returns:
        Volumes [m^3] (areas [m^2] in 2D), shape ``(q,)``; exactly 0 when
        no vertex is more than ``eps`` beyond the plane.
    """
    q = planes.shape[0]
    if q == 0:
        return np.zeros(0)
    if isinstance(outer, PlanarOuter):
        return _cap_areas(outer.polygon, planes, eps)
    # (q, k); NaN for free vertex slots (every comparison is false).
    heights = plane_heights(outer.points[: outer.vertex_end], planes)
    plane, vertex = np.nonzero(heights > eps)
    if vertex.size == 0:
        return np.zeros(q)
    # Facets of the vertices beyond, once per plane; a -1 (no facet) maps
    # to the extra slot m, which has no triangles.
    m = outer.facet_capacity + 1
    code = np.unique(plane[:, None] * m + outer.vertex_planes[vertex] % m)
    plane, facet = np.divmod(code, m)
    count = outer.tri_count[facet]
    stop = np.cumsum(count)
    simplex = np.repeat(outer.tri_start[facet] - stop + count, count)
    simplex += np.arange(simplex.size)
    pair = np.repeat(np.arange(code.size), count)
    S = heights[plane[pair, None], outer.fan[simplex]]  # (K, 3)
    S.sort(axis=1)
    beyond = (S > eps).sum(axis=1)
    S = np.where(S > eps, S, np.minimum(S, 0.0))
    s2, s1, s0 = S[:, 0], S[:, 1], S[:, 2]  # s0 >= s1 >= s2
    with np.errstate(divide="ignore", invalid="ignore"):
        one = (s0 * s0) / ((s0 - s1) * (s0 - s2))
        two = 1.0 - (s2 * s2) / ((s2 - s0) * (s2 - s1))
    fraction = np.where(
        beyond == 1, one, np.where(beyond == 2, two, beyond == 3)
    )
    area = np.bincount(
        pair, weights=outer.fan_area[simplex] * fraction, minlength=code.size
    )
    # Distance from the anchor to each facet plane, o_g - n_g^T q.
    facet_plane = outer.planes4[facet]
    height = -np.einsum("kx,kx->k", facet_plane[:, :3], anchors[plane])
    height -= facet_plane[:, 3]
    return np.bincount(plane, weights=area * height, minlength=q) / 3.0


def _cap_areas(
    polygon: np.ndarray, planes: np.ndarray, eps: float
) -> np.ndarray:
    """Areas [m^2] of a convex polygon beyond each line (2D caps).

    Args:
        polygon: Vertices [m], counter-clockwise, shape ``(k, 2)``.
        planes: Lines as rows :math:`(n, -o)`, shape ``(q, 3)``.
        eps: Distance [m] under which a vertex is on a line.

    Returns:
        Areas, shape ``(q,)``.
    """
    areas = np.zeros(planes.shape[0])
    for j, plane in enumerate(planes):
        s = polygon @ plane[:2] + plane[2]
        if not (s > eps).any():
            continue
        clipped = []
        k = polygon.shape[0]
        for i in range(k):
            i2 = (i + 1) % k
            if s[i] >= 0.0:
                clipped.append(polygon[i])
            if (s[i] > 0.0) != (s[i2] > 0.0) and s[i] != s[i2]:
                t = s[i] / (s[i] - s[i2])
                clipped.append(polygon[i] + t * (polygon[i2] - polygon[i]))
        if len(clipped) < 3:
            continue
        P = np.array(clipped)
        x, y = P[:, 0], P[:, 1]
        areas[j] = 0.5 * abs(
            float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
        )
    return areas


def uncertainty_volumes(
    inner: Polyhedron,
    outer: Polyhedron,
    *,
    eps: float = HALFSPACE_TOL,
    incidence_tol: float = HALFSPACE_TOL,
) -> np.ndarray:
    """:math:`V(\\nu(F))` [m^3] of each facet F of ``inner`` in ``outer``.

    The outer polytope is given the facet polygons of
    :class:`~robust_region.outer_approximation.OuterApproximation`
    (vertices within ``incidence_tol`` of a plane are on it: the accuracy
    of vertex enumeration), then :func:`cap_volumes` cuts it by each facet
    plane of ``inner`` (anchored at a vertex of the facet). The polygons
    are not checked against ``outer.volume`` (a polytope from an
    intersection often has nearly coplanar facets); use
    :class:`~robust_region.outer_approximation.OuterApproximation` for a
    checked structure.

    Args:
        inner: Inner polytope (3D), facets ``inner.A x <= inner.b``.
        outer: Outer polytope (3D) containing it.
        eps: Distance [m] under which a vertex is on a facet plane of
            ``inner``.
        incidence_tol: Distance [m] under which a vertex is on a facet of
            ``outer``.

    Returns:
        Volumes, shape ``(len(inner.b),)``, in the order of ``inner.A``.
    """
    shell = OuterApproximation.from_polytope(
        np.asarray(outer.A),
        np.asarray(outer.b),
        np.asarray(outer.vertices),
        np.asarray(inner.centroid),
        volume=None,  # no cross-check: nearly coplanar facets are common
        tol=incidence_tol,
    )
    A, b = np.asarray(inner.A), np.asarray(inner.b)
    vertices = np.asarray(inner.vertices)
    heights = np.abs(vertices @ A.T - b)
    anchors = vertices[np.argmin(heights, axis=0)]
    anchors = anchors - (np.einsum("kx,kx->k", anchors, A) - b)[:, None] * A
    return cap_volumes(shell, np.column_stack([A, -b]), anchors, eps)
