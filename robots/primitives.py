r"""Capsules fitted to the collision geometry, for smooth distances.

Polytope distances are not smooth enough to be NLP constraints, so the
posture generator uses capsules (``posegen`` writes their symbolic
distances). :func:`fit_capsules` fits **one or more capsules per collision
geometry object**, in the object's parent joint frame, such that:

1. **Containment, by construction.** The union of an object's capsules
   contains the object's convex hull (:func:`robots.collision.hull_geometry`),
   hence its mesh. The hull is cut by planes into convex pieces (recursive
   slabs across the pieces' principal axes); the vertices of each piece
   are computed exactly by clipping the edges of its parent piece against
   the cutting plane, and each piece gets a capsule containing all its
   vertices, hence (capsules are convex) the whole piece. The pieces
   cover the hull, so the capsules do too.
2. **Tightness.** The *excess* of the union over the hull, the largest
   distance from a point of the union to the hull, is estimated by
   sampling each capsule's surface (the distance to a convex set is
   convex, so its maximum over a capsule is on the capsule's surface) and
   computing exact point-to-hull distances with coal. The piece whose
   capsule has the largest excess is split, choosing among cutting planes
   (three principal axes of the piece, three positions each) the one that
   minimises the larger of the two new pieces' excess, until every piece
   has an excess of at most :data:`TARGET_EXCESS` or the object has
   :data:`MAX_PARTS` pieces.

Geometry types:

- meshes (convex hull), convex polytopes and boxes: as above;
- spheres and capsules: one capsule, the same shape (no excess);
- cylinders: the cutting starts from a circumscribed prism with
  :data:`CYLINDER_SIDES` sides (which contains the cylinder); excesses are
  measured against the cylinder itself.

Fitting a point set (:func:`fit_capsule_to_points`): for each of its three
principal axes (PCA), the axis line is placed through the centre of the
smallest circle enclosing the points projected orthogonally to the axis;
then, for a few candidate radii from that circle's radius up to twice it,
the shortest segment on the axis whose capsule contains every point is
computed in closed form. The candidate of least volume
:math:`\pi r^2 L + \tfrac43 \pi r^3` wins, and its radius is finally
recomputed as the largest point-to-segment distance, so containment holds
by construction. While choosing cuts, a faster variant centres the axis on
the bounding box of the projections and scores pieces with a lower bound
of the excess (largest violation of the hull's facet inequalities).

Fitting talos takes several seconds, so fitted capsules are cached on disk
(:func:`cache_directory`), keyed by a hash of the robot's name, the
content of its URDF, its collision geometry (as loaded, after any
correction), the fitting parameters and :data:`FIT_VERSION`: two robots,
or two versions of one URDF, never share an entry, while the key does
not depend on where the files are installed.
:func:`primitive_excess` measures excess and containment independently of
the fitting, for tests and reports.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.spatial import ConvexHull, QhullError

from .collision import hull_geometry, hull_vertices

if TYPE_CHECKING:
    from .loader import RobotModel

logger = logging.getLogger(__name__)

#: Number of candidate radii tried per axis.
RADIUS_CANDIDATES = 16

#: Candidate radii of the excess-minimising fit, as multiples of the
#: largest distance of the points to the axis (larger radii shorten the
#: segment, so the end caps bulge less beyond flat end faces).
TIGHT_SCALES = np.geomspace(1.0, 3.0, 24)

#: Version of the fitting method; bump it to invalidate on-disk caches.
FIT_VERSION = 2

#: Largest excess of an object's capsules over its convex hull [m] that
#: stops the splitting.
TARGET_EXCESS = 0.015

#: Largest number of capsules (pieces) per geometry object.
MAX_PARTS = 12

#: Number of sides of the prism circumscribed to a cylinder.
CYLINDER_SIDES = 32

#: Sampling step on capsule surfaces while fitting [m].
FIT_SPACING = 0.004

#: Sampling step on capsule surfaces in :func:`primitive_excess` [m].
REPORT_SPACING = 0.003

#: Relative positions of the cutting planes along a piece's axis extent.
CUT_POSITIONS = (0.2, 0.35, 0.5, 0.65, 0.8)

#: Environment variable overriding :func:`cache_directory`; set it to an
#: empty string to disable the on-disk cache.
CACHE_ENVIRONMENT_VARIABLE = "ROBUST_POSEGEN_CACHE"

#: Radius of the probe sphere used for point-to-geometry distances [m].
_PROBE_RADIUS = 1e-9


@dataclass(frozen=True)
class Capsule:
    """A capsule: the points within ``radius`` of the segment [a, b].

    Attributes:
        name: Name of the geometry object it was fitted to.
        parent_joint: Index of the Pinocchio joint the geometry is attached
            to.
        a: Segment end point in the parent joint frame [m], read-only.
        b: Other segment end point in the parent joint frame [m], read-only
            (equal to ``a`` for a sphere).
        radius: Radius [m].
        part: Index of the capsule among those of its geometry object.
        geometry: Index of its geometry object in
            ``collision_model.geometryObjects``, or None for a capsule not
            fitted to a robot's geometry.
    """

    name: str
    parent_joint: int
    a: np.ndarray
    b: np.ndarray
    radius: float
    part: int = 0
    geometry: int | None = None

    def __post_init__(self) -> None:
        for field_name in ("a", "b"):
            point = np.array(getattr(self, field_name), dtype=float)
            if point.shape != (3,):
                raise ValueError(
                    f"Capsule {self.name!r}: {field_name} has shape "
                    f"{point.shape}, expected (3,)"
                )
            point.setflags(write=False)
            object.__setattr__(self, field_name, point)
        if not self.radius >= 0.0:
            raise ValueError(
                f"Capsule {self.name!r}: radius {self.radius} must be >= 0"
            )
        object.__setattr__(self, "radius", float(self.radius))
        if self.part < 0:
            raise ValueError(
                f"Capsule {self.name!r}: part {self.part} must be >= 0"
            )
        if self.geometry is not None and self.geometry < 0:
            raise ValueError(
                f"Capsule {self.name!r}: geometry {self.geometry} must be "
                ">= 0 or None"
            )

    @property
    def length(self) -> float:
        """Length of the segment [m]."""
        return float(np.linalg.norm(self.b - self.a))

    @property
    def volume(self) -> float:
        """Volume of the capsule [m^3]."""
        return float(
            np.pi * self.radius**2 * self.length
            + 4.0 / 3.0 * np.pi * self.radius**3
        )

    def distances(self, points: npt.ArrayLike) -> np.ndarray:
        """Distances from points to the capsule's segment.

        Args:
            points: ``(n, 3)`` points in the parent joint frame [m].

        Returns:
            Distance of each point to the segment [m]; a point is inside the
            capsule when its distance is at most :attr:`radius`.
        """
        return segment_distances(np.atleast_2d(points), self.a, self.b)


@dataclass(frozen=True)
class PrimitiveReport:
    """Measured tightness and containment of one object's capsules.

    Attributes:
        name: Geometry object name.
        joint: Name of its parent joint.
        capsules: Number of capsules fitted to the object.
        excess: Largest distance from a sampled point of the capsules'
            surfaces to the object's convex hull [m] (0 when the capsules
            are the shape itself).
        containment: Largest signed distance from a hull point (vertices
            and points sampled on the faces) to the union of the capsules
            [m]; at most about 1e-9 when the union contains the hull.
        spacing: Sampling step on the capsule surfaces [m]; the true excess
            may exceed :attr:`excess` by up to about this much.
    """

    name: str
    joint: str
    capsules: int
    excess: float
    containment: float
    spacing: float


def segment_distances(
    points: np.ndarray, a: np.ndarray, b: np.ndarray
) -> np.ndarray:
    """Distances from points to a segment.

    Args:
        points: ``(n, 3)`` points [m].
        a: Segment end point [m].
        b: Other segment end point [m].

    Returns:
        Distance of each point to the segment [a, b] [m].
    """
    direction = b - a
    squared_length = float(direction @ direction)
    if squared_length == 0.0:
        return np.linalg.norm(points - a, axis=1)
    t = np.clip((points - a) @ direction / squared_length, 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * direction), axis=1)


def capsule_surface_points(
    a: npt.ArrayLike, b: npt.ArrayLike, radius: float, spacing: float
) -> np.ndarray:
    """Sample the surface of a capsule about every ``spacing``.

    The cylindrical part is sampled on a grid of rings, the two caps with a
    Fibonacci lattice on the whole sphere, each point assigned to the cap
    of the end it is on the outer side of.

    Args:
        a: Segment end point [m].
        b: Other segment end point [m].
        radius: Capsule radius [m].
        spacing: Approximate distance between neighbouring samples [m].

    Returns:
        ``(n, 3)`` points on the capsule's surface [m].

    Raises:
        ValueError: If ``spacing`` is not positive.
    """
    if not spacing > 0.0:
        raise ValueError(f"spacing {spacing} must be > 0")
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    axis = b - a
    length = float(np.linalg.norm(axis))
    u = axis / length if length > 0.0 else np.array([0.0, 0.0, 1.0])
    helper = np.eye(3)[int(np.argmin(np.abs(u)))]
    v = np.cross(u, helper)
    v /= np.linalg.norm(v)
    w = np.cross(u, v)
    n_around = max(8, int(np.ceil(2.0 * np.pi * radius / spacing)))
    angles = 2.0 * np.pi * np.arange(n_around) / n_around
    ring = radius * (np.outer(np.cos(angles), v) + np.outer(np.sin(angles), w))
    n_along = max(2, int(np.ceil(length / spacing)) + 1)
    along = np.linspace(0.0, length, n_along)
    cylinder = (a + np.outer(along, u))[:, None, :] + ring[None, :, :]
    n_sphere = max(16, int(np.ceil(4.0 * np.pi * radius**2 / spacing**2)))
    k = np.arange(n_sphere) + 0.5
    z = 1.0 - 2.0 * k / n_sphere
    phi = np.pi * (3.0 - np.sqrt(5.0)) * k
    s = np.sqrt(np.maximum(1.0 - z**2, 0.0))
    directions = (
        np.outer(s * np.cos(phi), v)
        + np.outer(s * np.sin(phi), w)
        + np.outer(z, u)
    )
    ends = np.where((directions @ u >= 0.0)[:, None], b, a)
    caps = ends + radius * directions
    return np.vstack([cylinder.reshape(-1, 3), caps])


def point_distances(
    geometry: coal.CollisionGeometry, points: npt.ArrayLike
) -> np.ndarray:
    """Distances from points to a convex coal geometry (0 inside).

    Args:
        geometry: Convex coal geometry (convex hull or primitive), in the
            frame of the points.
        points: ``(n, 3)`` points [m].

    Returns:
        Distance of each point to the geometry [m], 0 for points inside.
    """
    points = np.atleast_2d(np.asarray(points, dtype=float))
    probe = coal.Sphere(_PROBE_RADIUS)
    request = coal.DistanceRequest()
    identity = coal.Transform3s()
    transform = coal.Transform3s()
    distances = np.empty(len(points))
    for k, point in enumerate(points):
        transform.setTranslation(point)
        distances[k] = coal.distance(
            probe,
            transform,
            geometry,
            identity,
            request,
            coal.DistanceResult(),
        )
    return np.maximum(distances + _PROBE_RADIUS, 0.0)


def _enclosing_circle_center(points_2d: np.ndarray) -> np.ndarray:
    """Approximate centre of the smallest circle enclosing 2D points."""
    try:
        points_2d = points_2d[ConvexHull(points_2d).vertices]
    except (QhullError, ValueError):
        pass  # degenerate (collinear) points: keep them all
    lower, upper = points_2d.min(axis=0), points_2d.max(axis=0)
    start = 0.5 * (lower + upper)
    scale = max(float(np.max(upper - lower)), 1e-9)

    def radius(center: np.ndarray) -> float:
        return float(np.max(np.linalg.norm(points_2d - center, axis=1)))

    from scipy.optimize import minimize  # lazy: 0.3 s to import

    result = minimize(
        radius,
        start,
        method="Nelder-Mead",
        options={"xatol": 1e-7 * scale, "fatol": 1e-9 * scale},
    )
    return result.x if radius(result.x) < radius(start) else start


def _segments_on_axis(
    t: np.ndarray, rho: np.ndarray, scales: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Shortest segments on an axis whose capsules contain given points.

    Args:
        t: Coordinates of the points along the axis [m].
        rho: Distances of the points to the axis [m].
        scales: Candidate radii, as multiples of ``rho.max()``.

    Returns:
        Segment start and end coordinates along the axis [m] and the
        radius [m] of each candidate: the largest point-to-segment
        distance, so that every candidate contains every point.
    """
    radii = np.maximum(float(rho.max()) * scales, 1e-12)
    # Point i is covered by the end caps when the segment spans
    # [t_i - s_i, t_i + s_i] with s_i = sqrt(r^2 - rho_i^2).
    slack = np.sqrt(np.maximum(radii[:, None] ** 2 - rho[None, :] ** 2, 0.0))
    starts = np.max(t - slack, axis=1)
    ends = np.min(t + slack, axis=1)
    sphere = starts <= ends  # a sphere on the axis suffices
    middle = 0.5 * (starts + ends)
    starts, ends = (
        np.where(sphere, middle, ends),
        np.where(sphere, middle, starts),
    )
    beyond = np.maximum(
        np.maximum(starts[:, None] - t, t - ends[:, None]), 0.0
    )
    exact_radii = np.sqrt(beyond**2 + rho**2).max(axis=1)
    return starts, ends, exact_radii


def _best_segment_on_axis(
    t: np.ndarray, rho: np.ndarray
) -> tuple[float, float, float]:
    """Find the least-volume capsule on an axis containing given points.

    Args:
        t: Coordinates of the points along the axis [m].
        rho: Distances of the points to the axis [m].

    Returns:
        Segment start and end coordinates along the axis [m] and the volume
        [m^3] of the capsule, whose radius is the largest point-to-segment
        distance.
    """
    starts, ends, radii = _segments_on_axis(
        t, rho, np.linspace(1.0, 2.0, RADIUS_CANDIDATES)
    )
    volumes = np.pi * radii**2 * (ends - starts) + 4.0 / 3.0 * np.pi * radii**3
    best = int(np.argmin(volumes))
    return float(starts[best]), float(ends[best]), float(volumes[best])


def _principal_axes(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centroid and principal axes (rows, major first) of points."""
    centroid = points.mean(axis=0)
    centered = points - centroid
    _, vectors = np.linalg.eigh(centered.T @ centered)
    return centroid, vectors.T[::-1].copy()


def _fit_points(
    points: np.ndarray, refine: bool
) -> tuple[np.ndarray, np.ndarray, float]:
    """Fit a least-volume capsule containing points (module docstring).

    Args:
        points: ``(n, 3)`` points [m], n >= 1.
        refine: Centre the axes on the smallest enclosing circle of the
            projections (slower) instead of their bounding box.

    Returns:
        Segment end points [m] and radius [m] of a capsule containing every
        point.
    """
    centroid, axes = _principal_axes(points)
    centered = points - centroid
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for k in range(3):
        axis = axes[k]
        normal_basis = np.delete(axes, k, axis=0)  # (2, 3)
        projected = centered @ normal_basis.T
        if refine:
            center_2d = _enclosing_circle_center(projected)
        else:
            center_2d = 0.5 * (projected.min(axis=0) + projected.max(axis=0))
        origin = centroid + center_2d @ normal_basis
        relative = points - origin
        t = relative @ axis
        rho = np.linalg.norm(relative - np.outer(t, axis), axis=1)
        start, end, volume = _best_segment_on_axis(t, rho)
        if best is None or volume < best[0]:
            best = (volume, origin + start * axis, origin + end * axis)
    assert best is not None  # the loop runs three times
    _, a, b = best
    return a, b, float(segment_distances(points, a, b).max())


def _fit_tight(
    points: np.ndarray, halfspaces: np.ndarray, refine: bool
) -> tuple[np.ndarray, np.ndarray, float, float]:
    r"""Fit a capsule containing points with the least excess bound.

    Candidates: the three principal axes of the points, through the centre
    of the bounding box (and, if ``refine``, of the smallest enclosing
    circle) of the projections, with radii :data:`TIGHT_SCALES` times the
    largest distance to the axis; each candidate contains every point.
    The winner minimises the excess bound over the halfspaces (the
    capsule's largest violation of them, from its support function
    :math:`\max(n \cdot a, n \cdot b) + r`), then the volume.

    Args:
        points: ``(n, 3)`` points [m], n >= 1.
        halfspaces: ``(f, 4)`` rows ``[normal, offset]`` of the shape
            measuring the excess.
        refine: Also try the enclosing-circle centres.

    Returns:
        Segment end points [m], radius [m] and excess bound [m].
    """
    centroid, axes = _principal_axes(points)
    centered = points - centroid
    normals, offsets = halfspaces[:, :3], halfspaces[:, 3]
    best: tuple[float, float, np.ndarray, np.ndarray] | None = None
    for k in range(3):
        axis = axes[k]
        normal_basis = np.delete(axes, k, axis=0)  # (2, 3)
        projected = centered @ normal_basis.T
        centers = [0.5 * (projected.min(axis=0) + projected.max(axis=0))]
        if refine:
            centers.append(_enclosing_circle_center(projected))
        for center_2d in centers:
            origin = centroid + center_2d @ normal_basis
            relative = points - origin
            t = relative @ axis
            rho = np.linalg.norm(relative - np.outer(t, axis), axis=1)
            starts, ends, radii = _segments_on_axis(t, rho, TIGHT_SCALES)
            ends_a = origin + np.outer(starts, axis)
            ends_b = origin + np.outer(ends, axis)
            bounds = np.max(
                np.maximum(ends_a @ normals.T, ends_b @ normals.T)
                + radii[:, None]
                + offsets,
                axis=1,
            )
            bounds = np.round(np.maximum(bounds, 0.0), 12)
            volumes = np.pi * radii**2 * (ends - starts) + (
                4.0 / 3.0 * np.pi * radii**3
            )
            j = int(np.lexsort((volumes, bounds))[0])
            candidate = (
                float(bounds[j]),
                float(volumes[j]),
                ends_a[j],
                ends_b[j],
            )
            if best is None or candidate[:2] < best[:2]:
                best = candidate
    assert best is not None  # the loops run
    bound, _, a, b = best
    return a, b, float(segment_distances(points, a, b).max()), bound


def fit_capsule_to_points(
    points: npt.ArrayLike,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Fit a small capsule containing a point set.

    See the module docstring for the method.

    Args:
        points: ``(n, 3)`` points [m], n >= 1.

    Returns:
        Segment end points ``a``, ``b`` [m] and radius [m] of a capsule
        containing every point.

    Raises:
        ValueError: If ``points`` is not a non-empty ``(n, 3)`` array.
    """
    points = np.atleast_2d(np.asarray(points, dtype=float))
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise ValueError(
            f"points has shape {points.shape}, expected (n, 3) with n >= 1"
        )
    return _fit_points(points, refine=True)


def _polytope(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Get the vertices of the convex hull of points, and segments on it.

    Args:
        points: ``(n, 3)`` points [m].

    Returns:
        The hull's vertices ``(m, 3)`` [m] and ``(e, 2)`` index pairs of
        segments of the hull's boundary that include all its edges (the
        edges of qhull's triangles, or all vertex pairs for a flat hull).
    """
    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError):
        hull = None
    if hull is not None:
        vertices = hull.vertices
        remap = np.full(len(points), -1)
        remap[vertices] = np.arange(len(vertices))
        simplices = remap[hull.simplices]
        edges = np.vstack(
            [simplices[:, [0, 1]], simplices[:, [1, 2]], simplices[:, [0, 2]]]
        )
        edges = np.unique(np.sort(edges, axis=1), axis=0)
        return points[vertices], edges
    # Flat or smaller: keep the extreme points of the 2D hull in the
    # plane of the points (or all of them), and every pair as segment.
    centered = points - points.mean(axis=0)
    _, singular, axes = np.linalg.svd(centered, full_matrices=False)
    rank = int(np.sum(singular > 1e-12 * max(singular[0], 1e-300)))
    if rank == 2:
        try:
            points = points[ConvexHull(centered @ axes[:2].T).vertices]
        except (QhullError, ValueError):
            pass
    elif rank <= 1:
        t = centered @ axes[0]
        points = points[[int(np.argmin(t)), int(np.argmax(t))]]
    count = len(points)
    first, second = np.triu_indices(count, k=1)
    return points, np.column_stack([first, second])


def _clip(
    vertices: np.ndarray,
    edges: np.ndarray,
    normal: np.ndarray,
    offset: float,
) -> np.ndarray:
    """Intersect a convex polytope with the halfspace ``normal.x <= offset``.

    Args:
        vertices: ``(m, 3)`` vertices of the polytope [m].
        edges: ``(e, 2)`` vertex index pairs including all its edges.
        normal: Normal of the cutting plane.
        offset: Offset of the cutting plane [m].

    Returns:
        Points whose convex hull is the intersection: the vertices inside
        and the intersections of the crossing edges with the plane [m].
    """
    side = vertices @ normal - offset
    first, second = edges[:, 0], edges[:, 1]
    crossing = ((side[first] < 0.0) & (side[second] > 0.0)) | (
        (side[first] > 0.0) & (side[second] < 0.0)
    )
    first, second = first[crossing], second[crossing]
    fraction = side[first] / (side[first] - side[second])
    cut = vertices[first] + fraction[:, None] * (
        vertices[second] - vertices[first]
    )
    return np.vstack([vertices[side <= 0.0], cut])


@dataclass
class _Piece:
    """A convex piece of a hull and its capsule (mutable fitting state)."""

    vertices: np.ndarray
    edges: np.ndarray
    a: np.ndarray
    b: np.ndarray
    radius: float
    bound: float  # lower bound of the excess [m]
    splittable: bool = field(default=True)


@dataclass(frozen=True)
class _Shape:
    """The convex set capsules must cover, with what measures excess."""

    vertices: np.ndarray  # of a polytope containing the set [m]
    halfspaces: np.ndarray  # (f, 4) rows [n, d]: n.x + d <= 0 inside
    geometry: coal.CollisionGeometry  # exact set, for distances


def _excess(
    shape: _Shape, a: np.ndarray, b: np.ndarray, radius: float
) -> float:
    """Sampled excess of a capsule over the exact shape [m]."""
    points = capsule_surface_points(a, b, radius, FIT_SPACING)
    normals, offsets = shape.halfspaces[:, :3], shape.halfspaces[:, 3]
    # Points inside the containing polytope are within the prism's excess
    # of the shape (0 for polytopes): only the others need distances.
    outside = points[np.max(points @ normals.T + offsets, axis=1) > 0.0]
    if len(outside) == 0:
        return 0.0
    return float(point_distances(shape.geometry, outside).max())


def _make_piece(shape: _Shape, points: np.ndarray, refine: bool) -> _Piece:
    """Build a piece from points whose convex hull it is."""
    vertices, edges = _polytope(points)
    a, b, radius, bound = _fit_tight(vertices, shape.halfspaces, refine)
    return _Piece(vertices, edges, a, b, radius, bound)


def _split(shape: _Shape, piece: _Piece) -> tuple[_Piece, _Piece] | None:
    """Split a piece by the best plane, or None when no plane helps.

    Candidate planes are orthogonal to the piece's principal axes, at
    :data:`CUT_POSITIONS` of its extent; the best minimises the larger
    excess bound of the two halves.
    """
    _, axes = _principal_axes(piece.vertices)
    best: tuple[float, np.ndarray, float] | None = None
    for axis in axes:
        t = piece.vertices @ axis
        low, high = float(t.min()), float(t.max())
        if high - low < 1e-6:
            continue
        for position in CUT_POSITIONS:
            offset = low + position * (high - low)
            bounds = [
                # Interior points do not change containment: fit the
                # clipped points without computing their hull.
                _fit_tight(
                    _clip(piece.vertices, piece.edges, sign * axis, c),
                    shape.halfspaces,
                    False,
                )[3]
                for sign, c in ((1.0, offset), (-1.0, -offset))
            ]
            score = max(bounds)
            if best is None or score < best[0]:
                best = (score, axis, offset)
    if best is None or best[0] >= piece.bound - 1e-6:
        return None
    _, axis, offset = best
    return (
        _make_piece(
            shape, _clip(piece.vertices, piece.edges, axis, offset), False
        ),
        _make_piece(
            shape, _clip(piece.vertices, piece.edges, -axis, -offset), False
        ),
    )


def fit_pieces(
    shape: _Shape, target_excess: float, max_parts: int
) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Cover a convex shape with capsules by recursive splitting.

    Args:
        shape: Shape to cover.
        target_excess: Excess [m] below which pieces are not split.
        max_parts: Largest number of pieces.

    Returns:
        Segment end points [m] and radius [m] of each piece's capsule.
    """
    pieces = [_make_piece(shape, shape.vertices, False)]
    while len(pieces) < max_parts:
        candidates = [
            k
            for k, p in enumerate(pieces)
            if p.splittable and p.bound > target_excess
        ]
        if not candidates:
            break
        worst = max(candidates, key=lambda k: pieces[k].bound)
        halves = _split(shape, pieces[worst])
        if halves is None:
            pieces[worst].splittable = False
            continue
        pieces[worst : worst + 1] = list(halves)
    for piece in pieces:
        # The slower fit (enclosing-circle centres) only where it helps.
        if piece.bound > 0.0:
            a, b, radius, bound = _fit_tight(
                piece.vertices, shape.halfspaces, True
            )
            if bound < piece.bound:
                piece.a, piece.b, piece.radius = a, b, radius
                piece.bound = bound
    return [(p.a, p.b, p.radius) for p in pieces]


def _cylinder_shape(geometry: coal.Cylinder) -> _Shape:
    """A prism circumscribed to a cylinder, measured on the cylinder."""
    sides = CYLINDER_SIDES
    angles = 2.0 * np.pi * np.arange(sides) / sides
    circumradius = geometry.radius / np.cos(np.pi / sides)
    ring = circumradius * np.column_stack([np.cos(angles), np.sin(angles)])
    half = geometry.halfLength
    vertices = np.vstack(
        [np.column_stack([ring, np.full(sides, z)]) for z in (-half, half)]
    )
    return _Shape(vertices, ConvexHull(vertices).equations, geometry)


def _polytope_shape(geometry_object: pin.GeometryObject) -> _Shape:
    """The convex hull of a mesh, convex or box, measured on itself."""
    vertices = hull_vertices(geometry_object)
    return _Shape(
        vertices,
        ConvexHull(vertices).equations,
        hull_geometry(geometry_object),
    )


def _fit_geometry(
    geometry_object: pin.GeometryObject,
    target_excess: float,
    max_parts: int,
) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Fit capsules to one geometry object, in its geometry frame."""
    geometry = geometry_object.geometry
    half_z = np.array([0.0, 0.0, 1.0])
    if isinstance(geometry, coal.Sphere):
        return [(np.zeros(3), np.zeros(3), float(geometry.radius))]
    if isinstance(geometry, coal.Capsule):
        return [
            (
                -geometry.halfLength * half_z,
                geometry.halfLength * half_z,
                float(geometry.radius),
            )
        ]
    if isinstance(geometry, coal.Cylinder):
        shape = _cylinder_shape(geometry)
    else:
        shape = _polytope_shape(geometry_object)
    return fit_pieces(shape, target_excess, max_parts)


def _to_capsules(
    robot: RobotModel,
    geometry: np.ndarray,
    part: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    radius: np.ndarray,
) -> tuple[Capsule, ...]:
    """Build capsules from arrays (parent joint frame)."""
    objects = robot.collision_model.geometryObjects
    return tuple(
        Capsule(
            name=objects[int(g)].name,
            parent_joint=int(objects[int(g)].parentJoint),
            a=a[k],
            b=b[k],
            radius=float(radius[k]),
            part=int(part[k]),
            geometry=int(g),
        )
        for k, g in enumerate(geometry)
    )


def fit_robot_capsules(
    robot: RobotModel,
    target_excess: float = TARGET_EXCESS,
    max_parts: int = MAX_PARTS,
) -> tuple[Capsule, ...]:
    """Fit capsules to every collision geometry object (no caching).

    Args:
        robot: Loaded robot.
        target_excess: Excess [m] below which pieces are not split.
        max_parts: Largest number of capsules per geometry object.

    Returns:
        Capsules ordered by geometry object, then part (see the module
        docstring).

    Raises:
        ValueError: If ``target_excess`` is negative or ``max_parts`` < 1.
    """
    if not target_excess >= 0.0:
        raise ValueError(f"target_excess {target_excess} must be >= 0")
    if max_parts < 1:
        raise ValueError(f"max_parts {max_parts} must be >= 1")
    geometry, part, ends_a, ends_b, radii = [], [], [], [], []
    for index, geometry_object in enumerate(
        robot.collision_model.geometryObjects
    ):
        placement = geometry_object.placement
        fitted = _fit_geometry(geometry_object, target_excess, max_parts)
        for k, (a, b, radius) in enumerate(fitted):
            geometry.append(index)
            part.append(k)
            ends_a.append(placement.act(np.asarray(a, dtype=float)))
            ends_b.append(placement.act(np.asarray(b, dtype=float)))
            radii.append(radius)
    return _to_capsules(
        robot,
        np.array(geometry),
        np.array(part),
        np.array(ends_a),
        np.array(ends_b),
        np.array(radii),
    )


def cache_directory() -> Path | None:
    """Get the directory of the on-disk capsule cache.

    Returns:
        ``$ROBUST_POSEGEN_CACHE`` if set, else ``~/.cache/robust-posegen``;
        None when the variable is set to an empty string (caching
        disabled).
    """
    value = os.environ.get(CACHE_ENVIRONMENT_VARIABLE)
    if value is None:
        return Path.home() / ".cache" / "robust-posegen"
    return Path(value) if value else None


def update_geometry_digest(
    digest: hashlib._Hash, geometry_model: pin.GeometryModel
) -> None:
    """Hash each geometry object of a model into a digest, in place.

    Each object's name, parent joint, geometry type, placement and
    geometry (hull vertices, or a primitive's dimensions).
    """
    for geometry_object in geometry_model.geometryObjects:
        geometry = geometry_object.geometry
        digest.update(
            f"|{geometry_object.name}|{geometry_object.parentJoint}|"
            f"{type(geometry).__name__}|".encode()
        )
        digest.update(
            np.ascontiguousarray(
                geometry_object.placement.homogeneous, dtype=float
            ).tobytes()
        )
        if isinstance(geometry, (coal.Sphere, coal.Capsule, coal.Cylinder)):
            values = [geometry.radius, getattr(geometry, "halfLength", 0.0)]
            data = np.array(values, dtype=float)
        else:
            data = hull_vertices(geometry_object)
        digest.update(np.ascontiguousarray(data, dtype=float).tobytes())


def cache_key(
    robot: RobotModel,
    target_excess: float = TARGET_EXCESS,
    max_parts: int = MAX_PARTS,
) -> str:
    """Hash what the fitted capsules depend on.

    Args:
        robot: Loaded robot.
        target_excess: Fitting parameter [m].
        max_parts: Fitting parameter.

    Returns:
        Hexadecimal SHA-256 of :data:`FIT_VERSION`, the fitting
        parameters, the robot's name and the SHA-256 of its URDF's content
        (:attr:`robots.RobotModel.urdf_sha256`), and each geometry object's
        name, parent joint, placement and geometry (hull vertices or
        primitive dimensions).
    """
    digest = hashlib.sha256()
    digest.update(
        f"{FIT_VERSION}|{target_excess!r}|{max_parts}|{CYLINDER_SIDES}|"
        f"{robot.name}|{robot.urdf_sha256}".encode()
    )
    update_geometry_digest(digest, robot.collision_model)
    return digest.hexdigest()


def cache_path(
    robot: RobotModel,
    target_excess: float = TARGET_EXCESS,
    max_parts: int = MAX_PARTS,
) -> Path | None:
    """Get the cache file of a robot's capsules.

    Args:
        robot: Loaded robot.
        target_excess: Fitting parameter [m].
        max_parts: Fitting parameter.

    Returns:
        The file path in :func:`cache_directory`, or None when caching is
        disabled.
    """
    directory = cache_directory()
    if directory is None:
        return None
    key = cache_key(robot, target_excess, max_parts)
    return directory / f"capsules-{robot.name}-{key[:24]}.npz"


def write_cache_arrays(path: Path, what: str, **arrays: np.ndarray) -> bool:
    """Write arrays to an ``.npz`` cache file atomically.

    Written to a temporary file in the same directory, then renamed, so a
    reader never sees a partial file.

    Args:
        path: Cache file.
        what: What is cached, for the log (e.g. ``"capsule"``).
        **arrays: The arrays to store.

    Returns:
        True when written; False (logged at debug level) when the
        directory cannot be created or written.
    """
    temporary: Path | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(
            dir=path.parent, prefix=path.stem, suffix=".tmp", delete=False
        ) as stream:
            temporary = Path(stream.name)
            np.savez(stream, **arrays)  # type: ignore[arg-type]
        os.replace(temporary, path)
    except OSError as exn:
        logger.debug("%s cache not written to %s: %s", what, path, exn)
        if temporary is not None:
            temporary.unlink(missing_ok=True)
        return False
    return True


def read_cache_arrays(path: Path, what: str) -> dict[str, np.ndarray] | None:
    """Read the arrays of an ``.npz`` cache file.

    Args:
        path: Cache file.
        what: What is cached, for the log.

    Returns:
        The arrays, or None when the file is missing or unreadable
        (logged at debug level).
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            return {name: np.array(data[name]) for name in data.files}
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
        logger.debug("%s cache %s unreadable: %s", what, path, e)
        return None


def save_capsules(
    path: Path, robot: RobotModel, capsules: tuple[Capsule, ...], key: str
) -> bool:
    """Write capsules to a cache file atomically (temporary file + rename).

    Args:
        path: Cache file.
        robot: Robot the capsules were fitted to.
        capsules: Capsules of :func:`fit_robot_capsules`.
        key: :func:`cache_key` of the robot and parameters.

    Returns:
        True when written; False (logged at debug level) when the
        directory cannot be created or written.
    """
    del robot  # the key identifies it
    return write_cache_arrays(
        path,
        "capsule",
        version=np.array(FIT_VERSION),
        key=np.array(key),
        geometry=np.array([c.geometry for c in capsules], dtype=int),
        part=np.array([c.part for c in capsules], dtype=int),
        a=np.array([c.a for c in capsules], dtype=float),
        b=np.array([c.b for c in capsules], dtype=float),
        radius=np.array([c.radius for c in capsules], dtype=float),
    )


def load_capsules(
    path: Path, robot: RobotModel, key: str
) -> tuple[Capsule, ...] | None:
    """Read capsules from a cache file, validating them.

    Args:
        path: Cache file.
        robot: Robot the capsules are for.
        key: Expected :func:`cache_key`.

    Returns:
        The capsules, or None when the file is missing, unreadable, of
        another version or key, or malformed (shapes, non-finite values,
        negative radii, geometry indices and parts not in order).
    """
    arrays = read_cache_arrays(path, "capsule")
    if arrays is None:
        return None
    try:
        version, stored_key = int(arrays["version"]), str(arrays["key"])
        geometry, part = arrays["geometry"], arrays["part"]
        a, b, radius = arrays["a"], arrays["b"], arrays["radius"]
    except (KeyError, TypeError, ValueError) as exn:
        logger.debug("capsule cache %s malformed: %s", path, exn)
        return None
    count = len(robot.collision_model.geometryObjects)
    n = len(radius)
    valid = (
        version == FIT_VERSION
        and stored_key == key
        and n >= count
        and geometry.shape == part.shape == radius.shape == (n,)
        and a.shape == b.shape == (n, 3)
        and geometry.dtype.kind == part.dtype.kind == "i"
        and bool(np.all(np.isfinite(a)))
        and bool(np.all(np.isfinite(b)))
        and bool(np.all(np.isfinite(radius)))
        and bool(np.all(radius >= 0.0))
    )
    if valid:
        # Geometry objects in order, each with parts 0, 1, ...
        starts = np.flatnonzero(part == 0)
        valid = (
            np.array_equal(geometry[starts], np.arange(count))
            and bool(np.all(np.diff(geometry) >= 0))
            and np.array_equal(part, np.arange(n) - starts[geometry])
        )
    if not valid:
        logger.debug("capsule cache %s invalid, refitting", path)
        return None
    return _to_capsules(robot, geometry, part, a, b, radius)


def cached_fit_capsules(
    robot: RobotModel,
    target_excess: float = TARGET_EXCESS,
    max_parts: int = MAX_PARTS,
) -> tuple[Capsule, ...]:
    """Fit capsules, reading and writing the on-disk cache.

    Args:
        robot: Loaded robot.
        target_excess: Excess [m] below which pieces are not split.
        max_parts: Largest number of capsules per geometry object.

    Returns:
        The capsules of :func:`fit_robot_capsules`, from the cache when a
        valid entry exists.
    """
    path = cache_path(robot, target_excess, max_parts)
    if path is None:
        return fit_robot_capsules(robot, target_excess, max_parts)
    key = cache_key(robot, target_excess, max_parts)
    capsules = load_capsules(path, robot, key)
    if capsules is None:
        capsules = fit_robot_capsules(robot, target_excess, max_parts)
        save_capsules(path, robot, capsules, key)
    return capsules


@functools.lru_cache(maxsize=None)
def fit_capsules(robot: RobotModel) -> tuple[Capsule, ...]:
    """Fit capsules to the collision geometry of a robot (cached).

    Cached per process and on disk (:func:`cached_fit_capsules`).

    Args:
        robot: Loaded robot.

    Returns:
        One or more capsules per geometry object, ordered by geometry object
        (``robot.collision_model.geometryObjects``), then part; the union of
        an object's capsules contains its convex hull, with an excess of at
        most :data:`TARGET_EXCESS` where :data:`MAX_PARTS` pieces suffice
        (see the module docstring).
    """
    return cached_fit_capsules(robot)


def capsules_by_geometry(
    robot: RobotModel,
) -> tuple[tuple[int, ...], ...]:
    """Group the indices of :func:`fit_capsules` by geometry object.

    Args:
        robot: Loaded robot.

    Returns:
        For each geometry object, the indices of its capsules.
    """
    groups: list[list[int]] = [
        [] for _ in robot.collision_model.geometryObjects
    ]
    for k, capsule in enumerate(fit_capsules(robot)):
        assert capsule.geometry is not None  # set by the fitting
        groups[capsule.geometry].append(k)
    return tuple(tuple(group) for group in groups)


def capsule_pairs(robot: RobotModel) -> tuple[tuple[int, int], ...]:
    """Index pairs into :func:`fit_capsules` matching the collision pairs.

    Args:
        robot: Loaded robot.

    Returns:
        For each pair of ``robot.collision_pairs`` (in order), every pair of
        one capsule of its first object and one of its second, in part
        order.
    """
    index = {
        g.name: k for k, g in enumerate(robot.collision_model.geometryObjects)
    }
    groups = capsules_by_geometry(robot)
    return tuple(
        (i, j)
        for first, second in robot.collision_pairs
        for i in groups[index[first]]
        for j in groups[index[second]]
    )


def _hull_check_points(
    geometry_object: pin.GeometryObject, rng: np.random.Generator
) -> np.ndarray:
    """Points of an object's hull boundary: vertices and face samples [m].

    Args:
        geometry_object: Geometry object.
        rng: Random generator for the face samples.

    Returns:
        ``(n, 3)`` points in the geometry frame [m].
    """
    geometry = geometry_object.geometry
    if isinstance(geometry, (coal.Sphere, coal.Capsule, coal.Cylinder)):
        directions = rng.normal(size=(2000, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        radius = float(geometry.radius)
        if isinstance(geometry, coal.Sphere):
            return radius * directions
        half = float(geometry.halfLength)
        if isinstance(geometry, coal.Capsule):
            ends = np.where(directions[:, 2:] >= 0.0, half, -half)
            return radius * directions + ends * np.array([0.0, 0.0, 1.0])
        angles = rng.uniform(0.0, 2.0 * np.pi, 2000)
        heights = rng.uniform(-half, half, 2000)
        side = np.column_stack(
            [radius * np.cos(angles), radius * np.sin(angles), heights]
        )
        discs = np.sqrt(rng.uniform(0.0, 1.0, 2000)) * radius
        caps = np.column_stack(
            [
                discs * np.cos(angles),
                discs * np.sin(angles),
                np.where(heights >= 0.0, half, -half),
            ]
        )
        rim = side.copy()
        rim[:, 2] = np.where(heights >= 0.0, half, -half)
        return np.vstack([side, caps, rim])
    vertices = hull_vertices(geometry_object)
    triangles = vertices[ConvexHull(vertices).simplices]  # (t, 3, 3)
    weights = rng.dirichlet(np.ones(3), size=(len(triangles), 8))
    faces = np.einsum("tsk,tkd->tsd", weights, triangles).reshape(-1, 3)
    return np.vstack([vertices, faces])


def _report_facets(
    geometry_object: pin.GeometryObject,
) -> np.ndarray | None:
    """Facet inequalities of a polytope hull, or None for curved shapes."""
    if isinstance(
        geometry_object.geometry, (coal.Sphere, coal.Capsule, coal.Cylinder)
    ):
        return None
    return ConvexHull(hull_vertices(geometry_object)).equations


def primitive_excess(
    robot: RobotModel, spacing: float = REPORT_SPACING, seed: int = 0
) -> dict[str, PrimitiveReport]:
    """Measure the excess and containment of each object's capsules.

    Independent of the fitting: the capsules of :func:`fit_capsules` are
    sampled afresh every ``spacing`` on their surfaces and the largest
    coal distance to the object's convex hull (or primitive) is the
    excess; containment is checked on the hull's vertices and points
    sampled on its faces.

    Args:
        robot: Loaded robot.
        spacing: Sampling step on the capsule surfaces [m].
        seed: Seed of the face samples.

    Returns:
        A report per geometry object, by object name, in the order of
        ``robot.collision_model.geometryObjects``.
    """
    rng = np.random.default_rng(seed)
    capsules = fit_capsules(robot)
    reports = {}
    for index, group in enumerate(capsules_by_geometry(robot)):
        geometry_object = robot.collision_model.geometryObjects[index]
        inverse = geometry_object.placement.inverse()
        # Capsules in the geometry frame, where the hull is.
        local = [
            (
                inverse.act(capsules[k].a),
                inverse.act(capsules[k].b),
                capsules[k].radius,
            )
            for k in group
        ]
        shape = hull_geometry(geometry_object)
        facets = _report_facets(geometry_object)
        excess = 0.0
        for a, b, radius in local:
            points = capsule_surface_points(a, b, radius, spacing)
            if facets is not None:
                # Points satisfying every facet inequality are in the
                # polytope (distance 0): skip them.
                violation = points @ facets[:, :3].T + facets[:, 3]
                points = points[np.max(violation, axis=1) > 0.0]
            if len(points):
                distances = point_distances(shape, points)
                excess = max(excess, float(distances.max()))
        check = _hull_check_points(geometry_object, rng)
        containment = np.min(
            [segment_distances(check, a, b) - r for a, b, r in local], axis=0
        ).max()
        reports[geometry_object.name] = PrimitiveReport(
            name=geometry_object.name,
            joint=robot.model.names[geometry_object.parentJoint],
            capsules=len(group),
            excess=excess,
            containment=float(containment),
            spacing=spacing,
        )
    return reports
