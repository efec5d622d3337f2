r"""Capsules fitted to the collision geometry, for smooth distances.

Polytope distances are not smooth enough to be NLP constraints, so the
posture generator uses capsules (``posegen`` writes their symbolic
distances). :func:`fit_capsules` fits one capsule per collision geometry
object (no merging per link), in the object's parent joint frame, and
every capsule **contains** its geometry:

- meshes, convex polytopes and boxes: the capsule contains every vertex of
  the convex hull, hence (by convexity of capsules) the whole hull and
  every mesh vertex;
- spheres and capsules: the capsule is the same shape;
- cylinders: the least-volume coaxial capsule containing both rim circles
  (a short, wide cylinder gets a sphere).

Fitting a point set: for each of its three principal axes (PCA), the axis
line is placed through the centre of the smallest circle enclosing the
points projected orthogonally to the axis; then, for a few candidate
radii from that circle's radius up to twice it, the shortest segment on
the axis whose capsule contains every point is computed in closed form.
The candidate of least volume :math:`\pi r^2 L + \tfrac43 \pi r^3` wins,
and its radius is finally recomputed as the largest point-to-segment
distance, so containment holds by construction.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.optimize import minimize

from .collision import hull_vertices

if TYPE_CHECKING:
    from .loader import RobotModel

#: Number of candidate radii tried per axis.
RADIUS_CANDIDATES = 16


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
    """

    name: str
    parent_joint: int
    a: np.ndarray
    b: np.ndarray
    radius: float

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


def _enclosing_circle_center(points_2d: np.ndarray) -> np.ndarray:
    """Approximate centre of the smallest circle enclosing 2D points."""
    lower, upper = points_2d.min(axis=0), points_2d.max(axis=0)
    start = 0.5 * (lower + upper)
    scale = max(float(np.max(upper - lower)), 1e-9)

    def radius(center: np.ndarray) -> float:
        return float(np.max(np.linalg.norm(points_2d - center, axis=1)))

    result = minimize(
        radius,
        start,
        method="Nelder-Mead",
        options={"xatol": 1e-7 * scale, "fatol": 1e-9 * scale},
    )
    return result.x if radius(result.x) < radius(start) else start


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
    rho_max = float(rho.max())
    best: tuple[float, float, float] | None = None
    for scale in np.linspace(1.0, 2.0, RADIUS_CANDIDATES):
        radius = max(rho_max * scale, 1e-12)
        # Point i is covered by the end caps when the segment spans
        # [t_i - s_i, t_i + s_i] with s_i = sqrt(r^2 - rho_i^2).
        slack = np.sqrt(np.maximum(radius**2 - rho**2, 0.0))
        start = float(np.max(t - slack))
        end = float(np.min(t + slack))
        if start <= end:  # a sphere on the axis suffices
            start = end = 0.5 * (start + end)
        else:
            start, end = end, start
        beyond = np.maximum(np.maximum(start - t, t - end), 0.0)
        exact_radius = float(np.sqrt(beyond**2 + rho**2).max())
        volume = np.pi * exact_radius**2 * (end - start) + (
            4.0 / 3.0 * np.pi * exact_radius**3
        )
        if best is None or volume < best[2]:
            best = (start, end, volume)
    assert best is not None  # RADIUS_CANDIDATES >= 1
    return best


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
    centroid = points.mean(axis=0)
    centered = points - centroid
    _, _, axes = np.linalg.svd(centered, full_matrices=True)
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for k in range(3):
        axis = axes[k]
        normal_basis = np.delete(axes, k, axis=0)  # (2, 3)
        center_2d = _enclosing_circle_center(centered @ normal_basis.T)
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


def _fit_geometry(geometry_object: pin.GeometryObject) -> Capsule:
    """Fit a capsule to one geometry object, in its parent joint frame."""
    geometry = geometry_object.geometry
    placement = geometry_object.placement
    half_z = np.array([0.0, 0.0, 1.0])
    if isinstance(geometry, coal.Sphere):
        a_local = b_local = np.zeros(3)
        radius = float(geometry.radius)
    elif isinstance(geometry, coal.Capsule):
        a_local = -geometry.halfLength * half_z
        b_local = geometry.halfLength * half_z
        radius = float(geometry.radius)
    elif isinstance(geometry, coal.Cylinder):
        # By symmetry a coaxial capsule contains the cylinder iff it
        # contains one point of each rim circle.
        half_length, radius = geometry.halfLength, float(geometry.radius)
        start, end, _ = _best_segment_on_axis(
            np.array([-half_length, half_length]), np.array([radius, radius])
        )
        a_local, b_local = start * half_z, end * half_z
        beyond = max(half_length - end, 0.0)
        radius = float(np.hypot(beyond, radius))
    else:
        vertices = hull_vertices(geometry_object)
        a_local, b_local, radius = fit_capsule_to_points(vertices)
    return Capsule(
        name=geometry_object.name,
        parent_joint=int(geometry_object.parentJoint),
        a=placement.act(np.asarray(a_local, dtype=float)),
        b=placement.act(np.asarray(b_local, dtype=float)),
        radius=radius,
    )


@functools.lru_cache(maxsize=None)
def fit_capsules(robot: RobotModel) -> tuple[Capsule, ...]:
    """Fit one capsule per collision geometry object of a robot (cached).

    Args:
        robot: Loaded robot.

    Returns:
        Capsules in the order of ``robot.collision_model.geometryObjects``,
        each containing its geometry (see the module docstring).
    """
    return tuple(
        _fit_geometry(g) for g in robot.collision_model.geometryObjects
    )


def capsule_pairs(robot: RobotModel) -> tuple[tuple[int, int], ...]:
    """Index pairs into :func:`fit_capsules` matching the collision pairs.

    Args:
        robot: Loaded robot.

    Returns:
        For each pair of ``robot.collision_pairs``, the indices of its two
        capsules in ``fit_capsules(robot)``, in the same order.
    """
    index = {
        g.name: k for k, g in enumerate(robot.collision_model.geometryObjects)
    }
    return tuple((index[a], index[b]) for a, b in robot.collision_pairs)
