"""Load catalog humanoids into Pinocchio, with limits, postures and contacts.

:func:`load_robot` builds a :class:`RobotModel` from the files listed in
:mod:`robots.catalog`, and caches it per name. Loading does the following:

1. Locate example-robot-data's ``share`` directory from the installed
   distribution's file list (no hard-coded path), and build the model with
   a free-flyer root joint (``pin.JointModelFreeFlyer()``), passing the
   ``share`` directory as package directory so ``package://`` URIs resolve.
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
   after step 4, the planar faces of the catalog (palms, forearms, knees),
   measured on the collision geometry (the visual geometry for links that
   have none, like g1's rubber hands) at the reference posture, since the
   palms also support the fingers of child joints.
4. Reference posture ``"half_sitting"``: the SRDF's where it has one,
   otherwise (g1) the catalog's ``standing_joints`` with the base at the
   origin. The SRDF postures do not all stand on z = 0 (romeo's base is at
   z = 0 with its soles at z = -0.84 m; talos's soles are rolled by about
   2 mrad and 0.4 mm above the sole links' origin), so every posture
   is *flattened*: first a rigid correction of the base moves the mean sole
   frame to z = 0 with zero roll and pitch (its x, y and yaw are kept), then
   Gauss-Newton iterations on the base and all joints, with minimum-norm
   steps, bring both sole surfaces exactly flat onto z = 0 (each sole keeps
   its x, y and yaw). The corrections are logged.
5. Collision pairs between geometry objects on different joints: all pairs,
   minus those the SRDF disables; without an SRDF, minus the pairs of
   geometries on adjacent joints (parent and child) and the pairs closer
   than :data:`TOUCH_DISTANCE` at the reference posture. For every robot,
   pairs still penetrating at the reference posture are also removed, with
   a warning, so that the reference posture is collision free on the
   convex hulls (:mod:`robots.collision`).
"""

from __future__ import annotations

import functools
import importlib.metadata
import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import coal
import numpy as np
import pinocchio as pin

from .catalog import RobotDescription, get_description
from .collision import hull_geometry, pair_distances
from .exceptions import (
    PostureAdjustmentError,
    RobotDataNotFoundError,
    UnknownPostureError,
    UnknownSurfaceError,
)
from .surfaces import (
    ContactSurface,
    foot_surface,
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
        name: Catalog name.
        urdf_relpath: URDF path relative to example-robot-data's ``robots/``.
        srdf_relpath: SRDF path relative to the same directory, or None.
        model: Kinematic and dynamic model, with a free-flyer root joint.
        collision_model: Collision geometry; its ``collisionPairs`` are the
            kept :attr:`collision_pairs`.
        visual_model: Visual geometry.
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
    urdf_relpath: str
    srdf_relpath: str | None
    model: pin.Model
    collision_model: pin.GeometryModel
    visual_model: pin.GeometryModel
    postures: Mapping[str, np.ndarray]
    lower_limits: np.ndarray
    upper_limits: np.ndarray
    effort_limits: np.ndarray
    actuated: np.ndarray
    unlimited_effort_joints: tuple[str, ...]
    collision_pairs: tuple[tuple[str, str], ...]
    surfaces: Mapping[str, ContactSurface]
    hulls: tuple[coal.CollisionGeometry, ...]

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


def _standing_posture(
    model: pin.Model, joints: Mapping[str, float]
) -> np.ndarray:
    """Build a configuration from joint angles, others at neutral."""
    q = pin.neutral(model)
    for joint_name, angle in joints.items():
        joint = model.joints[model.getJointId(joint_name)]
        q[joint.idx_q] = angle
    return q


def _build(description: RobotDescription) -> RobotModel:
    """Build a robot from its description (uncached)."""
    robots_dir = robots_directory()
    urdf_path = robots_dir / description.urdf_relpath
    if not urdf_path.is_file():
        raise RobotDataNotFoundError(str(urdf_path))
    srdf_path = None
    if description.srdf_relpath is not None:
        srdf_path = robots_dir / description.srdf_relpath
        if not srdf_path.is_file():
            raise RobotDataNotFoundError(str(srdf_path))
    model, collision_model, visual_model = pin.buildModelsFromUrdf(
        str(urdf_path),
        package_dirs=[str(example_robot_data_share())],
        root_joint=pin.JointModelFreeFlyer(),
    )
    lower, upper, effort, actuated, unlimited = _limits(
        model, description.name
    )

    surfaces: dict[str, ContactSurface] = {}
    for foot in description.feet:
        surfaces[foot.name] = foot_surface(
            model, collision_model, foot.name, foot.frame
        )
    for hand in description.hands:
        surfaces[hand.name] = hand_surface(
            model, visual_model, hand.name, hand.frame, hand.distal_axis
        )
    feet = (
        surfaces[description.feet[0].name],
        surfaces[description.feet[1].name],
    )

    raw = _srdf_postures(model, srdf_path) if srdf_path is not None else {}
    if REFERENCE_POSTURE not in raw:
        raw[REFERENCE_POSTURE] = _standing_posture(
            model, description.standing_joints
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

    for face in description.faces:
        surfaces[face.name] = planar_surface(
            model,
            collision_model,
            face.name,
            face.frame,
            face.outward_axis,
            face.length_axis,
            face.size,
            descendants=face.descendants,
            region=face.region,
            q=postures[REFERENCE_POSTURE],
            fallback_model=visual_model,
        )

    hulls = tuple(hull_geometry(g) for g in collision_model.geometryObjects)
    pairs = _collision_pairs(
        model,
        collision_model,
        hulls,
        description,
        srdf_path,
        postures[REFERENCE_POSTURE],
    )
    actuated.setflags(write=False)
    return RobotModel(
        name=description.name,
        urdf_relpath=description.urdf_relpath,
        srdf_relpath=description.srdf_relpath,
        model=model,
        collision_model=collision_model,
        visual_model=visual_model,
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


@functools.lru_cache(maxsize=None)
def load_robot(name: str) -> RobotModel:
    """Load a catalog humanoid (cached per name).

    Args:
        name: Robot name, one of :func:`robots.list_robots`.

    Returns:
        The loaded robot, shared between calls with the same name.

    Raises:
        UnknownRobotError: If ``name`` is not in the catalog.
        RobotDataNotFoundError: If example-robot-data or one of the robot's
            files is missing.
        PostureAdjustmentError: If the reference posture cannot be made to
            stand flat on z = 0.
    """
    return _build(get_description(name))
