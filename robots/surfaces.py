"""Named contact surfaces of the humanoids: soles and hands.

A :class:`ContactSurface` is attached to a Pinocchio frame by a fixed
``offset``. Its z axis is the contact normal pointing from the environment
into the robot, like a sole frame when standing, and its contact points
are expressed in the surface frame.

Feet (kind ``"surface"``, 4 points):
    The points are the four corners of the bounding box, in the sole frame,
    of the vertices of the foot's collision geometry (its convex hull),
    taken at the bottom of that box: the offset moves the sole frame's
    origin down (or up) to the lowest vertex, so z = 0 of the surface frame
    is the sole plane. When the foot's collision geometry is made of
    spheres (g1), the points are the sphere bottoms instead (the points the
    spheres touch the ground with) and the offset puts z = 0 at their
    plane.

Hands (kind ``"point"``, 1 point):
    The contact point is the tip of the hand along its distal axis (wrist
    to fingers): the farthest vertex, along that axis, of the visual
    geometry attached to the hand frame's parent joint and, at the
    reference configuration, of the collision hulls of that joint and of
    the joints below it (the fingers), projected onto the axis through the
    frame origin. So when the hand pushes along its distal axis on a table,
    no finger is below the contact point's plane. The visual geometry is
    used because some hands (g1's rubber hand) have no collision geometry.
    The surface normal (z axis) is minus the distal axis, pointing back
    into the arm.

Planar faces (kind ``"surface"``, 4 points): palms, forearms, knees.
    :func:`planar_surface` builds a face of a link from the direction the
    face looks at (its *outward* direction ``n``, from the robot to the
    environment, expressed in the link frame) and the vertices ``V`` of
    the convex hulls of the link's geometry (and, for hands, of the links
    below it, the fingers), at a reference configuration:

    * the surface z axis is ``-n`` and the plane z = 0 is the supporting
      plane ``n . v = max(n . V)`` of the hulls, so every hull vertex has
      z >= 0: when the face lies flat on a table nothing goes below it.
      ``V`` holds the geometry of the selected links in both the
      collision model and the fallback (visual) model, and every
      collision hull on the link's joint;
    * the *footprint* is the part of one hull within ``max_gap`` of that
      plane (the slab 0 <= z <= ``max_gap``), projected on the plane, and
      optionally restricted to a band along the rectangle's length axis
      (``region``); every point of the footprint is within ``max_gap`` of
      the hull;
    * the contact points are the corners of a rectangle centred on the
      footprint's centroid, of at most the requested size, shrunk until it
      fits in the footprint; its length runs along ``length_axis``.

Grasps (kind ``"grasp"``): a hand closed on a bar.
    :func:`grasp_surface` places the surface frame on the axis of a bar
    of given ``radius`` held by the hand: the x axis along the bar, the z
    axis the *approach* direction (from the bar towards the palm, so the
    bar pushing on the palm pushes along +z, into the robot as for every
    surface). The contact points are where the hand touches the bar: for
    each convex hull rigidly attached to the hand (the hand's joint and
    the joints below it, at a reference configuration) that comes within
    ``touch_tolerance`` of the bar surface, the point of the bar surface
    nearest to it; no hull may enter the bar. Unlike the planar kinds,
    each point has its own normal (:attr:`ContactSurface.normals`): the
    bar's outward radial direction there, the direction in which the bar
    pushes the hand. A friction cone at each point, with points on
    opposite sides of the bar, makes the grasp *bilateral*: radial forces
    in the directions the hand wraps, forces the other way and along the
    bar by friction under squeezing.

Custom surfaces:
    :func:`custom_surface` builds a user-defined surface from a frame, a
    placement (position and roll-pitch-yaw) and points (and normals, for
    a grasp), and validates them.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from .collision import hull_geometry, hull_vertices
from .exceptions import (
    InvalidSurfaceError,
    UnknownFrameError,
    UnsupportedGeometryError,
)

if TYPE_CHECKING:
    from .loader import RobotModel

logger = logging.getLogger(__name__)

#: Valid values of :attr:`ContactSurface.kind`.
SURFACE_KINDS: tuple[str, ...] = ("point", "surface", "grasp")

#: Largest gap [m] between a bar and a hull of the hand for the hull to
#: carry a contact point of a grasp (:func:`grasp_surface`).
GRASP_TOUCH_TOLERANCE = 5e-3

#: Half length [m] of the bar segment a grasp is measured against.
GRASP_BAR_HALF_LENGTH = 0.2

#: Tolerance [m] on the coplanarity of sphere contact points.
COPLANARITY_TOLERANCE = 1e-6

#: Default depth [m] of the footprint of a planar face: its contact points
#: are at most this far from the link's hull.
CONTACT_GAP = 5e-3

#: Largest ``|z|`` [m] of the points given to :func:`custom_surface`; they are
#: projected on z = 0.
PLANARITY_TOLERANCE = 1e-9

#: Chebyshev radius [m] below which a footprint is considered empty.
_EMPTY_RADIUS = 1e-7


@dataclass(frozen=True)
class ContactSurface:
    """A contact surface (or point) attached to a robot frame.

    Attributes:
        name: Surface name, e.g. ``"left_foot"`` or ``"right_hand"``.
        frame: Name of the Pinocchio frame the surface is attached to.
        offset: Fixed placement of the surface frame in ``frame``. Its z axis
            is the contact normal, pointing from the environment into the
            robot.
        points: ``(k, 3)`` contact points in the surface frame [m],
            read-only; they lie in the plane z = 0 (except for a grasp).
        kind: ``"surface"`` (6D placement constraint), ``"point"`` (3D
            position constraint) or ``"grasp"`` (a hand closed on a bar
            along the surface x axis, see :func:`grasp_surface`).
        normals: ``(k, 3)`` unit contact normals in the surface frame
            (from the environment into the robot), read-only: required
            for a grasp, None otherwise (every normal is then the z axis,
            see :attr:`point_normals`).
    """

    name: str
    frame: str
    offset: pin.SE3
    points: np.ndarray
    kind: str
    normals: np.ndarray | None = None

    def __post_init__(self) -> None:
        """Validate the kind and points, and freeze read-only copies.

        Raises:
            InvalidSurfaceError: If the kind is unknown, or the points are not
                a non-empty ``(k, 3)`` array of finite numbers. It derives
                from :class:`ValueError`.
        """
        if self.kind not in SURFACE_KINDS:
            raise InvalidSurfaceError(
                self.name,
                "kind",
                self.kind,
                "one of " + ", ".join(repr(k) for k in SURFACE_KINDS),
            )
        points = np.array(self.points, dtype=float, copy=True)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
            raise InvalidSurfaceError(
                self.name,
                "points shape",
                points.shape,
                "(k, 3) with k >= 1",
            )
        if not np.all(np.isfinite(points)):
            raise InvalidSurfaceError(
                self.name, "points", points.tolist(), "finite numbers"
            )
        points.setflags(write=False)
        # Frozen dataclass: store the read-only copies with object.__setattr__.
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "offset", pin.SE3(self.offset))
        if (self.normals is None) != (self.kind != "grasp"):
            raise InvalidSurfaceError(
                self.name,
                "normals",
                None if self.normals is None else "given",
                "per-point normals for a grasp surface, none otherwise",
            )
        if self.normals is not None:
            normals = np.array(self.normals, dtype=float, copy=True)
            if normals.shape != points.shape or not np.all(
                np.isfinite(normals)
            ):
                raise InvalidSurfaceError(
                    self.name,
                    "normals",
                    normals.tolist(),
                    f"{points.shape} finite numbers, one normal per point",
                )
            norms = np.linalg.norm(normals, axis=1)
            if np.any(np.abs(norms - 1.0) > 1e-6):
                raise InvalidSurfaceError(
                    self.name,
                    "normals",
                    normals.tolist(),
                    "unit vectors",
                )
            normals.setflags(write=False)
            object.__setattr__(self, "normals", normals)

    @property
    def point_normals(self) -> np.ndarray:
        """Contact normals ``(k, 3)`` in the surface frame [-].

        :attr:`normals` for a grasp, the z axis for every other point.
        """
        if self.normals is not None:
            return self.normals
        return np.tile([0.0, 0.0, 1.0], (len(self.points), 1))

    def world_normals(self, placement: pin.SE3) -> np.ndarray:
        """Express the contact normals in the world frame.

        Args:
            placement: Placement of the surface frame in the world frame.

        Returns:
            ``(k, 3)`` unit normals in the world frame [-].
        """
        return self.point_normals @ placement.rotation.T

    def world_points(self, placement: pin.SE3) -> np.ndarray:
        """Express the contact points in the world frame.

        Args:
            placement: Placement of the surface frame in the world frame, see
                :func:`surface_placement`.

        Returns:
            ``(k, 3)`` contact points in the world frame [m].
        """
        return self.points @ placement.rotation.T + placement.translation


def _frame_id(model: pin.Model, frame: str) -> int:
    """Get a frame index, raising our exception when it does not exist."""
    if not model.existFrame(frame):
        raise UnknownFrameError(frame, [f.name for f in model.frames])
    return int(model.getFrameId(frame))


def _geometries_on_joint(
    geometry_model: pin.GeometryModel, joint: int
) -> list[pin.GeometryObject]:
    """List the geometry objects rigidly attached to a joint."""
    return [
        g for g in geometry_model.geometryObjects if g.parentJoint == joint
    ]


def _extent_vertices(geometry_object: pin.GeometryObject) -> np.ndarray:
    """Get points whose convex hull contains a geometry, in its frame [m].

    Meshes, polytopes and boxes give their hull vertices; curved primitives
    give the corners of their bounding box (conservative).
    """
    geometry = geometry_object.geometry
    if isinstance(geometry, coal.Sphere):
        half = np.full(3, geometry.radius)
    elif isinstance(geometry, coal.Cylinder):
        half = np.array(
            [geometry.radius, geometry.radius, geometry.halfLength]
        )
    elif isinstance(geometry, coal.Capsule):
        half = np.array(
            [
                geometry.radius,
                geometry.radius,
                geometry.halfLength + geometry.radius,
            ]
        )
    else:
        return hull_vertices(geometry_object)
    signs = np.array(
        [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
        dtype=float,
    )
    return signs * half


def _in_frame(
    frame_placement: pin.SE3,
    geometry_object: pin.GeometryObject,
    points: np.ndarray,
) -> np.ndarray:
    """Express geometry-frame points in a frame of the same joint."""
    transform = frame_placement.inverse() * geometry_object.placement
    return points @ transform.rotation.T + transform.translation


def foot_surface(
    model: pin.Model,
    collision_model: pin.GeometryModel,
    name: str,
    frame: str,
) -> ContactSurface:
    """Build a sole surface from a foot's collision geometry.

    Args:
        model: Pinocchio model.
        collision_model: Collision model matching ``model``.
        name: Surface name, e.g. ``"left_foot"``.
        frame: Frame whose z axis is the sole normal (up when standing).

    Returns:
        A ``"surface"`` contact with 4 points: the bottom corners of the
        bounding box of the foot geometry, or the sphere bottoms when the
        foot geometry is made of spheres (see the module docstring).

    Raises:
        UnknownFrameError: If ``frame`` is not in the model.
        UnsupportedGeometryError: If no collision geometry is attached to the
            frame's parent joint.
    """
    frame_id = _frame_id(model, frame)
    frame_object = model.frames[frame_id]
    geometries = _geometries_on_joint(
        collision_model, frame_object.parentJoint
    )
    if not geometries:
        raise UnsupportedGeometryError(
            f"<collision geometry of joint "
            f"{model.names[frame_object.parentJoint]!r}>",
            "none",
            ["BVHModelOBBRSS", "Sphere"],
        )
    unit_z = np.array([0.0, 0.0, 1.0])
    if all(isinstance(g.geometry, coal.Sphere) for g in geometries):
        # Sphere bottoms: the points the spheres touch flat ground with.
        bottoms = np.array(
            [
                _in_frame(frame_object.placement, g, np.zeros((1, 3)))[0]
                - g.geometry.radius * unit_z
                for g in geometries
            ]
        )
        height = float(bottoms[:, 2].min())
        spread = float(bottoms[:, 2].max()) - height
        if spread > COPLANARITY_TOLERANCE:
            logger.warning(
                "Sphere contact points of %s are not coplanar in frame %s "
                "(spread %.2e m): projecting them on the lowest plane",
                name,
                frame,
                spread,
            )
        corners = bottoms.copy()
        corners[:, 2] = 0.0
    else:
        vertices = np.vstack(
            [
                _in_frame(frame_object.placement, g, _extent_vertices(g))
                for g in geometries
            ]
        )
        lower = vertices.min(axis=0)
        upper = vertices.max(axis=0)
        height = float(lower[2])
        # Counter-clockwise seen from above (+z).
        corners = np.array(
            [
                [lower[0], lower[1], 0.0],
                [upper[0], lower[1], 0.0],
                [upper[0], upper[1], 0.0],
                [lower[0], upper[1], 0.0],
            ]
        )
    offset = pin.SE3(np.eye(3), height * unit_z)
    return ContactSurface(
        name=name, frame=frame, offset=offset, points=corners, kind="surface"
    )


def _axis_rotation(distal_axis: Sequence[float]) -> np.ndarray:
    """Rotation whose z axis is minus a signed frame axis.

    Args:
        distal_axis: One of the six signed unit axes, e.g. ``(1, 0, 0)``.

    Returns:
        Rotation matrix (columns x, y, z of the surface frame).

    Raises:
        ValueError: If ``distal_axis`` is not a signed unit axis.
    """
    axis = np.asarray(distal_axis, dtype=float)
    nonzero = np.flatnonzero(axis)
    if axis.shape != (3,) or len(nonzero) != 1 or abs(axis[nonzero[0]]) != 1:
        raise ValueError(
            f"distal_axis {tuple(distal_axis)} is not a signed unit axis; "
            "valid axes are (+-1, 0, 0), (0, +-1, 0), (0, 0, +-1)"
        )
    z_axis = -axis
    x_axis = np.roll(np.abs(axis), 1)  # next frame axis, orthogonal to z
    y_axis = np.cross(z_axis, x_axis)
    return np.column_stack([x_axis, y_axis, z_axis])


def hand_surface(
    model: pin.Model,
    geometry_model: pin.GeometryModel,
    name: str,
    frame: str,
    distal_axis: Sequence[float],
    *,
    collision_model: pin.GeometryModel | None = None,
    q: npt.ArrayLike | None = None,
) -> ContactSurface:
    r"""Build a hand contact point at the tip of the hand and its fingers.

    With :math:`a` the distal axis, the point is :math:`\rho a` with
    :math:`\rho = \max_v a \cdot v` over the vertices :math:`v` (in
    ``frame``) of the measured geometry.

    Args:
        model: Pinocchio model.
        geometry_model: Geometry model used to measure the rigid hand (the
            visual model, see the module docstring).
        name: Surface name, e.g. ``"left_hand"``.
        frame: Frame the contact is attached to.
        distal_axis: Signed axis of ``frame`` from the wrist to the fingers.
        collision_model: Collision model whose hulls on the hand's joint
            and the joints below it (fingers) are measured too, placed at
            ``q``; None measures the rigid hand only.
        q: Configuration (size ``model.nq``) placing the fingers; defaults
            to the neutral configuration.

    Returns:
        A ``"point"`` contact whose single point is the surface frame origin,
        on ``frame``'s distal axis at the tip of the hand geometry; its z
        axis is minus the distal axis.

    Raises:
        UnknownFrameError: If ``frame`` is not in the model.
        ValueError: If ``distal_axis`` is not a signed unit axis.
    """
    rotation = _axis_rotation(distal_axis)
    frame_id = _frame_id(model, frame)
    frame_object = model.frames[frame_id]
    geometries = _geometries_on_joint(geometry_model, frame_object.parentJoint)
    axis = -rotation[:, 2]
    reach = 0.0
    for geometry_object in geometries:
        vertices = _in_frame(
            frame_object.placement,
            geometry_object,
            _extent_vertices(geometry_object),
        )
        reach = max(reach, float((vertices @ axis).max()))
    if collision_model is not None:
        reach = max(
            reach,
            _subtree_reach(model, collision_model, frame_id, axis, q),
        )
    offset = pin.SE3(rotation, reach * axis)
    return ContactSurface(
        name=name,
        frame=frame,
        offset=offset,
        points=np.zeros((1, 3)),
        kind="point",
    )


def _placed(
    model: pin.Model,
    geometry_model: pin.GeometryModel,
    q: npt.ArrayLike | None,
) -> tuple[pin.Data, pin.GeometryData]:
    """Frame and geometry placements at ``q`` (None: neutral)."""
    configuration = (
        pin.neutral(model) if q is None else np.asarray(q, dtype=float)
    )
    data = model.createData()
    geometry_data = pin.GeometryData(geometry_model)
    pin.updateGeometryPlacements(
        model, data, geometry_model, geometry_data, configuration
    )
    pin.updateFramePlacements(model, data)
    return data, geometry_data


def _subtree_reach(
    model: pin.Model,
    collision_model: pin.GeometryModel,
    frame_id: int,
    axis: np.ndarray,
    q: npt.ArrayLike | None,
) -> float:
    r"""Farthest extent [m] of a joint's subtree hulls along a frame axis.

    Args:
        model: Pinocchio model.
        collision_model: Collision model matching ``model``.
        frame_id: Frame whose parent joint roots the subtree.
        axis: Unit direction in that frame.
        q: Configuration (size ``model.nq``); None for the neutral one.

    Returns:
        :math:`\max a \cdot v` over the hull vertices in the frame, or
        0 when the subtree has no collision geometry.
    """
    data, geometry_data = _placed(model, collision_model, q)
    frame_inverse = data.oMf[frame_id].inverse()
    joints = descendant_joints(model, model.frames[frame_id].parentJoint)
    reach = 0.0
    for k, geometry_object in enumerate(collision_model.geometryObjects):
        if geometry_object.parentJoint not in joints:
            continue
        local = frame_inverse * geometry_data.oMg[k]
        vertices = (
            _extent_vertices(geometry_object) @ local.rotation.T
            + local.translation
        )
        reach = max(reach, float((vertices @ axis).max()))
    return reach


def _unit_vector(
    surface: str, field: str, vector: Sequence[float]
) -> np.ndarray:
    """Normalise a direction, raising our exception when it is invalid.

    Args:
        surface: Surface name, for the error message.
        field: Argument name, for the error message.
        vector: Direction with 3 finite components, not zero.

    Returns:
        The unit vector.

    Raises:
        InvalidSurfaceError: If ``vector`` is not a finite non-zero 3-vector.
    """
    array = np.asarray(vector, dtype=float)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise InvalidSurfaceError(
            surface, field, tuple(np.ravel(array).tolist()), "3 finite numbers"
        )
    norm = float(np.linalg.norm(array))
    if norm < 1e-12:
        raise InvalidSurfaceError(
            surface, field, tuple(array.tolist()), "a non-zero direction"
        )
    return array / norm


def face_rotation(
    outward_axis: Sequence[float],
    length_axis: Sequence[float],
    name: str = "<face>",
) -> np.ndarray:
    """Rotation of a face's surface frame in its link frame.

    The surface z axis is minus the outward direction (so it points from the
    environment into the robot) and its x axis is the component of
    ``length_axis`` orthogonal to z.

    Args:
        outward_axis: Direction the face looks at, from the robot to the
            environment, in the link frame (normalised here).
        length_axis: Direction of the rectangle's length in the link frame,
            not parallel to ``outward_axis``.
        name: Surface name, for error messages.

    Returns:
        Rotation matrix whose columns are the surface x, y, z axes expressed
        in the link frame.

    Raises:
        InvalidSurfaceError: If an axis is not a finite non-zero 3-vector, or
            the two axes are parallel.
    """
    z_axis = -_unit_vector(name, "outward_axis", outward_axis)
    length = _unit_vector(name, "length_axis", length_axis)
    x_axis = length - (length @ z_axis) * z_axis
    norm = float(np.linalg.norm(x_axis))
    if norm < 1e-6:
        raise InvalidSurfaceError(
            name,
            "length_axis",
            tuple(np.asarray(length_axis, dtype=float).tolist()),
            "a direction not parallel to outward_axis "
            f"{tuple((-z_axis).tolist())}",
        )
    x_axis /= norm
    return np.column_stack([x_axis, np.cross(z_axis, x_axis), z_axis])


def frame_subtree(model: pin.Model, frame_id: int) -> frozenset[int]:
    """List a frame and the frames below it in the kinematic tree.

    The tree is the one of ``Frame.parentFrame``: body frames, fixed-joint
    frames and joint frames, so the subtree of a hand's body frame holds
    the rigidly attached links and the finger links of child joints.

    Args:
        model: Pinocchio model.
        frame_id: Index of the root frame.

    Returns:
        Indices of ``frame_id`` and its descendant frames.
    """
    subtree = {frame_id}
    for index in range(len(model.frames)):
        chain = []
        current = index
        while current not in subtree and current != 0:
            chain.append(current)
            parent = model.frames[current].parentFrame
            if parent == current:
                break
            current = parent
        if current in subtree:
            subtree.update(chain)
    return frozenset(subtree)


def _link_geometries(
    model: pin.Model,
    geometry_models: Sequence[pin.GeometryModel],
    frame_id: int,
    descendants: bool,
) -> tuple[int, list[int]]:
    """Select the geometry of a link, from the first model that has some.

    Args:
        model: Pinocchio model.
        geometry_models: Geometry models to try in order (collision, then
            visual for links without collision geometry).
        frame_id: Frame of the link.
        descendants: Also take the geometry of the frames below the link.

    Returns:
        The index of the geometry model used in ``geometry_models`` and the
        indices of the selected geometry objects in it.

    Raises:
        UnsupportedGeometryError: If no model has geometry on those frames.
    """
    frames = frame_subtree(model, frame_id) if descendants else {frame_id}
    for which, geometry_model in enumerate(geometry_models):
        selected = [
            k
            for k, g in enumerate(geometry_model.geometryObjects)
            if g.parentFrame in frames
        ]
        if selected:
            return which, selected
    raise UnsupportedGeometryError(
        f"<geometry of frame {model.frames[frame_id].name!r}"
        + (" and its descendants>" if descendants else ">"),
        "none",
        ["BVHModelOBBRSS", "Box", "Convex"],
    )


def _supported_vertices(
    model: pin.Model,
    geometry_models: Sequence[pin.GeometryModel],
    frame_id: int,
    descendants: bool,
    q: np.ndarray,
) -> dict[tuple[int, int], np.ndarray]:
    """Points of every geometry a face's plane must support, link frame.

    The geometry of the selected frames (the link's frame, and with
    ``descendants`` the frames below it) in every model (collision, then
    the fallback visual), and every object of the first model (the
    collision model, which the mesh checks use) rigidly attached to the
    link's joint, on any frame of it.

    Args:
        model: Pinocchio model.
        geometry_models: Collision model, then the fallback models.
        frame_id: Frame of the link.
        descendants: Also the frames below the link.
        q: Configuration (``model.nq``) placing the descendant links.

    Returns:
        ``(model index, object index)`` to the points (n, 3) [m] whose
        convex hull contains the object, in the link frame.
    """
    frames = frame_subtree(model, frame_id) if descendants else {frame_id}
    joint = model.frames[frame_id].parentJoint
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    frame_inverse = data.oMf[frame_id].inverse()
    out: dict[tuple[int, int], np.ndarray] = {}
    for which, geometry_model in enumerate(geometry_models):
        geometry_data = pin.GeometryData(geometry_model)
        pin.updateGeometryPlacements(
            model, data, geometry_model, geometry_data, q
        )
        for k, geometry_object in enumerate(geometry_model.geometryObjects):
            if geometry_object.parentFrame not in frames and not (
                which == 0 and geometry_object.parentJoint == joint
            ):
                continue
            transform = frame_inverse * geometry_data.oMg[k]
            vertices = _extent_vertices(geometry_object)
            out[(which, k)] = (
                vertices @ transform.rotation.T + transform.translation
            )
    return out


def _polygon_centroid(polygon: np.ndarray) -> np.ndarray:
    """Centroid of a convex polygon given by its vertices in order.

    Args:
        polygon: ``(m, 2)`` vertices, counter-clockwise.

    Returns:
        Area centroid (the vertex mean for degenerate polygons) [m].
    """
    x, y = polygon[:, 0], polygon[:, 1]
    x_next, y_next = np.roll(x, -1), np.roll(y, -1)
    cross = x * y_next - x_next * y
    area = 0.5 * cross.sum()
    if abs(area) < 1e-14:
        return polygon.mean(axis=0)
    return np.array(
        [
            ((x + x_next) * cross).sum() / (6.0 * area),
            ((y + y_next) * cross).sum() / (6.0 * area),
        ]
    )


def _slab_footprint(
    vertices: np.ndarray,
    max_gap: float,
    halfspaces: np.ndarray,
) -> np.ndarray | None:
    r"""Project the part of a convex hull near the plane z = 0 onto it.

    The polytope is :math:`\{x \in \mathrm{hull}(V) : z \le g,\ H x \le
    h\}`; its vertices are found by halfspace intersection from its
    Chebyshev centre, then projected on z = 0.

    Args:
        vertices: ``(n, 3)`` hull vertices in the surface frame [m], all
            with z >= 0.
        max_gap: Slab thickness :math:`g` [m].
        halfspaces: ``(r, 4)`` extra halfspaces ``[H | -h]`` (each row
            ``H x - h <= 0``), e.g. the ``region`` band.

    Returns:
        ``(m, 2)`` counter-clockwise vertices of the footprint [m], or None
        when the slab misses the hull or the footprint is degenerate.
    """
    try:
        hull = ConvexHull(vertices)
    except QhullError:
        return None  # Flat or degenerate geometry: no volume to project.
    slab = np.array([[0.0, 0.0, 1.0, -max_gap]])
    equations = np.vstack([hull.equations, slab, halfspaces])
    normals, offsets = equations[:, :3], -equations[:, 3]
    norms = np.linalg.norm(normals, axis=1)
    # Chebyshev centre: max r s.t. normals x + r |normal| <= offsets.
    from scipy.optimize import linprog  # lazy: 0.3 s to import

    result = linprog(
        c=[0.0, 0.0, 0.0, -1.0],
        A_ub=np.column_stack([normals, norms]),
        b_ub=offsets,
        bounds=[(None, None)] * 3 + [(0.0, None)],
        method="highs",
    )
    if result.status != 0 or result.x[3] < _EMPTY_RADIUS:
        return None
    try:
        section = HalfspaceIntersection(equations, result.x[:3])
        footprint = ConvexHull(section.intersections[:, :2])
    except QhullError:
        return None
    return footprint.points[footprint.vertices]


def _inscribed_rectangle(
    polygon: np.ndarray, size: tuple[float, float]
) -> tuple[np.ndarray, float, float]:
    """Fit an axis-aligned rectangle in a convex polygon, at its centroid.

    The rectangle is centred on the polygon's centroid. It starts at the
    requested size; if that does not fit it is shrunk uniformly until it
    fits, then the side that is not blocked grows back towards its
    requested half size.

    Args:
        polygon: ``(m, 2)`` counter-clockwise vertices [m].
        size: Requested length (x) and width (y) [m].

    Returns:
        Centre [m], half length [m] and half width [m].
    """
    center = _polygon_centroid(polygon)
    edges = np.roll(polygon, -1, axis=0) - polygon
    normals = np.column_stack([edges[:, 1], -edges[:, 0]])  # outward (ccw)
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    slack = np.einsum("ij,ij->i", normals, polygon - center)  # >= 0
    weights = np.abs(normals)
    half = 0.5 * np.asarray(size, dtype=float)
    need = weights @ half
    scale = min(1.0, float(np.min(slack / np.maximum(need, 1e-300))))
    half = scale * half
    requested = 0.5 * np.asarray(size, dtype=float)
    for axis in (0, 1):
        other = 1 - axis
        room = slack - weights[:, other] * half[other]
        blocking = weights[:, axis] > 1e-12
        limit = np.min(room[blocking] / weights[blocking, axis])
        half[axis] = max(half[axis], min(requested[axis], float(limit)))
    return center, float(half[0]), float(half[1])


def planar_surface(
    model: pin.Model,
    geometry_model: pin.GeometryModel,
    name: str,
    frame: str,
    outward_axis: Sequence[float],
    length_axis: Sequence[float],
    size: tuple[float, float],
    *,
    descendants: bool = False,
    region: tuple[float, float] | None = None,
    q: npt.ArrayLike | None = None,
    fallback_model: pin.GeometryModel | None = None,
    max_gap: float = CONTACT_GAP,
) -> ContactSurface:
    """Build a rectangular contact face of a link from its hull.

    See the module docstring for the construction. The plane is a
    supporting plane of the union of all the geometry that could touch a
    table under the face: the geometry of the selected frames (``frame``,
    and its descendants if asked) in both models (``geometry_model`` and
    ``fallback_model``), and every object of ``geometry_model`` rigidly
    attached to the link's joint (e.g. g1's wrist hull beside its rubber
    hand, which has visual geometry only): nothing of it lies below the
    plane. The rectangle lies in the footprint of one selected geometry
    object of the first model that has some, the one with the largest
    footprint.

    Args:
        model: Pinocchio model.
        geometry_model: Geometry to measure (collision model).
        name: Surface name, e.g. ``"left_palm"``.
        frame: Frame of the link the surface is attached to.
        outward_axis: Direction the face looks at, from the link towards the
            environment, in ``frame`` (e.g. ``(0, -1, 0)``).
        length_axis: Direction of the rectangle's length (surface x axis)
            in ``frame``, not parallel to ``outward_axis``.
        size: Largest length and width of the rectangle [m].
        descendants: Also measure the geometry of the links below ``frame``
            (fingers below a hand), at configuration ``q``.
        region: Bounds ``(lower, upper)`` [m] on the coordinate along
            ``length_axis`` (in ``frame``, from its origin) of the footprint
            the rectangle must lie in, e.g. the top of a shin. The
            supporting plane still supports all the geometry.
        q: Configuration (size ``model.nq``) placing the descendant links;
            defaults to the neutral configuration.
        fallback_model: Geometry used when ``geometry_model`` has none on the
            selected frames (the visual model for g1's rubber hand).
        max_gap: Depth of the footprint [m]: every contact point is within
            this distance of the link's hull.

    Returns:
        A ``"surface"`` contact with 4 counter-clockwise points (seen from
        +z), centred on the surface frame origin.

    Raises:
        UnknownFrameError: If ``frame`` is not in the model.
        InvalidSurfaceError: If an axis, the size, the region or ``max_gap``
            is invalid, or the footprint in ``region`` is empty.
        UnsupportedGeometryError: If no geometry is attached to the frames.
    """
    frame_id = _frame_id(model, frame)
    rotation = face_rotation(outward_axis, length_axis, name)
    size_array = np.asarray(size, dtype=float)
    if size_array.shape != (2,) or not np.all(
        np.isfinite(size_array) & (size_array > 0.0)
    ):
        raise InvalidSurfaceError(
            name,
            "size",
            tuple(np.ravel(size_array).tolist()),
            "2 positive lengths [m]",
        )
    if not (np.isfinite(max_gap) and max_gap > 0.0):
        raise InvalidSurfaceError(name, "max_gap", max_gap, "a length > 0")
    if region is not None and not (
        len(region) == 2
        and np.all(np.isfinite(region))
        and region[0] < region[1]
    ):
        raise InvalidSurfaceError(
            name,
            "region",
            tuple(np.asarray(region, dtype=float).tolist()),
            "bounds (lower, upper), lower < upper",
        )
    models = [geometry_model]
    if fallback_model is not None:
        models.append(fallback_model)
    which, selected = _link_geometries(model, models, frame_id, descendants)
    if which > 0:
        logger.info(
            "%s: no collision geometry on frame %s, using the fallback model",
            name,
            frame,
        )
    configuration = (
        pin.neutral(model) if q is None else np.asarray(q, dtype=float)
    )
    supported = _supported_vertices(
        model, models, frame_id, descendants, configuration
    )
    # Vertices of each geometry in the link frame: the footprint's
    # candidates are the selected objects of the first model with some.
    link_vertices = [supported[(which, k)] for k in selected]
    outward = -rotation[:, 2]
    # The plane supports every geometry, selected or not (a collision
    # hull on the link's joint, g1's wrist beside its rubber hand).
    height = max(float((v @ outward).max()) for v in supported.values())
    plane_origin = height * outward
    halfspaces = np.zeros((0, 4))
    if region is not None:
        # length . (R p + o) in [lower, upper], with p the surface point.
        length = _unit_vector(name, "length_axis", length_axis)
        direction = rotation.T @ length
        shift = float(length @ plane_origin)
        halfspaces = np.array(
            [
                [*direction, -(region[1] - shift)],
                [*(-direction), region[0] - shift],
            ]
        )
    best: np.ndarray | None = None
    best_area = 0.0
    for vertices in link_vertices:
        surface_vertices = (vertices - plane_origin) @ rotation
        footprint = _slab_footprint(surface_vertices, max_gap, halfspaces)
        if footprint is None:
            continue
        area = float(ConvexHull(footprint).volume)
        if area > best_area:
            best, best_area = footprint, area
    if best is None:
        raise InvalidSurfaceError(
            name,
            "region",
            None if region is None else tuple(map(float, region)),
            f"a band where the hull of {frame!r} comes within "
            f"{max_gap} m of its supporting plane",
        )
    center, half_length, half_width = _inscribed_rectangle(best, size)
    corners = np.array(
        [
            [-half_length, -half_width, 0.0],
            [half_length, -half_width, 0.0],
            [half_length, half_width, 0.0],
            [-half_length, half_width, 0.0],
        ]
    )
    offset = pin.SE3(
        rotation, plane_origin + rotation @ np.array([*center, 0.0])
    )
    return ContactSurface(
        name=name, frame=frame, offset=offset, points=corners, kind="surface"
    )


def descendant_joints(model: pin.Model, root: int) -> frozenset[int]:
    """Joint ``root`` and every joint below it in the kinematic tree.

    Args:
        model: Pinocchio model.
        root: Joint index.

    Returns:
        The joint indices (``root`` included).
    """
    joints = set()
    for joint in range(1, model.njoints):
        ancestor = joint
        while ancestor > 0 and ancestor != root:
            ancestor = model.parents[ancestor]
        if ancestor == root:
            joints.add(joint)
    return frozenset(joints)


def grasp_surface(
    model: pin.Model,
    geometry_model: pin.GeometryModel,
    name: str,
    frame: str,
    center: Sequence[float],
    axis: Sequence[float],
    approach: Sequence[float],
    radius: float,
    *,
    q: npt.ArrayLike | None = None,
    touch_tolerance: float = GRASP_TOUCH_TOLERANCE,
    half_length: float = GRASP_BAR_HALF_LENGTH,
) -> ContactSurface:
    r"""Build the grasp of a bar by a hand, from the hand's hulls.

    See the module docstring. The surface frame has its origin at
    ``center`` (on the bar axis), its x axis along ``axis`` and its z
    axis along the component of ``approach`` orthogonal to it. The bar is
    the capsule of radius :math:`r` around the segment
    :math:`[-h, h]` of the surface x axis. For every convex hull of the
    collision geometry on ``frame``'s joint and the joints below it,
    placed at ``q``, with coal's signed distance :math:`d` to the bar:

    * :math:`d < 0` (the hull enters the bar) is an error;
    * :math:`d \le` ``touch_tolerance`` gives a contact point: the point
      :math:`(x, r \cos\alpha, r \sin\alpha)` of the bar surface
      nearest to the hull, with normal :math:`(0, \cos\alpha,
      \sin\alpha)` (outward radial: the bar pushes the hand away from
      its axis).

    Args:
        model: Pinocchio model.
        geometry_model: Collision geometry of the hand.
        name: Surface name, e.g. ``"right_grasp"``.
        frame: Frame of the hand.
        center: Point of the bar axis in ``frame`` [m].
        axis: Bar direction in ``frame``.
        approach: Direction from the bar towards the palm in ``frame``,
            not parallel to ``axis``.
        radius: Bar radius :math:`r` [m] > 0.
        q: Configuration (size ``model.nq``) placing the finger links;
            defaults to the neutral configuration.
        touch_tolerance: Largest hull-bar gap [m] of a contact point.
        half_length: :math:`h` [m] > 0, covering the hand's width.

    Returns:
        A ``"grasp"`` surface, its points sorted by angle about the bar.

    Raises:
        UnknownFrameError: If ``frame`` is not in the model.
        InvalidSurfaceError: If a direction, the radius, the tolerance or
            the half length is invalid, a hull enters the bar, or fewer
            than 2 hulls touch it.
        UnsupportedGeometryError: If a hand geometry is not supported.
    """
    frame_id = _frame_id(model, frame)
    x_axis = _unit_vector(name, "axis", axis)
    z_axis = _unit_vector(name, "approach", approach)
    z_axis = z_axis - (z_axis @ x_axis) * x_axis
    if float(np.linalg.norm(z_axis)) < 1e-6:
        raise InvalidSurfaceError(
            name,
            "approach",
            tuple(np.asarray(approach, dtype=float).tolist()),
            f"a direction not parallel to axis {tuple(x_axis.tolist())}",
        )
    z_axis /= np.linalg.norm(z_axis)
    rotation = np.column_stack([x_axis, np.cross(z_axis, x_axis), z_axis])
    for field, value in (
        ("radius", radius),
        ("touch_tolerance", touch_tolerance),
        ("half_length", half_length),
    ):
        if not (np.isfinite(value) and value > 0.0):
            raise InvalidSurfaceError(name, field, value, "a length > 0 [m]")
    center_array = np.asarray(center, dtype=float)
    if center_array.shape != (3,) or not np.all(np.isfinite(center_array)):
        raise InvalidSurfaceError(
            name, "center", np.ravel(center_array).tolist(), "3 numbers [m]"
        )
    offset = pin.SE3(rotation, center_array)
    data, geometry_data = _placed(model, geometry_model, q)
    surface_world = data.oMf[frame_id] * offset
    # coal's capsule runs along its z: the surface x axis.
    bar_placement = pin.SE3(
        surface_world.rotation[:, [1, 2, 0]], surface_world.translation
    )
    bar = coal.Capsule(float(radius), 2.0 * float(half_length))
    joints = descendant_joints(model, model.frames[frame_id].parentJoint)
    found = []
    for k, geometry_object in enumerate(geometry_model.geometryObjects):
        if geometry_object.parentJoint not in joints:
            continue
        request = coal.DistanceRequest()
        request.enable_signed_distance = True
        result = coal.DistanceResult()
        placement = geometry_data.oMg[k]
        distance = coal.distance(
            hull_geometry(geometry_object),
            coal.Transform3s(placement.rotation, placement.translation),
            bar,
            coal.Transform3s(
                bar_placement.rotation, bar_placement.translation
            ),
            request,
            result,
        )
        if distance < -1e-9:
            raise InvalidSurfaceError(
                name,
                "radius",
                float(radius),
                f"a bar clear of the hand ({geometry_object.name} enters "
                f"it by {-distance:.4f} m)",
            )
        if distance <= touch_tolerance:
            local = surface_world.actInv(
                np.array(result.getNearestPoint2(), dtype=float)
            )
            angle = math.atan2(local[2], local[1])
            found.append((angle, float(local[0]), geometry_object.name))
    if len(found) < 2:
        raise InvalidSurfaceError(
            name,
            "radius",
            float(radius),
            f"a bar that at least 2 hulls of the hand touch within "
            f"{touch_tolerance} m (touching: "
            f"{[item[2] for item in found]})",
        )
    found.sort(key=lambda item: (round(item[0], 6), item[1]))
    angles = np.array([item[0] for item in found])
    radial = np.column_stack(
        [np.zeros(len(found)), np.cos(angles), np.sin(angles)]
    )
    points = radial * float(radius)
    points[:, 0] = [item[1] for item in found]
    logger.debug(
        "%s: %d contact points on %s",
        name,
        len(found),
        ", ".join(item[2] for item in found),
    )
    return ContactSurface(
        name=name,
        frame=frame,
        offset=offset,
        points=points,
        kind="grasp",
        normals=radial,
    )


def custom_surface(
    robot_or_model: RobotModel | pin.Model,
    name: str,
    frame: str,
    position: npt.ArrayLike,
    rpy: npt.ArrayLike,
    points: npt.ArrayLike,
    kind: str = "surface",
    *,
    normals: npt.ArrayLike | None = None,
) -> ContactSurface:
    """Define a contact surface on any frame of a robot.

    Example:
        A 4 cm x 2 cm pad under talos's left gripper:

        >>> import numpy as np
        >>> from robots import custom_surface, load_robot
        >>> pad = custom_surface(
        ...     load_robot("talos"), "pad", "gripper_left_base_link",
        ...     position=[0.0, 0.0, -0.15], rpy=[np.pi, 0.0, 0.0],
        ...     points=[[-0.02, -0.01, 0], [0.02, -0.01, 0],
        ...             [0.02, 0.01, 0], [-0.02, 0.01, 0]])
        >>> pad.points.shape
        (4, 3)

    Args:
        robot_or_model: Loaded robot or Pinocchio model owning ``frame``.
        name: Surface name.
        frame: Pinocchio frame the surface is attached to.
        position: Origin of the surface frame in ``frame`` [m].
        rpy: Roll, pitch, yaw of the surface frame in ``frame`` [rad]
            (``R = Rz(yaw) Ry(pitch) Rx(roll)``); its z axis is the contact
            normal, pointing from the environment into the robot.
        points: ``(k, 3)`` contact points in the surface frame [m], with
            ``|z| <= PLANARITY_TOLERANCE`` (they are projected on z = 0),
            except for a grasp. A single ``(3,)`` point is accepted.
        kind: ``"surface"``, ``"point"`` or ``"grasp"`` (a hand closed on
            a bar along the surface x axis, see :func:`grasp_surface`).
        normals: ``(k, 3)`` unit contact normals in the surface frame
            (from the environment into the robot; normalised here), for a
            grasp only.

    Returns:
        The contact surface.

    Raises:
        UnknownFrameError: If ``frame`` is not in the model.
        InvalidSurfaceError: If ``name`` is empty, ``position`` or ``rpy``
            is not 3 finite numbers, ``points`` is not a non-empty ``(k, 3)``
            array of finite numbers in the plane z = 0 (any points for a
            grasp), ``kind`` is unknown, or ``normals`` is missing for a
            grasp, given for another kind, or not one non-zero normal per
            point. It derives from :class:`ValueError`.
    """
    model = (
        robot_or_model
        if isinstance(robot_or_model, pin.Model)
        else robot_or_model.model
    )
    if not isinstance(name, str) or not name:
        raise InvalidSurfaceError(
            str(name), "name", name, "a non-empty string"
        )
    _frame_id(model, frame)
    vectors = {}
    for field, value in (("position", position), ("rpy", rpy)):
        array = np.asarray(value, dtype=float)
        if array.shape != (3,) or not np.all(np.isfinite(array)):
            raise InvalidSurfaceError(
                name, field, np.ravel(array).tolist(), "3 finite numbers"
            )
        vectors[field] = array
    array = np.array(points, dtype=float)
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != 3 or len(array) == 0:
        raise InvalidSurfaceError(
            name, "points shape", array.shape, "(k, 3) with k >= 1"
        )
    if not np.all(np.isfinite(array)):
        raise InvalidSurfaceError(
            name, "points", array.tolist(), "finite numbers"
        )
    normal_array = None
    if normals is not None:
        normal_array = np.array(normals, dtype=float).reshape(-1, 3)
        lengths = np.linalg.norm(normal_array, axis=1)
        if normal_array.shape != array.shape or not np.all(
            np.isfinite(lengths) & (lengths > 1e-9)
        ):
            raise InvalidSurfaceError(
                name,
                "normals",
                np.asarray(normals, dtype=float).tolist(),
                f"{len(array)} non-zero (3,) normals, one per point",
            )
        normal_array /= lengths[:, None]
    off_plane = np.abs(array[:, 2])
    if kind == "grasp":
        off_plane = np.zeros(len(array))
    if off_plane.max() > PLANARITY_TOLERANCE:
        worst = int(np.argmax(off_plane))
        raise InvalidSurfaceError(
            name,
            f"point {worst} z",
            float(array[worst, 2]),
            f"|z| <= {PLANARITY_TOLERANCE} m (points lie in the plane z = 0 "
            "of the surface frame)",
        )
    if kind != "grasp":
        array[:, 2] = 0.0
    rotation = pin.utils.rpyToMatrix(*vectors["rpy"])
    return ContactSurface(
        name=name,
        frame=frame,
        offset=pin.SE3(rotation, vectors["position"]),
        points=array,
        kind=kind,
        normals=normal_array,
    )


def surface_placement(
    robot: RobotModel, surface: str | ContactSurface, q: npt.ArrayLike
) -> pin.SE3:
    """Compute the placement of a contact surface in the world frame.

    Args:
        robot: Loaded robot.
        surface: Surface name or surface.
        q: Configuration vector of size ``robot.model.nq``.

    Returns:
        Placement of the surface frame in the world frame.

    Raises:
        UnknownSurfaceError: If ``surface`` is an unknown name.
    """
    if isinstance(surface, str):
        surface = robot.surface(surface)
    model = robot.model
    data = model.createData()
    frame_id = _frame_id(model, surface.frame)
    pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
    return data.oMf[frame_id] * surface.offset
