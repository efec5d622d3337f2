"""Morphing between robust polyhedra (paper section VIII-B, Figs. 11-12).

Given two robust polyhedra :math:`P_0` and :math:`P_1` computed for two
scalings of the same acceleration polytope,

.. math::

    G_\\lambda = \\{g + s_\\lambda d_k\\}_k, \\qquad
    s_\\lambda = (1 - \\lambda) s_0 + \\lambda s_1, \\qquad
    \\lambda \\in [0, 1],

we want a cheap approximation :math:`\\tilde P_\\lambda` of the exact
polyhedron :math:`P_\\lambda = P(G_\\lambda)` without solving SOCPs. Two
interpolations are provided.

**The paper's morph** (:func:`morph_polyhedra`), after Kent, Carlson and
Parent (1992): both polyhedra are centrally projected on the unit sphere
around their barycentres :math:`c_0, c_1`, the two spherical subdivisions
are overlaid into a common topology, and matching points are interpolated
linearly. Here the overlay is built from its vertices: the directions of
the vertices of :math:`P_0`, those of :math:`P_1`, and every intersection
of a spherical edge of one with a spherical edge of the other. The point of
:math:`P_i` in direction :math:`u` is found by ray casting from
:math:`c_i` (the exact inverse of the central projection):

.. math::

    x_i(u) = c_i + \\rho_i(u)\\, u, \\qquad
    \\rho_i(u) = \\min_{j:\\, a_j^T u > 0}
        \\frac{b_j - a_j^T c_i}{a_j^T u},

and :math:`\\tilde P_\\lambda = \\operatorname{conv}\\{(1-\\lambda) x_0(u)
+ \\lambda x_1(u)\\}_u`. Each face of the overlay is planar on both
polyhedra, so this vertex set is exactly the paper's interpolated mesh;
taking the convex hull (the interpolated faces need not stay planar, nor
the mesh convex) can only add volume. Extra directions
(``n_extra_directions``, a Fibonacci lattice) make the morph tend to the
radial interpolation :math:`\\rho_\\lambda = (1-\\lambda)\\rho_0 +
\\lambda\\rho_1` around the interpolated centre; on the paper's case 2000 extra
directions left the hull unchanged (same vertices, volume equal to 1e-15),
so the overlay vertices already carry the whole radial interpolation.

**The Minkowski combination** (:func:`minkowski_combination`),
:math:`(1-\\lambda) P_0 \\oplus \\lambda P_1`, the hull of the pairwise
combinations of vertices. Its support function is exactly

.. math::

    h_\\lambda(d) = (1 - \\lambda) h_0(d) + \\lambda h_1(d),

so each facet moves linearly between its two end positions, which is the
natural interpolation of an outer description by support queries (the
recursive projection computes :math:`P` through its support function).

Which to use, and is :math:`\\tilde P_\\lambda` optimistic?

* Convexity in the scale at a fixed CoM: the equilibrium equations are
  linear in :math:`(f_k, s)` for a fixed :math:`c`, so if :math:`c` is
  robust at :math:`s_0` and :math:`s_1` it is robust at every
  :math:`s_\\lambda` (interpolate the forces). With nested sets
  (:math:`0 \\in \\operatorname{conv}\\{d_k\\}`, so :math:`G_{s}` grows with
  :math:`s`) this only gives :math:`P_\\lambda \\supseteq P_0 \\cap P_1`,
  the larger-scale polyhedron. It does **not** give
  :math:`P_\\lambda \\supseteq (1-\\lambda)P_0 \\oplus \\lambda P_1`: the
  moment :math:`m\\, c \\times (g + s d_k)` is bilinear in :math:`(c, s)`,
  and combining the feasible triples :math:`(c_0, s_0, F_0)` and
  :math:`(c_1, s_1, F_1)` leaves the residual moment
  :math:`m\\lambda(1-\\lambda)(s_1 - s_0)(c_1 - c_0) \\times d_k` per
  vertex. The set :math:`\\{(c, s)\\}` of robust pairs is not jointly
  convex, so neither interpolation is conservative by construction.
* Always, :math:`\\tilde P^{paper}_\\lambda \\subseteq (1-\\lambda) P_0
  \\oplus \\lambda P_1`: every morph vertex is a convex combination of a
  point of :math:`P_0` and a point of :math:`P_1`.
* Measured on the paper's stance with lozenge G
  (``tests/test_morphing.py``, ``benchmarks/fig12_morphing.py``, inner
  approximations at tol 1e-2 as keypoints). At :math:`g_m = 0.55, 1.55`,
  :math:`\\lambda = 0.5` (exact :math:`V = 0.357` m^3): the Minkowski
  combination has :math:`V = 0.395` m^3 (bigger than the exact outer
  approximation, 0.036 m^3 outside it, 360 of its 836 vertices certified
  non-robust, worst slack -0.021 weight), the paper's morph
  :math:`V = 0.350` m^3 (:math:`\\delta = 0.030`) yet 0.006 m^3 of it
  outside the exact outer approximation (338 of 1108 vertices
  non-robust). Over 10 scales in [0.55, 3.55] and 1-3 keypoint intervals
  (22 non-keypoint cases): the Minkowski combination is bigger than the
  exact P in 22/22 cases with 6-29 % of its volume outside it; the
  paper's morph is *smaller* than the exact P in 18/22 cases (contrary to
  the paper's remark that it is bigger) but 1-12 % of its volume is
  outside it; all 440 random points drawn in those excess volumes were
  certified non-robust by
  :func:`~robust_region.feasibility.is_in_equilibrium`. Neither morph
  contains the exact P either. Max :math:`\\delta` for 1, 2, 3 intervals:
  0.198, 0.073, 0.042 (paper's morph), 0.211, 0.133, 0.094 (Minkowski).

Which to use: the paper's morph, for its fit (about half the error of the
Minkowski combination, and within the paper's 12 % once keypoints are
less than 2 m/s^2 apart). The Minkowski combination is simpler (no centre,
no overlay, any dimension, exact support-function interpolation) but is
the more optimistic of the two, and it is *not* conservative. Both give
false positives: the only conservative cheap choice is the upper keypoint
:math:`P(s_{i+1}) \\subseteq P(s)`, a poor fit (:math:`\\delta` up to 0.86
here). Test a CoM taken from a morph with
:func:`~robust_region.feasibility.is_in_equilibrium` at the intended
scale.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from scipy.spatial import ConvexHull, QhullError

from .accelerations import sphere_points
from .exceptions import InvalidInputError
from .polyhedron import Polyhedron, polyhedron_from_vertices

__all__ = [
    "barycentre",
    "edge_intersections",
    "interpolate_keypoints",
    "minkowski_combination",
    "morph_directions",
    "morph_polyhedra",
    "ray_cast",
    "support_function",
]

logger = logging.getLogger(__name__)

#: Sine of the angle [rad] between two great circles below which they are
#: considered identical (their arcs then share endpoints only).
ARC_TOL = 1e-12

#: Valid values of the ``center`` argument.
CENTERS = ("volume", "vertex")


def _check_lambda(lam: float) -> float:
    value = float(lam)
    if not np.isfinite(value) or value < 0.0 or value > 1.0:
        raise InvalidInputError("lam", lam, "must be in [0, 1]")
    return value


def _check_pair(P0: Polyhedron, P1: Polyhedron, dimension: int | None):
    if P0.dimension != P1.dimension:
        raise InvalidInputError(
            "P1", P1.dimension, f"dimension must be {P0.dimension}"
        )
    if dimension is not None and P0.dimension != dimension:
        raise InvalidInputError(
            "P0", P0.dimension, f"only dimension {dimension} is supported"
        )


def barycentre(P: Polyhedron, center: str = "volume") -> np.ndarray:
    """Barycentre of a polytope, a strictly interior point [m].

    .. math::

        c_V = \\frac{1}{V}\\int_P x\\, dx \\quad (\\text{volume}), \\qquad
        c_v = \\frac{1}{n}\\sum_i v_i \\quad (\\text{vertex}).

    The volume centroid does not depend on how finely the boundary is
    discretized (an inner approximation has many vertices where the
    boundary is curved, which drags the vertex mean), so it is the
    default.

    Args:
        P: The polytope.
        center: ``"volume"`` (centroid of the solid) or ``"vertex"``
            (mean of the vertices).

    Returns:
        The barycentre, shape ``(d,)`` [m].

    Raises:
        InvalidInputError: Unknown ``center``.
    """
    if center == "vertex":
        return np.array(P.vertices.mean(axis=0))
    if center != "volume":
        raise InvalidInputError("center", center, f"expected one of {CENTERS}")
    V = np.asarray(P.vertices)
    origin = V.mean(axis=0)
    hull = ConvexHull(V - origin)
    # Cone of each boundary simplex from the (interior) origin.
    simplices = hull.points[hull.simplices]  # (f, d, d)
    weights = np.abs(np.linalg.det(simplices))
    centroids = simplices.sum(axis=1) / (V.shape[1] + 1)
    return origin + weights @ centroids / weights.sum()


def support_function(P: Polyhedron, directions: npt.ArrayLike) -> np.ndarray:
    """Support function :math:`h_P(d) = \\max_{v} d^T v` [m].

    Args:
        P: The polytope.
        directions: Directions, shape ``(N, d)`` or ``(d,)`` (any norm).

    Returns:
        :math:`h_P(d)`, shape ``(N,)`` [m times the norm of ``d``].
    """
    D = np.atleast_2d(np.asarray(directions, dtype=float))
    return np.max(D @ np.asarray(P.vertices).T, axis=1)


def ray_cast(
    P: Polyhedron, origin: npt.ArrayLike, directions: npt.ArrayLike
) -> np.ndarray:
    """Boundary points of ``P`` along rays from an interior point.

    .. math::

        x(u) = o + \\rho(u)\\, u, \\qquad
        \\rho(u) = \\min_{j:\\, a_j^T u > 0}
            \\frac{b_j - a_j^T o}{a_j^T u}

    Args:
        P: A bounded polytope :math:`\\{x \\mid A x \\le b\\}`.
        origin: Strictly interior point :math:`o` [m].
        directions: Ray directions :math:`u`, shape ``(N, d)`` (any
            non-zero norm).

    Returns:
        Boundary points, shape ``(N, d)`` [m].

    Raises:
        InvalidInputError: ``origin`` is not strictly inside ``P``.
    """
    o = np.asarray(origin, dtype=float).reshape(-1)
    U = np.atleast_2d(np.asarray(directions, dtype=float))
    slack = P.b - P.A @ o
    if np.any(slack <= 0.0):
        raise InvalidInputError(
            "origin", o, f"not strictly inside (margin {slack.min():.3g} m)"
        )
    rate = U @ P.A.T  # (N, m)
    with np.errstate(divide="ignore"):
        steps = np.where(
            rate > 0.0, slack / np.where(rate > 0, rate, 1), np.inf
        )
    return o + steps.min(axis=1)[:, None] * U


def _extreme_points(points: np.ndarray) -> np.ndarray:
    """Vertices of the hull of ``points`` (a cheap qhull pass).

    :func:`~robust_region.polyhedron.polyhedron_from_vertices` merges the
    triangles of every input point's hull; dropping the interior points
    first (all but ~3% of the pairwise sums of a Minkowski combination)
    makes it about 30x faster. Flat or tiny sets are returned unchanged
    for ``polyhedron_from_vertices`` to diagnose.
    """
    try:
        center = points.mean(axis=0)
        return points[ConvexHull(points - center).vertices]
    except QhullError:
        return points


def _unit(X: np.ndarray) -> np.ndarray:
    return X / np.linalg.norm(X, axis=-1, keepdims=True)


def _spherical_edges(P: Polyhedron, center: np.ndarray) -> np.ndarray:
    """Edges of ``P`` projected on the unit sphere around ``center``.

    Returns:
        Endpoint pairs, shape ``(E, 2, 3)``, unit vectors.
    """
    pairs = set()
    for facet in P.facets():
        if facet.size < 2:
            continue
        for i, j in zip(facet, np.roll(facet, -1), strict=True):
            pairs.add((min(int(i), int(j)), max(int(i), int(j))))
    index = np.array(sorted(pairs), dtype=int).reshape(-1, 2)
    return _unit(np.asarray(P.vertices)[index] - center)


def _on_arc(x: np.ndarray, a: np.ndarray, b: np.ndarray, tol: float):
    """Whether unit vectors ``x`` lie strictly inside the minor arcs (a, b).

    ``x`` is on the great circle of (a, b); it is inside the minor arc iff
    it is on the same side of ``a`` and ``b`` as the arc, i.e.
    :math:`(a \\times x)^T n > 0` and :math:`(x \\times b)^T n > 0` with
    :math:`n = a \\times b`.
    """
    n = np.cross(a, b)
    return (np.einsum("ij,ij->i", np.cross(a, x), n) > tol) & (
        np.einsum("ij,ij->i", np.cross(x, b), n) > tol
    )


def edge_intersections(
    edges0: np.ndarray,
    edges1: np.ndarray,
    *,
    arc_tol: float = ARC_TOL,
    chunk: int = 200_000,
) -> np.ndarray:
    """Crossings of two sets of spherical edges (minor great arcs).

    Arcs :math:`(a, b)` and :math:`(p, q)` lie on great circles of normals
    :math:`n_1 = a \\times b` and :math:`n_2 = p \\times q`; the circles
    meet at :math:`\\pm (n_1 \\times n_2) / \\|n_1 \\times n_2\\|`, which is a
    crossing when it lies inside both arcs.

    Args:
        edges0: Unit endpoints, shape ``(E0, 2, 3)``.
        edges1: Unit endpoints, shape ``(E1, 2, 3)``.
        arc_tol: Sine tolerance [-]: parallel circles (shared great
            circle) and crossings at an endpoint are skipped, the
            endpoints being vertices of the overlay already.
        chunk: Pairs processed at once (memory bound).

    Returns:
        Crossing directions, shape ``(M, 3)``, unit vectors.
    """
    E0, E1 = len(edges0), len(edges1)
    i0, i1 = np.divmod(np.arange(E0 * E1), E1)
    found = []
    for start in range(0, i0.size, chunk):
        a, b = edges0[i0[start : start + chunk]].transpose(1, 0, 2)
        p, q = edges1[i1[start : start + chunk]].transpose(1, 0, 2)
        line = np.cross(np.cross(a, b), np.cross(p, q))
        norm = np.linalg.norm(line, axis=1)
        keep = norm > arc_tol
        a, b, p, q = a[keep], b[keep], p[keep], q[keep]
        x = line[keep] / norm[keep, None]
        for candidate in (x, -x):
            hit = _on_arc(candidate, a, b, arc_tol) & _on_arc(
                candidate, p, q, arc_tol
            )
            found.append(candidate[hit])
    return np.vstack(found) if found else np.zeros((0, 3))


def morph_directions(
    P0: Polyhedron,
    P1: Polyhedron,
    *,
    center: str = "volume",
    n_extra_directions: int = 0,
) -> np.ndarray:
    """Vertex directions of the common topology of two polyhedra.

    The union of the central projections (around each barycentre) of the
    vertices of :math:`P_0` and :math:`P_1`, the crossings of their
    spherical edges (:func:`edge_intersections`) and, optionally,
    ``n_extra_directions`` well-spread directions.

    Args:
        P0: First polyhedron (3D).
        P1: Second polyhedron (3D).
        center: Barycentre, ``"volume"`` or ``"vertex"``
            (:func:`barycentre`).
        n_extra_directions: Additional Fibonacci directions (0 for the
            paper's topology; >= 4 otherwise).

    Returns:
        Unit directions, shape ``(N, 3)``.
    """
    _check_pair(P0, P1, 3)
    c0, c1 = barycentre(P0, center), barycentre(P1, center)
    parts = [
        _unit(np.asarray(P0.vertices) - c0),
        _unit(np.asarray(P1.vertices) - c1),
        edge_intersections(_spherical_edges(P0, c0), _spherical_edges(P1, c1)),
    ]
    if n_extra_directions:
        parts.append(sphere_points(int(n_extra_directions)))
    logger.debug(
        "common topology: %d + %d vertices, %d edge crossings",
        len(parts[0]),
        len(parts[1]),
        len(parts[2]),
    )
    return np.vstack(parts)


def morph_polyhedra(
    P0: Polyhedron,
    P1: Polyhedron,
    lam: float,
    *,
    center: str = "volume",
    n_extra_directions: int = 0,
) -> Polyhedron:
    """The paper's morph: interpolation on a common spherical topology.

    With :math:`u` ranging over the vertex directions of the overlay
    (:func:`morph_directions`) and :math:`x_i(u)` the boundary point of
    :math:`P_i` hit by the ray from its barycentre :math:`c_i`
    (:func:`ray_cast`),

    .. math::

        \\tilde P_\\lambda = \\operatorname{conv}
            \\{(1 - \\lambda)\\, x_0(u) + \\lambda\\, x_1(u)\\}_u
        = \\operatorname{conv}\\{c_\\lambda +
            ((1-\\lambda)\\rho_0(u) + \\lambda\\rho_1(u))\\, u\\}_u,

    with :math:`c_\\lambda = (1-\\lambda) c_0 + \\lambda c_1`. At
    :math:`\\lambda = 0` the points are the vertices of :math:`P_0` plus
    points on its boundary, so :math:`\\tilde P_0 = P_0` (and likewise at
    1).

    Args:
        P0: Polyhedron at :math:`\\lambda = 0` (3D).
        P1: Polyhedron at :math:`\\lambda = 1` (3D).
        lam: Interpolation parameter :math:`\\lambda \\in [0, 1]`.
        center: Barycentre used for the projections, ``"volume"``
            (default) or ``"vertex"``.
        n_extra_directions: Additional well-spread ray directions (0
            reproduces the paper's common topology).

    Returns:
        The interpolated polyhedron.

    Raises:
        InvalidInputError: ``lam`` outside [0, 1], a dimension other than
            3, or an unknown ``center``.
    """
    value = _check_lambda(lam)
    U = morph_directions(
        P0, P1, center=center, n_extra_directions=n_extra_directions
    )
    x0 = ray_cast(P0, barycentre(P0, center), U)
    x1 = ray_cast(P1, barycentre(P1, center), U)
    return polyhedron_from_vertices(
        _extreme_points((1.0 - value) * x0 + value * x1)
    )


def minkowski_combination(
    P0: Polyhedron, P1: Polyhedron, lam: float
) -> Polyhedron:
    """Minkowski combination :math:`(1-\\lambda) P_0 \\oplus \\lambda P_1`.

    .. math::

        (1-\\lambda) P_0 \\oplus \\lambda P_1
        = \\operatorname{conv}\\{(1-\\lambda) v + \\lambda w
            \\mid v \\in V(P_0),\\, w \\in V(P_1)\\},
        \\qquad h_\\lambda = (1-\\lambda) h_0 + \\lambda h_1.

    Args:
        P0: Polytope at :math:`\\lambda = 0`.
        P1: Polytope at :math:`\\lambda = 1`, same dimension.
        lam: Interpolation parameter :math:`\\lambda \\in [0, 1]`.

    Returns:
        The combination (equal to :math:`P_0` at 0 and :math:`P_1` at 1).

    Raises:
        InvalidInputError: ``lam`` outside [0, 1] or different dimensions.
    """
    value = _check_lambda(lam)
    _check_pair(P0, P1, None)
    V0 = (1.0 - value) * np.asarray(P0.vertices)
    V1 = value * np.asarray(P1.vertices)
    points = (V0[:, None, :] + V1[None, :, :]).reshape(-1, V0.shape[1])
    return polyhedron_from_vertices(_extreme_points(points))


def interpolate_keypoints(
    scales: Sequence[float],
    polyhedra: Sequence[Polyhedron],
    scale: float,
    *,
    method: str = "minkowski",
    center: str = "volume",
) -> Polyhedron:
    """Piecewise morph between keypoint polyhedra at increasing scales.

    Finds the keypoints :math:`s_i \\le s \\le s_{i+1}` and morphs between
    their polyhedra at :math:`\\lambda = (s - s_i) / (s_{i+1} - s_i)`.

    Args:
        scales: Increasing keypoint scales :math:`s_i` of G [m/s^2]
            (at least 2).
        polyhedra: Polyhedron computed at each keypoint scale.
        scale: Query scale :math:`s \\in [s_0, s_{last}]` [m/s^2].
        method: ``"minkowski"`` (:func:`minkowski_combination`) or
            ``"paper"`` (:func:`morph_polyhedra`).
        center: Barycentre of the paper's morph.

    Returns:
        The interpolated polyhedron.

    Raises:
        InvalidInputError: Unsorted or mismatched keypoints, a scale out
            of range or an unknown method.
    """
    s = np.asarray(scales, dtype=float)
    if s.ndim != 1 or s.size < 2 or s.size != len(polyhedra):
        raise InvalidInputError(
            "scales", scales, "need >= 2 scales, one per polyhedron"
        )
    if np.any(np.diff(s) <= 0.0):
        raise InvalidInputError("scales", scales, "must be increasing")
    if not s[0] <= scale <= s[-1]:
        raise InvalidInputError(
            "scale", scale, f"must be in [{s[0]:g}, {s[-1]:g}]"
        )
    if method not in ("minkowski", "paper"):
        raise InvalidInputError(
            "method", method, "expected 'minkowski' or 'paper'"
        )
    i = int(
        np.clip(np.searchsorted(s, scale, side="right") - 1, 0, s.size - 2)
    )
    lam = float(np.clip((scale - s[i]) / (s[i + 1] - s[i]), 0.0, 1.0))
    if method == "minkowski":
        return minkowski_combination(polyhedra[i], polyhedra[i + 1], lam)
    return morph_polyhedra(polyhedra[i], polyhedra[i + 1], lam, center=center)
