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
    The contact point is the tip of the rigid hand along its distal axis
    (wrist to fingers): the farthest vertex, along that axis, of the visual
    geometry attached to the hand frame's parent joint, projected onto the
    axis through the frame origin. The visual geometry is used because
    some hands (g1's rubber hand) have no collision geometry. The surface
    normal (z axis) is minus the distal axis, pointing back into the arm.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .collision import hull_vertices
from .exceptions import UnknownFrameError, UnsupportedGeometryError

if TYPE_CHECKING:
    from .loader import RobotModel

logger = logging.getLogger(__name__)

#: Valid values of :attr:`ContactSurface.kind`.
SURFACE_KINDS: tuple[str, ...] = ("point", "surface")

#: Tolerance [m] on the coplanarity of sphere contact points.
COPLANARITY_TOLERANCE = 1e-6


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
            read-only; they lie in the plane z = 0.
        kind: ``"surface"`` (6D placement constraint) or ``"point"``
            (3D position constraint).
    """

    name: str
    frame: str
    offset: pin.SE3
    points: np.ndarray
    kind: str

    def __post_init__(self) -> None:
        if self.kind not in SURFACE_KINDS:
            raise ValueError(
                f"Surface {self.name!r} has kind {self.kind!r}; valid kinds "
                f"are: {', '.join(repr(k) for k in SURFACE_KINDS)}"
            )
        points = np.array(self.points, dtype=float, copy=True)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
            raise ValueError(
                f"Surface {self.name!r} has points of shape {points.shape}, "
                "expected (k, 3) with k >= 1"
            )
        points.setflags(write=False)
        # Frozen dataclass: store the read-only copies with object.__setattr__.
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "offset", pin.SE3(self.offset))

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
) -> ContactSurface:
    """Build a hand contact point at the tip of the rigid hand.

    Args:
        model: Pinocchio model.
        geometry_model: Geometry model used to measure the hand (the visual
            model, see the module docstring).
        name: Surface name, e.g. ``"left_hand"``.
        frame: Frame the contact is attached to.
        distal_axis: Signed axis of ``frame`` from the wrist to the fingers.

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
    offset = pin.SE3(rotation, reach * axis)
    return ContactSurface(
        name=name,
        frame=frame,
        offset=offset,
        points=np.zeros((1, 3)),
        kind="point",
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
