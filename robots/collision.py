"""Collision validation on the real geometry, with coal.

Mesh-mesh distances with coal take about 200 ms for all of talos's pairs,
while distances between the meshes' convex hulls take well under 1 ms per
pair, so validation runs on convex hulls: :func:`hull_geometry` builds them
once per geometry object (``BVHModel.buildConvexHull(True, "Qt")``), and
primitive shapes (spheres, cylinders, boxes, capsules) are used as they
are. A convex hull contains its mesh, so a pair that is collision-free on
hulls is collision-free on meshes; distances are signed (negative is
penetration depth, computed by coal's EPA).

The symbolic (CasADi) capsule distances used by the posture generator live
in ``posegen``; this module is numeric only.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .exceptions import UnknownGeometryError, UnsupportedGeometryError

if TYPE_CHECKING:
    from .loader import RobotModel

logger = logging.getLogger(__name__)

#: coal geometry classes used as they are (no hull needed).
PRIMITIVE_TYPES: tuple[type, ...] = (
    coal.Sphere,
    coal.Cylinder,
    coal.Box,
    coal.Capsule,
    coal.Convex,
)

#: Names of the supported coal geometry classes, for error messages.
SUPPORTED_TYPES: tuple[str, ...] = tuple(
    sorted(
        ["BVHModelOBBRSS", "BVHModelBase"]
        + [t.__name__ for t in PRIMITIVE_TYPES]
    )
)


def hull_geometry(
    geometry_object: pin.GeometryObject,
) -> coal.CollisionGeometry:
    """Get the convex geometry used to validate a geometry object.

    Meshes (coal ``BVHModel``) are replaced by their convex hull, computed by
    qhull through coal; primitives are returned unchanged. Pinocchio has
    already applied ``meshScale`` to the mesh vertices when loading, so the
    hull is in the geometry frame, at scale.

    Args:
        geometry_object: Pinocchio geometry object.

    Returns:
        A convex coal geometry expressed in the geometry object's frame
        (placed by ``geometry_object.placement`` in its parent joint frame).

    Raises:
        UnsupportedGeometryError: If the geometry is neither a mesh nor a
            supported primitive.
    """
    geometry = geometry_object.geometry
    if isinstance(geometry, PRIMITIVE_TYPES):
        return geometry
    if isinstance(geometry, coal.BVHModelBase):
        if geometry.convex is None:
            geometry.buildConvexHull(True, "Qt")
        return geometry.convex
    raise UnsupportedGeometryError(
        geometry_object.name, type(geometry).__name__, SUPPORTED_TYPES
    )


def hull_vertices(geometry_object: pin.GeometryObject) -> np.ndarray:
    """Get the vertices of a geometry object's convex hull.

    Args:
        geometry_object: Pinocchio geometry object whose geometry is a mesh,
            a convex polytope or a box.

    Returns:
        ``(n, 3)`` vertices in the geometry object's frame [m].

    Raises:
        UnsupportedGeometryError: If the geometry is a curved primitive
            (sphere, cylinder, capsule) that has no vertices.
    """
    geometry = hull_geometry(geometry_object)
    if isinstance(geometry, coal.Convex):
        return np.array(geometry.points(), dtype=float)
    if isinstance(geometry, coal.Box):
        half = np.asarray(geometry.halfSide, dtype=float)
        signs = np.array(
            [
                [sx, sy, sz]
                for sx in (-1, 1)
                for sy in (-1, 1)
                for sz in (-1, 1)
            ],
            dtype=float,
        )
        return signs * half
    raise UnsupportedGeometryError(
        geometry_object.name,
        type(geometry).__name__,
        ["BVHModelOBBRSS", "Box", "Convex"],
    )


def _to_transform(placement: pin.SE3) -> coal.Transform3s:
    """Convert a Pinocchio placement to a coal transform."""
    return coal.Transform3s(placement.rotation, placement.translation)


def pair_distances(
    model: pin.Model,
    collision_model: pin.GeometryModel,
    hulls: Sequence[coal.CollisionGeometry],
    q: npt.ArrayLike,
    index_pairs: Iterable[tuple[int, int]],
) -> np.ndarray:
    """Compute signed distances between geometry objects at a configuration.

    This is the low-level routine behind :func:`check_collisions`, usable
    before a :class:`robots.RobotModel` exists.

    Args:
        model: Pinocchio model.
        collision_model: Geometry model matching ``model``.
        hulls: Convex geometry of each geometry object, indexed like
            ``collision_model.geometryObjects`` (see :func:`hull_geometry`).
        q: Configuration vector of size ``model.nq``.
        index_pairs: Pairs of geometry object indices.

    Returns:
        Signed distance of each pair [m], negative when penetrating.
    """
    q = np.asarray(q, dtype=float)
    data = model.createData()
    geometry_data = pin.GeometryData(collision_model)
    pin.updateGeometryPlacements(
        model, data, collision_model, geometry_data, q
    )
    transforms = [_to_transform(m) for m in geometry_data.oMg]
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    distances = []
    for i, j in index_pairs:
        result = coal.DistanceResult()
        distances.append(
            coal.distance(
                hulls[i],
                transforms[i],
                hulls[j],
                transforms[j],
                request,
                result,
            )
        )
    return np.array(distances, dtype=float)


class PairDistance(NamedTuple):
    """Signed distance between two geometry objects.

    Attributes:
        pair: Names of the two geometry objects.
        distance: Signed distance [m], negative when penetrating.
    """

    pair: tuple[str, str]
    distance: float


@dataclass(frozen=True)
class CollisionReport:
    """Signed distances of collision pairs at one configuration.

    Attributes:
        pairs: Names of the geometry objects of each pair.
        distances: Signed distance of each pair [m] (convex hulls), negative
            when penetrating; read-only.
    """

    pairs: tuple[tuple[str, str], ...]
    distances: np.ndarray

    @property
    def worst(self) -> PairDistance | None:
        """Closest pair and its distance, or None when there is no pair."""
        if not self.pairs:
            return None
        k = int(np.argmin(self.distances))
        return PairDistance(self.pairs[k], float(self.distances[k]))

    def penetrations(self, threshold: float = 0.0) -> tuple[PairDistance, ...]:
        """List the pairs closer than a threshold, closest first.

        Args:
            threshold: Distance [m] below which a pair is reported; 0 lists
                penetrating pairs, a positive value adds a safety margin.

        Returns:
            The pairs whose distance is strictly below ``threshold``.
        """
        order = np.argsort(self.distances)
        return tuple(
            PairDistance(self.pairs[k], float(self.distances[k]))
            for k in order
            if self.distances[k] < threshold
        )

    def is_collision_free(self, margin: float = 0.0) -> bool:
        """Tell whether every pair is at least ``margin`` apart.

        Args:
            margin: Minimum distance [m] required between every pair.

        Returns:
            True when no pair is closer than ``margin``.
        """
        return not self.penetrations(margin)


def check_collisions(
    robot: RobotModel,
    q: npt.ArrayLike,
    pairs: Iterable[tuple[str, str]] | None = None,
) -> CollisionReport:
    """Compute signed distances between the robot's convex hulls.

    Args:
        robot: Loaded robot.
        q: Configuration vector of size ``robot.model.nq``.
        pairs: Pairs of geometry object names; defaults to
            ``robot.collision_pairs``.

    Returns:
        The distance of every pair.

    Raises:
        UnknownGeometryError: If a pair names an unknown geometry object.
        ValueError: If ``q`` does not have size ``robot.model.nq``.
    """
    q = np.atleast_1d(np.asarray(q, dtype=float))
    if q.shape != (robot.model.nq,):
        raise ValueError(
            f"q has shape {q.shape}, expected ({robot.model.nq},)"
        )
    name_pairs = tuple(robot.collision_pairs if pairs is None else pairs)
    names = [g.name for g in robot.collision_model.geometryObjects]
    index = {name: k for k, name in enumerate(names)}
    index_pairs = []
    for first, second in name_pairs:
        for name in (first, second):
            if name not in index:
                raise UnknownGeometryError(name, names)
        index_pairs.append((index[first], index[second]))
    distances = pair_distances(
        robot.model, robot.collision_model, robot.hulls, q, index_pairs
    )
    distances.setflags(write=False)
    return CollisionReport(
        pairs=tuple((a, b) for a, b in name_pairs), distances=distances
    )
