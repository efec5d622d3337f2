r"""Symbolic (CasADi SX) kinematics and statics of a Pinocchio model.

The PyPI ``pin`` wheel has no ``pinocchio.casadi``, so this module builds
the expressions itself by walking ``model.joints``, ``model.parents``,
``model.jointPlacements``, ``model.inertias`` and ``model.frames``. All
expressions are functions of one symbol vector :attr:`SymbolicKinematics.q`
of size ``nq``, laid out as in Pinocchio.

Conventions (those of Pinocchio):

- A placement is a pair ``(R, p)``: rotation matrix (3x3) and position
  (3,) in [m] of a frame in the world frame, :math:`{}^oM_i`.
- The free-flyer configuration is :math:`(x, y, z, q_x, q_y, q_z, q_w)`
  and its velocity is :math:`(v, \omega)` expressed in the *local* base
  frame. The quaternion is normalised inside the expressions, so they are
  also defined (and smooth) off the unit sphere; an NLP adds
  :meth:`SymbolicKinematics.configuration_constraints` to stay on it.
- Continuous joints (``RUB*``) use :math:`(\cos\theta, \sin\theta)`,
  normalised likewise.
- Jacobians returned by :meth:`SymbolicKinematics.point_jacobian` are
  ``LOCAL_WORLD_ALIGNED`` linear Jacobians of size ``(3, nv)``, so that
  :math:`\tau = J^T f` is the generalized force of a world-frame force
  :math:`f` applied at the point. They differ from ``ca.jacobian(p, q)``
  (size ``(3, nq)``) on the free-flyer block.

Generalized forces :math:`J^T f` and the gravity torques are computed by a
backward pass over the kinematic tree (one pass for all forces) instead of
forming Jacobians: the total world wrench of each subtree is accumulated
from the leaves to the root and projected onto each joint's motion
subspace. This is exact and linear in the number of joints.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robust_region.accelerations import (
    STANDARD_GRAVITY as _STANDARD_GRAVITY,
)

from .exceptions import (
    InvalidInputError,
    UnknownFrameError,
    UnsupportedJointError,
)

#: Standard gravity vector of the world frame, in [m] / [s]^2 (z up):
#: the project's one constant, defined in robust_region.
STANDARD_GRAVITY: np.ndarray = _STANDARD_GRAVITY

#: A frame designated by its name or its index in ``model.frames``.
FrameRef = str | int

#: Anything that can stand for a 3-vector in an expression.
Vector3 = npt.ArrayLike | ca.SX

_AXES = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0])}
_AXES["Z"] = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class _JointSpec:
    """How one joint moves, extracted once from the Pinocchio model.

    Attributes:
        kind: ``"free"`` (free-flyer), ``"revolute"``, ``"unbounded"``
            (revolute parametrised by cos and sin) or ``"prismatic"``.
        axis: Unit axis (3,) in the joint frame (zeros for the free-flyer).
        idx_q: First index of the joint in ``q``.
        idx_v: First index of the joint in the velocity vector.
    """

    kind: Literal["free", "revolute", "unbounded", "prismatic"]
    axis: np.ndarray
    idx_q: int
    idx_v: int


def _joint_spec(joint: pin.JointModel, name: str) -> _JointSpec:
    """Classify a Pinocchio joint and read its axis.

    Args:
        joint: A joint of ``model.joints``.
        name: Its name (for the error message).

    Returns:
        The joint's kind, axis and indices.

    Raises:
        UnsupportedJointError: If the joint type is not supported.
    """
    short = joint.shortname()
    iq, iv = int(joint.idx_q), int(joint.idx_v)
    if short == "JointModelFreeFlyer":
        return _JointSpec("free", np.zeros(3), iq, iv)
    for prefix, kind in (
        ("JointModelRUB", "unbounded"),
        ("JointModelR", "revolute"),
        ("JointModelP", "prismatic"),
    ):
        suffix = short[len(prefix) :]
        if short.startswith(prefix) and suffix in _AXES:
            return _JointSpec(kind, _AXES[suffix], iq, iv)  # type: ignore
    unaligned = {
        "JointModelRevoluteUnaligned": "revolute",
        "JointModelPrismaticUnaligned": "prismatic",
        "JointModelRevoluteUnboundedUnaligned": "unbounded",
    }
    if short in unaligned:
        axis = _unaligned_axis(joint, unaligned[short] == "prismatic")
        return _JointSpec(unaligned[short], axis, iq, iv)  # type: ignore
    raise UnsupportedJointError(name, short)


def _unaligned_axis(joint: pin.JointModel, prismatic: bool) -> np.ndarray:
    """Unit axis of an unaligned one-DoF joint, in its joint frame.

    ``extract().axis`` is bound for the revolute and prismatic unaligned
    joints but not for ``JointModelRevoluteUnboundedUnaligned``; there we
    read the (constant) motion subspace :math:`S` of ``joint.calc``.

    Args:
        joint: The joint model.
        prismatic: Whether the axis is the linear part of :math:`S`.

    Returns:
        The unit axis (3,).
    """
    axis = getattr(joint.extract(), "axis", None)
    if axis is None:
        data = joint.createData()
        q = np.zeros(joint.idx_q + joint.nq)
        q[joint.idx_q] = 1.0  # (cos, sin) = (1, 0) for unbounded joints
        joint.calc(data, q)
        motion = np.asarray(data.S).reshape(-1)
        axis = motion[:3] if prismatic else motion[3:]
    axis = np.array(axis, dtype=float).reshape(3)
    return axis / np.linalg.norm(axis)


def _skew(u: ca.SX | ca.DM) -> ca.SX:
    r"""Cross-product matrix :math:`[u]_\times` of a 3-vector."""
    return ca.vertcat(
        ca.horzcat(0, -u[2], u[1]),
        ca.horzcat(u[2], 0, -u[0]),
        ca.horzcat(-u[1], u[0], 0),
    )


def _axis_rotation(axis: np.ndarray, c: ca.SX, s: ca.SX) -> ca.SX:
    r"""Rotation about a fixed unit axis (Rodrigues' formula).

    .. math::

        R = c I + s [a]_\times + (1 - c) a a^T

    CasADi folds the zero and unit coefficients of axis-aligned joints, so
    ``RX`` gives the familiar sparse matrix.

    Args:
        axis: Unit axis (3,).
        c: Cosine of the angle.
        s: Sine of the angle.

    Returns:
        The 3x3 rotation matrix.
    """
    a = ca.DM(axis)
    return c * ca.DM.eye(3) + s * _skew(a) + (1 - c) * (a @ a.T)


def _quaternion_rotation(quat: ca.SX) -> ca.SX:
    r"""Rotation matrix of a (not necessarily unit) quaternion.

    With :math:`(x, y, z, w)` and :math:`s = 2 / (x^2 + y^2 + z^2 + w^2)`,
    the matrix is that of the normalised quaternion, without a square
    root:

    .. math::

        R = \begin{bmatrix}
        1 - s(y^2 + z^2) & s(xy - zw) & s(xz + yw) \\
        s(xy + zw) & 1 - s(x^2 + z^2) & s(yz - xw) \\
        s(xz - yw) & s(yz + xw) & 1 - s(x^2 + y^2)
        \end{bmatrix}

    Args:
        quat: Quaternion (4,) in Pinocchio's order :math:`(x, y, z, w)`.

    Returns:
        The 3x3 rotation matrix.
    """
    x, y, z, w = quat[0], quat[1], quat[2], quat[3]
    s = 2 / (x * x + y * y + z * z + w * w)
    xx, yy, zz = s * x * x, s * y * y, s * z * z
    xy, xz, yz = s * x * y, s * x * z, s * y * z
    xw, yw, zw = s * x * w, s * y * w, s * z * w
    return ca.vertcat(
        ca.horzcat(1 - yy - zz, xy - zw, xz + yw),
        ca.horzcat(xy + zw, 1 - xx - zz, yz - xw),
        ca.horzcat(xz - yw, yz + xw, 1 - xx - yy),
    )


def _as_vector3(value: Vector3, field: str) -> ca.SX:
    """Convert a numeric or symbolic 3-vector into a (3, 1) SX column.

    Args:
        value: Array-like of 3 numbers, or a ``ca.SX`` / ``ca.DM`` with 3
            entries.
        field: Argument name for the error message.

    Returns:
        The vector as a (3, 1) ``ca.SX``.

    Raises:
        InvalidInputError: If ``value`` does not have 3 entries.
    """
    if isinstance(value, (ca.SX, ca.DM)):
        if value.numel() != 3:
            raise InvalidInputError(field, value, "expected 3 entries")
        return ca.SX(ca.reshape(value, 3, 1))
    array = np.asarray(value, dtype=float).reshape(-1)
    if array.shape != (3,):
        raise InvalidInputError(field, value, "expected 3 entries")
    return ca.SX(ca.DM(array))


def _accumulate(
    wrenches: list[tuple[ca.SX, ca.SX] | None],
    joint_id: int,
    force: ca.SX,
    moment: ca.SX,
) -> None:
    """Add a world wrench to the running total of a subtree, in place.

    Args:
        wrenches: Running (force, moment) per joint, ``None`` if none yet.
        joint_id: Joint whose subtree receives the wrench.
        force: Force (3, 1) in [N].
        moment: Moment (3, 1) about the world origin in [N.m].
    """
    current = wrenches[joint_id]
    if current is None:
        wrenches[joint_id] = (force, moment)
    else:
        wrenches[joint_id] = (current[0] + force, current[1] + moment)


class SymbolicKinematics:
    """CasADi SX kinematics, centre of mass and statics of a robot.

    Build it with :func:`symbolic_kinematics`, which caches one instance
    per model. The forward pass over all joints runs once in the
    constructor; frame placements, the CoM and torques are assembled on
    demand from it, so their expressions share subexpressions.

    Attributes:
        model: The Pinocchio model (kept by reference, not copied).
        q: Configuration symbols, ``ca.SX`` of size ``(nq, 1)``.
    """

    model: pin.Model
    q: ca.SX

    def __init__(self, model: pin.Model) -> None:
        """Walk the model and build the world placement of every joint.

        Args:
            model: A Pinocchio model whose joints are all supported.

        Raises:
            UnsupportedJointError: If a joint type is not supported.
        """
        self.model = model
        self.q = ca.SX.sym("q", model.nq)
        self._specs: list[_JointSpec | None] = [None]
        for joint_id in range(1, model.njoints):
            self._specs.append(
                _joint_spec(model.joints[joint_id], model.names[joint_id])
            )
        self._frame_ids: dict[str, int] = {}
        for frame_id, frame in enumerate(model.frames):
            self._frame_ids.setdefault(frame.name, frame_id)
        self._frame_names = [frame.name for frame in model.frames]
        self._mass = float(
            sum(model.inertias[i].mass for i in range(1, model.njoints))
        )
        self._rotations: list[ca.SX] = [ca.SX.eye(3)]
        self._positions: list[ca.SX] = [ca.SX.zeros(3, 1)]
        # Placement of each joint in its parent joint's frame.
        self._local: list[tuple[ca.SX, ca.SX]] = [
            (ca.SX.eye(3), ca.SX.zeros(3, 1))
        ]
        self._chains: dict[tuple[int, int], tuple[ca.SX, ca.SX]] = {}
        for joint_id in range(1, model.njoints):
            self._forward(joint_id)
        self._frame_cache: dict[int, tuple[ca.SX, ca.SX]] = {}
        self._com: ca.SX | None = None
        self._model_fingerprint = _fingerprint(model)

    # Forward kinematics ---------------------------------------------------

    def _forward(self, joint_id: int) -> None:
        r"""Append :math:`{}^oM_i = {}^oM_{\lambda(i)} M_{0,i} M_J(q)`.

        Args:
            joint_id: Index of the joint; its parent is already built.
        """
        spec = self._specs[joint_id]
        assert spec is not None  # joint 0 is the universe, never built
        q = self.q
        if spec.kind == "free":
            rotation = _quaternion_rotation(q[spec.idx_q + 3 : spec.idx_q + 7])
            translation = q[spec.idx_q : spec.idx_q + 3]
        elif spec.kind == "revolute":
            angle = q[spec.idx_q]
            rotation = _axis_rotation(spec.axis, ca.cos(angle), ca.sin(angle))
            translation = ca.SX.zeros(3, 1)
        elif spec.kind == "unbounded":
            c, s = q[spec.idx_q], q[spec.idx_q + 1]
            norm = ca.sqrt(c * c + s * s)
            rotation = _axis_rotation(spec.axis, c / norm, s / norm)
            translation = ca.SX.zeros(3, 1)
        else:  # prismatic
            rotation = ca.SX.eye(3)
            translation = ca.DM(spec.axis) * q[spec.idx_q]
        placement = self.model.jointPlacements[joint_id]
        rotation_0 = ca.DM(placement.rotation)
        parent = self.model.parents[joint_id]
        parent_rotation = self._rotations[parent]
        parent_position = self._positions[parent]
        local_rotation = rotation_0 @ rotation
        local_position = rotation_0 @ translation + ca.DM(
            placement.translation
        )
        self._local.append((local_rotation, local_position))
        self._rotations.append(parent_rotation @ local_rotation)
        self._positions.append(
            parent_position + parent_rotation @ local_position
        )

    def _check_joint(self, joint_id: int) -> int:
        """Validate a joint index.

        Args:
            joint_id: Index in ``model.joints`` (0 is the universe).

        Returns:
            The index as an ``int``.

        Raises:
            InvalidInputError: If the index is out of range.
        """
        if not 0 <= int(joint_id) < self.model.njoints:
            raise InvalidInputError(
                "joint_id",
                joint_id,
                f"expected an index in [0, {self.model.njoints - 1}]",
            )
        return int(joint_id)

    def frame_id(self, frame: FrameRef) -> int:
        """Index of a frame in ``model.frames``.

        Args:
            frame: Frame name or index.

        Returns:
            The frame index (the first frame of that name).

        Raises:
            UnknownFrameError: If no frame has this name or index; the
                error lists the closest valid names.
        """
        if isinstance(frame, str):
            if frame not in self._frame_ids:
                raise UnknownFrameError(frame, self._frame_names)
            return self._frame_ids[frame]
        if isinstance(frame, (int, np.integer)) and not isinstance(
            frame, bool
        ):
            if 0 <= frame < len(self._frame_names):
                return int(frame)
        raise UnknownFrameError(frame, self._frame_names)

    def joint_placement(self, joint_id: int) -> tuple[ca.SX, ca.SX]:
        """World placement :math:`{}^oM_i` of a joint frame.

        Args:
            joint_id: Index in ``model.joints`` (0 is the universe).

        Returns:
            Rotation (3, 3) and position (3, 1) in [m], as ``ca.SX`` of
            :attr:`q`.

        Raises:
            InvalidInputError: If ``joint_id`` is out of range.
        """
        joint_id = self._check_joint(joint_id)
        return self._rotations[joint_id], self._positions[joint_id]

    def _chain(self, ancestor: int, joint_id: int) -> tuple[ca.SX, ca.SX]:
        """Placement of ``joint_id`` in the frame of its ``ancestor``."""
        if joint_id == ancestor:
            return ca.SX.eye(3), ca.SX.zeros(3, 1)
        key = (ancestor, joint_id)
        if key not in self._chains:
            rotation, position = self._chain(
                ancestor, self.model.parents[joint_id]
            )
            local_rotation, local_position = self._local[joint_id]
            self._chains[key] = (
                rotation @ local_rotation,
                position + rotation @ local_position,
            )
        return self._chains[key]

    def _ancestors(self, joint_id: int) -> list[int]:
        """The joint and its ancestors, up to the universe (0)."""
        path = [joint_id]
        while path[-1] != 0:
            path.append(self.model.parents[path[-1]])
        return path

    def relative_placement(
        self, joint_a: int, joint_b: int
    ) -> tuple[ca.SX, ca.SX]:
        r"""Placement :math:`{}^aM_b` of joint ``b``'s frame in joint ``a``'s.

        Built along the tree path through the deepest common ancestor
        :math:`c`, :math:`{}^aM_b = ({}^cM_a)^{-1}\,{}^cM_b`, so it depends
        only on the joints between ``a`` and ``b`` (not on the free flyer
        or the joints above :math:`c`): rows written in a joint's frame
        have sparser derivatives than rows in the world frame.

        Args:
            joint_a: Index in ``model.joints`` of the reference joint.
            joint_b: Index of the placed joint.

        Returns:
            Rotation (3, 3) and position (3, 1) in [m], as ``ca.SX`` of
            :attr:`q`.

        Raises:
            InvalidInputError: If an index is out of range.
        """
        joint_a = self._check_joint(joint_a)
        joint_b = self._check_joint(joint_b)
        above_b = set(self._ancestors(joint_b))
        common = next(j for j in self._ancestors(joint_a) if j in above_b)
        rotation_a, position_a = self._chain(common, joint_a)
        rotation_b, position_b = self._chain(common, joint_b)
        return (
            rotation_a.T @ rotation_b,
            rotation_a.T @ (position_b - position_a),
        )

    def frame_placement(
        self, frame: FrameRef, offset: pin.SE3 | None = None
    ) -> tuple[ca.SX, ca.SX]:
        r"""World placement of a frame, optionally composed with an offset.

        .. math::

            {}^oM_f = {}^oM_{i} \, {}^iM_f \, M_{\text{offset}}

        where :math:`i` is the frame's parent joint. The result matches
        ``data.oMf[frame]`` after ``pin.framesForwardKinematics``.

        Args:
            frame: Frame name or index in ``model.frames``.
            offset: Constant placement of the returned frame in ``frame``.

        Returns:
            Rotation (3, 3) and position (3, 1) in [m], as ``ca.SX``.

        Raises:
            UnknownFrameError: If the frame does not exist.
        """
        frame_id = self.frame_id(frame)
        if frame_id not in self._frame_cache:
            frame_model = self.model.frames[frame_id]
            joint_rotation, joint_position = self.joint_placement(
                frame_model.parentJoint
            )
            local = frame_model.placement
            self._frame_cache[frame_id] = (
                joint_rotation @ ca.DM(local.rotation),
                joint_position + joint_rotation @ ca.DM(local.translation),
            )
        rotation, position = self._frame_cache[frame_id]
        if offset is None:
            return rotation, position
        return (
            rotation @ ca.DM(offset.rotation),
            position + rotation @ ca.DM(offset.translation),
        )

    def point_position(self, frame: FrameRef, local_point: Vector3) -> ca.SX:
        r"""World position of a point fixed in a frame.

        .. math::

            p = {}^oR_f \, {}^fp + {}^op_f

        Args:
            frame: Frame name or index.
            local_point: Coordinates (3,) of the point in the frame, in [m];
                numeric or ``ca.SX`` (e.g. an NLP parameter).

        Returns:
            World position (3, 1) in [m].

        Raises:
            UnknownFrameError: If the frame does not exist.
            InvalidInputError: If ``local_point`` does not have 3 entries.
        """
        rotation, position = self.frame_placement(frame)
        return position + rotation @ _as_vector3(local_point, "local_point")

    # Mass distribution ----------------------------------------------------

    @property
    def mass(self) -> float:
        """Total mass of the robot in [kg] (all bodies but the universe)."""
        return self._mass

    def com(self) -> ca.SX:
        r"""Position of the centre of mass in the world frame.

        .. math::

            c = \frac{1}{m} \sum_i m_i ({}^oR_i c_i + {}^op_i)

        Matches ``pin.centerOfMass(model, data, q)``.

        Returns:
            CoM position (3, 1) in [m].
        """
        if self._com is None:
            total = ca.SX.zeros(3, 1)
            for _, point, weight in self._body_points():
                total += weight * point
            self._com = total / self._mass
        return self._com

    def _body_points(self) -> list[tuple[int, ca.SX, float]]:
        """World CoM of each body with a mass.

        Returns:
            Triples (joint index, world CoM (3, 1) in [m], mass in [kg]).
        """
        points = []
        for joint_id in range(1, self.model.njoints):
            inertia = self.model.inertias[joint_id]
            if inertia.mass == 0.0:
                continue
            rotation, position = self.joint_placement(joint_id)
            point = position + rotation @ ca.DM(inertia.lever)
            points.append((joint_id, point, float(inertia.mass)))
        return points

    # Statics --------------------------------------------------------------

    def _generalized_force(
        self, point_forces: Sequence[tuple[int, ca.SX, ca.SX]]
    ) -> ca.SX:
        r"""Generalized force :math:`\sum_k J_k^T f_k` by a backward pass.

        Each force :math:`f_k` (world frame) applied at world point
        :math:`p_k` on the body of joint :math:`j_k` contributes the world
        wrench :math:`(f_k, p_k \times f_k)` (moment about the world
        origin). Summing these wrenches over each subtree, from the leaves
        to the root, gives the wrench :math:`(f, n)` transmitted through
        each joint :math:`i`, whose generalized force is its projection on
        the joint's motion subspace (with world axis :math:`a = {}^oR_i
        a_i` and origin :math:`o = {}^op_i`):

        - revolute: :math:`\tau = a \cdot (n - o \times f)`
        - prismatic: :math:`\tau = a \cdot f`
        - free-flyer (velocity in the local frame):
          :math:`\tau = ({}^oR_i^T f, \; {}^oR_i^T (n - o \times f))`

        This equals :math:`\sum_k J_k^T f_k` with the ``(3, nv)``
        ``LOCAL_WORLD_ALIGNED`` point Jacobians of Pinocchio, at a cost
        linear in the number of joints.

        Args:
            point_forces: Triples (joint index, world point (3, 1) in [m],
                world force (3, 1) in [N]).

        Returns:
            Generalized force (nv, 1) in [N] or [N.m] per coordinate.
        """
        njoints = self.model.njoints
        # World wrench (force, moment about the world origin) on each
        # subtree; None while a subtree carries no force.
        wrenches: list[tuple[ca.SX, ca.SX] | None] = [None] * njoints
        for joint_id, point, force in point_forces:
            _accumulate(wrenches, joint_id, force, ca.cross(point, force))
        tau: list[ca.SX] = [ca.SX(0)] * self.model.nv
        for joint_id in range(njoints - 1, 0, -1):
            wrench = wrenches[joint_id]
            if wrench is None:
                continue
            force, moment = wrench
            spec = self._specs[joint_id]
            assert spec is not None
            rotation, origin = self.joint_placement(joint_id)
            if spec.kind == "prismatic":
                tau[spec.idx_v] = ca.dot(rotation @ ca.DM(spec.axis), force)
            elif spec.kind == "free":
                local_moment = moment - ca.cross(origin, force)
                for k in range(3):
                    tau[spec.idx_v + k] = ca.dot(rotation[:, k], force)
                    tau[spec.idx_v + 3 + k] = ca.dot(
                        rotation[:, k], local_moment
                    )
            else:  # revolute and unbounded
                tau[spec.idx_v] = ca.dot(
                    rotation @ ca.DM(spec.axis),
                    moment - ca.cross(origin, force),
                )
            parent = self.model.parents[joint_id]
            if parent != 0:
                _accumulate(wrenches, parent, force, moment)
        return ca.vertcat(*tau)

    def _weights(
        self, gravity: Vector3 | None
    ) -> list[tuple[int, ca.SX, ca.SX]]:
        """Weight :math:`m_i g` of each body, applied at its CoM.

        Args:
            gravity: Gravity vector (3,) in [m] / [s]^2, numeric or
                ``ca.SX``; ``None`` means :data:`STANDARD_GRAVITY`.

        Returns:
            Triples (joint index, world CoM (3, 1), weight (3, 1) in [N]).
        """
        g = _as_vector3(
            STANDARD_GRAVITY if gravity is None else gravity, "gravity"
        )
        return [(j, p, m * g) for j, p, m in self._body_points()]

    def generalized_gravity(self, gravity: Vector3 | None = None) -> ca.SX:
        r"""Generalized gravity torques :math:`g(q)`.

        .. math::

            g(q) = -\sum_i J_{c_i}^T \, m_i \, \vec{g}

        so that :math:`\tau = g(q)` holds the robot still without contact.
        Matches ``pin.computeGeneralizedGravity`` with
        ``model.gravity.linear = gravity``.

        Args:
            gravity: Gravity vector (3,) in [m] / [s]^2, numeric or a
                ``ca.SX`` parameter; default :data:`STANDARD_GRAVITY`.

        Returns:
            Torques (nv, 1) in [N.m] (or [N] for prismatic coordinates).

        Raises:
            InvalidInputError: If ``gravity`` does not have 3 entries.
        """
        return -self._generalized_force(self._weights(gravity))

    def point_jacobian(self, frame: FrameRef, local_point: Vector3) -> ca.SX:
        r"""Linear Jacobian of a point fixed in a frame, in Pinocchio's form.

        :math:`\dot p = J v` with :math:`v` Pinocchio's velocity (for the
        free-flyer: linear and angular velocity in the local base frame),
        :math:`\dot p` in the world frame (``LOCAL_WORLD_ALIGNED``). Column
        of a revolute joint with world axis :math:`a` at :math:`o`:
        :math:`a \times (p - o)`; of a prismatic joint: :math:`a`; of the
        free-flyer: :math:`[{}^oR, \; -[p - o]_\times {}^oR]`.

        Note that this is not ``ca.jacobian(point, q)``, which is taken
        with respect to the ``nq`` configuration coordinates.

        Args:
            frame: Frame name or index.
            local_point: Coordinates (3,) of the point in the frame, in [m].

        Returns:
            Jacobian (3, nv), dimensionless or in [m] / [rad].

        Raises:
            UnknownFrameError: If the frame does not exist.
            InvalidInputError: If ``local_point`` does not have 3 entries.
        """
        point = self.point_position(frame, local_point)
        joint_id = self.model.frames[self.frame_id(frame)].parentJoint
        columns = [ca.SX.zeros(3, 1) for _ in range(self.model.nv)]
        for support in list(self.model.supports[joint_id])[1:]:
            spec = self._specs[support]
            assert spec is not None
            rotation, origin = self.joint_placement(support)
            if spec.kind == "prismatic":
                columns[spec.idx_v] = rotation @ ca.DM(spec.axis)
            elif spec.kind == "free":
                lever = _skew(point - origin) @ rotation
                for k in range(3):
                    columns[spec.idx_v + k] = rotation[:, k]
                    columns[spec.idx_v + 3 + k] = -lever[:, k]
            else:
                axis = rotation @ ca.DM(spec.axis)
                columns[spec.idx_v] = ca.cross(axis, point - origin)
        return ca.horzcat(*columns)

    def static_torques(
        self,
        points: Sequence[tuple[FrameRef, Vector3]],
        forces: ca.SX | npt.ArrayLike,
        gravity: Vector3 | None = None,
    ) -> ca.SX:
        r"""Joint torques that hold a posture under gravity and point forces.

        .. math::

            \tau = g(q) - \sum_k J_k^T f_k

        where :math:`J_k` is :meth:`point_jacobian` of the k-th contact
        point and :math:`f_k` the world-frame force exerted *on the robot*
        there. The first six entries (free-flyer) must vanish for static
        equilibrium. Computed by one backward pass for the weights and all
        forces together (see :meth:`generalized_gravity`).

        Args:
            points: Contact points as (frame, coordinates (3,) in the frame
                in [m]).
            forces: Stacked world forces :math:`(f_1, \ldots, f_k)` of size
                ``3 k`` in [N], numeric or ``ca.SX``.
            gravity: Gravity vector (3,) in [m] / [s]^2; default
                :data:`STANDARD_GRAVITY`.

        Returns:
            Generalized forces (nv, 1) in [N.m] (or [N]).

        Raises:
            UnknownFrameError: If a frame does not exist.
            InvalidInputError: If ``forces`` does not have ``3 k`` entries.
        """
        if not isinstance(forces, (ca.SX, ca.DM)):
            forces = ca.DM(np.asarray(forces, dtype=float).reshape(-1))
        if forces.numel() != 3 * len(points):
            raise InvalidInputError(
                "forces",
                forces,
                f"expected {3 * len(points)} entries (3 per point)",
            )
        forces = ca.SX(ca.reshape(forces, forces.numel(), 1))
        point_forces = self._weights(gravity)
        for k, (frame, local_point) in enumerate(points):
            joint_id = self.model.frames[self.frame_id(frame)].parentJoint
            point_forces.append(
                (
                    joint_id,
                    self.point_position(frame, local_point),
                    forces[3 * k : 3 * k + 3],
                )
            )
        return -self._generalized_force(point_forces)

    def configuration_constraints(
        self, q: ca.SX | ca.MX | None = None
    ) -> ca.SX | ca.MX:
        r"""Unit-norm constraints of quaternions and (cos, sin) pairs.

        The expressions normalise these blocks of ``q`` themselves; an NLP
        keeps them on the unit sphere with these equality constraints:

        .. math::

            q_x^2 + q_y^2 + q_z^2 + q_w^2 - 1 = 0, \qquad
            c^2 + s^2 - 1 = 0

        Args:
            q: Configuration vector of size ``nq`` (``ca.SX`` or ``ca.MX``);
                default :attr:`q`.

        Returns:
            One residual per free-flyer and per continuous joint, in model
            order, of the same type as ``q`` (possibly of size 0).

        Raises:
            InvalidInputError: If ``q`` does not have ``nq`` entries.
        """
        if q is None:
            q = self.q
        if q.numel() != self.model.nq:
            raise InvalidInputError(
                "q", q, f"expected {self.model.nq} entries"
            )
        residuals = []
        for spec in self._specs[1:]:
            assert spec is not None
            if spec.kind == "free":
                block = q[spec.idx_q + 3 : spec.idx_q + 7]
            elif spec.kind == "unbounded":
                block = q[spec.idx_q : spec.idx_q + 2]
            else:
                continue
            residuals.append(ca.sumsqr(block) - 1)
        if not residuals:
            return type(q)(0, 1)
        return ca.vertcat(*residuals)  # type: ignore[arg-type]

    # ca.Function helpers --------------------------------------------------

    def function(
        self,
        name: str,
        outputs: Sequence[ca.SX],
        output_names: Sequence[str] | None = None,
        parameters: Sequence[ca.SX] = (),
        parameter_names: Sequence[str] | None = None,
        *,
        cse: bool = True,
    ) -> ca.Function:
        """Compile expressions of :attr:`q` into a ``ca.Function``.

        The function has inputs ``(q, *parameters)``. Common-subexpression
        elimination (CasADi's ``"cse"`` option) roughly halves the graph
        of the kinematic expressions at a build cost that grows quickly
        with its size: it takes tens of ms for the CoM and its Jacobian,
        but about 20 s for the distances and Jacobian of talos's 887
        capsule pairs, where ``cse=False`` is the better choice.

        Args:
            name: Name of the function.
            outputs: Expressions of :attr:`q` (and of ``parameters``).
            output_names: Names of the outputs; default ``o0, o1, ...``.
            parameters: Extra purely symbolic ``ca.SX`` inputs.
            parameter_names: Names of the extra inputs; default
                ``p0, p1, ...``.
            cse: Whether to eliminate common subexpressions.

        Returns:
            The compiled function.
        """
        if output_names is None:
            output_names = [f"o{k}" for k in range(len(outputs))]
        if parameter_names is None:
            parameter_names = [f"p{k}" for k in range(len(parameters))]
        return ca.Function(
            name,
            [self.q, *parameters],
            list(outputs),
            ["q", *parameter_names],
            list(output_names),
            {"cse": cse},
        )

    def com_function(self) -> ca.Function:
        """CoM and its derivative with respect to ``q``.

        Returns:
            ``ca.Function`` ``q -> (com (3, 1) [m], dcom_dq (3, nq))``.
        """
        com = self.com()
        return self.function(
            "com", [com, ca.jacobian(com, self.q)], ["com", "dcom_dq"]
        )

    def frame_placement_function(self, frame: FrameRef) -> ca.Function:
        """World placement of a frame as a function of ``q``.

        Args:
            frame: Frame name or index.

        Returns:
            ``ca.Function`` ``q -> (R (3, 3), p (3, 1) [m])``.

        Raises:
            UnknownFrameError: If the frame does not exist.
        """
        rotation, position = self.frame_placement(frame)
        name = f"placement_{self.frame_id(frame)}"
        return self.function(name, [rotation, position], ["R", "p"])


_CACHE: dict[int, SymbolicKinematics] = {}


def _row_names(model: pin.Model, velocity: bool) -> list[str]:
    """Joint name of each velocity (or configuration) row."""
    names = [""] * (model.nv if velocity else model.nq)
    for j in range(1, model.njoints):
        joint = model.joints[j]
        start, size = (
            (joint.idx_v, joint.nv) if velocity else (joint.idx_q, joint.nq)
        )
        for k in range(size):
            suffix = f"[{k}]" if size > 1 else ""
            names[start + k] = model.names[j] + suffix
    return names


def velocity_names(model: pin.Model) -> list[str]:
    """Joint name of each velocity row (``name[k]`` for multi-DoF joints)."""
    return _row_names(model, velocity=True)


def configuration_names(model: pin.Model) -> list[str]:
    """Joint name of each configuration entry (``name[k]`` for multi)."""
    return _row_names(model, velocity=False)


def _fingerprint(model: pin.Model) -> tuple[str, int, int, int, int]:
    """Cheap summary of a model to detect that it was changed."""
    return (model.name, model.nq, model.nv, model.njoints, model.nframes)


def symbolic_kinematics(
    model: pin.Model, *, use_cache: bool = True
) -> SymbolicKinematics:
    """Symbolic kinematics of a model, built once and cached.

    The cache is keyed on ``id(model)``; an entry is reused only if it
    holds this very object (the entry keeps the model alive, so its id is
    not recycled) and the model's name, ``nq``, ``nv``, ``njoints`` and
    ``nframes`` are unchanged. In-place edits of placements or inertias
    are *not* detected: pass ``use_cache=False`` (or call
    :func:`clear_kinematics_cache`) after such edits.

    Args:
        model: The Pinocchio model.
        use_cache: Whether to look up and store the result in the cache.

    Returns:
        The symbolic kinematics of ``model``.

    Raises:
        UnsupportedJointError: If a joint type is not supported.
    """
    if not use_cache:
        return SymbolicKinematics(model)
    cached = _CACHE.get(id(model))
    if (
        cached is not None
        and cached.model is model
        and cached._model_fingerprint == _fingerprint(model)
    ):
        return cached
    kinematics = SymbolicKinematics(model)
    _CACHE[id(model)] = kinematics
    return kinematics


def clear_kinematics_cache() -> None:
    """Forget all models cached by :func:`symbolic_kinematics`."""
    _CACHE.clear()
