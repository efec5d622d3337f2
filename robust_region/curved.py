r"""Regions bounded by the CoM ball: exact volumes and certified polytopes.

With the CoM ball safeguard :math:`B = \{c \mid \|c - c_0\| \le R\}`
(section II-B) the region is an intersection

.. math::

    P = Q \cap B, \qquad
    Q = \{c \mid \text{forces exist for every } g_k\},

and where the ball is active the boundary of :math:`P` is a piece of the
sphere. Algorithm 1 on :math:`P` then converges like the sphere of Fig. 9:
a polytope with :math:`n` vertices inscribed in (or :math:`n` planes
circumscribing) a smooth surface misses a volume of order :math:`1/n`
(eq. 32), so that a bilateral grasp whose region is the whole ball
needed 965 support SOCPs for a 1 % gap and 9585 for 0.1 %. What is known
in closed form about :math:`B` is used instead:

* **Relaxation.** For :math:`\lambda \ge 1`,
  :math:`Q_\lambda = Q \cap \lambda B` satisfies
  :math:`Q_\lambda \cap B = Q \cap B = P`. Algorithm 1 runs on
  :math:`Q_\lambda` (the same SOCP with the ball's radius times
  :data:`RELAXED_RADIUS_SCALE`), so that its support points are certified
  points of :math:`Q` and its planes bound :math:`Q_\lambda \supseteq P`;
  where the ball is active, :math:`Q_\lambda` reaches beyond :math:`B`,
  and a few support points on the larger sphere span all of it.
* **Exact volumes.** :math:`V(X \cap B)` of a polytope :math:`X`
  (:func:`ball_deficits`), so that the gap
  :math:`V(P_\text{outer} \cap B) - V(P_\text{inner} \cap B)` that stops
  Algorithm 1 is the gap of the curved sets: it vanishes where the ball is
  active, and the iterations go to the boundary of :math:`Q` inside the
  ball, which converges like a polyhedron.
* **Certified polytopes.** The returned pair (:func:`clip_to_ball`) is
  cut by :math:`K_M`, the hull of :math:`M` points of the sphere, and
  :math:`T_M`, the intersection of the tangent half-spaces at the same
  points: the inner polytope is
  :math:`\operatorname{conv}((P_\text{inner} \cap K_M) \cup V_B)`
  (:math:`V_B` the vertices of :math:`P_\text{inner}` in the ball), the
  outer one :math:`P_\text{outer} \cap T_M` (and a coarse
  :math:`T_{256}`). Every vertex of the inner polytope lies in
  :math:`\operatorname{conv}\{c^*_j\}`, so it is in equilibrium with the
  same convex combination of the support points' forces (the set of
  pairs (CoM, forces) is convex), and in the ball; the outer polytope is
  an intersection of support planes of :math:`Q_\lambda` and tangent
  planes of :math:`B`, each of which holds on :math:`P`. :math:`M`
  follows from the gap left for it (:func:`ball_points_for`): no SOCP is
  solved for it, only edges clipped by planes and a few qhull hulls.

**Volume of a polytope cut by the ball.** Let the boundary of a polytope
:math:`X` be triangulated, each triangle :math:`t` oriented outwards on
the plane :math:`n_t^T c = o_t`, at signed distance
:math:`h_t = o_t - n_t^T c_0` from the centre. The cones from
:math:`c_0` over the triangles add up to :math:`X` (with signs when
:math:`c_0 \notin X`), and the part of a cone inside the ball is a cone
over :math:`t \cap D_t`, :math:`D_t` the disc cut by the plane
(radius :math:`\sqrt{R^2 - h_t^2}` around the foot of :math:`c_0`), plus
a spherical sector over the rest of :math:`t`:

.. math::

    V(X \cap B) = \sum_t \frac{h_t}{3} S(t \cap D_t)
      + \frac{R^3}{3}\bigl(\Omega(t) - \Omega(t \cap D_t)\bigr),

with :math:`S` the area and :math:`\Omega` the solid angle seen from
:math:`c_0` (signed as :math:`h_t`). Both are sums over the edges of
:math:`t` of the triangles (foot, edge) cut by the circle: straight
pieces are triangles (area :math:`\frac12 n^T (X \times Y)`, solid angle
by Van Oosterom and Strackee's formula), arcs of angle :math:`\theta`
are sectors (area :math:`\frac12 \rho^2 \theta`, solid angle
:math:`\theta (1 - |h|/R)`). Written as the deficit of each triangle
with respect to its tetrahedron :math:`(c_0, t)`, which is zero for a
triangle inside the ball, :math:`V(X \cap B) = V(X) - \sum_t \delta_t`
needs only the triangles that reach out of the ball.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from scipy.spatial import ConvexHull, QhullError, cKDTree

from .accelerations import sphere_points
from .conversions import MergedHull, merge_coplanar_triangles
from .exceptions import EmptyRegionError, GeometryError, InvalidInputError
from .polytope import Polyhedron

__all__ = [
    "BALL_GAP_CONSTANT",
    "MAX_BALL_POINTS",
    "MIN_BALL_POINTS",
    "RELAXED_RADIUS_SCALE",
    "Ball",
    "ClippedPolytopes",
    "ball_deficits",
    "ball_points_for",
    "cap_volumes_bound",
    "clip_to_ball",
    "clipped_volume",
    "sphere_fraction",
]

#: :math:`\lambda`: radius of the ball of the relaxed problem over the
#: CoM ball's radius [-]. Three points of the larger sphere whose
#: triangle's circumcircle subtends at most :math:`\arccos(1/\lambda)`
#: (60 degrees for 2) span all of the ball below them, so the six axis
#: queries of the initialization already cover a ball inside
#: :math:`Q` (the octahedron inscribed in the sphere of radius
#: :math:`2R` contains the ball of radius :math:`1.15 R`).
RELAXED_RADIUS_SCALE = 2.0

#: :math:`C` in :math:`(V(T_M) - V(K_M)) / V(B) \approx C / M` for
#: :math:`M` Fibonacci directions (:func:`~robust_region.accelerations.
#: sphere_points`), the inscribed hull and the tangent planes on the same
#: directions [-]: measured 9.0 +- 0.3 for M = 100 to 12 800 (inner part
#: 5.8, outer part 3.1).
BALL_GAP_CONSTANT = 9.0

#: Fewest directions of the ball polytopes [-].
MIN_BALL_POINTS = 64

#: Most directions of the ball polytopes [-]: it bounds the output's size
#: and the time of the cut, measured on this project's shared 2-core
#: machine for 23 170 directions: 0.2 s for a region that is the whole
#: ball, 2.2 s (and a process peak of 460 MB) for a grasp whose ball binds
#: on part of its boundary, after a first call that builds the sphere's
#: triangulation (0.3 s). 25 000 directions leave a gap of 0.036 % of the
#: ball's volume.
MAX_BALL_POINTS = 25_000

#: Directions of the ball polytopes searched around a vertex (k-d tree):
#: a vertex of the circumscribing polytope is on three tangent planes,
#: those of its nearest directions (an empty circumcircle), up to ties.
_NEAREST = 8

#: Index of the next vertex of a triangle (edge i joins i and i + 1).
_NEXT = np.array([1, 2, 0])


class Ball(NamedTuple):
    """A ball :math:`\\{c \\mid \\|c - c_0\\| \\le R\\}`.

    Attributes:
        center: :math:`c_0` [m], shape ``(3,)``.
        radius: :math:`R > 0` [m].
    """

    center: np.ndarray
    radius: float

    @classmethod
    def checked(cls, center: npt.ArrayLike, radius: float) -> Ball:
        """A ball from a centre and a radius, validated.

        Raises:
            InvalidInputError: A centre that is not a finite 3-vector or a
                radius that is not finite and positive.
        """
        c = np.asarray(center, dtype=float).reshape(-1)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise InvalidInputError(
                "ball.center", center, "expected a finite (3,) vector"
            )
        r = float(radius)
        if not (math.isfinite(r) and r > 0.0):
            raise InvalidInputError(
                "ball.radius", radius, "must be finite and > 0 [m]"
            )
        c.setflags(write=False)
        return cls(c, r)

    @property
    def volume(self) -> float:
        """:math:`\\frac43 \\pi R^3` [m^3]."""
        return 4.0 * math.pi * self.radius**3 / 3.0

    def support(self, directions: np.ndarray) -> np.ndarray:
        """:math:`h(d) = c_0^T d + R \\|d\\|` [m] for rows ``d``."""
        d = np.atleast_2d(directions)
        return d @ self.center + self.radius * np.linalg.norm(d, axis=1)


def _triple(w: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """:math:`w^T (u \times v)` over the last axis (broadcasting)."""
    return (
        w[..., 0] * (u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1])
        + w[..., 1] * (u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2])
        + w[..., 2] * (u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0])
    )


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Dot products over the last axis (broadcasting)."""
    return (
        u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1] + u[..., 2] * v[..., 2]
    )


def ball_deficits(
    triangles: np.ndarray,
    normals: np.ndarray,
    offsets: np.ndarray,
    ball: Ball,
) -> np.ndarray:
    """Volume of each boundary cone outside the ball, for triangles.

    For a triangle :math:`t` of the boundary of a polytope :math:`X`,
    oriented counter-clockwise seen from outside on the plane
    :math:`n^T c = o`:

    .. math::

        \\delta_t = V_s(\\operatorname{cone}(c_0, t))
                  - V_s(\\operatorname{cone}(c_0, t) \\cap B)
                  = \\frac{h}{3}\\bigl(S(t) - S(t \\cap D)\\bigr)
                  - \\frac{R^3}{3}
                    \\bigl(\\Omega(t) - \\Omega(t \\cap D)\\bigr),

    signed like :math:`h = o - n^T c_0` (see the module docstring), so
    that :math:`V(X \\cap B) = V(X) - \\sum_t \\delta_t` over a closed
    surface. It is zero (exactly) for a triangle inside the ball.

    Args:
        triangles: Vertices [m], shape ``(T, 3, 3)``, on their planes.
        normals: Unit outward normals of their planes, shape ``(T, 3)``.
        offsets: Plane offsets :math:`o` [m], shape ``(T,)``.
        ball: The ball.

    Returns:
        :math:`\\delta_t` [m^3], shape ``(T,)``.
    """
    T = triangles.shape[0]
    out = np.zeros(T)
    if T == 0:
        return out
    R = float(ball.radius)
    rel = triangles - ball.center
    outside = (np.einsum("kvx,kvx->kv", rel, rel) > R * R).any(axis=1)
    k = np.flatnonzero(outside)
    if k.size == 0:
        return out
    # Components, each of shape (q, 3): one column per triangle vertex.
    x, y, z = rel[k].transpose(2, 0, 1)
    n = normals[k]
    h = offsets[k] - n @ ball.center
    length = np.sqrt(x * x + y * y + z * z)
    # Products of consecutive vertices (i, i + 1).
    x1, y1, z1 = x[:, _NEXT], y[:, _NEXT], z[:, _NEXT]
    triple = (
        x[:, 0] * (y[:, 1] * z[:, 2] - z[:, 1] * y[:, 2])
        + y[:, 0] * (z[:, 1] * x[:, 2] - x[:, 1] * z[:, 2])
        + z[:, 0] * (x[:, 1] * y[:, 2] - y[:, 1] * x[:, 2])
    )
    dots = x * x1 + y * y1 + z * z1  # a.b, b.c, c.a
    la, lb, lc = length.T
    # Van Oosterom-Strackee: the solid angle of the whole triangle.
    omega_t = 2.0 * np.arctan2(
        triple,
        la * lb * lc + dots[:, 0] * lc + dots[:, 2] * lb + dots[:, 1] * la,
    )
    cone = (R**3 / 3.0) * omega_t  # triangles whose plane misses B
    cut = np.flatnonzero(np.abs(h) < R)
    if cut.size:
        cone[cut] = _cut_cones((x[cut], y[cut], z[cut]), n[cut], h[cut], R)
    out[k] = triple / 6.0 - cone
    return out


def _cut_cones(
    rel: tuple[np.ndarray, np.ndarray, np.ndarray],
    n: np.ndarray,
    h: np.ndarray,
    R: float,
) -> np.ndarray:
    """:math:`V_s(\\operatorname{cone}(c_0, t) \\cap B)` for planes cutting B.

    Args:
        rel: Components of the vertices relative to the centre [m], three
            arrays ``(q, 3)`` (one column per vertex).
        n: Unit normals, ``(q, 3)``.
        h: Signed distances of the centre below the planes [m], ``(q,)``,
            with :math:`|h| < R`.
        R: Radius [m].

    Returns:
        Signed volumes [m^3], ``(q,)``.
    """
    habs = np.abs(h)[:, None]  # (q, 1), broadcast over the 3 edges
    h2 = habs * habs
    rho2 = R * R - h2
    nx, ny, nz = n[:, 0:1], n[:, 1:2], n[:, 2:3]
    # Vertices seen from the foot of the centre on the plane.
    X = (
        rel[0] - h[:, None] * nx,
        rel[1] - h[:, None] * ny,
        rel[2] - h[:, None] * nz,
    )
    Y = tuple(v[:, _NEXT] for v in X)
    D = tuple(b - a for a, b in zip(X, Y, strict=True))

    def dot(
        u: tuple[np.ndarray, ...], v: tuple[np.ndarray, ...]
    ) -> np.ndarray:
        return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]

    def det(
        u: tuple[np.ndarray, ...], v: tuple[np.ndarray, ...]
    ) -> np.ndarray:
        # n^T (u x v)
        return (
            nx * (u[1] * v[2] - u[2] * v[1])
            + ny * (u[2] * v[0] - u[0] * v[2])
            + nz * (u[0] * v[1] - u[1] * v[0])
        )

    a2 = dot(D, D)
    a1 = dot(X, D)
    a0 = dot(X, X) - rho2
    disc = a1 * a1 - a2 * a0
    crosses = (disc > 0.0) & (a2 > 0.0)
    root = np.sqrt(np.where(crosses, disc, 0.0))
    safe = np.where(a2 > 0.0, a2, 1.0)
    # Parameters of the edge's entry into and exit from the disc; an edge
    # outside it is one arc (s1 = s2 = 1).
    s1 = np.where(crosses, (-a1 - root) / safe, 1.0)
    s1 = np.minimum(np.maximum(s1, 0.0), 1.0)
    s2 = np.where(crosses, (-a1 + root) / safe, 1.0)
    s2 = np.minimum(np.maximum(s2, s1), 1.0)
    Q1 = tuple(a + s1 * d for a, d in zip(X, D, strict=True))
    Q2 = tuple(a + s2 * d for a, d in zip(X, D, strict=True))

    def solid(
        U: tuple[np.ndarray, ...], V: tuple[np.ndarray, ...]
    ) -> np.ndarray:
        # Solid angle of the triangle (foot, U, V) seen from the centre,
        # Van Oosterom-Strackee divided by |h| (continuous at h = 0).
        lu = np.sqrt(h2 + dot(U, U))
        lv = np.sqrt(h2 + dot(V, V))
        return 2.0 * np.arctan2(
            det(U, V), lu * lv + h2 + dot(U, V) + habs * (lu + lv)
        )

    theta = np.arctan2(det(X, Q1), dot(X, Q1)) + np.arctan2(
        det(Q2, Y), dot(Q2, Y)
    )  # arcs outside the disc
    chord = det(Q1, Q2)  # twice the area of the part inside the disc
    area = 0.5 * (rho2 * theta + chord).sum(axis=1)
    omega_in = (theta * (1.0 - habs / R) + solid(Q1, Q2)).sum(axis=1)
    omega_all = solid(X, Y).sum(axis=1)
    sign = np.where(h >= 0.0, 1.0, -1.0)
    return h * area / 3.0 + (R**3 / 3.0) * sign * (omega_all - omega_in)


def clipped_volume(polytope: Polyhedron, ball: Ball) -> float:
    """:math:`V(X \\cap B)` [m^3] of a polytope, exactly.

    The hull of the vertices (qhull's triangles, each on its own plane)
    and :func:`ball_deficits`. Meant for tests and checks: the engine keeps
    the deficits of its own triangulations.

    Args:
        polytope: A 3D polytope.
        ball: The ball.

    Returns:
        The volume.
    """
    V = np.asarray(polytope.vertices)
    center = V.mean(axis=0)
    hull = ConvexHull(V - center)
    triangles = V[hull.simplices]
    normals = hull.equations[:, :3]
    edge1 = triangles[:, 1] - triangles[:, 0]
    edge2 = triangles[:, 2] - triangles[:, 0]
    flip = _triple(normals, edge1, edge2) < 0.0
    triangles[flip] = triangles[flip][:, [0, 2, 1]]
    offsets = -hull.equations[:, 3] + normals @ center
    deficit = ball_deficits(triangles, normals, offsets, ball)
    return float(hull.volume - deficit.sum())


def cap_volumes_bound(planes: np.ndarray, ball: Ball) -> np.ndarray:
    """:math:`V(B \\cap \\{n^T c \\ge o\\})` [m^3] for rows :math:`(n, -o)`.

    The spherical cap :math:`\\pi s^2 (3R - s)/3` of height
    :math:`s = \\min(\\max(R - (o - n^T c_0), 0), 2R)`: an upper bound of
    the part of an uncertainty volume inside the ball.

    Args:
        planes: Rows :math:`(n, -o)`, unit :math:`n`, shape ``(q, 4)``.
        ball: The ball.

    Returns:
        Volumes, shape ``(q,)``.
    """
    R = float(ball.radius)
    distance = -planes[:, 3] - planes[:, :3] @ ball.center
    s = np.clip(R - distance, 0.0, 2.0 * R)
    return math.pi * s * s * (3.0 * R - s) / 3.0


def sphere_fraction(
    polytope: Polyhedron, ball: Ball, samples: int = 4096
) -> float:
    """Share of the sphere's area inside a polytope (estimate) [-].

    The share of ``samples`` Fibonacci points of the sphere that the
    polytope contains: it sizes the ball polytopes
    (:func:`ball_points_for`), not a certificate.
    """
    points = ball.center + ball.radius * sphere_points(samples)
    return float(np.mean(polytope.contains(points, tol=0.0)))


def ball_points_for(gap: float, fraction: float, ball: Ball) -> int:
    """Number :math:`M` of ball directions for a volume gap [m^3].

    :math:`M = C \\varphi V(B) / \\text{gap}`, with :math:`C` =
    :data:`BALL_GAP_CONSTANT` and :math:`\\varphi` the share of the
    sphere inside the region (where the ball polytopes cut it), clamped to
    [:data:`MIN_BALL_POINTS`, :data:`MAX_BALL_POINTS`].

    Args:
        gap: Volume the ball polytopes may add to the gap [m^3].
        fraction: :math:`\\varphi` [-] (:func:`sphere_fraction`).
        ball: The ball.

    Returns:
        :math:`M`.
    """
    if not gap > 0.0:
        return MAX_BALL_POINTS
    wanted = BALL_GAP_CONSTANT * max(fraction, 0.0) * ball.volume / gap
    return int(min(max(math.ceil(wanted), MIN_BALL_POINTS), MAX_BALL_POINTS))


class ClippedPolytopes(NamedTuple):
    """The certified pair of :func:`clip_to_ball`.

    Attributes:
        inner: A polytope between :math:`P_\\text{in} \\cap K_M` and
            :math:`P_\\text{in} \\cap B` (the inner polytope itself when it
            lies in the ball).
        outer: :math:`P_\\text{out} \\cap T_M` (the outer polytope itself
            when it lies in the ball).
        directions: :math:`M`, the number of ball directions (0 when
            neither polytope reaches out of the ball) [-].
    """

    inner: Polyhedron
    outer: Polyhedron
    directions: int


class _SpherePolytopes(NamedTuple):
    """:math:`K_M` and :math:`T_M` of the unit sphere at the origin.

    Attributes:
        points: The directions :math:`u_i`, shape ``(M, 3)``.
        tree: A k-d tree of ``points``.
        planes: Planes :math:`(n, -o)` of the triangles of :math:`K_M`,
            shape ``(F, 4)``.
        around: The triangles around each direction, as ``(start,
            triangles)``: those of direction ``i`` are
            ``triangles[start[i]:start[i + 1]]``.
        corners: Vertices of :math:`T_M`, one per triangle (the point on
            its three tangent planes), shape ``(F, 3)``.
        reach: :math:`\\max \\|x\\|` over the corners [-]: :math:`T_M` lies
            in the ball of this radius.
        edges: Edges of :math:`K_M` (rows of ``points``), ``(E, 2)``.
        duals: The two triangles on each edge: the edge of :math:`T_M`
            dual to it joins their corners, ``(E, 2)``.
        inner_volume: :math:`V(K_M)` [-].
    """

    points: np.ndarray
    tree: cKDTree
    planes: np.ndarray
    around: tuple[np.ndarray, np.ndarray]
    corners: np.ndarray
    reach: float
    edges: np.ndarray
    duals: np.ndarray
    inner_volume: float


#: Ratio between consecutive numbers of directions [-]: a request is
#: rounded up to the next power of this ratio so that the (cached) sphere
#: polytopes are shared between requests of similar sizes.
_DIRECTION_STEP = 2.0**0.25


def _directions(count: int) -> int:
    """``count`` rounded up to the grid of :data:`_DIRECTION_STEP`."""
    k = math.ceil(math.log(max(count, 4)) / math.log(_DIRECTION_STEP) - 1e-9)
    return int(min(round(_DIRECTION_STEP**k), MAX_BALL_POINTS))


@functools.lru_cache(maxsize=8)
def _sphere_polytopes(count: int) -> _SpherePolytopes:
    """:math:`K_M`, :math:`T_M` of the unit sphere (cached per ``count``).

    Raises:
        GeometryError: qhull fails on the sphere's points.
    """
    U = sphere_points(count)
    try:
        hull = ConvexHull(U)
    except QhullError as exn:  # pragma: no cover - points in general
        raise GeometryError(f"qhull failed on the sphere: {exn}") from exn
    triangles = hull.simplices.astype(np.int64)
    # The corner of T on the tangent planes of a triangle's vertices:
    # u_i^T x = 1 for its three directions.
    corners = np.linalg.solve(
        U[triangles], np.ones((triangles.shape[0], 3, 1))
    )[..., 0]
    # Edge opposite vertex j of triangle s, shared with neighbour j.
    F = triangles.shape[0]
    s = np.repeat(np.arange(F), 3)
    j = np.tile(np.arange(3), F)
    other = hull.neighbors.astype(np.int64).reshape(-1)
    keep = s < other
    s, j, other = s[keep], j[keep], other[keep]
    edges = np.column_stack(
        [triangles[s, (j + 1) % 3], triangles[s, (j + 2) % 3]]
    )
    duals = np.column_stack([s, other])
    planes = hull.equations.copy()
    for array in (U, planes, corners, edges, duals):
        array.setflags(write=False)
    order = np.argsort(triangles.reshape(-1), kind="stable")
    start = np.searchsorted(triangles.reshape(-1)[order], np.arange(count + 1))
    around = (start, order // 3)
    for array in around:
        array.setflags(write=False)
    return _SpherePolytopes(
        points=U,
        tree=cKDTree(U),
        planes=planes,
        around=around,
        corners=corners,
        reach=float(np.max(np.linalg.norm(corners, axis=1))),
        edges=edges,
        duals=duals,
        inner_volume=float(hull.volume),
    )


@functools.lru_cache(maxsize=8)
def _outer_volume(count: int) -> float:
    """:math:`V(T_M)` of the unit sphere [-] (hull of its corners)."""
    return float(ConvexHull(_sphere_polytopes(count).corners).volume)


def _clip_segments(
    starts: np.ndarray,
    ends: np.ndarray,
    normals: np.ndarray,
    offsets: np.ndarray,
    eps: float,
    pairs: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """The parts of segments inside half-spaces (Cyrus-Beck).

    Along :math:`a + t (b - a)`, each plane bounds :math:`t` from above
    (the segment leaves) or from below (it enters); the part inside is
    :math:`[t_0, t_1] \\cap [0, 1]`. Only a plane with an end of the
    segment beyond it (or within ``eps``) can bound :math:`t` within
    :math:`[0, 1]`: those (segment, plane) pairs are found with one dense
    product per chunk of about :math:`2^{19}` pairs, and only they are
    computed. Every segment is clipped by every plane of ``normals`` and
    by the planes ``pairs`` lists for it.

    Args:
        starts: Segment starts :math:`a` [m], shape ``(E, 3)``.
        ends: Segment ends :math:`b` [m], shape ``(E, 3)``.
        normals: Unit normals of the planes for all segments, ``(m, 3)``.
        offsets: Their offsets [m], shape ``(m,)``.
        eps: A point within ``eps`` [m] of a plane is on it.
        pairs: ``(segment, normal, offset)`` rows of planes for one
            segment each, shapes ``(p,)``, ``(p, 3)``, ``(p,)``.

    Returns:
        The end points of the non-empty parts [m], shape ``(2 k, 3)``.
    """
    E = starts.shape[0]
    if E == 0:
        return np.zeros((0, 3))
    t0, t1 = np.zeros(E), np.ones(E)
    dead = np.zeros(E, dtype=bool)

    def bound(segment: np.ndarray, sa: np.ndarray, sb: np.ndarray) -> None:
        slope = sb - sa
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -sa / slope
        leaving, entering = slope > 0.0, slope < 0.0
        np.minimum.at(t1, segment[leaving], t[leaving])
        np.maximum.at(t0, segment[entering], t[entering])
        dead[segment[(slope == 0.0) & (sa > eps)]] = True

    chunk = max(1, (1 << 19) // max(normals.shape[0], 1))
    for first in range(0, E if normals.shape[0] else 0, chunk):
        sa = starts[first : first + chunk] @ normals.T - offsets
        sb = ends[first : first + chunk] @ normals.T - offsets
        row, col = np.nonzero(np.maximum(sa, sb) > -eps)
        bound(row + first, sa[row, col], sb[row, col])
    if pairs is not None and pairs[0].size:
        segment, n, o = pairs
        bound(
            segment, _dot(starts[segment], n) - o, _dot(ends[segment], n) - o
        )
    keep = (t0 <= t1) & ~dead
    t0, t1 = np.clip(t0[keep], 0.0, 1.0), np.clip(t1[keep], 0.0, 1.0)
    a = starts[keep]
    step = ends[keep] - a
    return np.vstack([a + t0[:, None] * step, a + t1[:, None] * step])


def _near_directions(
    tree: cKDTree, queries: np.ndarray, chords: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """All (query, direction) pairs closer than each query's chord.

    k nearest neighbours with an upper bound (arrays, no Python lists),
    doubling k for the queries whose k-th neighbour is still inside.

    Args:
        tree: k-d tree of unit directions.
        queries: Unit vectors, shape ``(q, 3)``.
        chords: Euclidean radii, shape ``(q,)``.

    Returns:
        ``(query, direction)`` index arrays.
    """
    n = tree.n
    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    pending = np.arange(queries.shape[0])
    k = 16
    while pending.size:
        k = min(k, n)
        distance, index = tree.query(
            queries[pending],
            k=k,
            distance_upper_bound=float(np.max(chords[pending])),
        )
        distance = distance.reshape(pending.size, k)
        index = index.reshape(pending.size, k)
        inside = distance <= chords[pending, None]
        full = inside[:, -1] & (k < n)
        done = ~full
        r, c = np.nonzero(inside[done])
        rows.append(pending[done][r])
        cols.append(index[done][r, c])
        pending = pending[full]
        k *= 4
    if not rows:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(rows), np.concatenate(cols).astype(np.int64)


def _tangent_pairs(
    starts: np.ndarray,
    ends: np.ndarray,
    directions: np.ndarray,
    ball: Ball,
    eps: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The tangent planes that can bound each segment, from a k-d tree.

    :math:`u^T (x - c_0)` is affine along a segment, so a tangent plane
    :math:`u^T (x - c_0) \\le R` can bound it only if an end :math:`e` is
    beyond it (within ``eps``): the angle between :math:`u` and
    :math:`e - c_0` is below :math:`\\arccos(R / \\|e - c_0\\|)`, which only
    ends outside the ball have. One k-d tree query per such end.

    Returns:
        ``(segment, normal, offset)`` rows for :func:`_clip_segments`.
    """
    c0, R = np.asarray(ball.center), float(ball.radius)
    ends_all = np.vstack([starts, ends]) - c0
    length = np.sqrt(_dot(ends_all, ends_all))
    far = np.flatnonzero(length > R - eps)
    if far.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, np.zeros((0, 3)), np.zeros(0)
    cosine = np.minimum((R - eps) / length[far], 1.0)
    chord = np.sqrt(np.maximum(2.0 - 2.0 * cosine, 0.0)) * (1.0 + 1e-9)
    query, index = _near_directions(
        cKDTree(directions), ends_all[far] / length[far, None], chord + 1e-12
    )
    segment = far[query] % starts.shape[0]
    u = directions[index]
    return segment, u, u @ c0 + R


def _clip_to_sphere(
    starts: np.ndarray, ends: np.ndarray, ball: Ball
) -> np.ndarray:
    """The parts of segments inside the ball, exactly.

    :math:`\\|a + t (b - a) - c_0\\|^2 \\le R^2` on an interval of
    :math:`t`, cut to :math:`[0, 1]`.

    Returns:
        The end points of the non-empty parts [m], shape ``(2 k, 3)``.
    """
    a = starts - ball.center
    d = ends - starts
    A = _dot(d, d)
    B = _dot(a, d)
    C = _dot(a, a) - ball.radius**2
    disc = B * B - A * C
    keep = (disc >= 0.0) & (A > 0.0)
    root = np.sqrt(disc[keep])
    t0 = np.clip((-B[keep] - root) / A[keep], 0.0, 1.0)
    t1 = np.clip((-B[keep] + root) / A[keep], 0.0, 1.0)
    inside = t0 < t1
    a, d = starts[keep][inside], d[keep][inside]
    return np.vstack([a + t0[inside, None] * d, a + t1[inside, None] * d])


def _hull_of(
    points: np.ndarray, tol: float, *, edges: bool = False
) -> tuple[MergedHull, np.ndarray]:
    """The hull of ``points`` (qhull), coplanar triangles merged.

    Returns:
        The merged hull and, with ``edges``, the edges of qhull's
        triangulation [m], shape ``(e, 2, 3)`` (diagonals of merged facets
        included; else an empty array).

    Raises:
        EmptyRegionError: Fewer than four points or a flat set.
    """
    # Clipped edges share their end points: one copy of each (qhull is
    # several times slower on repeated points).
    scale = max(tol, 1e-300)
    _, first = np.unique(
        np.round(points / scale).astype(np.int64), axis=0, return_index=True
    )
    points = points[np.sort(first)]
    if points.shape[0] < 4:
        raise EmptyRegionError(
            f"the region cut by the CoM ball has {points.shape[0]} vertices"
        )
    center = points.mean(axis=0)
    try:
        hull = ConvexHull(points - center)
    except QhullError as exn:
        raise EmptyRegionError(
            f"the region cut by the CoM ball is flat or empty: {exn}"
        ) from exn
    merged = merge_coplanar_triangles(hull, center, tol)
    if not edges:
        return merged, np.zeros((0, 2, 3))
    tri = hull.simplices
    pairs = np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    pairs = np.unique(np.sort(pairs, axis=1), axis=0)
    return merged, points[pairs]


def _in_ball(points: np.ndarray, ball: Ball, eps: float) -> np.ndarray:
    """Mask of the points within ``eps`` [m] of the ball."""
    rel = points - ball.center
    return _dot(rel, rel) <= (ball.radius + eps) ** 2


def _cutting_directions(
    vertices: np.ndarray, sphere: _SpherePolytopes, ball: Ball, eps: float
) -> np.ndarray:
    """Which tangent planes of the ball cut a polytope, as a mask.

    The tangent plane at :math:`u` cuts the polytope iff a vertex is
    beyond it: :math:`u^T (v - c_0) > R`, i.e. the angle between
    :math:`u` and :math:`v - c_0` is below
    :math:`\\arccos(R / \\|v - c_0\\|)`, which only vertices outside the
    ball have. One k-d tree query per such vertex.

    Args:
        vertices: The polytope's vertices [m], shape ``(k, 3)``.
        sphere: The directions.
        ball: The ball.
        eps: Distance [m] within which a vertex is on a plane.

    Returns:
        Boolean mask over the directions.
    """
    rel = vertices - ball.center
    length = np.sqrt(_dot(rel, rel))
    far = length > ball.radius + eps
    cuts = np.zeros(sphere.points.shape[0], dtype=bool)
    if not far.any():
        return cuts
    cosine = (ball.radius + eps) / length[far]
    # Chord of the angle, slightly widened: the test below is exact.
    chord = np.sqrt(np.maximum(2.0 - 2.0 * cosine, 0.0)) * (1.0 + 1e-9)
    query, index = _near_directions(
        sphere.tree, rel[far] / length[far, None], chord
    )
    owner = np.flatnonzero(far)[query]
    beyond = _dot(sphere.points[index], rel[owner]) > ball.radius + eps
    cuts[index[beyond]] = True
    return cuts


def _inside(
    points: np.ndarray, normals: np.ndarray, offsets: np.ndarray, eps: float
) -> np.ndarray:
    """Mask of the points within ``eps`` of every half-space (chunked)."""
    out = np.zeros(points.shape[0], dtype=bool)
    chunk = max(1, (1 << 19) // max(normals.shape[0], 1))
    for first in range(0, points.shape[0], chunk):
        block = points[first : first + chunk] @ normals.T - offsets
        out[first : first + chunk] = np.all(block <= eps, axis=1)
    return out


#: Tolerance of the final consistency checks of the cut polytopes,
#: relative to the ball's radius [-]: the engine's own checks allow
#: 1e-6 m (``support_tol``). The constructions use the tighter ``tol`` of
#: :func:`clip_to_ball`; on axis-aligned stances their vertices (from
#: nearly parallel planes) came out about 1e-9 m beyond a plane.
CHECK_RTOL = 1e-6


def _check_limit(eps: float, ball: Ball) -> float:
    """The largest violation the final checks accept [m]."""
    return max(eps, CHECK_RTOL * float(ball.radius))


#: Directions of the coarse ball polytope that first trims the outer
#: approximation (see :func:`_clip_outer`) [-].
_COARSE_DIRECTIONS = 256


class _Cut(NamedTuple):
    """A polytope cut by tangent planes, with what the next cut needs."""

    polytope: Polyhedron
    edges: np.ndarray  # (e, 2, 3) [m]
    cuts: np.ndarray  # mask of the directions whose tangent plane cut it


def _cut_by_tangents(
    polytope: Polyhedron,
    edges: np.ndarray,
    ball: Ball,
    sphere: _SpherePolytopes,
    eps: float,
) -> _Cut:
    """:math:`X \\cap T_M`, exactly, for a polytope :math:`X`.

    See :func:`clip_to_ball`.

    Raises:
        GeometryError: A vertex violates a plane.
        EmptyRegionError: qhull fails on the vertices.
    """
    c0, R = np.asarray(ball.center), float(ball.radius)
    U = sphere.points
    normals, offsets = polytope.A, polytope.b
    # Planes of X that can cut T_M (T_M is in the ball of radius reach R);
    # tangent planes of the ball among them are handled locally.
    height = offsets - normals @ c0
    near = height < sphere.reach * R + eps
    tangent = near & (np.abs(height - R) <= eps)
    other = near & ~tangent
    cuts = _cutting_directions(polytope.vertices, sphere, ball, eps)
    if not near.any():  # T_M inside X
        corners = c0 + R * sphere.corners
        return _Cut(
            Polyhedron.with_volume(
                U, U @ c0 + R, corners, _outer_volume(U.shape[0]) * R**3
            ),
            corners[sphere.duals],
            np.ones(U.shape[0], dtype=bool),
        )
    if not cuts.any():  # X inside T_M
        return _Cut(polytope, edges, cuts)
    J = np.flatnonzero(cuts)
    # Vertices on edges of T_M (between two planes of J) and on edges of X
    # that leave the ball (those inside it are inside T_M).
    dual = cuts[sphere.edges].all(axis=1)
    ends = c0 + R * sphere.corners[sphere.duals[dual]]
    pairs = None
    if tangent.any():
        pairs = _tangent_pairs(
            ends[:, 0], ends[:, 1], normals[tangent], ball, eps
        )
    leaving = ~(
        _in_ball(edges[:, 0], ball, eps) & _in_ball(edges[:, 1], ball, eps)
    )
    starts, stops = edges[leaving, 0], edges[leaving, 1]
    empty = np.zeros((0, 3))
    candidates = np.vstack(
        [
            _clip_segments(
                ends[:, 0],
                ends[:, 1],
                normals[other],
                offsets[other],
                eps,
                pairs,
            ),
            _clip_segments(
                starts,
                stops,
                empty,
                np.zeros(0),
                eps,
                _tangent_pairs(starts, stops, U[J], ball, eps),
            ),
            edges[~leaving].reshape(-1, 3),
        ]
    )
    merged, hull_edges = _hull_of(candidates, eps, edges=True)
    vertices = merged.vertices
    # Incidences and checks: the planes of X, and the tangent planes of
    # each vertex's nearest directions (the largest u^T (v - c0) over all
    # directions is the nearest one's, so a vertex beyond or on a tangent
    # plane has it among its nearest).
    heights = vertices @ normals.T - offsets
    rel = vertices - c0
    unit = rel / np.maximum(np.sqrt(_dot(rel, rel)), 1e-300)[:, None]
    _, nearest = sphere.tree.query(unit, k=_NEAREST)
    reach = np.einsum("kx,kjx->kj", rel, U[nearest]) - R
    excess = max(float(np.max(heights)), float(np.max(reach)))
    if excess > _check_limit(eps, ball):
        raise GeometryError(
            "a vertex of the outer approximation cut by the ball violates "
            f"a plane by {excess:.3g} m"
        )
    own = (np.abs(heights) <= eps).sum(axis=0) >= 3
    touched = np.bincount(nearest[np.abs(reach) <= eps], minlength=U.shape[0])
    planes = np.flatnonzero(touched >= 3)
    result = Polyhedron.with_volume(
        np.vstack([normals[own], U[planes]]),
        np.concatenate([offsets[own], U[planes] @ c0 + R]),
        vertices,
        merged.volume,
    )
    return _Cut(result, hull_edges, cuts)


def _clip_to_inscribed(
    starts: np.ndarray,
    ends: np.ndarray,
    ball: Ball,
    sphere: _SpherePolytopes,
    eps: float,
) -> np.ndarray:
    """The parts of segments inside the ball's inner polytope :math:`K_M`.

    The part inside the ball is found exactly (:func:`_clip_to_sphere`);
    its ends are then clipped by the planes of the triangles of
    :math:`K_M` around the directions of those ends (the triangles of
    their four nearest directions), where :math:`K_M` and the sphere part.

    Returns:
        The end points of the non-empty parts [m], shape ``(2 k, 3)``.
    """
    inside = _clip_to_sphere(starts, ends, ball)
    k = inside.shape[0] // 2
    if k == 0:
        return inside
    a, b = inside[:k], inside[k:]
    c0, R = np.asarray(ball.center), float(ball.radius)
    both = np.vstack([a, b]) - c0
    unit = both / np.maximum(np.sqrt(_dot(both, both)), 1e-300)[:, None]
    _, nearest = sphere.tree.query(unit, k=min(4, sphere.points.shape[0]))
    start, members = sphere.around
    rows, tris = [], []
    for j in range(nearest.shape[1]):
        vertex = nearest[:, j]
        count = start[vertex + 1] - start[vertex]
        owner = np.repeat(np.arange(both.shape[0]), count)
        first = np.repeat(start[vertex] - np.cumsum(count) + count, count)
        rows.append(owner % k)
        tris.append(members[first + np.arange(first.size)])
    code = np.unique(
        np.concatenate(rows) * sphere.planes.shape[0] + np.concatenate(tris)
    )
    segment, tri = np.divmod(code, sphere.planes.shape[0])
    n = sphere.planes[tri, :3]
    offset = n @ c0 - R * sphere.planes[tri, 3]
    return _clip_segments(
        a, b, np.zeros((0, 3)), np.zeros(0), eps, (segment, n, offset)
    )


def _triangle_planes(
    triangles: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Unit outward normals and offsets [m] of counter-clockwise triangles.

    The offset is the largest height of the three vertices, so that the
    plane has the triangle beneath it.
    """
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    u, v = b - a, c - a
    normals = np.column_stack(
        [
            u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1],
            u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2],
            u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0],
        ]
    )
    normals /= np.sqrt(_dot(normals, normals))[:, None]
    offsets = np.einsum("kvx,kx->kv", triangles, normals).max(axis=1)
    return normals, offsets


def _clip_inner(
    inner: Polyhedron,
    inner_triangles: np.ndarray,
    ball: Ball,
    sphere: _SpherePolytopes,
    candidates_mask: np.ndarray,
    eps: float,
) -> Polyhedron:
    """The inner result of :func:`clip_to_ball` (see there).

    The candidate points are found with the planes of the triangles
    (independent of how the facets were merged, so that the result scales
    with the stance) and checked against the facets of ``inner``, which
    contain :math:`\\operatorname{conv}\\{c^*_k\\}`.

    Args:
        inner: :math:`P_\\text{in}`.
        inner_triangles: Its surface [m], ``(t, 3, 3)``.
        ball: The ball.
        sphere: The directions.
        candidates_mask: Directions whose sphere point may be in
            :math:`P_\\text{in}` (a superset).
        eps: Tolerance [m].

    Raises:
        EmptyRegionError: The result has no interior.
        GeometryError: A vertex fails its checks.
    """
    c0, R = np.asarray(ball.center), float(ball.radius)
    normals, offsets = _triangle_planes(inner_triangles)
    points = c0 + R * sphere.points
    inside = np.zeros(points.shape[0], dtype=bool)
    index = np.flatnonzero(candidates_mask)
    inside[index] = _inside(points[index], normals, offsets, eps)
    if inside.all():  # the ball's inner polytope lies in P_in
        K = sphere.planes[:, :3]
        return Polyhedron.with_volume(
            K,
            K @ c0 - R * sphere.planes[:, 3],
            points,
            sphere.inner_volume * R**3,
        )
    # The vertices of P_in cap K_M: points of K in P_in, edges of K near
    # the region clipped by P_in (an edge may cross it with both ends
    # outside), edges of P_in clipped by K; and the vertices of P_in in
    # the ball (between K and the sphere, still in P).
    near = candidates_mask[sphere.edges].any(axis=1)
    ends = points[sphere.edges[near]]
    edges = np.concatenate(
        [inner_triangles[:, [0, 1]], inner_triangles[:, [1, 2]]]
        + [inner_triangles[:, [2, 0]]]
    )
    vertices = inner_triangles.reshape(-1, 3)
    candidates = np.vstack(
        [
            points[inside],
            _clip_segments(ends[:, 0], ends[:, 1], normals, offsets, eps),
            _clip_to_inscribed(edges[:, 0], edges[:, 1], ball, sphere, eps),
            vertices[_in_ball(vertices, ball, eps)],
        ]
    )
    excess = float(np.max(candidates @ inner.A.T - inner.b, initial=-np.inf))
    limit = _check_limit(eps, ball)
    if excess > limit or not np.all(_in_ball(candidates, ball, limit)):
        raise GeometryError(
            "a vertex of the inner approximation cut by the ball is "
            f"outside it by {excess:.3g} m or outside the ball"
        )
    merged, _ = _hull_of(candidates, eps)
    return Polyhedron.with_volume(
        merged.normals, merged.offsets, merged.vertices, merged.volume
    )


def clip_to_ball(
    inner: Polyhedron,
    inner_triangles: np.ndarray,
    outer: Polyhedron,
    outer_edges: np.ndarray,
    ball: Ball,
    directions: int,
    *,
    tol: float = 1e-9,
) -> ClippedPolytopes:
    """The certified pair cut by the ball polytopes.

    With :math:`u_1, \\dots, u_M` Fibonacci directions
    (:func:`~robust_region.accelerations.sphere_points`),
    :math:`K_M = \\operatorname{conv}\\{c_0 + R u_i\\} \\subseteq B` and
    :math:`T_M = \\bigcap_i \\{u_i^T c \\le u_i^T c_0 + R\\} \\supseteq B`:

    * the **outer** result is :math:`P_\\text{out} \\cap T_{256} \\cap
      T_M` (the coarse level, for :math:`M > 512` only, first trims what
      lies far outside the ball, so that few tangent planes of
      :math:`T_M` meet what is left). At each level only the tangent
      planes that cut the current polytope :math:`X` matter (set
      :math:`J`, from a k-d tree), and every new vertex lies on an edge of
      :math:`X` leaving the ball or on an edge of :math:`T` between two
      planes of :math:`J`: the vertices are the end points of those edges
      clipped by the other polytope (Cyrus-Beck), hulled. The
      H-representation is made of the planes of ``outer`` and tangent
      planes with three vertices or more on them, each of which holds on
      the region;
    * the **inner** result is
      :math:`\\operatorname{conv}((P_\\text{in} \\cap K_M) \\cup V_B)`,
      :math:`V_B` the vertices of :math:`P_\\text{in}` in the ball: the hull
      of the points of :math:`K_M` in :math:`P_\\text{in}`, of the edges of
      :math:`K_M` near the region clipped by :math:`P_\\text{in}`, of the
      edges of :math:`P_\\text{in}` clipped by :math:`K_M` and of
      :math:`V_B` (every vertex of :math:`P_\\text{in} \\cap K_M` is on an
      edge of one of them). Each point is in :math:`P_\\text{in} \\cap B`,
      hence so is the hull; it does not depend on how
      :math:`P_\\text{in}` is triangulated.

    A polytope within the ball is returned unchanged. Checked: every
    inner vertex satisfies the facets of ``inner`` and lies in the ball,
    and every outer vertex satisfies the planes of ``outer`` and the
    tangent plane of its nearest direction (the one it is the most beyond
    of all), within ``tol`` times the radius.

    Args:
        inner: Inner approximation :math:`P_\\text{in}` (its vertices
            certified points of :math:`Q`).
        inner_triangles: Its surface [m], ``(t, 3, 3)``, counter-clockwise
            seen from outside (the candidate points are found with the
            planes of the triangles).
        outer: Outer approximation :math:`P_\\text{out} \\supseteq P`.
        outer_edges: Its edges [m], shape ``(e, 2, 3)``.
        ball: The ball :math:`B`.
        directions: :math:`M` requested (rounded up to a grid of ratio
            :math:`2^{1/4}` so that the sphere's triangulation is cached).
        tol: Relative tolerance of the checks [-].

    Returns:
        The pair and :math:`M`.

    Raises:
        EmptyRegionError: The inner result has no interior.
        GeometryError: qhull fails or a check fails.
    """
    eps = tol * float(ball.radius)
    if bool(np.all(_in_ball(outer.vertices, ball, eps))):
        return ClippedPolytopes(inner, outer, 0)  # P_in is in P_out
    M = _directions(directions)
    sphere = _sphere_polytopes(M)
    cut = _Cut(outer, outer_edges, np.zeros(0, dtype=bool))
    height = outer.b - outer.A @ ball.center
    if M > 2 * _COARSE_DIRECTIONS and np.any(
        height < sphere.reach * ball.radius + eps
    ):
        coarse = _sphere_polytopes(_COARSE_DIRECTIONS)
        cut = _cut_by_tangents(cut.polytope, cut.edges, ball, coarse, eps)
    cut = _cut_by_tangents(cut.polytope, cut.edges, ball, sphere, eps)
    if bool(np.all(_in_ball(inner.vertices, ball, eps))):
        result_inner = inner
    else:
        # A sphere point inside P_in is inside the cut outer polytope,
        # whose tangent plane there then cuts it.
        result_inner = _clip_inner(
            inner, inner_triangles, ball, sphere, cut.cuts, eps
        )
    return ClippedPolytopes(result_inner, cut.polytope, M)
