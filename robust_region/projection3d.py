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

Implementation notes:

* The outer approximation is kept as vertices plus a vertex/plane
  incidence matrix, and clipped incrementally by each new plane: the new
  vertices are the old ones inside the plane plus the intersections of the
  plane with the edges that cross it (two vertices form an edge iff they
  share ``d - 1`` planes). This is exact combinatorics, much cheaper than a
  new vertex enumeration.
* The outer approximation is triangulated (a fan from its vertex centroid
  over fan-triangulated facet polygons, from the incidence, no qhull);
  :math:`V(\\nu(F))` for all facets to update is then one vectorised
  pass cutting every simplex analytically by the facet plane
  (:func:`_cap_volumes`).
* Caching, Algorithm 1 lines 11-19: :math:`\\nu` is recomputed only for new
  inner facets and for cached :math:`\\nu` that the new plane cuts. With
  :math:`R = P_\\text{outer}^\\text{old} \\cap \\{d^T c \\ge d^T c^*\\}`
  the part cut off, :math:`\\nu(F)` is cut iff
  :math:`R \\cap \\{n^T c > o\\} \\neq \\emptyset`, i.e. iff a vertex
  of ``R`` (known from the clipping) is beyond the facet plane: one matrix
  product for all facets. Since :math:`\\operatorname{CUT}(\\nu,
  \\text{plane}) = P_\\text{outer}^\\text{new} \\cap \\{n^T c \\ge o\\}`,
  the new value is computed from the new outer approximation. Forgetting
  this invalidation makes the loop repeat a direction forever (the bug of
  the authors' implementation).
* Inner facets are matched across iterations by their plane (offset within
  ``coplanar_tol``, normal within ``normal_tol``); the inner hull is
  updated with qhull's incremental mode.
* Consistency is checked at each step (inner points inside the outer
  approximation, outer volume non-increasing); on failure the outer
  approximation is rebuilt from all planes (qhull, then cddlib) with a
  warning, and :class:`~robust_region.exceptions.GeometryError` is raised
  if it is still inconsistent. An inexact oracle is tolerated: a plane is
  never placed below a known point of :math:`P`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from scipy.spatial import ConvexHull, QhullError

from .exceptions import EmptyRegionError, GeometryError, InvalidInputError
from .polyhedron import (
    HALFSPACE_TOL,
    Polyhedron,
    _merge_triangles,
    _MergeState,
    _thickness,
    polyhedron_from_halfspaces,
)

#: Thickness [m] of the shell within which two volume computations of the
#: same outer approximation may differ.
SHELL_TOL = 1e-6

__all__ = [
    "ProjectionRecord",
    "RecursiveProjection3D",
    "SupportFunction",
    "UncertaintyVolumes",
]

logger = logging.getLogger(__name__)

#: Steps between two full consistency checks of the clipped outer
#: approximation (all points and vertices against all planes); the steps
#: in between check what the clip changed.
_FULL_CHECK_PERIOD = 32

#: Largest (planes x outer planes) product for which :func:`_cap_volumes`
#: dedupes its codes with a boolean mark array instead of np.unique.
_CODE_MASK_SIZE = 1 << 22

#: Support oracle: unit direction ``d`` (shape ``(3,)``) to a point of
#: :math:`\arg\max_{c \in P} d^T c` [m]. Exceptions propagate.
SupportFunction = Callable[[np.ndarray], np.ndarray]


class ProjectionRecord(NamedTuple):
    """State after one iteration (one entry of ``history``).

    Attributes:
        iterations: Number of steps done so far.
        support_calls: Number of oracle calls so far (including init).
        inner_volume: :math:`V(P_\\text{inner})` [m^3].
        outer_volume: :math:`V(P_\\text{outer})` [m^3].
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


class _Outer:
    """Outer approximation: vertices, planes, incidence, triangulation.

    ``planes[v]`` lists the planes (rows of ``normals``) that vertex ``v``
    lies on, left-packed and padded with -1; it is combinatorial
    (inherited through the clipping), not re-measured. ``bases`` holds an
    orthonormal basis of each plane, shape ``(m, d - 1, d)``, carried
    along with the planes.

    The triangulation cones the boundary to ``apex``, a fixed point inside
    (the mean of the support points when the approximation was built
    from scratch; every later outer approximation contains those points,
    hence the apex). Each facet polygon is fanned (vertices sorted by
    angle, :func:`_facet_fans`); the boundary triangles are grouped by
    facet (``tri_facet`` sorted, ``facet_start``) so that a clip only
    re-triangulates the facets it touches and keeps the simplices and
    volumes of the others.

    ``fresh`` lists the vertices created (or given a plane) by the clip
    that produced this approximation and ``new_plane`` the row of the new
    plane (-1 if none): the consistency check of a clipped approximation
    only needs those. ``None`` means built from scratch.
    """

    def __init__(
        self,
        vertices: np.ndarray,
        normals: np.ndarray,
        offsets: np.ndarray,
        planes: np.ndarray,
        bases: np.ndarray,
        apex: np.ndarray,
        triangles: np.ndarray,
        tri_facet: np.ndarray,
        simplex_volumes: np.ndarray,
        fresh: np.ndarray | None = None,
        new_plane: int = -1,
    ) -> None:
        self.vertices = vertices  # (k, d) [m]
        self.normals = normals  # (m, d) irredundant planes
        self.offsets = offsets  # (m,) [m]
        self.planes = planes  # (k, w) plane rows of each vertex, -1 pad
        self.bases = bases  # (m, d - 1, d)
        self.apex = apex  # (d,) [m]
        self.triangles = triangles  # (T, d) boundary simplices
        self.tri_facet = tri_facet  # (T,) sorted facet of each
        self.facet_start = np.concatenate(
            [[0], np.cumsum(np.bincount(tri_facet, minlength=offsets.size))]
        )
        self.simplex_volumes = simplex_volumes  # (T,) cones to the apex
        self.volume = float(simplex_volumes.sum())  # [m^3]
        self.fresh = fresh
        self.new_plane = new_plane

    @classmethod
    def build(
        cls,
        vertices: np.ndarray,
        normals: np.ndarray,
        offsets: np.ndarray,
        incidence: np.ndarray,
        apex: np.ndarray,
    ) -> _Outer:
        """From a boolean vertex/plane incidence matrix ``(k, m)``."""
        vertex, facet = np.nonzero(incidence)  # grouped by vertex
        count = incidence.sum(axis=1)
        rank = np.arange(vertex.size) - _starts(count)[vertex]
        planes = np.full(
            (vertices.shape[0], max(int(count.max(initial=0)), 1)), -1
        )
        planes[vertex, rank] = facet
        bases = _plane_basis(normals)
        triangles, tri_facet = _facet_fans(vertices, vertex, facet, bases)
        return cls(
            vertices,
            normals,
            offsets,
            planes,
            bases,
            apex,
            triangles,
            tri_facet,
            _simplex_volumes(vertices[triangles] - apex),
        )


def _starts(count: np.ndarray) -> np.ndarray:
    """Start of each group in a flat array, from the group sizes."""
    count = count.astype(np.int64, copy=False)
    return np.cumsum(count) - count


def _facet_fans(
    vertices: np.ndarray,
    vertex: np.ndarray,
    facet: np.ndarray,
    bases: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate facets of a polytope from vertex/facet incidence pairs.

    The vertices of each facet are sorted by angle around the facet centre
    in the plane basis (by abscissa along the edge in 2D) and fanned from
    the first one.

    Args:
        vertices: Vertices [m], shape ``(k, d)``.
        vertex: Vertex of each incidence pair, shape ``(N,)``.
        facet: Facet (plane row) of each pair, shape ``(N,)``.
        bases: Plane bases, shape ``(m, d - 1, d)``.

    Returns:
        ``(triangles, facet)``: boundary simplices as vertex indices,
        shape ``(T, d)``, and their facet, shape ``(T,)``, sorted.
    """
    d = vertices.shape[1]
    # Facet ids are small plane rows: group them by counting (sorted ids,
    # as np.unique would give, without its sort).
    count = np.bincount(facet)
    present = count > 0
    ids = np.flatnonzero(present)
    local = (np.cumsum(present) - 1)[facet]
    count = count[ids]
    points = vertices[vertex]
    centers = np.empty((ids.size, d))
    for axis in range(d):
        centers[:, axis] = np.bincount(local, weights=points[:, axis])
    centers /= count[:, None]  # every listed facet has a vertex
    rel = points - centers[local]
    coords = np.einsum("ij,ikj->ik", rel, bases[facet])  # (N, d - 1)
    key = coords[:, 0] if d == 2 else np.arctan2(coords[:, 1], coords[:, 0])
    order = np.lexsort((key, local))
    local, vertex = local[order], vertex[order]
    start = _starts(count)
    rank = np.arange(local.size) - start[local]
    if d == 2:
        index = np.flatnonzero(rank < count[local] - 1)
        triangles = np.stack([vertex[index], vertex[index + 1]], axis=1)
    else:
        index = np.flatnonzero((rank >= 1) & (rank < count[local] - 1))
        triangles = np.stack(
            [vertex[start[local[index]]], vertex[index], vertex[index + 1]],
            axis=1,
        )
    return triangles, ids[local[index]]


def _plane_basis(normals: np.ndarray) -> np.ndarray:
    """Orthonormal in-plane bases of unit normals, shape ``(m, d - 1, d)``.

    In 2D the basis is the tangent :math:`(-n_y, n_x)`. In 3D it is
    :math:`u = n \\times e / \\|n \\times e\\|`, with ``e`` the axis
    least aligned with ``n``, and :math:`w = n \\times u` (written out: the
    generic ``np.cross`` costs more than the rest of a clip).
    """
    if normals.shape[1] == 2:
        return np.stack([-normals[:, 1], normals[:, 0]], axis=1)[:, None, :]
    x, y, z = normals[:, 0], normals[:, 1], normals[:, 2]
    zero = np.zeros_like(x)
    small = np.argmin(np.abs(normals), axis=1)[:, None]
    # n x e_x = (0, z, -y); n x e_y = (-z, 0, x); n x e_z = (y, -x, 0).
    u = np.where(
        small == 0,
        np.stack([zero, z, -y], axis=1),
        np.where(
            small == 1,
            np.stack([-z, zero, x], axis=1),
            np.stack([y, -x, zero], axis=1),
        ),
    )
    u /= np.sqrt((u * u).sum(axis=1))[:, None]
    ux, uy, uz = u[:, 0], u[:, 1], u[:, 2]
    w = np.stack([y * uz - z * uy, z * ux - x * uz, x * uy - y * ux], axis=1)
    return np.stack([u, w], axis=1)


def _plane_basis_one(normal: np.ndarray) -> np.ndarray:
    """:func:`_plane_basis` of one normal, in plain floats (same values)."""
    if normal.shape[0] == 2:
        return np.array([[-normal[1], normal[0]]])
    x, y, z = (float(value) for value in normal)
    ax, ay, az = abs(x), abs(y), abs(z)
    # First axis of least |component| (np.argmin's tie rule).
    if ax <= ay and ax <= az:
        ux, uy, uz = 0.0, z, -y
    elif ay <= az:
        ux, uy, uz = -z, 0.0, x
    else:
        ux, uy, uz = y, -x, 0.0
    norm = math.sqrt(ux * ux + uy * uy + uz * uz)
    ux, uy, uz = ux / norm, uy / norm, uz / norm
    return np.array(
        [
            [ux, uy, uz],
            [y * uz - z * uy, z * ux - x * uz, x * uy - y * ux],
        ]
    )


def _simplex_volumes(edges: np.ndarray) -> np.ndarray:
    """Volumes :math:`|\\det E| / d!` of simplices, edges ``(T, d, d)``."""
    if edges.shape[1] == 2:
        return 0.5 * np.abs(
            edges[:, 0, 0] * edges[:, 1, 1] - edges[:, 0, 1] * edges[:, 1, 0]
        )
    a, b, c = edges[:, 0], edges[:, 1], edges[:, 2]
    det = (
        a[:, 0] * (b[:, 1] * c[:, 2] - b[:, 2] * c[:, 1])
        - a[:, 1] * (b[:, 0] * c[:, 2] - b[:, 2] * c[:, 0])
        + a[:, 2] * (b[:, 0] * c[:, 1] - b[:, 1] * c[:, 0])
    )
    return np.abs(det) / 6.0


def _cut_outer(
    outer: _Outer, normal: np.ndarray, offset: float, eps: float
) -> tuple[_Outer, np.ndarray] | None:
    """Clip :math:`P_\\text{outer}` by :math:`\\{n^T x \\le o\\}`.

    The kept vertices are those not beyond the plane (within ``eps`` of it
    counts as on it); the new ones are the intersections of the plane with
    the edges from a vertex inside to a vertex beyond. In 2D and 3D two
    vertices of a polytope are the ends of an edge iff they share
    ``d - 1`` supporting planes; only the planes of the vertices beyond
    (the touched facets) can be shared with one of them, so the edges are
    found among the vertices on those planes. Only the touched facets and
    the new one are re-triangulated.

    Returns:
        ``(clipped, removed)`` where ``removed`` holds the vertices [m] of
        the cut-off part :math:`P_\\text{outer} \\cap \\{n^T x \\ge o\\}`,
        or ``None`` if no vertex is more than ``eps`` beyond the plane.

    Raises:
        GeometryError: If no vertex is inside (the plane would empty it),
            or the incidence is inconsistent.
    """
    d = outer.vertices.shape[1]
    V, W = outer.vertices, outer.planes
    s = V @ normal - offset
    beyond = s > eps
    outer_index = np.flatnonzero(beyond)
    if outer_index.size == 0:
        return None
    inside = s < -eps
    on = ~beyond & ~inside
    if not inside.any():
        raise GeometryError(
            "the new plane leaves no interior in the outer approximation"
        )
    m = outer.offsets.shape[0]
    # Planes of the vertices beyond; the last entry is the -1 padding.
    is_touched = np.zeros(m + 1, dtype=bool)
    is_touched[W[outer_index]] = True
    is_touched[m] = False
    touched = np.flatnonzero(is_touched)
    # Column of each touched plane; the last entry maps the -1 padding.
    column = np.cumsum(is_touched) - 1
    column[~is_touched] = -1
    LW = column[W]  # (k, w)
    candidate = np.flatnonzero(inside & (LW >= 0).any(axis=1))

    def member(rows: np.ndarray) -> np.ndarray:
        matrix = np.zeros((rows.size, touched.size))
        local = LW[rows]
        r, c = (local >= 0).nonzero()
        matrix[r, local[r, c]] = 1.0
        return matrix

    inner_planes = member(candidate)
    outer_planes = member(outer_index)
    # Shared-plane counts: exact small integers from a BLAS product.
    shared = inner_planes @ outer_planes.T
    a, c = (shared > d - 1.5).nonzero()
    ia, ib = candidate[a], outer_index[c]
    si, sb = s[ia], s[ib]
    crossing = V[ia] + (si / (si - sb))[:, None] * (V[ib] - V[ia])
    kept_index = np.flatnonzero(~beyond)
    nk, nc = kept_index.size, a.size
    # Planes of the new vertices: the kept ones keep theirs (plus the new
    # plane m if on it), a crossing has those common to its edge ends.
    common_row, common_col = (inner_planes[a] * outer_planes[c]).nonzero()
    common = np.bincount(common_row, minlength=nc)
    kept_planes = W[kept_index]
    degree = (kept_planes >= 0).sum(axis=1)
    on_kept = on[kept_index]
    width = max(
        int((degree + on_kept).max(initial=0)),
        int(common.max(initial=0)) + 1,
    )
    planes = np.full((nk + nc, width), -1)
    span = min(width, W.shape[1])
    planes[:nk, :span] = kept_planes[:, :span]
    row = np.flatnonzero(on_kept)
    planes[row, degree[row]] = m
    planes[
        nk + common_row,
        np.arange(common_row.size) - _starts(common)[common_row],
    ] = touched[common_col]
    planes[nk + np.arange(nc), common] = m
    # Drop planes on faces of dimension < d - 1 (fewer than d vertices).
    keep = np.bincount(planes[planes >= 0], minlength=m + 1) >= d
    renumber = np.full(m + 2, -1)  # the last entry maps the -1 padding
    renumber[: m + 1][keep] = np.arange(int(keep.sum()))
    normals = np.vstack([outer.normals, normal])
    offsets = np.append(outer.offsets, offset)
    bases = np.vstack([outer.bases, _plane_basis_one(normal)[None]])
    if not keep.all():
        planes = renumber[planes]
        planes = -np.sort(-planes, axis=1)  # left-pack again
        planes = planes[:, : max(int((planes >= 0).sum(axis=1).max()), 1)]
        normals, offsets, bases = normals[keep], offsets[keep], bases[keep]
    vertices = np.vstack([V[kept_index], crossing])
    # Triangulation: keep the facets not touched, redo the others.
    kept_tri = np.flatnonzero(~is_touched[outer.tri_facet])
    renumber_vertex = np.full(V.shape[0], -1)
    renumber_vertex[kept_index] = np.arange(nk)
    old_triangles = renumber_vertex[outer.triangles[kept_tri]]
    old_facets = renumber[outer.tri_facet[kept_tri]]
    if (old_triangles < 0).any() or (old_facets < 0).any():
        raise GeometryError(
            "inconsistent outer incidence: a facet not touched by the cut "
            "has a vertex beyond it"
        )
    redo = np.zeros(offsets.size + 1, dtype=bool)  # last: the padding
    redo[renumber[np.append(touched, m)]] = True
    redo[-1] = False
    pair_vertex, slot = redo[planes].nonzero()
    new_triangles, new_facets = _facet_fans(
        vertices, pair_vertex, planes[pair_vertex, slot], bases
    )
    tri_facet = np.concatenate([old_facets, new_facets])
    order = np.argsort(tri_facet, kind="stable")
    clipped = _Outer(
        vertices,
        normals,
        offsets,
        planes,
        bases,
        outer.apex,
        np.vstack([old_triangles, new_triangles])[order],
        tri_facet[order],
        np.concatenate(
            [
                outer.simplex_volumes[kept_tri],
                _simplex_volumes(vertices[new_triangles] - outer.apex),
            ]
        )[order],
        fresh=np.concatenate([row, nk + np.arange(nc)]),
        new_plane=int(renumber[m]),
    )
    removed = np.vstack([V[~inside], crossing])
    return clipped, removed


def _cap_volumes(
    outer: _Outer, normals: np.ndarray, offsets: np.ndarray, eps: float
) -> np.ndarray:
    """Volumes [m^3] of the uncertainty volumes of several planes at once.

    For each plane ``j``, :math:`\\nu_j = P_\\text{outer} \\cap
    \\{n_j^T x \\ge o_j\\}`.

    Each simplex of the outer triangulation with a vertex beyond the plane
    is cut analytically; they are found as the simplices of the facets of
    the vertices beyond (all of them if the apex is beyond). With
    :math:`s_i = n^T v_i - o` at its vertices sorted decreasingly, ``k``
    of them beyond (:math:`s_i > \\text{eps}`, the others clamped to
    :math:`\\le 0`) and :math:`t_{ij} = s_i / (s_i - s_j) \\in [0, 1]` the
    position of the crossing on edge ``ij``, the fraction of the simplex
    beyond the plane is, in 3D,

    .. math::

        k = 1: t_{01} t_{02} t_{03}, \\qquad
        k = 3: 1 - t_{30} t_{31} t_{32}, \\\\
        k = 2: t_{02} t_{03} (1 - t_{13}) + t_{02} t_{13} (1 - t_{12})
               + t_{12} t_{13}

    (the ``k = 2`` part is a prism cut into three tetrahedra), and in 2D
    :math:`t_{01} t_{02}` for ``k = 1`` and :math:`1 - t_{20} t_{21}` for
    ``k = 2``. Every denominator is at least ``eps``: no cancellation.

    Args:
        outer: Outer approximation with its triangulation.
        normals: Plane normals, shape ``(q, d)``.
        offsets: Plane offsets [m], shape ``(q,)``.
        eps: Distance [m] under which a vertex is on the plane.

    Returns:
        Volumes, shape ``(q,)``; exactly 0 when no vertex is beyond.
    """
    q = offsets.shape[0]
    volumes = np.zeros(q)
    if q == 0:
        return volumes
    d = normals.shape[1]
    m = outer.offsets.shape[0]
    heights = outer.vertices @ normals.T - offsets  # (k, q)
    apex = outer.apex @ normals.T - offsets  # (q,)
    vertex, plane = np.nonzero(heights > eps)
    facets = outer.planes[vertex]  # (P, w)
    valid = facets >= 0
    codes = [(plane[:, None] * m + facets)[valid]]
    whole = np.flatnonzero(apex > eps)
    if whole.size:
        codes.append((whole[:, None] * m + np.arange(m)).reshape(-1))
    code = np.concatenate(codes) if len(codes) > 1 else codes[0]
    if code.size == 0:
        return volumes
    if q * m <= _CODE_MASK_SIZE:
        # Sorted unique codes by marking (np.unique sorts).
        mark = np.zeros(q * m, dtype=bool)
        mark[code] = True
        code = np.flatnonzero(mark)
    else:
        code = np.unique(code)
    plane, facet = code // m, code % m
    low = outer.facet_start[facet]
    size = outer.facet_start[facet + 1] - low
    shift = np.repeat(low - _starts(size), size)
    simplex = np.arange(shift.size) + shift
    plane = np.repeat(plane, size)
    H = np.empty((simplex.size, d + 1))
    H[:, 0] = apex[plane]
    H[:, 1:] = heights[outer.triangles[simplex], plane[:, None]]
    count = (H > eps).sum(axis=1)
    full = count == d + 1
    full_plane = plane[full]
    full_volume = outer.simplex_volumes[simplex[full]]
    part = (count > 0) & ~full
    simplex, plane, k = simplex[part], plane[part], count[part]
    if simplex.size == 0:
        return np.bincount(full_plane, weights=full_volume, minlength=q)
    S = -np.sort(-H[part], axis=1)  # (K, d + 1) decreasing
    S = np.where(S > eps, S, np.minimum(S, 0.0))
    fraction = np.zeros(k.size)

    def t(rows: np.ndarray, i: int, j: int) -> np.ndarray:
        si = rows[:, i]
        return si / (si - rows[:, j])

    one = k == 1
    rows = S[one]
    product = t(rows, 0, 1)
    for j in range(2, d + 1):
        product = product * t(rows, 0, j)
    fraction[one] = product
    last = k == d
    rows = S[last]
    product = t(rows, d, 0)
    for j in range(1, d):
        product = product * t(rows, d, j)
    fraction[last] = 1.0 - product
    if d == 3:
        two = k == 2
        rows = S[two]
        t02, t03 = t(rows, 0, 2), t(rows, 0, 3)
        t12, t13 = t(rows, 1, 2), t(rows, 1, 3)
        fraction[two] = (
            t02 * t03 * (1.0 - t13) + t02 * t13 * (1.0 - t12) + t12 * t13
        )
    # One pass in the same order as two np.add.at calls (same rounding).
    return np.bincount(
        np.concatenate([full_plane, plane]),
        weights=np.concatenate(
            [full_volume, outer.simplex_volumes[simplex] * fraction]
        ),
        minlength=q,
    )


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
        normal_tol: Largest component-wise difference of two unit normals
            (dimensionless) for two inner facets to be the same facet across
            iterations (their offsets must also agree within
            ``coplanar_tol``).
        flat_tol: Width [m] under which the support points are flat.
        support_tol: Inconsistency [m] of the oracle above which a warning
            is logged (a returned point beyond an earlier plane, or below a
            known point).
        volume_rtol: Relative growth of the outer volume (dimensionless)
            tolerated before it is treated as a numerical failure.

    Raises:
        InvalidInputError: If ``init_directions`` is malformed.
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
        self._inner_hull: ConvexHull | None = None
        self._merge_state: _MergeState | None = None
        self._inner_cache: Polyhedron | None = None
        self._outer_cache: Polyhedron | None = None
        self._nu_volumes = np.zeros(0)
        self._center = np.zeros(self._d)
        self._update_inner_hull()
        self._outer = self._rebuild_outer()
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

    @property
    def inner(self) -> Polyhedron:
        """Inner approximation :math:`\\operatorname{conv}\\{c^*\\}`.

        Its facets (rows of ``A``) are in the order of
        :meth:`uncertainty_volumes`.
        """
        if self._inner_cache is None:
            self._inner_cache = Polyhedron(
                self._facet_normals,
                self._facet_offsets,
                self._inner_vertices,
                _volume=self._inner_volume,
            )
        return self._inner_cache

    @property
    def outer(self) -> Polyhedron:
        """Outer approximation :math:`\\bigcap_k\\{d_k^T c \\le o_k\\}`."""
        if self._outer_cache is None:
            self._outer_cache = Polyhedron(
                self._outer.normals,
                self._outer.offsets,
                self._outer.vertices,
                _volume=self._outer.volume,
            )
        return self._outer_cache

    @property
    def inner_volume(self) -> float:
        """:math:`V(P_\\text{inner})` [m^3]."""
        return self._inner_volume

    @property
    def outer_volume(self) -> float:
        """:math:`V(P_\\text{outer})` [m^3]."""
        return self._outer.volume

    @property
    def gap(self) -> float:
        """:math:`V(P_\\text{outer}) - V(P_\\text{inner})` [m^3]."""
        return self._outer.volume - self._inner_volume

    @property
    def relative_gap(self) -> float:
        """Gap relative to the inner volume (dimensionless)."""
        return self.gap / self._inner_volume

    @property
    def converged(self) -> bool:
        """True when no inner facet has a positive uncertainty volume."""
        return not np.any(self._nu_volumes > 0.0)

    def uncertainty_volumes(self) -> UncertaintyVolumes:
        """Cached :math:`V(\\nu(F))` of each inner facet (read-only copy)."""
        return UncertaintyVolumes(
            self._facet_normals.copy(),
            self._facet_offsets.copy(),
            self._nu_volumes.copy(),
        )

    def recompute_uncertainty_volumes(self) -> UncertaintyVolumes:
        """:math:`V(\\nu(F))` recomputed from scratch, cache untouched.

        Independent of the incremental machinery: each :math:`\\nu(F)` is
        enumerated from the H-rep of :math:`P_\\text{outer}` plus
        :math:`-n^T c \\le -o` with :func:`polyhedron_from_halfspaces`
        (Chebyshev centre, qhull, cddlib fallback); a set without interior
        has volume 0. Meant for testing.
        """
        volumes = np.zeros(self._facet_offsets.shape[0])
        for i, (n, o) in enumerate(
            zip(self._facet_normals, self._facet_offsets, strict=True)
        ):
            try:
                cap = polyhedron_from_halfspaces(
                    np.vstack([self._outer.normals, -n]),
                    np.append(self._outer.offsets, -o),
                    interior_tol=self.coplanar_tol,
                )
            except EmptyRegionError:
                continue
            volumes[i] = cap.volume
        return UncertaintyVolumes(
            self._facet_normals.copy(), self._facet_offsets.copy(), volumes
        )

    # -- iteration ------------------------------------------------------------

    def step(self, direction: npt.ArrayLike | None = None) -> None:
        """One iteration of Algorithm 1.

        Args:
            direction: Query direction (normalised here). ``None`` selects
                the normal of the inner facet with the largest uncertainty
                volume; if every uncertainty volume is zero (the
                approximations coincide), nothing is done.

        Raises:
            InvalidInputError: If the direction is zero or not finite, or
                the oracle returns a malformed point.
            GeometryError: If the approximations become inconsistent even
                after a rebuild from scratch.
        """
        if direction is None:
            if self.converged:
                logger.debug("step(): all uncertainty volumes are zero")
                return
            unit = self._facet_normals[int(np.argmax(self._nu_volumes))]
        else:
            unit = self._unit(direction, "direction")
        _, offset, relaxed = self._query(unit)

        start = time.perf_counter()
        removed: np.ndarray | None = None
        if relaxed:
            self._outer = self._rebuild_outer()
        else:
            old_volume = self._outer.volume
            try:
                result = _cut_outer(
                    self._outer, unit, offset, self.coplanar_tol
                )
                if result is not None:
                    self._check_outer(
                        result[0],
                        old_volume,
                        full=self.iterations % _FULL_CHECK_PERIOD == 0,
                    )
                    self._outer, removed = result
            except GeometryError as exn:
                logger.warning(
                    "incremental outer update inconsistent (%s); "
                    "rebuilding from all %d planes",
                    exn,
                    self._count,
                )
                self._outer = self._rebuild_outer()
                relaxed = True  # every cached volume is stale
        self._outer_cache = None
        old_normals = self._facet_normals
        old_offsets = self._facet_offsets
        old_volumes = self._nu_volumes
        self._update_inner_hull()
        self.timings["hull"] += time.perf_counter() - start

        start = time.perf_counter()
        match = self._match_facets(old_normals, old_offsets)
        stale = match < 0
        if relaxed:
            stale[:] = True
        volumes = np.where(stale, 0.0, old_volumes[match])
        if removed is not None and not relaxed:
            # nu(F) is cut iff the removed part R = P_outer_old beyond the
            # new plane reaches beyond F's plane: a vertex of R beyond it.
            kept = np.flatnonzero(~stale)
            reach = (
                removed @ self._facet_normals[kept].T
                - (self._facet_offsets[kept])
            )
            stale[kept[(reach > self.coplanar_tol).any(axis=0)]] = True
        self.timings["invalidate"] += time.perf_counter() - start

        start = time.perf_counter()
        index = np.flatnonzero(stale)
        volumes[index] = _cap_volumes(
            self._outer,
            self._facet_normals[index],
            self._facet_offsets[index],
            self.coplanar_tol,
        )
        self._nu_volumes = volumes
        self.timings["volume"] += time.perf_counter() - start

        self.iterations += 1
        self.history.append(
            ProjectionRecord(
                self.iterations,
                self.support_calls,
                self._inner_volume,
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
        while True:
            if self.relative_gap <= tol:
                reason = "tol"
            elif self.gap <= abs_tol:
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
                    on_step(self.relative_gap)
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

    def _ensure_full_dimension(self) -> None:
        """Query the normals of a flat point set until it has interior.

        Raises:
            EmptyRegionError: If the support points stay flat.
        """
        for _ in range(self._d):
            width, normal = _thickness(self._pts)
            if width > self.flat_tol:
                return
            self._query(normal)
            self._query(-normal)
            new_width, _ = _thickness(self._pts)
            if new_width <= width + self.flat_tol:
                break
        points = self._pts
        width, normal = _thickness(points)
        if width <= self.flat_tol:
            raise EmptyRegionError(
                f"the region is flat or degenerate: the {points.shape[0]} "
                f"support points have width {width:.3g} m <= "
                f"{self.flat_tol:.3g} m along "
                f"{np.array2string(normal, precision=3)}; it has no "
                f"{self._d}D interior"
            )

    def _update_inner_hull(self) -> None:
        """Add the new support points to the inner hull (qhull incremental).

        Falls back to a hull from scratch if the incremental update fails.
        """
        points = self._pts
        hull = self._inner_hull
        try:
            if hull is None:
                raise QhullError("no hull yet")
            hull.add_points(points[hull.points.shape[0] :] - self._center)
        except QhullError:
            self._center = points.mean(axis=0)
            hull = ConvexHull(points - self._center, incremental=True)
            self._merge_state = None
        self._inner_hull = hull
        merged = _merge_triangles(
            hull, self._center, self.coplanar_tol, self._merge_state
        )
        self._merge_state = merged.state
        self._facet_normals = merged.normals
        self._facet_offsets = merged.offsets
        self._inner_vertices = merged.vertices
        self._inner_volume = merged.volume
        self._inner_cache = None

    def _match_facets(
        self, old_normals: np.ndarray, old_offsets: np.ndarray
    ) -> np.ndarray:
        """Index of the same (unchanged) old facet for each facet, or -1.

        Two facets are the same when their offsets agree within
        ``coplanar_tol`` and their normals within ``normal_tol``; candidates
        are found by binary search on the sorted old offsets.
        """
        count = self._facet_offsets.shape[0]
        match = np.full(count, -1)
        if old_offsets.shape[0] == 0:
            return match
        order = np.argsort(old_offsets)
        sorted_offsets = old_offsets[order]
        low = np.searchsorted(
            sorted_offsets, self._facet_offsets - self.coplanar_tol, "left"
        )
        high = np.searchsorted(
            sorted_offsets, self._facet_offsets + self.coplanar_tol, "right"
        )
        for shift in range(int((high - low).max(initial=0))):
            todo = np.flatnonzero((match < 0) & (low + shift < high))
            if todo.size == 0:
                break
            candidate = order[low[todo] + shift]
            same = (
                np.abs(self._facet_normals[todo] - old_normals[candidate])
                <= self.normal_tol
            ).all(axis=1)
            match[todo[same]] = candidate[same]
        return match

    def _recompute_all_caps(self) -> None:
        self._nu_volumes = _cap_volumes(
            self._outer,
            self._facet_normals,
            self._facet_offsets,
            self.coplanar_tol,
        )

    def _rebuild_outer(self) -> _Outer:
        """Outer approximation from all planes (qhull, cddlib fallback).

        Raises:
            GeometryError: If the planes are unbounded or the result is
                inconsistent with the support points.
        """
        normals = self._dirs.copy()
        offsets = self._offs.copy()
        try:
            poly = polyhedron_from_halfspaces(
                normals,
                offsets,
                interior_point=self._pts.mean(axis=0),
            )
        except GeometryError as exn:
            raise GeometryError(
                "the query directions do not bound the region (or vertex "
                f"enumeration failed): {exn}"
            ) from exn
        vertices = poly.vertices
        # Incidence at the enumeration's own accuracy: vertices of nearly
        # parallel planes are only known to about 1e-8 m.
        incidence = np.abs(vertices @ normals.T - offsets) <= HALFSPACE_TOL
        facet = incidence.sum(axis=0) >= self._d
        outer = _Outer.build(
            vertices,
            normals[facet],
            offsets[facet],
            incidence[:, facet],
            self._pts.mean(axis=0),
        )
        # The facet fans rely on the incidence: cross-check with qhull, up
        # to a relative error and a shell of SHELL_TOL over the surface
        # (small regions: the vertices are only known to ~1e-8 m).
        surface = 6.0 * poly.volume ** (2.0 / 3.0)  # of the same-volume cube
        allowed = self.volume_rtol * poly.volume + SHELL_TOL * surface
        if not abs(outer.volume - poly.volume) <= allowed:
            raise GeometryError(
                f"inconsistent outer volume: {outer.volume:.9g} m^3 from the "
                f"facet fans, {poly.volume:.9g} m^3 from qhull"
            )
        self._check_outer(outer, np.inf)
        return outer

    def _check_outer(
        self, outer: _Outer, old_volume: float, full: bool = True
    ) -> None:
        """Check an outer approximation against the known facts.

        All support points are inside, every vertex satisfies every plane
        and lies on the planes its incidence says (within ``support_tol``),
        and the volume did not grow (within ``volume_rtol``).

        Unless ``full``, ``outer`` is the clip of an approximation that
        passed, and only what the clip changed is checked against all
        planes: the new support point, the new vertices (``outer.fresh``),
        and everything against the new plane. The incidence of every
        vertex is checked either way (linear).

        Raises:
            GeometryError: On the first failed check.
        """
        normals, offsets = outer.normals, outer.offsets
        vertices = outer.vertices
        if full or outer.fresh is None:
            excess = float((self._pts @ normals.T - offsets).max())
            violation = float((vertices @ normals.T - offsets).max())
        else:
            excess = float((self._pts[-1] @ normals.T - offsets).max())
            violation = float(
                (vertices[outer.fresh] @ normals.T - offsets).max(initial=0)
            )
            new = outer.new_plane
            if new >= 0:
                excess = max(
                    excess,
                    float((self._pts @ normals[new] - offsets[new]).max()),
                )
                violation = max(
                    violation,
                    float((vertices @ normals[new] - offsets[new]).max()),
                )
        if excess > self.support_tol:
            raise GeometryError(
                f"a support point is {excess:.3g} m outside the outer "
                "approximation"
            )
        if violation > self.support_tol:
            raise GeometryError(
                f"an outer vertex violates a plane by {violation:.3g} m"
            )
        planes = outer.planes
        on = planes >= 0
        residual = (
            np.einsum("kx,kwx->kw", vertices, normals[planes])
            - offsets[planes]
        )
        drift = float(np.abs(residual[on]).max(initial=0.0))
        if drift > self.support_tol:
            raise GeometryError(
                f"an outer vertex is {drift:.3g} m off a plane it is on"
            )
        if not outer.volume <= old_volume * (1.0 + self.volume_rtol):
            raise GeometryError(
                f"the outer volume grew from {old_volume:.6g} to "
                f"{outer.volume:.6g} m^3"
            )
