r"""The world a posture lives in: floors, slopes, tables, walls, bars.

An :class:`Environment` is a tuple of named convex obstacles:

:class:`HalfSpace`
    The solid :math:`\{x : n^T (x - p) \le 0\}` below a plane through
    ``point`` with outward unit ``normal`` (floors and slopes at any
    height and tilt).
:class:`Box`
    A box of full ``size`` [m] centred at ``center``, rotated by
    ``rotation`` (tables, steps, walls, boxes to squeeze).
:class:`Bar`
    The points within ``radius`` of the segment ``[a, b]`` (a capsule:
    bars, rails, handles; a cylinder is modelled by the capsule that
    contains it, which is conservative for avoidance).

Every robot link avoids every obstacle, except that a link in contact may
touch the obstacles that support its contact (the obstacles whose surface
passes within :data:`SUPPORT_TOLERANCE` of one of the contact's points,
see :func:`supporting_obstacles`): it may lie on their *support surface*
(:func:`support_face`) but not go into it by more than
:data:`TOUCH_ALLOWANCE` (see
:func:`posegen.constraints.collision.touch_pairs`). The support surface
of a half-space is its plane; of a box, the plane of the face the
contact lies on, over its whole extent (conservative near the face's
edges: a finger reaching past a table's edge still stays above the
table's top plane); of a bar, the bar itself (the NLP separates the
links from it by a plane, exactly).

When a scenario gives no environment, :func:`default_environment` builds
one from the contacts: a horizontal floor under the lowest contact point,
plus a support patch under each planar contact (a slab
:data:`PATCH_THICKNESS` thick whose top face is the contact plane,
extending :data:`PATCH_MARGIN` beyond the contact polygon, oriented by
the contact normal), so that steps, slopes and tables exist by default,
and the bar held by each grasp contact (along the grasp axis, of the
grasp's radius, :data:`GRASP_BAR_HALF_LENGTH` each way). A patch is cut
back on a side where it would come within :data:`PATCH_CLEARANCE` of
another contact that is not above it (the other foot beside a step): the
environment never contradicts the contacts it is built from.

Distances of robot capsules to obstacles are exact: for a half-space, the
signed heights of the capsule's end points minus its radius; for boxes
and bars, a separating plane (see :mod:`posegen.problem`). This module is
numeric only: the ``coal_geometry()`` method of each obstacle (e.g.
:meth:`Box.coal_geometry`) gives the exact shape to verify postures with
coal.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Union

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robust_region.contacts import frame_from_normal

from .exceptions import InvalidInputError

#: Distance [m] within which an obstacle supports a contact point.
SUPPORT_TOLERANCE: float = 0.01

#: Thickness [m] of the default support patch under a contact.
PATCH_THICKNESS: float = 0.03

#: How far [m] the default support patch extends beyond the contact
#: polygon.
PATCH_MARGIN: float = 0.05

#: Clearance [m] kept between a default support patch and the other
#: contacts.
PATCH_CLEARANCE: float = 0.02

#: Half length [m] of the default bar of a grasp contact.
GRASP_BAR_HALF_LENGTH: float = 0.3

#: Name of the default floor.
FLOOR_NAME: str = "floor"

#: Depth [m] by which a link in contact may reach into the support
#: surface of an obstacle supporting its contact (:func:`support_face`):
#: the NLP keeps every vertex of the link's outer polytope at or above
#: the surface less this, so that it may touch the surface (its contact
#: point lies on it) while the mesh check of the result
#: (``DEFAULT_PENETRATION_TOL`` = 5 mm in :mod:`posegen.solve`) passes
#: with a margin.
TOUCH_ALLOWANCE: float = 1e-3

#: Extent [m] of a half-space when drawn or converted to a finite shape.
HALF_SPACE_EXTENT: float = 4.0


def _vector(value: npt.ArrayLike, key: str) -> np.ndarray:
    """A read-only finite 3-vector."""
    array = np.array(value, dtype=float).reshape(-1)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise InvalidInputError(key, value, "expected 3 finite numbers")
    array.setflags(write=False)
    return array


def _unit(value: npt.ArrayLike, key: str) -> np.ndarray:
    """A read-only unit 3-vector."""
    array = np.array(_vector(value, key))
    norm = float(np.linalg.norm(array))
    if norm < 1e-9:
        raise InvalidInputError(key, value, "expected a non-zero vector")
    array /= norm
    array.setflags(write=False)
    return array


def _name(value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise InvalidInputError("name", value, "expected a non-empty string")
    return value


@dataclass(frozen=True)
class HalfSpace:
    """The solid below a plane.

    Attributes:
        name: Obstacle name.
        point: A point of the plane (3,) [m].
        normal: Outward unit normal (3,) [-], from the solid into free
            space.
    """

    name: str
    point: np.ndarray
    normal: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "name", _name(self.name))
        object.__setattr__(self, "point", _vector(self.point, "point"))
        object.__setattr__(self, "normal", _unit(self.normal, "normal"))

    @property
    def offset(self) -> float:
        """:math:`h = n^T p` [m]: the solid is :math:`n^T x \\le h`."""
        return float(self.normal @ self.point)

    def signed_distance(self, points: npt.ArrayLike) -> np.ndarray:
        """Signed distances (n,) [m] of points (n, 3) to the solid."""
        return np.asarray(points, dtype=float) @ self.normal - self.offset

    def coal_geometry(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        """The coal ``Halfspace`` and its placement (identity)."""
        return coal.Halfspace(self.normal, self.offset), pin.SE3.Identity()


@dataclass(frozen=True)
class Box:
    """A rotated box.

    Attributes:
        name: Obstacle name.
        center: Centre (3,) [m].
        rotation: Rotation (3, 3) of the box axes in the world [-].
        size: Full side lengths (3,) [m], all > 0.
    """

    name: str
    center: np.ndarray
    rotation: np.ndarray
    size: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "name", _name(self.name))
        object.__setattr__(self, "center", _vector(self.center, "center"))
        size = _vector(self.size, "size")
        if not np.all(size > 0):
            raise InvalidInputError("size", self.size, "expected sizes > 0")
        object.__setattr__(self, "size", size)
        rotation = np.array(self.rotation, dtype=float)
        if rotation.shape != (3, 3) or not np.allclose(
            rotation.T @ rotation, np.eye(3), atol=1e-6
        ):
            raise InvalidInputError(
                "rotation", self.rotation, "expected a rotation matrix"
            )
        rotation.setflags(write=False)
        object.__setattr__(self, "rotation", rotation)

    @property
    def vertices(self) -> np.ndarray:
        """The 8 corners (8, 3) [m]."""
        signs = np.array(
            [[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)],
            dtype=float,
        )
        return self.center + (0.5 * signs * self.size) @ self.rotation.T

    def signed_distance(self, points: npt.ArrayLike) -> np.ndarray:
        """Exact signed distances (n,) [m] of points (n, 3) to the box."""
        local = (np.asarray(points, dtype=float) - self.center) @ self.rotation
        q = np.abs(local) - 0.5 * self.size
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
        inside = np.minimum(q.max(axis=-1), 0.0)
        return outside + inside

    def coal_geometry(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        """The coal ``Box`` and its placement."""
        return (
            coal.Box(*(float(s) for s in self.size)),
            pin.SE3(self.rotation, self.center),
        )


@dataclass(frozen=True)
class Bar:
    """A capsule obstacle (bar, rail, handle).

    Attributes:
        name: Obstacle name.
        a: One end of the axis (3,) [m].
        b: Other end of the axis (3,) [m].
        radius: Radius [m] > 0.
    """

    name: str
    a: np.ndarray
    b: np.ndarray
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "name", _name(self.name))
        object.__setattr__(self, "a", _vector(self.a, "a"))
        object.__setattr__(self, "b", _vector(self.b, "b"))
        if not (math.isfinite(self.radius) and self.radius > 0):
            raise InvalidInputError("radius", self.radius, "expected > 0")
        object.__setattr__(self, "radius", float(self.radius))

    @property
    def length(self) -> float:
        """Axis length [m]."""
        return float(np.linalg.norm(self.b - self.a))

    def signed_distance(self, points: npt.ArrayLike) -> np.ndarray:
        """Exact signed distances (n,) [m] of points (n, 3) to the bar."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        axis = self.b - self.a
        length2 = float(axis @ axis)
        t = (
            np.zeros(len(p))
            if length2 == 0
            else np.clip((p - self.a) @ axis / length2, 0.0, 1.0)
        )
        closest = self.a + t[:, None] * axis
        return np.linalg.norm(p - closest, axis=1) - self.radius

    def coal_geometry(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        """The coal ``Capsule`` (axis along its z) and its placement."""
        axis = self.b - self.a
        length = float(np.linalg.norm(axis))
        z = axis / length if length > 0 else np.array([0.0, 0.0, 1.0])
        rotation = frame_from_normal(z)
        return (
            coal.Capsule(self.radius, length),
            pin.SE3(rotation, 0.5 * (self.a + self.b)),
        )


Obstacle = Union[HalfSpace, Box, Bar]


@dataclass(frozen=True)
class Environment:
    """Named convex obstacles.

    Attributes:
        obstacles: The obstacles, with unique names.
    """

    obstacles: tuple[Obstacle, ...] = ()

    def __post_init__(self) -> None:
        obstacles = tuple(self.obstacles)
        names = [o.name for o in obstacles]
        for name in names:
            if names.count(name) > 1:
                raise InvalidInputError(
                    "environment", name, "obstacle names must be unique"
                )
        for obstacle in obstacles:
            if not isinstance(obstacle, (HalfSpace, Box, Bar)):
                raise InvalidInputError(
                    "environment", obstacle, "expected HalfSpace, Box or Bar"
                )
        object.__setattr__(self, "obstacles", obstacles)

    def __len__(self) -> int:
        return len(self.obstacles)

    def __iter__(self):  # noqa: D105
        return iter(self.obstacles)

    def names(self) -> tuple[str, ...]:
        """Obstacle names, in order."""
        return tuple(o.name for o in self.obstacles)

    def signed_distance(self, points: npt.ArrayLike) -> np.ndarray:
        """Signed distances (n, n_obstacles) [m] of points (n, 3)."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        if not self.obstacles:
            return np.zeros((len(p), 0))
        return np.column_stack([o.signed_distance(p) for o in self.obstacles])


def supporting_obstacles(
    environment: Environment,
    points: npt.ArrayLike,
    normal: npt.ArrayLike | None = None,
    tol: float = SUPPORT_TOLERANCE,
) -> tuple[int, ...]:
    """Obstacles that support a contact.

    An obstacle supports a contact when one of the contact points is
    within ``tol`` of its surface, or when the contact lies in the plane
    of one of its faces whose outward normal is the contact normal (to
    within 5 degrees): e.g. the patch under the other foot on the same
    slope, which is the same surface.

    Args:
        environment: The environment.
        points: World contact points (k, 3) [m].
        normal: Contact normal (3,) [-], from the environment into the
            robot (None: only the distance test).
        tol: Largest distance [m] between a supporting obstacle's surface
            and a contact point.

    Returns:
        Indices of the supporting obstacles.
    """
    p = np.atleast_2d(np.asarray(points, dtype=float))
    distances = environment.signed_distance(p)
    close = (np.abs(distances) <= tol).any(axis=0)
    if normal is not None:
        n = _unit(normal, "normal")
        for k, obstacle in enumerate(environment.obstacles):
            if close[k]:
                continue
            for face_normal, offset in _faces(obstacle):
                if face_normal @ n >= math.cos(math.radians(5.0)) and np.all(
                    np.abs(p @ face_normal - offset) <= tol
                ):
                    close[k] = True
    return tuple(int(k) for k in np.flatnonzero(close))


def _faces(obstacle: Obstacle) -> list[tuple[np.ndarray, float]]:
    """Planar faces ``(outward unit normal, offset)`` of an obstacle.

    A box's faces are in the order of :func:`box_face_vertices`: face
    ``2 a + s`` is normal to its axis ``a`` (0, 1, 2), on the negative
    (``s = 0``) or positive (``s = 1``) side.
    """
    if isinstance(obstacle, HalfSpace):
        return [(obstacle.normal, obstacle.offset)]
    if isinstance(obstacle, Box):
        faces = []
        for axis in range(3):
            for sign in (-1.0, 1.0):
                n = sign * obstacle.rotation[:, axis]
                faces.append(
                    (n, float(n @ obstacle.center) + 0.5 * obstacle.size[axis])
                )
        return faces
    return []


def box_face_vertices(face: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Corners of a box face and of the opposite face.

    The corners are indexed as in :attr:`Box.vertices` (corner ``4 i_x +
    2 i_y + i_z`` at ``center + R (s * size / 2)``, ``s_j = 2 i_j - 1``).
    Face ``2 a + s`` is normal to box axis ``a``, on the side of sign
    ``2 s - 1``.

    Args:
        face: Face index in ``0..5``.

    Returns:
        The 4 corner indices of the face and the 4 of the opposite face.

    Raises:
        InvalidInputError: If ``face`` is not in ``0..5``.
    """
    if isinstance(face, bool) or face not in range(6):
        raise InvalidInputError("face", face, "expected an index in 0..5")
    axis, side = divmod(face, 2)
    bit = 4 >> axis
    on = tuple(k for k in range(8) if bool(k & bit) == bool(side))
    off = tuple(k for k in range(8) if bool(k & bit) != bool(side))
    return on, off


def face_plane(
    obstacle: HalfSpace | Box, face: int
) -> tuple[np.ndarray, float]:
    """Plane ``(outward unit normal n, offset h)`` of an obstacle's face.

    The obstacle lies in :math:`n^T x \\le h` (a box: entirely, not only
    its face).

    Args:
        obstacle: A half-space (face 0) or a box (faces ``0..5``, see
            :func:`box_face_vertices`).
        face: Face index.

    Returns:
        The unit normal (3,) [-] and the offset [m].

    Raises:
        InvalidInputError: If the obstacle is a bar or ``face`` is out of
            range.
    """
    if not isinstance(obstacle, (HalfSpace, Box)):
        raise InvalidInputError(
            "obstacle", obstacle, "expected a half-space or a box"
        )
    faces = _faces(obstacle)
    if isinstance(face, bool) or face not in range(len(faces)):
        raise InvalidInputError(
            "face", face, f"expected an index in 0..{len(faces) - 1}"
        )
    normal, offset = faces[face]
    return np.array(normal), float(offset)


def support_surface_distance(
    obstacle: Obstacle, face: int | None, points: npt.ArrayLike
) -> np.ndarray:
    """Signed distances (n,) [m] of points (n, 3) to a support surface.

    The support surface of :func:`support_face`: the plane
    :math:`n^T x = h` of a half-space or of a box face (distance
    :math:`n^T x - h`), which has the whole obstacle on its negative side,
    so that a point at distance :math:`\\ge -\\delta` from it is at most
    :math:`\\delta` inside the obstacle; for a bar, the bar itself
    (:meth:`Bar.signed_distance`).

    Args:
        obstacle: The obstacle.
        face: Its face (:func:`support_face`; None for a half-space's
            only face or a bar).
        points: World points (n, 3) [m].

    Raises:
        InvalidInputError: If ``face`` is not a face of a box.
    """
    p = np.atleast_2d(np.asarray(points, dtype=float))
    if isinstance(obstacle, Bar):
        return obstacle.signed_distance(p)
    if face is None and isinstance(obstacle, HalfSpace):
        face = 0
    if face is None:
        raise InvalidInputError("face", face, "expected a box face 0..5")
    normal, offset = face_plane(obstacle, face)
    return p @ normal - offset


def support_face(
    obstacle: Obstacle,
    points: npt.ArrayLike,
    normal: npt.ArrayLike | None = None,
) -> int | None:
    """The face of an obstacle that a contact lies on.

    A half-space has one face (0). For a box, the face whose plane is
    nearest to the contact points (smallest largest distance), ties (a
    contact at an edge, within 1 mm) broken by the face whose outward
    normal is closest to the contact normal. A bar has no planar face
    (None): its support surface is the bar itself.

    Args:
        obstacle: The supporting obstacle.
        points: World contact points (k, 3) [m].
        normal: Contact normal (3,) [-], from the environment into the
            robot (None: distances only).

    Returns:
        The face index (see :func:`box_face_vertices`), or None for a bar.
    """
    if isinstance(obstacle, Bar):
        return None
    if isinstance(obstacle, HalfSpace):
        return 0
    p = np.atleast_2d(np.asarray(points, dtype=float))
    n = None if normal is None else _unit(normal, "normal")
    faces = _faces(obstacle)
    gaps = np.array(
        [
            np.abs(p @ face_normal - offset).max()
            for face_normal, offset in faces
        ]
    )
    near = np.flatnonzero(gaps <= gaps.min() + 1e-3)
    if n is None or len(near) == 1:
        return int(near[np.argmin(gaps[near])])
    alignment = [float(faces[k][0] @ n) for k in near]
    return int(near[int(np.argmax(alignment))])


def support_patch(
    name: str,
    placement: pin.SE3,
    points: npt.ArrayLike,
    *,
    margin: float = PATCH_MARGIN,
    thickness: float = PATCH_THICKNESS,
    keep_out: Sequence[np.ndarray] = (),
    clearance: float = PATCH_CLEARANCE,
) -> Box:
    """The slab under a contact.

    Args:
        name: Box name.
        placement: World placement of the contact surface frame (z axis:
            normal into the robot).
        points: Contact points (k, 3) in the surface frame [m] (z = 0).
        margin: Extension beyond the points' bounding rectangle [m].
        thickness: Slab thickness [m] below the contact plane.
        keep_out: World points (m, 3) of the other contacts [m]: the
            extension is cut back, side by side, so that the slab stays
            ``clearance`` away from every other contact that is not
            above its top face (a foot beside a step's edge).
        clearance: See ``keep_out`` [m].

    Returns:
        A box whose top face is the contact plane.
    """
    local = np.atleast_2d(np.asarray(points, dtype=float))
    lower = local[:, :2].min(axis=0)
    upper = local[:, :2].max(axis=0)
    low_margin = np.full(2, float(margin))
    high_margin = np.full(2, float(margin))
    for other in keep_out:
        world = np.atleast_2d(np.asarray(other, dtype=float))
        rel = (world - placement.translation) @ placement.rotation
        if rel[:, 2].min() > clearance:  # above the top face: no conflict
            continue
        other_low = rel[:, :2].min(axis=0)
        other_high = rel[:, :2].max(axis=0)
        for axis in range(2):
            across = 1 - axis
            overlaps = (
                other_low[across] < upper[across] + margin + clearance
                and other_high[across] > lower[across] - margin - clearance
            )
            if not overlaps:
                continue
            if other_low[axis] >= upper[axis]:
                gap = other_low[axis] - upper[axis] - clearance
                high_margin[axis] = min(high_margin[axis], max(gap, 0.0))
            elif other_high[axis] <= lower[axis]:
                gap = lower[axis] - other_high[axis] - clearance
                low_margin[axis] = min(low_margin[axis], max(gap, 0.0))
            elif (
                other_low[axis] + other_high[axis] > lower[axis] + upper[axis]
            ):  # overlapping rectangles: no extension towards the other
                high_margin[axis] = 0.0
            else:
                low_margin[axis] = 0.0
    lower = lower - low_margin
    upper = upper + high_margin
    centre_local = np.array(
        [*(0.5 * (lower + upper)), -0.5 * thickness], dtype=float
    )
    rotation = np.asarray(placement.rotation, dtype=float)
    return Box(
        name,
        placement.act(centre_local),
        rotation,
        np.array([*(upper - lower), thickness]),
    )


def default_environment(
    contacts: Iterable[tuple[str, pin.SE3, npt.ArrayLike]],
    *,
    floor: bool = True,
    vertical: npt.ArrayLike = (0.0, 0.0, 1.0),
    patches: Sequence[bool] | None = None,
    bars: Sequence[float | None] | None = None,
) -> Environment:
    """The environment implied by the contacts.

    Args:
        contacts: ``(name, world placement of the surface frame, surface
            points (k, 3) [m])`` of each contact.
        floor: Add the horizontal floor under the lowest contact point.
        vertical: Upward unit vector (minus gravity's direction) [-].
        patches: Per contact, whether it gets a support patch (default:
            all).
        bars: Per contact, the radius [m] of the bar it grasps, or None
            (default: none): a grasp's bar runs along the surface x axis
            through its origin, :data:`GRASP_BAR_HALF_LENGTH` each way.

    Returns:
        The floor (named :data:`FLOOR_NAME`), one support patch per
        contact (named ``"<contact>_support"``; patches already inside
        the floor are left out) and one bar per grasp (named
        ``"<contact>_bar"``).

    Raises:
        InvalidInputError: If ``patches`` or ``bars`` does not have one
            entry per contact, or a bar radius is not positive.
    """
    up = _unit(vertical, "vertical")
    contacts = list(contacts)
    obstacles: list[Obstacle] = []
    floor_obstacle: HalfSpace | None = None
    if floor and contacts:
        world = np.vstack(
            [
                np.atleast_2d(np.asarray(points, dtype=float))
                @ placement.rotation.T
                + placement.translation
                for _, placement, points in contacts
            ]
        )
        lowest = world[int(np.argmin(world @ up))]
        floor_obstacle = HalfSpace(FLOOR_NAME, lowest, up)
        obstacles.append(floor_obstacle)
    wanted = [True] * len(contacts) if patches is None else list(patches)
    radii = [None] * len(contacts) if bars is None else list(bars)
    for key, values in (("patches", wanted), ("bars", radii)):
        if len(values) != len(contacts):
            raise InvalidInputError(
                key, len(values), f"expected {len(contacts)} entries"
            )
    world_points = [
        np.atleast_2d(np.asarray(points, dtype=float)) @ placement.rotation.T
        + placement.translation
        for _, placement, points in contacts
    ]
    for index, ((name, placement, points), keep) in enumerate(
        zip(contacts, wanted)
    ):
        if not keep:
            continue
        patch = support_patch(
            f"{name}_support",
            placement,
            points,
            keep_out=[w for j, w in enumerate(world_points) if j != index],
        )
        if floor_obstacle is not None and np.all(
            floor_obstacle.signed_distance(patch.vertices) <= 1e-9
        ):
            continue
        obstacles.append(patch)
    for (name, placement, _), radius in zip(contacts, radii):
        if radius is None:
            continue
        half = GRASP_BAR_HALF_LENGTH * np.asarray(placement.rotation[:, 0])
        origin = np.asarray(placement.translation)
        obstacles.append(
            Bar(f"{name}_bar", origin - half, origin + half, float(radius))
        )
    return Environment(tuple(obstacles))


_OBSTACLE_KEYS: Mapping[str, set[str]] = {
    "plane": {"type", "name", "point", "normal"},
    "box": {"type", "name", "center", "rpy", "size"},
    "bar": {"type", "name", "a", "b", "radius"},
}


def obstacle_from_dict(data: Mapping[str, Any]) -> Obstacle:
    """Build an obstacle from its JSON object.

    Forms: ``{"type": "plane", "name", "point": [x, y, z], "normal":
    [nx, ny, nz]}``; ``{"type": "box", "name", "center", "rpy" (optional,
    [rad]), "size": [sx, sy, sz]}`` (full sizes [m]); ``{"type": "bar",
    "name", "a", "b", "radius"}`` [m] (``"cylinder"`` and ``"capsule"`` are
    synonyms of ``"bar"``).

    Raises:
        InvalidInputError: On an unknown type, a missing or unknown key or
            a bad value.
    """
    if not isinstance(data, Mapping):
        raise InvalidInputError("obstacle", data, "expected an object")
    kind = data.get("type")
    if kind in ("cylinder", "capsule"):
        kind = "bar"
    if not isinstance(kind, str) or kind not in _OBSTACLE_KEYS:
        raise InvalidInputError(
            "type", data.get("type"), "expected plane, box, bar or cylinder"
        )
    keys = _OBSTACLE_KEYS[kind]
    extra = set(data) - keys
    if extra:
        raise InvalidInputError(sorted(extra)[0], data, "unknown key")
    missing = keys - set(data) - {"rpy"}
    if missing:
        raise InvalidInputError(sorted(missing)[0], data, "missing key")
    if kind == "plane":
        return HalfSpace(data["name"], data["point"], data["normal"])
    if kind == "box":
        rpy = _vector(data.get("rpy", (0.0, 0.0, 0.0)), "rpy")
        return Box(
            data["name"],
            data["center"],
            pin.rpy.rpyToMatrix(np.array(rpy)),
            data["size"],
        )
    radius = data["radius"]
    if isinstance(radius, bool) or not isinstance(radius, (int, float)):
        raise InvalidInputError("radius", radius, "expected a number")
    return Bar(data["name"], data["a"], data["b"], float(radius))


def obstacle_to_dict(obstacle: Obstacle) -> dict[str, Any]:
    """The JSON object of an obstacle.

    The inverse of :func:`obstacle_from_dict`.
    """
    if isinstance(obstacle, HalfSpace):
        return {
            "type": "plane",
            "name": obstacle.name,
            "point": obstacle.point.tolist(),
            "normal": obstacle.normal.tolist(),
        }
    if isinstance(obstacle, Box):
        return {
            "type": "box",
            "name": obstacle.name,
            "center": obstacle.center.tolist(),
            "rpy": pin.rpy.matrixToRpy(obstacle.rotation).tolist(),
            "size": obstacle.size.tolist(),
        }
    return {
        "type": "bar",
        "name": obstacle.name,
        "a": obstacle.a.tolist(),
        "b": obstacle.b.tolist(),
        "radius": obstacle.radius,
    }


def environment_from_list(items: Sequence[Any]) -> Environment:
    """Build an environment from a JSON list of obstacles.

    Raises:
        InvalidInputError: On a malformed obstacle (its index is named)
            or duplicate names.
    """
    if not isinstance(items, (list, tuple)):
        raise InvalidInputError("environment", items, "expected a list")
    obstacles = []
    for index, item in enumerate(items):
        try:
            obstacles.append(obstacle_from_dict(item))
        except InvalidInputError as exn:
            raise InvalidInputError(
                f"environment[{index}].{exn.field}", exn.value, exn.reason
            ) from exn
    return Environment(tuple(obstacles))
