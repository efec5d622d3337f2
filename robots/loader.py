"""Load humanoids into Pinocchio, with limits, postures and contacts.

:func:`load_robot` builds a :class:`RobotModel` from a
:class:`~robots.catalog.RobotDescription`: a catalog entry of
:mod:`robots.catalog`, a description file (:mod:`robots.description`) or
an object built in code, and caches it per resolved description (its
content, the files it resolves to and their content hashes). Loading
does the following:

1. Resolve the files (:func:`resolve_files`): catalog paths are relative
   to example-robot-data's ``robots/`` directory, whose ``share``
   directory is located from the installed distribution's file list (no
   hard-coded path); description files give absolute paths, paths
   relative to the file or ``package://`` URIs, or a ``robot_descriptions``
   module. Build the model with a free-flyer root joint
   (``pin.JointModelFreeFlyer()``), passing the package directories so the
   meshes' ``package://`` URIs resolve, and honour the ``up_axis`` of
   COLLADA meshes (:mod:`robots.collada`). Check that every frame the
   description names exists.
2. Limits: position limits come from the URDF; the free-flyer translation
   gets +-inf and its quaternion [-1, 1]. Effort limits come from the URDF;
   the free-flyer rows are 0 (not actuated, see :attr:`RobotModel.actuated`).
   **Policy for missing effort limits**: an actuated joint whose URDF effort
   limit is 0, negative, not finite or missing (Pinocchio then stores the
   largest float) is treated as *unlimited*: its effort limit is set to
   ``inf``, a warning is logged, and its name is listed in
   :attr:`RobotModel.unlimited_effort_joints` (romeo's fingers, for
   instance, have effort limit 0 in the URDF).
3. Contact surfaces (:mod:`robots.surfaces`): both soles and both hands;
   after step 4, the planar faces of the description (palms, forearms,
   knees), measured on the collision geometry (the visual geometry for
   links that have none, like g1's rubber hands) at the reference
   posture, since the palms also support the fingers of child joints.
   The measured surfaces are cached on disk (:mod:`robots.surface_cache`)
   and read back by later loads of the same robot.
4. Reference posture ``"half_sitting"``: the SRDF's where it has one,
   otherwise (g1) the description's ``standing_joints`` (other joints at
   zero moved into their limits) with the base at the origin, turned
   about the vertical so the feet point along +x (:func:`face_forward`);
   the description's other ``postures`` are built the same way. The SRDF
   postures do not all stand on z = 0 (romeo's base is at z = 0 with its
   soles at z = -0.84 m; talos's soles are rolled by about 2 mrad and
   0.4 mm above the sole links' origin), so every posture is *flattened*:
   first a rigid correction of the base moves the mean sole frame to
   z = 0 with zero roll and pitch (its x, y and yaw are kept), then
   Gauss-Newton iterations on the base and all joints, with minimum-norm
   steps, bring both sole surfaces exactly flat onto z = 0 (each sole keeps
   its x, y and yaw). The corrections are logged.
5. Collision pairs between geometry objects on different joints: all pairs,
   minus those the SRDF disables; without an SRDF, or with one disabling
   no pair (iCub's), minus the pairs of geometries on adjacent joints
   (parent and child) and the pairs closer than :data:`TOUCH_DISTANCE` at
   the reference posture. For every robot, pairs still penetrating at the
   reference posture are also removed, with a warning, so that the
   reference posture is collision free on the convex hulls
   (:mod:`robots.collision`).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib.metadata
import logging
import os
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import NamedTuple
from xml.etree import ElementTree

import coal
import numpy as np
import pinocchio as pin

from .catalog import (
    GraspSpec,
    RobotDescription,
    get_description,
    list_robots,
)
from .collada import correct_up_axes
from .collision import hull_geometry, pair_distances
from .description import (
    DESCRIPTION_SUFFIXES,
    load_robot_description,
    shipped_descriptions,
)
from .exceptions import (
    InvalidRobotDescriptionError,
    InvalidSurfaceError,
    PostureAdjustmentError,
    RobotDataNotFoundError,
    UnknownFrameError,
    UnknownJointError,
    UnknownPostureError,
    UnknownRobotError,
    UnknownSurfaceError,
)
from .robot_descriptions_ import PREFIX as ROBOT_DESCRIPTIONS_PREFIX
from .robot_descriptions_ import module_paths
from .surface_cache import (
    load_surfaces,
    save_surfaces,
    surfaces_cache_path,
    surfaces_key,
)
from .surfaces import (
    ContactSurface,
    foot_surface,
    frame_subtree,
    grasp_surface,
    hand_surface,
    planar_surface,
)

logger = logging.getLogger(__name__)

#: Pairs closer than this at the reference posture [m] are considered in
#: contact by design and disabled, for robots without an SRDF.
TOUCH_DISTANCE = 1e-3

#: Tolerance on the sole placement residual when flattening [m, rad].
FLATTEN_TOLERANCE = 1e-10

#: Name of the reference posture every robot has.
REFERENCE_POSTURE = "half_sitting"

#: URDF effort limits at or above this value [N.m] mean "missing".
_MISSING_EFFORT = 1e300

_PACKAGE_XML = "share/example-robot-data/package.xml"

#: Scheme of the ROS package URIs resolved in the package directories.
PACKAGE_URI = "package://"


@functools.lru_cache(maxsize=None)
def example_robot_data_share() -> Path:
    """Locate the ``share`` directory of the example-robot-data distribution.

    Returns:
        The directory holding ``example-robot-data/`` (pass it as package
        directory so ``package://example-robot-data/...`` URIs resolve).

    Raises:
        RobotDataNotFoundError: If example-robot-data is not installed, or has
            no ``package.xml``.
    """
    try:
        distribution = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exn:
        raise RobotDataNotFoundError("the example-robot-data package") from exn
    for file in distribution.files or ():
        if str(file).replace("\\", "/").endswith(_PACKAGE_XML):
            package_xml = Path(str(distribution.locate_file(file)))
            return package_xml.parent.parent
    raise RobotDataNotFoundError(f"{_PACKAGE_XML} in example-robot-data")


def robots_directory() -> Path:
    """Get example-robot-data's ``robots/`` directory.

    Returns:
        The directory the catalog's relative URDF and SRDF paths start from.
    """
    return example_robot_data_share() / "example-robot-data" / "robots"


def _read_only(array: np.ndarray) -> np.ndarray:
    """Copy an array and make the copy read-only."""
    copy = np.array(array, dtype=float, copy=True)
    copy.setflags(write=False)
    return copy


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A loaded humanoid: Pinocchio models, limits, postures and contacts.

    Instances are cached and shared by :func:`load_robot`: treat the
    Pinocchio models as read-only (``createData()`` your own data). Equality
    and hashing are by identity.

    Attributes:
        name: Robot name (catalog name or the description's ``name``).
        description: The description the robot was built from; its
            ``source`` is the description file, None for catalog robots.
        urdf_path: The URDF file loaded (absolute).
        srdf_path: The SRDF file loaded (absolute), or None.
        package_dirs: Directories ``package://`` URIs were looked up in.
        urdf_sha256: SHA-256 of the URDF file's content (hexadecimal).
        model: Kinematic and dynamic model, with a free-flyer root joint.
        collision_model: Collision geometry; its ``collisionPairs`` are the
            kept :attr:`collision_pairs`.
        visual_model: Visual geometry, loaded on first access (about
            0.6 s for talos, most of a cold load; solving postures never
            needs it, drawing them does).
        postures: Named configurations (size ``nq``, read-only), all flat on
            z = 0; includes ``"half_sitting"``.
        lower_limits: Lower position limits (size ``nq``) [m, rad].
        upper_limits: Upper position limits (size ``nq``) [m, rad].
        effort_limits: Effort limits (size ``nv``) [N, N.m]; 0 on the
            free-flyer rows (not actuated), ``inf`` for joints whose URDF
            limit is missing or zero.
        actuated: Boolean mask (size ``nv``) of actuated velocity rows.
        unlimited_effort_joints: Names of the joints whose effort limit was
            missing or zero in the URDF, now ``inf``.
        collision_pairs: Kept pairs of geometry object names, each ordered
            as in ``collision_model.geometryObjects``.
        surfaces: Contact surfaces by name.
        hulls: Convex geometry of each collision geometry object (convex
            hull of meshes, primitives as they are), in the same order.
    """

    name: str
    description: RobotDescription
    urdf_path: Path
    srdf_path: Path | None
    package_dirs: tuple[Path, ...]
    urdf_sha256: str
    model: pin.Model
    collision_model: pin.GeometryModel
    visual: _LazyVisualModel = dataclasses.field(repr=False)
    postures: Mapping[str, np.ndarray]
    lower_limits: np.ndarray
    upper_limits: np.ndarray
    effort_limits: np.ndarray
    actuated: np.ndarray
    unlimited_effort_joints: tuple[str, ...]
    collision_pairs: tuple[tuple[str, str], ...]
    surfaces: Mapping[str, ContactSurface]
    hulls: tuple[coal.CollisionGeometry, ...]

    @property
    def visual_model(self) -> pin.GeometryModel:
        """Visual geometry (every link's visual meshes), loaded once."""
        return self.visual.get()

    @property
    def source(self) -> str | None:
        """The description file the robot came from (None: catalog/code)."""
        return self.description.source

    @property
    def urdf_relpath(self) -> str:
        """The URDF location as the description writes it.

        Relative to example-robot-data's ``robots/`` directory for catalog
        robots; the resolved :attr:`urdf_path` when the description takes
        the URDF from ``robot_descriptions``.
        """
        if self.description.urdf is None:
            return str(self.urdf_path)
        return self.description.urdf

    @property
    def srdf_relpath(self) -> str | None:
        """The SRDF location as the description writes it, or None."""
        if self.description.srdf is None and self.srdf_path is not None:
            return str(self.srdf_path)
        return self.description.srdf

    def reference_posture(self, name: str = REFERENCE_POSTURE) -> np.ndarray:
        """Get a named posture.

        Args:
            name: Posture name, a key of :attr:`postures`.

        Returns:
            A writable copy of the configuration (size ``nq``).

        Raises:
            UnknownPostureError: If the robot has no posture ``name``.
        """
        try:
            return np.array(self.postures[name], copy=True)
        except KeyError:
            raise UnknownPostureError(name, self.postures) from None

    def surface(self, name: str) -> ContactSurface:
        """Get a contact surface by name.

        Args:
            name: Surface name, a key of :attr:`surfaces`.

        Returns:
            The contact surface.

        Raises:
            UnknownSurfaceError: If the robot has no surface ``name``.
        """
        try:
            return self.surfaces[name]
        except KeyError:
            raise UnknownSurfaceError(name, self.surfaces) from None

    @property
    def capsule_pairs(self) -> tuple[tuple[int, int], ...]:
        """Index pairs into ``fit_capsules(self)`` of :attr:`collision_pairs`.

        See :func:`robots.primitives.capsule_pairs`.
        """
        from .primitives import capsule_pairs

        return capsule_pairs(self)


def _limits(
    model: pin.Model, name: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[str, ...]]:
    """Extract position and effort limits with our policies.

    Args:
        model: Pinocchio model with a free-flyer root joint.
        name: Robot name, for log messages.

    Returns:
        Lower and upper position limits, effort limits, actuated mask, and
        the names of the joints given unlimited effort.
    """
    lower = np.array(model.lowerPositionLimit, dtype=float)
    upper = np.array(model.upperPositionLimit, dtype=float)
    lower[np.abs(lower) >= _MISSING_EFFORT] = -np.inf
    upper[np.abs(upper) >= _MISSING_EFFORT] = np.inf
    effort = np.array(model.effortLimit, dtype=float)
    actuated = np.ones(model.nv, dtype=bool)
    unlimited = []
    for joint_id in range(1, model.njoints):
        joint = model.joints[joint_id]
        rows = slice(joint.idx_v, joint.idx_v + joint.nv)
        if joint.shortname() == "JointModelFreeFlyer":
            quaternion = slice(joint.idx_q + 3, joint.idx_q + 7)
            lower[joint.idx_q : joint.idx_q + 3] = -np.inf
            upper[joint.idx_q : joint.idx_q + 3] = np.inf
            lower[quaternion] = -1.0
            upper[quaternion] = 1.0
            effort[rows] = 0.0
            actuated[rows] = False
            continue
        values = effort[rows]
        missing = ~np.isfinite(values) | (values <= 0.0)
        if np.any(missing | (values >= _MISSING_EFFORT)):
            effort[rows] = np.inf
            unlimited.append(model.names[joint_id])
    if unlimited:
        logger.warning(
            "%s: %d joints have a missing or zero URDF effort limit, "
            "treated as unlimited (inf): %s",
            name,
            len(unlimited),
            ", ".join(unlimited),
        )
    return lower, upper, effort, actuated, tuple(unlimited)


def _yaw_only(rotation: np.ndarray) -> np.ndarray:
    """Keep the yaw of a rotation, dropping its roll and pitch."""
    yaw = np.arctan2(rotation[1, 0], rotation[0, 0])
    return pin.utils.rpyToMatrix(0.0, 0.0, yaw)


def _flat(placement: pin.SE3) -> pin.SE3:
    """Project a placement on z = 0 with zero roll and pitch."""
    translation = np.array(placement.translation, dtype=float)
    translation[2] = 0.0
    return pin.SE3(_yaw_only(placement.rotation), translation)


def flatten_posture(
    model: pin.Model,
    q: np.ndarray,
    feet: tuple[ContactSurface, ContactSurface],
    tolerance: float = FLATTEN_TOLERANCE,
    max_iterations: int = 50,
) -> tuple[np.ndarray, float]:
    r"""Move a posture so both soles lie flat on the ground z = 0.

    First the base is moved rigidly so the mean sole frame (midpoint,
    mid-rotation) lies on z = 0 with zero roll and pitch, keeping its x, y
    and yaw. Then Gauss-Newton iterations with minimum-norm steps

    .. math::

        \Delta q = -J^+ e, \quad e = (\log_6(M_l^{*-1} M_l),
        \log_6(M_r^{*-1} M_r))

    drive each sole placement :math:`M` to its flat target :math:`M^*`
    (same x, y and yaw, z = 0, zero roll and pitch).

    Args:
        model: Pinocchio model with a free-flyer root joint.
        q: Configuration to flatten (size ``nq``).
        feet: Left and right sole surfaces.
        tolerance: Maximum norm of the residual :math:`e` [m, rad].
        max_iterations: Maximum number of Gauss-Newton iterations.

    Returns:
        The flattened configuration and the final residual norm [m, rad].
    """
    data = model.createData()
    frame_ids = [model.getFrameId(foot.frame) for foot in feet]

    def soles(config: np.ndarray) -> list[pin.SE3]:
        pin.framesForwardKinematics(model, data, config)
        return [
            data.oMf[fid] * foot.offset
            for fid, foot in zip(frame_ids, feet, strict=True)
        ]

    q = np.array(q, dtype=float, copy=True)
    left, right = soles(q)
    half = pin.exp3(0.5 * pin.log3(left.rotation.T @ right.rotation))
    middle = pin.SE3(
        left.rotation @ half, 0.5 * (left.translation + right.translation)
    )
    correction = _flat(middle) * middle.inverse()
    base = correction * pin.XYZQUATToSE3(q[:7])
    q[:7] = pin.SE3ToXYZQUAT(base)

    targets = [_flat(sole) for sole in soles(q)]
    residual = np.inf
    for _ in range(max_iterations):
        placements = soles(q)
        errors = []
        jacobians = []
        pin.computeJointJacobians(model, data, q)
        for fid, foot, placement, target in zip(
            frame_ids, feet, placements, targets, strict=True
        ):
            error = pin.log6(target.inverse() * placement).vector
            frame_jacobian = pin.getFrameJacobian(
                model, data, fid, pin.ReferenceFrame.LOCAL
            )
            # Jacobian of the surface frame (fixed offset) in its own frame.
            surface_jacobian = foot.offset.inverse().action @ frame_jacobian
            errors.append(error)
            jacobians.append(
                pin.Jlog6(target.inverse() * placement) @ surface_jacobian
            )
        error = np.concatenate(errors)
        residual = float(np.linalg.norm(error))
        if residual < tolerance:
            break
        step = -np.linalg.lstsq(np.vstack(jacobians), error, rcond=None)[0]
        q = pin.integrate(model, q, step)
    return q, residual


def _collision_pairs(
    model: pin.Model,
    collision_model: pin.GeometryModel,
    hulls: tuple[coal.CollisionGeometry, ...],
    description: RobotDescription,
    srdf_path: Path | None,
    q_reference: np.ndarray,
) -> tuple[tuple[str, str], ...]:
    """Select the collision pairs to keep and set them on the model.

    Args:
        model: Pinocchio model.
        collision_model: Collision model; its pairs are replaced.
        hulls: Convex geometry of each geometry object.
        description: Robot description.
        srdf_path: SRDF file, or None.
        q_reference: Reference posture, which must be collision free.

    Returns:
        Kept pairs of geometry object names.
    """
    collision_model.removeAllCollisionPairs()
    collision_model.addAllCollisionPairs()
    if srdf_path is not None:
        pin.removeCollisionPairs(model, collision_model, str(srdf_path), False)
    objects = collision_model.geometryObjects
    pairs = [(cp.first, cp.second) for cp in collision_model.collisionPairs]
    removed_reason: dict[tuple[int, int], str] = {}
    if srdf_path is None:
        for i, j in pairs:
            joint_i, joint_j = objects[i].parentJoint, objects[j].parentJoint
            if model.parents[joint_i] == joint_j or (
                model.parents[joint_j] == joint_i
            ):
                removed_reason[(i, j)] = "adjacent"
    threshold = TOUCH_DISTANCE if srdf_path is None else 0.0
    candidates = [p for p in pairs if p not in removed_reason]
    distances = pair_distances(
        model, collision_model, hulls, q_reference, candidates
    )
    for pair, distance in zip(candidates, distances, strict=True):
        if distance <= threshold:
            removed_reason[pair] = f"distance {distance:.4f} m at reference"
            if srdf_path is not None:
                logger.warning(
                    "%s: pair (%s, %s) penetrates at the reference posture "
                    "(%.4f m) although the SRDF keeps it: disabled",
                    description.name,
                    objects[pair[0]].name,
                    objects[pair[1]].name,
                    distance,
                )
    logger.info(
        "%s: %d collision pairs kept, %d removed beyond the SRDF",
        description.name,
        len(pairs) - len(removed_reason),
        len(removed_reason),
    )
    kept = [p for p in pairs if p not in removed_reason]
    collision_model.removeAllCollisionPairs()
    for i, j in kept:
        collision_model.addCollisionPair(pin.CollisionPair(i, j))
    return tuple(
        (objects[min(i, j)].name, objects[max(i, j)].name) for i, j in kept
    )


def _srdf_postures(model: pin.Model, srdf_path: Path) -> dict[str, np.ndarray]:
    """Read the SRDF's named configurations.

    ``model.referenceConfigurations`` is a map without ``keys()``: iterate it
    and use ``key()`` / ``data()``.
    """
    pin.loadReferenceConfigurations(model, str(srdf_path), False)
    return {
        item.key(): np.array(item.data(), dtype=float)
        for item in model.referenceConfigurations
    }


def _joint_configuration(
    model: pin.Model,
    joints: Mapping[str, float],
    description: RobotDescription,
    key: str,
) -> np.ndarray:
    """Build a configuration from joint angles, others at zero.

    Unlisted joints are at zero (Pinocchio's neutral configuration) moved
    into their position limits, since zero is outside some (iCub's elbows
    start at 0.096 rad).

    Args:
        model: Pinocchio model.
        joints: Angle [rad] (or position [m]) by joint name.
        description: Robot description, for error messages.
        key: Description key the angles come from, for error messages.

    Returns:
        The configuration (size ``nq``).

    Raises:
        UnknownJointError: If a joint is not in the model.
        InvalidRobotDescriptionError: If a joint has more than one degree
            of freedom, or an angle is outside the joint's limits.
    """
    q = pin.neutral(model)
    lower = np.asarray(model.lowerPositionLimit, dtype=float)
    upper = np.asarray(model.upperPositionLimit, dtype=float)
    for joint_id in range(2, model.njoints):  # after the free flyer
        joint = model.joints[joint_id]
        if joint.nq == 1:
            index = joint.idx_q
            q[index] = min(max(q[index], lower[index]), upper[index])
    for joint_name, angle in joints.items():
        if not model.existJointName(joint_name):
            raise UnknownJointError(
                joint_name,
                list(model.names)[2:],  # universe and the free flyer
                _context(key, description),
            )
        joint = model.joints[model.getJointId(joint_name)]
        if joint.nq == 2 and joint.nv == 1:
            # Continuous (unbounded revolute) joint: cos and sin.
            q[joint.idx_q : joint.idx_q + 2] = np.cos(angle), np.sin(angle)
            continue
        if joint.nq != 1:
            raise InvalidRobotDescriptionError(
                f"{key}.{joint_name}",
                angle,
                "a joint with one degree of freedom "
                f"({joint.shortname()} has {joint.nv})",
                description.source,
            )
        index = joint.idx_q
        if not lower[index] <= angle <= upper[index]:
            raise InvalidRobotDescriptionError(
                f"{key}.{joint_name}",
                angle,
                f"a value within the joint limits [{lower[index]:.6g}, "
                f"{upper[index]:.6g}] [rad or m]",
                description.source,
            )
        q[index] = angle
    return q


def face_forward(
    model: pin.Model,
    q: np.ndarray,
    feet: tuple[ContactSurface, ContactSurface],
    tolerance: float = 1e-9,
) -> np.ndarray:
    """Turn a configuration about the vertical so the feet point along +x.

    The base is rotated about the world z axis through the midpoint of the
    soles so that the mean sole frame has zero yaw; configurations whose
    yaw is within ``tolerance`` are returned unchanged. Postures built from
    joint angles put the base frame at the origin, and some base frames
    look backwards (iCub's ``root_link``).

    Args:
        model: Pinocchio model with a free-flyer root joint.
        q: Configuration (size ``nq``).
        feet: Left and right sole surfaces.
        tolerance: Largest yaw left uncorrected [rad].

    Returns:
        The turned configuration (a copy).
    """
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    left, right = (
        data.oMf[model.getFrameId(foot.frame)] * foot.offset for foot in feet
    )
    half = pin.exp3(0.5 * pin.log3(left.rotation.T @ right.rotation))
    rotation = left.rotation @ half
    yaw = float(np.arctan2(rotation[1, 0], rotation[0, 0]))
    q = np.array(q, dtype=float, copy=True)
    if abs(yaw) <= tolerance:
        return q
    center = 0.5 * (left.translation + right.translation)
    center[2] = 0.0
    turn = pin.SE3(pin.utils.rpyToMatrix(0.0, 0.0, -yaw), np.zeros(3))
    about_center = (
        pin.SE3(np.eye(3), center) * turn * pin.SE3(np.eye(3), -center)
    )
    q[:7] = pin.SE3ToXYZQUAT(about_center * pin.XYZQUATToSE3(q[:7]))
    return q


def _context(key: str, description: RobotDescription) -> str:
    """Where a description value comes from, for error messages."""
    where = description.source or f"the description of {description.name!r}"
    return f"key {key} of {where}"


def _check_frames(model: pin.Model, description: RobotDescription) -> None:
    """Check that every frame the description names exists.

    Raises:
        UnknownFrameError: Naming the frame and the description key.
    """
    frames = [f.name for f in model.frames]
    for key, spec in description.keyed_specs():
        if not model.existFrame(spec.frame):
            raise UnknownFrameError(
                spec.frame, frames, _context(f"{key}.frame", description)
            )
    for index, link in enumerate(description.ignore_up_axis):
        if not model.existBodyName(link):
            raise UnknownFrameError(
                link, frames, _context(f"ignore_up_axis[{index}]", description)
            )


def _srdf_disables_pairs(srdf_path: Path) -> bool:
    """Whether an SRDF has at least one ``disable_collisions`` element.

    An SRDF without any (iCub's, whose only ones are commented out) says
    nothing about collisions, so pairs are then pruned as without an SRDF.
    """
    try:
        root = ElementTree.parse(srdf_path).getroot()
    except (OSError, ElementTree.ParseError):
        return True  # let Pinocchio report the problem
    return next(root.iter("disable_collisions"), None) is not None


def _corrected(
    geometry_model: pin.GeometryModel,
    skip_frames: set[int],
    robot: str,
    kind: str,
) -> pin.GeometryModel:
    """Rotate a geometry model's COLLADA meshes to their up_axis."""
    corrected = correct_up_axes(geometry_model, skip_frames)
    if corrected:
        logger.info(
            "%s: %d %s meshes rotated to honour their COLLADA up_axis",
            robot,
            len(corrected),
            kind,
        )
    return geometry_model


def _absolute_mesh_paths(root: ElementTree.Element, base: Path) -> None:
    """Make the relative mesh file names of a parsed URDF absolute.

    A URDF read from a string has no directory to resolve them against.
    """
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename", "")
        if (
            filename
            and "://" not in filename
            and not Path(filename).is_absolute()
        ):
            mesh.set("filename", str(base / filename))


def _visual_subset(
    model: pin.Model,
    urdf_path: Path,
    package_dirs: Sequence[Path],
    links: set[str],
) -> pin.GeometryModel:
    """The visual geometry of some links only (other visuals dropped).

    Loading every visual mesh of talos takes about 0.6 s; the contact
    surfaces only measure a few links (hands, the fallback of faces).
    """
    root = ElementTree.parse(urdf_path).getroot()
    for link in root.iter("link"):
        if link.get("name") not in links:
            for visual in link.findall("visual"):
                link.remove(visual)
    _absolute_mesh_paths(root, urdf_path.parent)
    return pin.buildGeomFromUrdfString(
        model,
        ElementTree.tostring(root, encoding="unicode"),
        pin.GeometryType.VISUAL,
        package_dirs=[str(d) for d in package_dirs],
    )


def _mesh_stamps(
    urdf_path: Path, package_dirs: Sequence[Path], links: set[str]
) -> list[str]:
    """Path, size and modification time of the visual meshes of links.

    The surface cache's key (:func:`robots.surface_cache.surfaces_key`):
    editing a measured mesh file in place invalidates the cached surfaces.

    Returns:
        One ``"name|path|size|mtime_ns"`` entry per mesh, in URDF order
        (the name alone when it does not resolve to a file).
    """
    stamps = []
    for link in ElementTree.parse(urdf_path).getroot().iter("link"):
        if link.get("name") not in links:
            continue
        for visual in link.findall("visual"):
            for mesh in visual.iter("mesh"):
                filename = mesh.get("filename", "")
                if filename.startswith(PACKAGE_URI):
                    path = _package_file(filename, package_dirs)
                elif "://" in filename:
                    path = None
                else:
                    path = urdf_path.parent / filename
                if path is None or not path.is_file():
                    stamps.append(filename)
                    continue
                status = path.stat()
                stamps.append(
                    f"{filename}|{path}|{status.st_size}|{status.st_mtime_ns}"
                )
    return stamps


class _LazyVisualModel:
    """A robot's full visual geometry, built on first use (thread-safe).

    Attributes:
        urdf_path: The URDF file.
        package_dirs: Directories ``package://`` URIs are looked up in.
        skip_frames: Frames whose COLLADA up_axis is ignored.
        robot: Robot name, for the log.
    """

    def __init__(
        self,
        model: pin.Model,
        urdf_path: Path,
        package_dirs: Sequence[Path],
        skip_frames: set[int],
        robot: str,
    ) -> None:
        self._model = model
        self.urdf_path = urdf_path
        self.package_dirs = tuple(package_dirs)
        self.skip_frames = set(skip_frames)
        self.robot = robot
        self._value: pin.GeometryModel | None = None
        self._lock = threading.Lock()

    def get(self) -> pin.GeometryModel:
        """The visual geometry model (built once)."""
        with self._lock:
            if self._value is None:
                geometry_model = pin.buildGeomFromUrdf(
                    self._model,
                    str(self.urdf_path),
                    pin.GeometryType.VISUAL,
                    package_dirs=[str(d) for d in self.package_dirs],
                )
                self._value = _corrected(
                    geometry_model, self.skip_frames, self.robot, "visual"
                )
            return self._value

    @property
    def loaded(self) -> bool:
        """Whether the visual geometry has been built."""
        return self._value is not None

    def __getstate__(self) -> dict[str, object]:
        state = dict(self.__dict__)
        del state["_lock"]
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._lock = threading.Lock()


def _measured_links(
    model: pin.Model, description: RobotDescription
) -> set[str]:
    """Links whose visual geometry the contact surfaces may measure.

    Every link on the parent joint of a hand frame (:func:`hand_surface`)
    and the links of each face (with their descendants when the face takes
    them, :func:`planar_surface`'s fallback).
    """
    frames: set[int] = set()
    for hand in description.hands:
        joint = model.frames[model.getFrameId(hand.frame)].parentJoint
        frames |= {
            k for k, f in enumerate(model.frames) if f.parentJoint == joint
        }
    for face in description.faces:
        frame_id = model.getFrameId(face.frame)
        frames |= (
            set(frame_subtree(model, frame_id))
            if face.descendants
            else {frame_id}
        )
    return {
        model.frames[k].name
        for k in frames
        if model.frames[k].type == pin.FrameType.BODY
    }


def _measure_surfaces(
    model: pin.Model,
    collision_model: pin.GeometryModel,
    visual_model: pin.GeometryModel,
    description: RobotDescription,
    reference: np.ndarray,
) -> dict[str, ContactSurface]:
    """Measure the hands, faces and grasps of a description.

    Args:
        model: The robot's model.
        collision_model: Its collision geometry.
        visual_model: Its visual geometry (at least the links of
            :func:`_measured_links`).
        description: The description.
        reference: The reference posture the surfaces are measured at.

    Returns:
        The surfaces by name: hands, then faces, then grasps.

    Raises:
        InvalidRobotDescriptionError: If a grasp's bar misses the hand.
    """
    measured: dict[str, ContactSurface] = {}
    for hand in description.hands:
        measured[hand.name] = hand_surface(
            model,
            visual_model,
            hand.name,
            hand.frame,
            hand.distal_axis,
            collision_model=collision_model,
            q=reference,
        )
    for face in description.faces:
        measured[face.name] = planar_surface(
            model,
            collision_model,
            face.name,
            face.frame,
            face.outward_axis,
            face.length_axis,
            face.size,
            descendants=face.descendants,
            region=face.region,
            q=reference,
            fallback_model=visual_model,
        )

    for key, grasp in description.keyed_specs():
        if not isinstance(grasp, GraspSpec):
            continue
        try:
            measured[grasp.name] = grasp_surface(
                model,
                collision_model,
                grasp.name,
                grasp.frame,
                grasp.center,
                grasp.axis,
                grasp.approach,
                grasp.radius,
                q=reference,
            )
        except InvalidSurfaceError as exn:
            raise InvalidRobotDescriptionError(
                f"{key}.{exn.field}",
                exn.value,
                f"{exn.expected}, at posture {REFERENCE_POSTURE}",
                description.source,
            ) from exn
    return measured


def _build(description: RobotDescription, files: RobotFiles) -> RobotModel:
    """Build a robot from its description and resolved files (uncached)."""
    urdf_path, srdf_path = files.urdf, files.srdf
    model = pin.buildModelFromUrdf(str(urdf_path), pin.JointModelFreeFlyer())
    _check_frames(model, description)
    skip_frames = {
        model.getBodyId(link) for link in description.ignore_up_axis
    }
    collision_model = _corrected(
        pin.buildGeomFromUrdf(
            model,
            str(urdf_path),
            pin.GeometryType.COLLISION,
            package_dirs=[str(d) for d in files.package_dirs],
        ),
        skip_frames,
        description.name,
        "collision",
    )
    visual = _LazyVisualModel(
        model, urdf_path, files.package_dirs, skip_frames, description.name
    )
    lower, upper, effort, actuated, unlimited = _limits(
        model, description.name
    )

    surfaces: dict[str, ContactSurface] = {}
    for foot in description.feet:
        surfaces[foot.name] = foot_surface(
            model, collision_model, foot.name, foot.frame
        )
    feet = (
        surfaces[description.feet[0].name],
        surfaces[description.feet[1].name],
    )

    raw = _srdf_postures(model, srdf_path) if srdf_path is not None else {}
    # Built (so validated) even when the SRDF has a half_sitting.
    standing = _joint_configuration(
        model, description.standing_joints, description, "standing_joints"
    )
    if REFERENCE_POSTURE not in raw:
        raw[REFERENCE_POSTURE] = face_forward(model, standing, feet)
    for posture_name, joints in description.postures.items():
        key = f"postures.{posture_name}"
        if posture_name in raw:
            raise InvalidRobotDescriptionError(
                key,
                dict(joints),
                "a posture name the SRDF does not define already",
                description.source,
            )
        raw[posture_name] = face_forward(
            model, _joint_configuration(model, joints, description, key), feet
        )
    postures = {}
    for posture_name, q_raw in raw.items():
        q_flat, residual = flatten_posture(model, q_raw, feet)
        if residual > FLATTEN_TOLERANCE:
            raise PostureAdjustmentError(
                description.name, posture_name, residual, FLATTEN_TOLERANCE
            )
        difference = pin.difference(model, q_raw, q_flat)
        logger.info(
            "%s: posture %s flattened: base moved by %.4f m / %.4f rad, "
            "joints by at most %.2e rad",
            description.name,
            posture_name,
            np.linalg.norm(difference[:3]),
            np.linalg.norm(difference[3:6]),
            np.abs(difference[6:]).max(initial=0.0),
        )
        postures[posture_name] = _read_only(q_flat)

    measured_links = _measured_links(model, description)
    key = surfaces_key(
        description,
        files.urdf_sha256,
        files.srdf_sha256,
        postures[REFERENCE_POSTURE],
        collision_model,
        _mesh_stamps(urdf_path, files.package_dirs, measured_links),
    )
    path = surfaces_cache_path(description.name, key)
    measured = None if path is None else load_surfaces(path, key)
    if measured is None:
        # The surfaces measure a few links' visual meshes only.
        visual_model = _corrected(
            _visual_subset(
                model, urdf_path, files.package_dirs, measured_links
            ),
            skip_frames,
            description.name,
            "visual",
        )
        measured = _measure_surfaces(
            model,
            collision_model,
            visual_model,
            description,
            postures[REFERENCE_POSTURE],
        )
        if path is not None:
            save_surfaces(path, key, measured)
    surfaces.update(measured)

    hulls = tuple(hull_geometry(g) for g in collision_model.geometryObjects)
    pairs_srdf = srdf_path
    if srdf_path is not None and not _srdf_disables_pairs(srdf_path):
        logger.info(
            "%s: the SRDF disables no collision pair: pruning pairs as "
            "without an SRDF (adjacent joints, contacts at the reference)",
            description.name,
        )
        pairs_srdf = None
    pairs = _collision_pairs(
        model,
        collision_model,
        hulls,
        description,
        pairs_srdf,
        postures[REFERENCE_POSTURE],
    )
    actuated.setflags(write=False)
    return RobotModel(
        name=description.name,
        description=description,
        urdf_path=urdf_path,
        srdf_path=srdf_path,
        package_dirs=files.package_dirs,
        urdf_sha256=files.urdf_sha256,
        model=model,
        collision_model=collision_model,
        visual=visual,
        postures=MappingProxyType(postures),
        lower_limits=_read_only(lower),
        upper_limits=_read_only(upper),
        effort_limits=_read_only(effort),
        actuated=actuated,
        unlimited_effort_joints=unlimited,
        collision_pairs=pairs,
        surfaces=MappingProxyType(surfaces),
        hulls=hulls,
    )


class RobotFiles(NamedTuple):
    """The files a description resolves to on this machine.

    Attributes:
        urdf: URDF file (absolute).
        srdf: SRDF file (absolute), or None.
        package_dirs: Directories ``package://`` URIs of the URDF are looked
            up in, in order.
        urdf_sha256: SHA-256 of the URDF's content (hexadecimal).
        srdf_sha256: SHA-256 of the SRDF's content, or None.
    """

    urdf: Path
    srdf: Path | None
    package_dirs: tuple[Path, ...]
    urdf_sha256: str
    srdf_sha256: str | None


def _is_catalog_relative(description: RobotDescription, location: str) -> bool:
    """Whether a location is relative to example-robot-data's ``robots/``."""
    return (
        description.base_directory is None
        and not location.startswith(PACKAGE_URI)
        and not Path(location).is_absolute()
    )


def _package_file(uri: str, directories: Sequence[Path]) -> Path | None:
    """The first existing ``directory / rest`` of a ``package://rest`` URI."""
    relative = uri[len(PACKAGE_URI) :]
    return next(
        (d / relative for d in directories if (d / relative).is_file()), None
    )


def _resolve_location(
    description: RobotDescription,
    key: str,
    location: str,
    search_dirs: Sequence[Path],
) -> Path:
    """Resolve a URDF or SRDF location of a description to an existing file.

    Raises:
        RobotDataNotFoundError: If a catalog file of example-robot-data is
            missing.
        InvalidRobotDescriptionError: If another location does not resolve
            to an existing file.
    """
    if _is_catalog_relative(description, location):
        path = robots_directory() / location
        if not path.is_file():
            raise RobotDataNotFoundError(str(path))
        return path
    if location.startswith(PACKAGE_URI):
        found = _package_file(location, search_dirs)
        if found is not None:
            return found.resolve()
        raise InvalidRobotDescriptionError(
            key,
            location,
            "a package:// URI of an existing file in one of the package "
            "directories " + ", ".join(str(d) for d in search_dirs),
            description.source,
        )
    path = Path(location).expanduser()
    if not path.is_absolute():
        assert description.base_directory is not None  # catalog handled
        path = Path(description.base_directory) / path
    if not path.is_file():
        raise InvalidRobotDescriptionError(
            key,
            location,
            f"an existing file (resolved to {path})",
            description.source,
        )
    return path.resolve()


def _example_robot_data_dirs() -> list[Path]:
    """example-robot-data's ``share`` directory, if it is installed."""
    try:
        return [example_robot_data_share()]
    except RobotDataNotFoundError:
        return []


def _sha256(path: Path) -> str:
    """SHA-256 of a file's content (hexadecimal)."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def resolve_files(description: RobotDescription) -> RobotFiles:
    """Resolve the files of a description on this machine.

    URDF and SRDF locations are resolved as documented in
    :class:`robots.catalog.RobotDescription`. The package directories of
    the meshes are, in order: the description's ``package_dirs``, else
    the URDF's parent directories (nearest first) and example-robot-data's
    ``share`` directory; then those of the ``robot_descriptions`` module.

    Args:
        description: Robot description.

    Returns:
        The resolved files, with the hashes of their content.

    Raises:
        RobotDataNotFoundError: If example-robot-data or a catalog file is
            missing.
        InvalidRobotDescriptionError: If a location does not resolve to an
            existing file, or the ``robot_descriptions`` module is unknown.
        MissingDependencyError: If the description needs
            ``robot_descriptions`` and it is not installed.
    """
    explicit = []
    for index, directory in enumerate(description.package_dirs):
        path = Path(directory).expanduser()
        if not path.is_absolute():
            if description.base_directory is None:
                raise InvalidRobotDescriptionError(
                    f"package_dirs[{index}]",
                    directory,
                    "an absolute directory (the description has no base "
                    "directory)",
                    description.source,
                )
            path = Path(description.base_directory) / path
        if not path.is_dir():
            raise InvalidRobotDescriptionError(
                f"package_dirs[{index}]",
                directory,
                f"an existing directory (resolved to {path})",
                description.source,
            )
        explicit.append(path.resolve())
    if description.urdf is None and description.robot_descriptions is None:
        raise InvalidRobotDescriptionError(
            "urdf",
            None,
            "a URDF location, or a robot_descriptions module",
            description.source,
        )
    module_dirs: list[Path] = []
    module_srdf = None
    if description.robot_descriptions is not None:
        paths = module_paths(
            description.robot_descriptions, description.source
        )
        urdf = paths.urdf
        if not urdf.is_file():
            raise InvalidRobotDescriptionError(
                "robot_descriptions",
                description.robot_descriptions,
                f"a module whose URDF_PATH exists (not {urdf})",
                description.source,
            )
        module_dirs = list(paths.package_dirs)
        module_srdf = paths.srdf
    uri_dirs = (explicit or _example_robot_data_dirs()) + module_dirs
    if description.urdf is not None:
        urdf = _resolve_location(
            description, "urdf", description.urdf, uri_dirs
        )
    srdf = None
    if description.srdf is not None:
        srdf = _resolve_location(
            description, "srdf", description.srdf, uri_dirs
        )
    elif module_srdf is not None and module_srdf.is_file():
        srdf = module_srdf
    if explicit:
        package_dirs = explicit
    elif description.urdf is not None and _is_catalog_relative(
        description, description.urdf
    ):
        package_dirs = [example_robot_data_share()]
    else:
        package_dirs = list(urdf.parents) + _example_robot_data_dirs()
    package_dirs = list(dict.fromkeys(package_dirs + module_dirs))
    return RobotFiles(
        urdf=urdf,
        srdf=srdf,
        package_dirs=tuple(package_dirs),
        urdf_sha256=_sha256(urdf),
        srdf_sha256=None if srdf is None else _sha256(srdf),
    )


#: Loaded robots, by description content and resolved files.
_ROBOTS: dict[tuple[object, ...], RobotModel] = {}
_ROBOTS_LOCK = threading.Lock()


def _description_of(
    robot: str | os.PathLike[str] | RobotDescription,
) -> RobotDescription:
    """The description a :func:`load_robot` argument names."""
    if isinstance(robot, RobotDescription):
        return robot
    if isinstance(robot, os.PathLike):
        return load_robot_description(robot)
    if not isinstance(robot, str):
        raise TypeError(
            "load_robot takes a catalog name, a description file path or "
            f"a RobotDescription, not {type(robot).__name__}"
        )
    if robot in list_robots():
        return get_description(robot)
    if robot.startswith(ROBOT_DESCRIPTIONS_PREFIX):
        return _robot_descriptions_description(
            robot[len(ROBOT_DESCRIPTIONS_PREFIX) :]
        )
    if Path(robot).suffix.lower() in DESCRIPTION_SUFFIXES:
        return load_robot_description(robot)
    raise UnknownRobotError(
        robot,
        list_robots(),
        "not a robot description file (.json, .toml) or "
        f"'{ROBOT_DESCRIPTIONS_PREFIX}<module>' either",
    )


def _robot_descriptions_description(module: str) -> RobotDescription:
    """The known description of a ``robot_descriptions`` module's robot.

    The contact frames come from the catalog or shipped description whose
    name is the module name without its ``_description`` suffix; the files
    come from the module.

    Raises:
        UnknownRobotError: If no known description has that name.
    """
    name = module.removesuffix("_description")
    known = dict.fromkeys(list_robots()) | dict(shipped_descriptions())
    if name not in known:
        raise UnknownRobotError(
            name,
            known,
            f"no known contact frames for robot_descriptions module "
            f"{module!r}: write a description file with "
            f'"robot_descriptions": "{module}"',
        )
    path = known[name]
    base = (
        get_description(name) if path is None else load_robot_description(path)
    )
    return dataclasses.replace(
        base, urdf=None, srdf=None, package_dirs=(), robot_descriptions=module
    )


def load_robot(
    robot: str | os.PathLike[str] | RobotDescription,
) -> RobotModel:
    """Load a humanoid (cached per resolved description).

    Args:
        robot: One of

            * a catalog name, one of :func:`robots.list_robots`;
            * a description file path (``.json`` or ``.toml``, a string or
              a :class:`~pathlib.Path`; see :mod:`robots.description`);
            * ``"robot_descriptions:<module>"``, e.g.
              ``"robot_descriptions:icub_description"``: the URDF of that
              ``robot_descriptions`` module with the contact frames of the
              catalog or shipped description of the same robot;
            * a :class:`~robots.catalog.RobotDescription`.

    Returns:
        The loaded robot, shared between calls resolving to the same
        description, files and file contents.

    Raises:
        UnknownRobotError: If a name is neither in the catalog nor a
            description file.
        InvalidRobotDescriptionError: If a description is invalid, or a
            file it names is missing.
        UnknownFrameError: If a description names a frame the URDF lacks.
        UnknownJointError: If a posture names a joint the URDF lacks.
        MissingDependencyError: If ``robot_descriptions`` is needed and not
            installed.
        RobotDataNotFoundError: If example-robot-data or one of the catalog
            files is missing.
        PostureAdjustmentError: If a posture cannot be made to stand flat
            on z = 0.
    """
    description = _description_of(robot)
    files = resolve_files(description)
    key = (description.key(), files)
    with _ROBOTS_LOCK:
        if key not in _ROBOTS:
            _ROBOTS[key] = _build(description, files)
        return _ROBOTS[key]
