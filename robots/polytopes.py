r"""Outer polytopes with few vertices around the collision geometry.

The posture NLP writes one constraint row per polytope vertex, so each
collision geometry object gets a convex polytope with **few vertices**
that **contains** the object and exceeds it by a small, measured amount.

Construction (:func:`fit_polytope`), in the geometry frame:

1. **Support function.** The object's support function
   :math:`h(d) = \max_{x \in S} d^\top x` is exact for every geometry
   type: the maximum over the convex hull's vertices for meshes, convex
   polytopes and boxes, closed forms for spheres, capsules and cylinders
   (so curved shapes need no intermediate containing polytope).
2. **Start.** A discrete orientation polytope in the principal (PCA)
   frame of the hull, or in the geometry frame: the support half-spaces
   :math:`d^\top x \le h(d)` along the 3 axes (6-DOP), plus the 8 corner
   directions (14-DOP), plus the 12 edge directions (26-DOP). Every
   half-space contains the object, hence so does their intersection:
   **containment holds by construction**, and stays true under
   refinement.
3. **Refinement.** The distance to a convex set is convex, so the excess
   of the polytope over the object (largest distance of a polytope point
   to the object) is attained at a polytope vertex. The vertex :math:`v`
   farthest from the object, at distance :math:`\delta` from its closest
   point :math:`p` (coal), is cut off by the support half-space of normal
   :math:`n = (v - p) / \delta`, which passes through :math:`p`. This
   repeats while the excess exceeds ``max_excess`` and the cut polytope
   has at most ``max_vertices`` vertices.

The six starts (three DOPs, two frames) are refined independently; the
result is the one with the fewest vertices among those reaching
``max_excess``, else the one with the least excess. Vertices come from
:class:`scipy.spatial.HalfspaceIntersection` (interior point: the hull's
centroid), reduced to the extreme points of their convex hull.

:func:`fit_polytopes` caches the polytopes per process and on disk, in
the capsule cache directory of :mod:`robots.primitives`
(``$ROBUST_POSEGEN_CACHE``), keyed by the capsule cache key of the robot's
geometry, the parameters and :data:`POLYTOPE_FIT_VERSION`.
:func:`polytope_excess` re-measures excess and containment independently.
"""

from __future__ import annotations

import functools
import hashlib
import logging
from dataclasses import dataclass
from itertools import product
from pathlib import Path
from typing import TYPE_CHECKING

import coal
import numpy as np
import pinocchio as pin
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from .collision import hull_geometry, hull_vertices
from .primitives import (
    CACHE_ENVIRONMENT_VARIABLE as CACHE_ENVIRONMENT_VARIABLE,
)
from .primitives import (
    cache_directory,
    cache_key,
    point_distances,
    read_cache_arrays,
    write_cache_arrays,
)

if TYPE_CHECKING:
    from .loader import RobotModel

logger = logging.getLogger(__name__)

#: Version of the fitting method; bump it to invalidate on-disk caches.
POLYTOPE_FIT_VERSION = 1

#: Default largest excess of a polytope over its object [m].
MAX_EXCESS = 0.01

#: Default largest number of vertices of a polytope.
MAX_VERTICES = 64

#: Radius of the probe sphere used for point-to-geometry distances [m].
_PROBE_RADIUS = 1e-9

#: Number of farthest vertices whose cuts each refinement step tries.
CANDIDATE_CUTS = 8

#: Largest number of refinement steps (cuts) per start polytope.
MAX_CUTS = 200

#: Sampling step on polytope faces in :func:`polytope_excess` [m].
REPORT_SPACING = 0.005

_CURVED_TYPES = (coal.Sphere, coal.Capsule, coal.Cylinder)


def _dop_directions(kind: int) -> np.ndarray:
    """Unit directions of a k-DOP (6, 14 or 26), in its own frame."""
    axes = np.vstack([np.eye(3), -np.eye(3)])
    if kind == 6:
        return axes
    corners = np.array(list(product((-1.0, 1.0), repeat=3))) / np.sqrt(3.0)
    if kind == 14:
        return np.vstack([axes, corners])
    edges = []
    for i, j in ((0, 1), (0, 2), (1, 2)):
        for si, sj in product((-1.0, 1.0), repeat=2):
            edge = np.zeros(3)
            edge[i], edge[j] = si, sj
            edges.append(edge / np.sqrt(2.0))
    return np.vstack([axes, corners, np.array(edges)])


#: Sizes of the discrete orientation polytopes refinement starts from.
START_DOPS = (6, 14, 26)


@dataclass(frozen=True)
class Polytope:
    """A convex polytope containing a collision geometry object.

    Attributes:
        name: Name of the geometry object.
        geometry: Index of the object in ``collision_model.geometryObjects``.
        parent_joint: Index of the Pinocchio joint the object is attached
            to.
        vertices: ``(k, 3)`` vertices in the parent joint frame [m],
            read-only.
        excess: Largest distance from a point of the polytope to the
            object, measured at the vertices with coal [m].
    """

    name: str
    geometry: int
    parent_joint: int
    vertices: np.ndarray
    excess: float

    def __post_init__(self) -> None:
        """Validate and freeze the vertices.

        Raises:
            ValueError: If the vertices are not a finite ``(k, 3)`` array
                with k >= 4, or the excess is negative.
        """
        vertices = np.array(self.vertices, dtype=float)
        if (
            vertices.ndim != 2
            or vertices.shape[1] != 3
            or len(vertices) < 4
            or not np.all(np.isfinite(vertices))
        ):
            raise ValueError(
                f"Polytope {self.name!r}: vertices have shape "
                f"{vertices.shape}, expected finite (k, 3) with k >= 4"
            )
        if not self.excess >= 0.0:
            raise ValueError(
                f"Polytope {self.name!r}: excess {self.excess} must be >= 0"
            )
        vertices.setflags(write=False)
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "excess", float(self.excess))


class _Shape:
    """Support function and distances of a convex object (geometry frame).

    Attributes:
        geometry: Convex coal geometry the distances are measured to.
        points: Hull vertices, or None for curved primitives [m].
        centroid: A point strictly inside the object [m].
        axes: ``(3, 3)`` principal axes as columns.
    """

    def __init__(self, geometry_object: pin.GeometryObject) -> None:
        """Describe a geometry object's convex shape.

        Args:
            geometry_object: Pinocchio geometry object.
        """
        self.geometry = hull_geometry(geometry_object)
        if isinstance(self.geometry, _CURVED_TYPES):
            self.points: np.ndarray | None = None
            self.centroid = np.zeros(3)
            self.axes = np.eye(3)
        else:
            self.points = hull_vertices(geometry_object)
            self.centroid = self.points.mean(axis=0)
            centered = self.points - self.centroid
            _, vectors = np.linalg.eigh(centered.T @ centered)
            self.axes = vectors[:, ::-1]

    def support(self, directions: np.ndarray) -> np.ndarray:
        r"""Evaluate the support function :math:`h(d) = \max_x d^\top x`.

        Args:
            directions: ``(m, 3)`` directions (any norm).

        Returns:
            ``(m,)`` support values [m] times the directions' norms.
        """
        directions = np.atleast_2d(directions)
        if self.points is not None:
            return np.max(directions @ self.points.T, axis=1)
        geometry = self.geometry
        radius = float(geometry.radius)
        norms = np.linalg.norm(directions, axis=1)
        if isinstance(geometry, coal.Sphere):
            return radius * norms
        half = float(geometry.halfLength)
        axial = half * np.abs(directions[:, 2])
        if isinstance(geometry, coal.Capsule):
            return radius * norms + axial
        radial = np.linalg.norm(directions[:, :2], axis=1)
        return radius * radial + axial

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distances from points to the object and closest points.

        Args:
            points: ``(n, 3)`` points [m].

        Returns:
            Distances ``(n,)`` [m] (0 inside) and closest points ``(n, 3)``
            of the object [m].
        """
        probe = coal.Sphere(_PROBE_RADIUS)
        request = coal.DistanceRequest()
        identity = coal.Transform3s()
        transform = coal.Transform3s()
        distances = np.empty(len(points))
        nearest = np.empty((len(points), 3))
        for k, point in enumerate(points):
            transform.setTranslation(point)
            result = coal.DistanceResult()
            distances[k] = coal.distance(
                probe, transform, self.geometry, identity, request, result
            )
            nearest[k] = result.getNearestPoint2()
        return np.maximum(distances + _PROBE_RADIUS, 0.0), nearest


def polytope_vertices(
    normals: np.ndarray, offsets: np.ndarray, interior: np.ndarray
) -> np.ndarray:
    r"""Vertices of the polytope :math:`\{x : N x \le h\}`.

    Args:
        normals: ``(m, 3)`` outward normals N.
        offsets: ``(m,)`` offsets h [m].
        interior: A point strictly inside every half-space [m].

    Returns:
        ``(k, 3)`` extreme points of the polytope [m].

    Raises:
        ValueError: If qhull fails (empty, unbounded or degenerate
            polytope, or ``interior`` not strictly inside).
    """
    halfspaces = np.hstack([normals, -offsets[:, None]])
    try:
        points = HalfspaceIntersection(halfspaces, interior).intersections
        return points[ConvexHull(points).vertices]
    except QhullError as exn:
        raise ValueError(f"cannot compute polytope vertices: {exn}") from exn


def _refine(
    shape: _Shape,
    normals: np.ndarray,
    max_excess: float,
    max_vertices: int,
) -> tuple[np.ndarray, float]:
    """Cut a support polytope's farthest vertices until tight enough.

    Each step tries the cuts of the :data:`CANDIDATE_CUTS` farthest
    vertices and keeps, among those leaving at most ``max_vertices``
    vertices, the one of least (largest excess, sum of squared vertex
    distances); it stops when the excess is at most ``max_excess``, no
    candidate fits the budget, or the excess would grow.

    Args:
        shape: Object to contain.
        normals: ``(m, 3)`` unit normals of the starting half-spaces.
        max_excess: Excess [m] that stops the refinement.
        max_vertices: Largest number of vertices.

    Returns:
        The vertices [m] and their largest distance to the object [m] (the
        excess). The starting polytope is returned even if it has more than
        ``max_vertices`` vertices.
    """
    offsets = shape.support(normals)
    vertices = polytope_vertices(normals, offsets, shape.centroid)
    distances, nearest = shape.closest(vertices)
    for _ in range(MAX_CUTS):
        if distances.max() <= max_excess:
            break
        best = None
        order = np.argsort(-distances)[:CANDIDATE_CUTS]
        for index in order:
            if distances[index] <= max_excess:
                break
            normal = (vertices[index] - nearest[index]) / distances[index]
            trial_normals = np.vstack([normals, normal])
            trial_offsets = np.append(offsets, shape.support(normal))
            try:
                trial = polytope_vertices(
                    trial_normals, trial_offsets, shape.centroid
                )
            except ValueError:
                continue
            if len(trial) > max_vertices:
                continue
            trial_distances, trial_nearest = shape.closest(trial)
            score = (
                float(trial_distances.max()),
                float(np.sum(trial_distances**2)),
            )
            if best is None or score < best[0]:
                best = (
                    score,
                    trial_normals,
                    trial_offsets,
                    trial,
                    trial_distances,
                    trial_nearest,
                )
        if best is None or best[0][0] > distances.max():
            break
        _, normals, offsets, vertices, distances, nearest = best
    return vertices, float(distances.max())


def fit_polytope(
    geometry_object: pin.GeometryObject,
    max_excess: float = MAX_EXCESS,
    max_vertices: int = MAX_VERTICES,
) -> tuple[np.ndarray, float]:
    """Fit an outer polytope to one geometry object (geometry frame).

    Args:
        geometry_object: Pinocchio geometry object.
        max_excess: Excess [m] that stops the refinement.
        max_vertices: Largest number of vertices.

    Returns:
        The ``(k, 3)`` vertices in the geometry frame [m] and the excess
        [m] (see the module docstring).

    Raises:
        ValueError: If no start polytope has at most ``max_vertices``
            vertices.
    """
    shape = _Shape(geometry_object)
    best: tuple[np.ndarray, float] | None = None
    frames = [shape.axes]
    if not np.allclose(shape.axes, np.eye(3)):
        frames.append(np.eye(3))  # CAD meshes are often axis-aligned
    for axes, kind in product(frames, START_DOPS):
        normals = _dop_directions(kind) @ axes.T
        vertices, excess = _refine(shape, normals, max_excess, max_vertices)
        if len(vertices) > max_vertices:
            continue
        if best is None:
            best = (vertices, excess)
            continue
        reached, best_reached = excess <= max_excess, best[1] <= max_excess
        if (reached and not best_reached) or (
            (len(vertices), excess) < (len(best[0]), best[1])
            if reached and best_reached
            else not best_reached and excess < best[1]
        ):
            best = (vertices, excess)
    if best is None:
        raise ValueError(
            f"{geometry_object.name}: no start polytope has at most "
            f"{max_vertices} vertices"
        )
    return best


def fit_robot_polytopes(
    robot: RobotModel,
    max_excess: float = MAX_EXCESS,
    max_vertices: int = MAX_VERTICES,
) -> tuple[Polytope, ...]:
    """Fit a polytope to every collision geometry object (no caching).

    Args:
        robot: Loaded robot.
        max_excess: Excess [m] that stops the refinement.
        max_vertices: Largest number of vertices per polytope.

    Returns:
        One polytope per geometry object, in the order of
        ``robot.collision_model.geometryObjects``.

    Raises:
        ValueError: If ``max_excess`` is negative or ``max_vertices`` < 8.
    """
    _check_parameters(max_excess, max_vertices)
    polytopes = []
    for index, geometry_object in enumerate(
        robot.collision_model.geometryObjects
    ):
        vertices, excess = fit_polytope(
            geometry_object, max_excess, max_vertices
        )
        placement = geometry_object.placement
        polytopes.append(
            Polytope(
                name=geometry_object.name,
                geometry=index,
                parent_joint=int(geometry_object.parentJoint),
                vertices=vertices @ placement.rotation.T
                + placement.translation,
                excess=excess,
            )
        )
    return tuple(polytopes)


def _check_parameters(max_excess: float, max_vertices: int) -> None:
    """Validate the fitting parameters.

    Raises:
        ValueError: If ``max_excess`` is negative or ``max_vertices`` < 8
            (a 6-DOP has 8 vertices).
    """
    if not max_excess >= 0.0:
        raise ValueError(f"max_excess {max_excess} must be >= 0")
    if max_vertices < 8:
        raise ValueError(f"max_vertices {max_vertices} must be >= 8")


def polytope_cache_key(
    robot: RobotModel,
    max_excess: float = MAX_EXCESS,
    max_vertices: int = MAX_VERTICES,
) -> str:
    """Hash what the fitted polytopes depend on.

    Args:
        robot: Loaded robot.
        max_excess: Fitting parameter [m].
        max_vertices: Fitting parameter.

    Returns:
        Hexadecimal SHA-256 of :data:`POLYTOPE_FIT_VERSION`, the
        parameters, the start DOPs and :func:`robots.primitives.cache_key`
        (robot name, URDF content hash and every geometry object).
    """
    digest = hashlib.sha256()
    digest.update(
        f"polytopes|{POLYTOPE_FIT_VERSION}|{max_excess!r}|{max_vertices}|"
        f"{START_DOPS}|{cache_key(robot)}".encode()
    )
    return digest.hexdigest()


def polytope_cache_path(
    robot: RobotModel,
    max_excess: float = MAX_EXCESS,
    max_vertices: int = MAX_VERTICES,
) -> Path | None:
    """Get the cache file of a robot's polytopes.

    Args:
        robot: Loaded robot.
        max_excess: Fitting parameter [m].
        max_vertices: Fitting parameter.

    Returns:
        The file in :func:`robots.primitives.cache_directory`, or None when
        caching is disabled.
    """
    directory = cache_directory()
    if directory is None:
        return None
    key = polytope_cache_key(robot, max_excess, max_vertices)
    return directory / f"polytopes-{robot.name}-{key[:24]}.npz"


def save_polytopes(
    path: Path, polytopes: tuple[Polytope, ...], key: str
) -> bool:
    """Write polytopes to a cache file atomically (temporary file + rename).

    Args:
        path: Cache file.
        polytopes: Polytopes of :func:`fit_robot_polytopes`.
        key: :func:`polytope_cache_key` of the robot and parameters.

    Returns:
        True when written; False (logged at debug level) when the
        directory cannot be created or written.
    """
    return write_cache_arrays(
        path,
        "polytope",
        version=np.array(POLYTOPE_FIT_VERSION),
        key=np.array(key),
        counts=np.array([len(p.vertices) for p in polytopes]),
        vertices=np.vstack([p.vertices for p in polytopes]),
        excess=np.array([p.excess for p in polytopes], dtype=float),
    )


def load_polytopes(
    path: Path, robot: RobotModel, key: str
) -> tuple[Polytope, ...] | None:
    """Read polytopes from a cache file, validating them.

    Args:
        path: Cache file.
        robot: Robot the polytopes are for.
        key: Expected :func:`polytope_cache_key`.

    Returns:
        The polytopes, or None when the file is missing, unreadable, of
        another version or key, or malformed.
    """
    arrays = read_cache_arrays(path, "polytope")
    if arrays is None:
        return None
    objects = robot.collision_model.geometryObjects
    try:
        version, stored_key = int(arrays["version"]), str(arrays["key"])
        counts, vertices = arrays["counts"], arrays["vertices"]
        excess = arrays["excess"]
        valid = (
            version == POLYTOPE_FIT_VERSION
            and stored_key == key
            and counts.shape == excess.shape == (len(objects),)
            and counts.dtype.kind == "i"
            and bool(np.all(counts >= 4))
            and vertices.shape == (int(counts.sum()), 3)
        )
        if not valid:
            logger.debug("polytope cache %s invalid, refitting", path)
            return None
        splits = np.split(vertices, np.cumsum(counts)[:-1])
        return tuple(
            Polytope(
                name=objects[k].name,
                geometry=k,
                parent_joint=int(objects[k].parentJoint),
                vertices=splits[k],
                excess=float(excess[k]),
            )
            for k in range(len(objects))
        )
    except (KeyError, TypeError, ValueError) as exn:
        logger.debug("polytope cache %s malformed: %s", path, exn)
        return None


def cached_fit_polytopes(
    robot: RobotModel,
    max_excess: float = MAX_EXCESS,
    max_vertices: int = MAX_VERTICES,
) -> tuple[Polytope, ...]:
    """Fit polytopes, reading and writing the on-disk cache.

    Args:
        robot: Loaded robot.
        max_excess: Excess [m] that stops the refinement.
        max_vertices: Largest number of vertices per polytope.

    Returns:
        The polytopes of :func:`fit_robot_polytopes`, from the cache when a
        valid entry exists.

    Raises:
        ValueError: If ``max_excess`` is negative or ``max_vertices`` < 8.
    """
    _check_parameters(max_excess, max_vertices)
    path = polytope_cache_path(robot, max_excess, max_vertices)
    if path is None:
        return fit_robot_polytopes(robot, max_excess, max_vertices)
    key = polytope_cache_key(robot, max_excess, max_vertices)
    polytopes = load_polytopes(path, robot, key)
    if polytopes is None:
        polytopes = fit_robot_polytopes(robot, max_excess, max_vertices)
        save_polytopes(path, polytopes, key)
    return polytopes


@functools.lru_cache(maxsize=None)
def _fit_polytopes(
    robot: RobotModel, max_excess: float, max_vertices: int
) -> tuple[Polytope, ...]:
    """Process-wide cache of :func:`cached_fit_polytopes`."""
    return cached_fit_polytopes(robot, max_excess, max_vertices)


def fit_polytopes(
    robot: RobotModel,
    *,
    max_excess: float = MAX_EXCESS,
    max_vertices: int = MAX_VERTICES,
) -> tuple[Polytope, ...]:
    """Fit outer polytopes to the collision geometry of a robot (cached).

    Cached per process and on disk (:func:`cached_fit_polytopes`).

    Args:
        robot: Loaded robot.
        max_excess: Excess [m] that stops the refinement.
        max_vertices: Largest number of vertices per polytope.

    Returns:
        One polytope per geometry object, in the order of
        ``robot.collision_model.geometryObjects``; each contains its
        object, with an excess of at most ``max_excess`` where
        ``max_vertices`` vertices suffice (see the module docstring).

    Raises:
        ValueError: If ``max_excess`` is negative or ``max_vertices`` < 8.
    """
    _check_parameters(max_excess, max_vertices)
    return _fit_polytopes(robot, float(max_excess), int(max_vertices))


def _face_samples(vertices: np.ndarray, spacing: float) -> np.ndarray:
    """Points on the boundary of conv(vertices): vertices, edges, faces.

    Args:
        vertices: ``(k, 3)`` points [m].
        spacing: Approximate sampling step [m].

    Returns:
        ``(n, 3)`` points [m].
    """
    hull = ConvexHull(vertices)
    samples = [vertices]
    for simplex in hull.simplices:
        triangle = vertices[simplex]
        size = max(
            np.linalg.norm(triangle[1] - triangle[0]),
            np.linalg.norm(triangle[2] - triangle[0]),
            np.linalg.norm(triangle[2] - triangle[1]),
        )
        steps = max(int(np.ceil(size / spacing)), 1)
        i, j = np.meshgrid(np.arange(steps + 1), np.arange(steps + 1))
        keep = i + j <= steps
        u, v = i[keep] / steps, j[keep] / steps
        samples.append(
            triangle[0]
            + np.outer(u, triangle[1] - triangle[0])
            + np.outer(v, triangle[2] - triangle[0])
        )
    return np.vstack(samples)


def _boundary_points(
    geometry_object: pin.GeometryObject, count: int, rng: np.random.Generator
) -> np.ndarray:
    """Points of an object that a containing polytope must contain [m].

    Args:
        geometry_object: Geometry object.
        count: Number of random points for curved primitives.
        rng: Random generator.

    Returns:
        ``(n, 3)`` points in the geometry frame [m]: the hull vertices of
        polytopes; ``count`` random points on the surface of spheres and
        capsules, or on the two rims of cylinders (whose convex hull is
        the cylinder).
    """
    geometry = geometry_object.geometry
    if not isinstance(geometry, _CURVED_TYPES):
        return hull_vertices(geometry_object)
    directions = rng.normal(size=(count, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    radius = float(geometry.radius)
    if isinstance(geometry, coal.Sphere):
        return radius * directions
    half = float(geometry.halfLength)
    signs = np.where(directions[:, 2:] >= 0.0, half, -half)
    if isinstance(geometry, coal.Capsule):
        return radius * directions + signs * np.array([0.0, 0.0, 1.0])
    angles = rng.uniform(0.0, 2.0 * np.pi, count)
    rim = np.column_stack(
        [radius * np.cos(angles), radius * np.sin(angles), signs[:, 0]]
    )
    return rim


def polytope_excess(
    robot: RobotModel,
    polytopes: tuple[Polytope, ...],
    spacing: float = REPORT_SPACING,
    seed: int = 0,
) -> dict[str, tuple[float, float]]:
    """Measure each polytope's excess and containment independently.

    The polytope's faces are sampled every ``spacing`` (plus its
    vertices) and the largest coal distance to the object is the excess.
    Containment: the facets of the polytope are recomputed from its
    vertices (qhull) and the largest violation by the object's hull
    vertices (curved primitives: 2000 random surface points) is reported.

    Args:
        robot: Loaded robot.
        polytopes: One polytope per geometry object, as from
            :func:`fit_polytopes`.
        spacing: Sampling step on the faces [m].
        seed: Seed of the surface samples of curved primitives.

    Returns:
        By object name: ``(excess, violation)`` [m], where a violation <= 0
        means every checked point is inside the polytope.
    """
    rng = np.random.default_rng(seed)
    reports = {}
    for polytope in polytopes:
        geometry_object = robot.collision_model.geometryObjects[
            polytope.geometry
        ]
        placement = geometry_object.placement
        # Polytope in the geometry frame, where the hull is.
        local = (polytope.vertices - placement.translation) @ (
            placement.rotation
        )
        points = _face_samples(local, spacing)
        excess = float(
            point_distances(hull_geometry(geometry_object), points).max()
        )
        facets = ConvexHull(local).equations
        inside = _boundary_points(geometry_object, 2000, rng)
        violation = float(
            np.max(inside @ facets[:, :3].T + facets[:, 3], initial=-np.inf)
        )
        reports[polytope.name] = (excess, violation)
    return reports
