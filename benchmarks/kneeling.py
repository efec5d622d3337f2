r"""Kneeling witness postures, built by inverse kinematics.

Sampling joint angles and keeping the kneeling postures that happen to be
valid almost never works (the suite kept 1 of 1,362 such witnesses): with
the shins flat on the floor (the catalog knee face flat on it), the feet
of g1 and romeo reach below the floor at every ankle angle (by 16 mm and
37 mm at best, measured on the hulls) and talos clears it by 7 mm in a
narrow ankle range. A kneeling humanoid rests on the front edge of an
*inclined* shin, with the toes, the other foot or the hands on the floor,
as a person does. This module builds such a witness deliberately:

1. **Template** (:meth:`KneelIK.spec`). A variant
   (:data:`KNEEL_VARIANTS`) draws hip, knee and ankle flexion angles (on
   all fours also shoulder and elbow flexion) in the ranges of
   :data:`_TEMPLATES`; the other actuated joints are perturbed by
   :data:`KNEEL_NOISE` about the reference posture. The pitch joints and
   their signs come from the kinematics: the hip and ankle pitch joints
   are the leg joints whose axes are parallel to the knee's, a hip
   flexion moves the knee forward, an ankle dorsiflexion lifts the toes,
   a shoulder flexion moves the hand forward, the elbow is the arm joint
   that changes the shoulder-hand distance most.
2. **Inverse kinematics** (:meth:`KneelIK.solve`): a Levenberg-Marquardt
   solve over the base and every 1-dof joint but the fingers, within the
   joint limits (less :data:`LIMIT_MARGIN`), of

   .. math::

       \min_q\; \sum_c (z_c(q) - h_c)^2
       + \sum_{v} \min(0,\, z_v(q) - m_v)^2
       + \sum_{p \in A} \min(0,\, d_p(q) - d_p^{t})^2
       + w_{com}^2 \|P (c(q) - \bar p(q))\|^2
       + w_{reg}^2 \|q_j - q_j^{tpl}\|^2,

   with :math:`z_c` the heights [m] of the contact features (the corners
   of a sole or palm; the *lowest* hull point of a knee, of the toes or
   of a fist), :math:`z_v` the heights of the hull vertices of the
   contact links (:math:`m_v = 0`: they touch the floor and never enter
   it) and of the NLP's outer polytope vertices of every other link
   (:math:`m_v` = :data:`FLOOR_CLEARANCE`), :math:`d_p` the distances of
   the active self-collision pairs :math:`A` (mesh hulls at the suite's
   clearance, and the NLP's polytope pairs at their NLP bound, so that
   the witness is feasible for the NLP's conservative bodies too),
   :math:`P` the horizontal projection, :math:`c` the CoM and
   :math:`\bar p` a weighted mean of the contacts (the CoM over the
   support makes the force LP feasible more often). A polishing pass
   without the CoM and posture terms brings the contact and clearance
   errors under :data:`IK_TOLERANCE`; pairs left too close join the
   active set and the passes run again (:data:`SELF_ROUNDS`).
3. **Contacts** (:meth:`KneelIK.targets`). A sole or a palm is the
   catalog surface at its witness placement, flat on the floor. A knee
   (``<side>_kneecap``), the toes (``<side>_toes``) or a fist
   (``<side>_fist``) touch the floor along an edge of the link's hull:
   the contact is a custom surface (:func:`robots.custom_surface`) on
   the knee face's, the sole's or the hand point's frame, its normal the
   floor's, its points the hull points within :data:`EDGE_GAP` of the
   floor projected on it (one point, the two ends of a line, or the four
   extremes of a patch).

The caller keeps the witness only if its meshes are collision-free, it is
inside its default environment (coal) and the force LP is feasible, as for
the other families of :mod:`posture_suite`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from posegen import ContactTarget
from posegen.bodies import body_set
from posegen.constraints.collision import (
    DEFAULT_COLLISION_MARGIN,
    select_self_pairs,
)
from posegen.distances import coal_signed_distance, coal_transform
from robots import (
    ContactSurface,
    RobotModel,
    check_collisions,
    custom_surface,
    fit_polytopes,
    surface_placement,
)
from robust_region.accelerations import STANDARD_GRAVITY

#: Kneeling variants: name -> description.
KNEEL_VARIANTS: dict[str, str] = {
    "knee_foot": "one knee + the other foot flat (+ that knee's toes)",
    "knees_toes": "both knees + both toes (upright kneeling)",
    "knees_hands": "both knees + both palms or fists (+ the toes)",
}

#: Clearance [m] of the NLP's outer polytopes of the links not in contact
#: above the floor at a witness.
FLOOR_CLEARANCE: float = 0.01

#: Hull points of an edge contact (knee, toes, fist) lie within this
#: distance [m] of the floor (they are projected on it).
EDGE_GAP: float = 0.003

#: Largest contact height error, floor penetration and active pair
#: shortfall [m] of a converged witness.
IK_TOLERANCE: float = 1e-6

#: Active pairs are pushed this much [m] beyond their threshold (the
#: suite's mesh clearance, or the NLP's polytope bound).
SELF_MARGIN: float = 0.002

#: Pairs closer than their threshold plus this [m] join the active set
#: after passes that left a pair too close.
SELF_ACTIVATION: float = 0.01

#: Rounds of the self-collision active set.
SELF_ROUNDS: int = 4

#: A knee touches the floor with the shin hull points at most this far
#: [m] below the knee joint along the shin (the catalog knee band).
KNEE_BAND: float = 0.12

#: The toes are the foot hull points in this front fraction of the
#: foot's length [-].
TOE_FRACTION: float = 0.3

#: Optimised joints stay this far inside their limits [rad].
LIMIT_MARGIN: float = 0.02

#: Half-width [rad] of the perturbation of the joints without a template.
KNEEL_NOISE: float = 0.15

#: Probability [-] that the optional toe contacts are used, and that a
#: ``knees_hands`` witness starts with palms rather than fists.
TOES_PROBABILITY: float = 0.5

#: Weight of a hand contact relative to a leg contact in the IK's CoM
#: target [-]: a CoM nearer the knees loads the (weaker) arms less.
HAND_COM_WEIGHT: float = 0.3

#: Points sampled on each rim of a cylinder: its lowest point is within
#: ``r (1 - cos(pi / n))`` [m] of a sample (0.05 mm on talos's wrists).
_RIM_POINTS: int = 48

#: Round-off allowance [m] of mesh distances (a pair at its reference
#: distance is not too close).
_DISTANCE_TOLERANCE: float = 1e-9

#: Two edge points closer than this [m] are merged.
_MERGE_DISTANCE: float = 0.005

#: Template ranges [rad] of each variant, as flexion angles (positive:
#: hip flexion, knee flexion, ankle dorsiflexion, shoulder flexion from
#: the reference, elbow flexion from straight): ``kneel`` a kneeling leg,
#: ``stand`` the leg of the foot flat on the floor, ``crawl`` all fours.
_TEMPLATES: dict[str, dict[str, tuple[float, float]]] = {
    "kneel": {"hip": (-0.3, 0.3), "knee": (1.4, 2.0), "ankle": (-0.3, 0.3)},
    "stand": {"hip": (1.1, 1.6), "knee": (1.2, 1.8), "ankle": (0.0, 0.4)},
    "crawl": {
        "hip": (1.0, 1.6),
        "knee": (1.3, 2.0),
        "ankle": (-0.3, 0.3),
        "shoulder": (1.1, 1.7),
        "elbow": (0.1, 0.5),
    },
}

#: Initial forward pitch [rad] of the base on all fours.
_CRAWL_PITCH: tuple[float, float] = (0.9, 1.4)

#: Weights (CoM [1/m], posture [1/rad], relative to the contact rows
#: [1/m]) of the first pass, tried in order until the contacts are
#: reached: a CoM well over the contacts makes the force LP feasible more
#: often, a weaker pull lets the IK reach contacts farther from the
#: template. The polishing pass has no CoM or posture term.
_FIRST_PASS_WEIGHTS: tuple[tuple[float, float], ...] = (
    (0.5, 0.1),
    (0.1, 0.1),
)


@dataclass(frozen=True)
class _Leg:
    """Pitch joints of a leg (indices into q and v, flexion signs)."""

    hip: tuple[int, int, float]
    knee: tuple[int, int, float]
    ankle: tuple[int, int, float]
    knee_joint: int
    foot_joint: int


@dataclass(frozen=True)
class _Feature:
    """A contact feature of the IK: points of one joint, a target height.

    ``mode`` is ``"all"`` (every point at the height: sole and palm
    corners) or ``"lowest"`` (the lowest point at the height: a knee, toe
    or fist edge). ``radius`` is subtracted from the height of each
    point (spheres: the lowest point of the sphere). ``weight`` is the
    feature's weight in the CoM target.
    """

    joint: int
    local: np.ndarray
    radius: np.ndarray
    mode: str
    weight: float = 1.0
    height: float = 0.0


@dataclass(frozen=True)
class _Pair:
    """A pair the IK keeps apart.

    ``kind`` is ``"mesh"`` (``a``, ``b``: collision geometry indices, on
    the hulls) or ``"body"`` (indices of the NLP's outer polytopes);
    ``target`` [m] is the distance the IK pushes an active pair to.
    """

    kind: str
    a: int
    b: int
    joint_a: int
    joint_b: int
    target: float


@dataclass(frozen=True)
class KneelSpec:
    """The contacts of a kneeling witness, before the IK.

    Attributes:
        variant: One of :data:`KNEEL_VARIANTS`.
        contacts: ``(name, kind)`` per contact, kind ``"catalog"`` (a
            catalog sole or palm, by its name) or ``"knee"``, ``"toes"``,
            ``"fist"`` (an edge contact of that side's shin, foot or
            hand, named ``<side>_kneecap``, ``<side>_toes``,
            ``<side>_fist``).
        template: Template configuration (nq,).
    """

    variant: str
    contacts: tuple[tuple[str, str], ...]
    template: np.ndarray


def _shape_vertices(shape: coal.CollisionGeometry) -> np.ndarray | None:
    """Vertices (n, 3) [m] of a convex hull or box in its frame, or None."""
    if isinstance(shape, coal.Convex):
        return np.array(shape.points(), dtype=float)
    if isinstance(shape, coal.Box):
        half = np.asarray(shape.halfSide, dtype=float)
        signs = np.array(
            [[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)],
            dtype=float,
        )
        return signs * half
    return None


def _world_axis(
    model: pin.Model, data: pin.Data, joint: int
) -> np.ndarray | None:
    """World rotation axis of a 1-dof revolute joint (None otherwise)."""
    j = model.joints[joint]
    if j.nv != 1:
        return None
    J = pin.getJointJacobian(model, data, joint, pin.LOCAL_WORLD_ALIGNED)
    axis = J[3:, j.idx_v]
    norm = float(np.linalg.norm(axis))
    return None if norm < 1e-9 else axis / norm


def _hull_points(
    robot: RobotModel, joints: set[int]
) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Hull points of the geometry on ``joints``, in the joint frames.

    Returns:
        Per joint: points (n, 3) [m] and radii (n,) [m] (0 for hull and
        box vertices; a sphere is its centre with its radius; a cylinder
        is sampled on its rims; other curved shapes are the vertices of
        their outer polytope).
    """
    polytopes = fit_polytopes(robot)
    found: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
    for k, geometry in enumerate(robot.collision_model.geometryObjects):
        joint = int(geometry.parentJoint)
        if joint not in joints:
            continue
        shape = robot.hulls[k]
        vertices = _shape_vertices(shape)
        if isinstance(shape, coal.Sphere):
            local = geometry.placement.translation.reshape(1, 3)
            radius = np.array([float(shape.radius)])
        elif isinstance(shape, coal.Cylinder):
            # Its lowest point is on a rim: sample both rims.
            angles = 2 * np.pi * np.arange(_RIM_POINTS) / _RIM_POINTS
            rim = float(shape.radius) * np.column_stack(
                [np.cos(angles), np.sin(angles)]
            )
            rims = np.vstack(
                [
                    np.column_stack([rim, np.full(len(rim), h)])
                    for h in (-shape.halfLength, shape.halfLength)
                ]
            )
            local = (
                rims @ geometry.placement.rotation.T
                + geometry.placement.translation
            )
            radius = np.zeros(len(local))
        elif vertices is not None:
            local = (
                vertices @ geometry.placement.rotation.T
                + geometry.placement.translation
            )
            radius = np.zeros(len(local))
        else:
            local = np.asarray(polytopes[k].vertices, dtype=float)
            radius = np.zeros(len(local))
        found.setdefault(joint, []).append((local, radius))
    return {
        joint: (
            np.vstack([p for p, _ in parts]),
            np.concatenate([r for _, r in parts]),
        )
        for joint, parts in found.items()
    }


def _polytope_points(
    robot: RobotModel, joints: set[int]
) -> dict[int, np.ndarray]:
    """Outer polytope vertices (n, 3) [m] per joint, in the joint frame."""
    found: dict[int, list[np.ndarray]] = {}
    for polytope in fit_polytopes(robot):
        joint = int(polytope.parent_joint)
        if joint in joints:
            found.setdefault(joint, []).append(
                np.asarray(polytope.vertices, dtype=float)
            )
    return {joint: np.vstack(parts) for joint, parts in found.items()}


def _subtree(model: pin.Model, joint: int) -> set[int]:
    """A joint and the joints below it."""
    return {j for j in range(1, model.njoints) if joint in model.supports[j]}


class KneelIK:
    """Kneeling witness builder of one robot (see the module docstring).

    Args:
        robot: The robot.
        reference: Reference configuration (nq,), e.g. ``half_sitting``.
        perturbed: ``(idx_q, idx_v)`` of the joints the template perturbs.
        mesh_clearance: Smallest mesh distance [m] of a witness's
            collision pairs (pairs closer at the reference may keep their
            reference distance), as in :mod:`posture_suite`.
        gravity: Gravity (3,) [m/s^2]; the floor is normal to it.
    """

    def __init__(
        self,
        robot: RobotModel,
        reference: np.ndarray,
        perturbed: Sequence[tuple[int, int]],
        *,
        mesh_clearance: float,
        gravity: np.ndarray = STANDARD_GRAVITY,
    ) -> None:
        self.robot = robot
        self.model = robot.model
        self.reference = np.asarray(reference, dtype=float).copy()
        g = np.asarray(gravity, dtype=float)
        self.up = -g / np.linalg.norm(g)
        model = self.model
        data = model.createData()
        pin.computeJointJacobians(model, data, self.reference)
        pin.framesForwardKinematics(model, data, self.reference)
        self.legs = {side: self._leg(data, side) for side in ("left", "right")}
        self.hand_joints = {
            side: self._frame_joint(f"{side}_hand")
            for side in ("left", "right")
        }
        # Fingers (the joints below the hands) keep the reference: the
        # palm surfaces support them there.
        fingers: set[int] = set()
        for joint in self.hand_joints.values():
            fingers |= _subtree(model, joint) - {joint}
        self.fingers = fingers
        finger_q = {
            model.joints[j].idx_q for j in fingers if model.joints[j].nq
        }
        pitch_q = {
            i
            for leg in self.legs.values()
            for i in (leg.hip[0], leg.knee[0], leg.ankle[0])
        }
        self.perturbed = [
            (i, v)
            for i, v in perturbed
            if i not in pitch_q and i not in finger_q
        ]
        # Optimised velocity rows: the base and the 1-dof joints but the
        # fingers; they stay LIMIT_MARGIN inside their limits.
        rows = list(range(6))
        lower = robot.lower_limits.copy()
        upper = robot.upper_limits.copy()
        for j in range(1, model.njoints):
            joint = model.joints[j]
            if joint.nv != 1 or joint.nq != 1 or j in fingers:
                continue
            rows.append(joint.idx_v)
            i = joint.idx_q
            if upper[i] - lower[i] > 2 * LIMIT_MARGIN:
                lower[i] += LIMIT_MARGIN
                upper[i] -= LIMIT_MARGIN
        self.rows = np.array(sorted(set(rows)))
        self.lower, self.upper = lower, upper
        self.row_q = {
            model.joints[j].idx_v: model.joints[j].idx_q
            for j in range(1, model.njoints)
            if model.joints[j].nv == 1
        }
        self.shoulders = {
            side: self._shoulder(data, side) for side in ("left", "right")
        }
        self.elbows = {side: self._elbow(side) for side in ("left", "right")}
        all_joints = set(range(1, model.njoints))
        self.hulls = _hull_points(robot, all_joints)
        self.polytopes = _polytope_points(robot, all_joints)
        self._init_pairs(mesh_clearance)
        self.bands: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = {}
        for side, leg in self.legs.items():
            self.bands[("knee", side)] = self._knee_band(data, leg)
            self.bands[("toes", side)] = self._toe_band(side, leg)

    def _init_pairs(self, mesh_clearance: float) -> None:
        """The pairs the IK keeps apart (see :class:`_Pair`).

        Mesh pairs: every collision pair of the robot, at least
        ``mesh_clearance`` apart (or their reference distance when closer
        there), the suite's witness criterion. Body pairs: the pairs of
        outer polytopes the NLP constrains at its default margin
        (:func:`posegen.constraints.collision.select_self_pairs` at the
        reference), at least their NLP bound apart, so that the witness
        is feasible for the NLP's conservative bodies too.
        """
        robot = self.robot
        objects = robot.collision_model.geometryObjects
        index = {g.name: k for k, g in enumerate(objects)}
        reference = np.asarray(
            check_collisions(robot, self.reference).distances, dtype=float
        )
        pairs = []
        thresholds = []
        for k, (first, second) in enumerate(robot.collision_pairs):
            a, b = index[first], index[second]
            closer = reference[k] < mesh_clearance
            threshold = reference[k] if closer else mesh_clearance
            pairs.append(
                _Pair(
                    "mesh",
                    a,
                    b,
                    int(objects[a].parentJoint),
                    int(objects[b].parentJoint),
                    float(threshold if closer else threshold + SELF_MARGIN),
                )
            )
            thresholds.append(threshold)
        self.centroids = []
        for shape in robot.hulls:
            vertices = _shape_vertices(shape)
            self.centroids.append(
                np.zeros(3) if vertices is None else vertices.mean(axis=0)
            )
        self.bodies = body_set(robot, "polytopes")
        _, _, constrained = select_self_pairs(
            self.bodies, self.reference, DEFAULT_COLLISION_MARGIN, None, None
        )
        self.body_pairs = [(a, b) for a, b, _ in constrained]
        for a, b, bound in constrained:
            pairs.append(
                _Pair(
                    "body",
                    a,
                    b,
                    self.bodies.parent_joint(a),
                    self.bodies.parent_joint(b),
                    float(bound) + SELF_MARGIN,
                )
            )
            thresholds.append(float(bound))
        self.body_centroids = [
            np.asarray(body.vertices, dtype=float).mean(axis=0)
            for body in self.bodies.bodies
        ]
        self.self_pairs = pairs
        self.thresholds = np.array(thresholds)

    # -- kinematic structure -------------------------------------------------

    def _frame_joint(self, surface: str) -> int:
        """Parent joint of a catalog surface's frame."""
        model = self.model
        frame = self.robot.surface(surface).frame
        return int(model.frames[model.getFrameId(frame)].parentJoint)

    def _base_shift(
        self, idx_q: int, frame: str, local: np.ndarray
    ) -> np.ndarray:
        """Motion [m], in the base frame, of a point fixed in ``frame``.

        The joint at configuration index ``idx_q`` moves by +1 mrad from
        the reference; the sign of the motion gives the joint's
        direction.
        """
        model = self.model
        data = model.createData()
        frame_id = model.getFrameId(frame)
        moved = []
        for delta in (0.0, 1e-3):
            q = self.reference.copy()
            q[idx_q] += delta
            pin.framesForwardKinematics(model, data, q)
            point = data.oMf[frame_id].act(np.asarray(local, dtype=float))
            moved.append(data.oMi[1].actInv(point))
        return moved[1] - moved[0]

    def _leg(self, data: pin.Data, side: str) -> _Leg:
        """Hip, knee and ankle pitch joints of a leg, with flexion signs.

        The hip and ankle pitch joints are the nearest joints above and
        below the knee whose axes are parallel to the knee's (within
        18 degrees) at the reference. Flexion signs: the knee flexes
        towards its larger range from the reference, a hip flexion moves
        the knee joint forward (+x of the base), an ankle dorsiflexion
        lifts the toe (+z of the base).

        Raises:
            ValueError: If the knee is not a revolute joint or a leg has
                no such hip or ankle joint.
        """
        model = self.model
        robot = self.robot
        knee = self._frame_joint(f"{side}_knee")
        foot = self._frame_joint(f"{side}_foot")
        axis = _world_axis(model, data, knee)
        if axis is None:
            raise ValueError(f"{robot.name}: {side} knee is not revolute")

        def parallel(j: int) -> bool:
            a = _world_axis(model, data, j)
            return a is not None and abs(float(a @ axis)) > 0.95

        hip = model.parents[knee]
        while hip > 0 and not parallel(hip):
            hip = model.parents[hip]
        below = [j for j in model.supports[foot] if knee in model.supports[j]]
        ankles = [j for j in below if j != knee and parallel(j)]
        if hip <= 0 or not ankles:
            raise ValueError(
                f"{robot.name}: no hip or ankle pitch joint on the {side} leg"
            )
        ankle = ankles[0]
        knee_frame = model.frames[
            model.getFrameId(robot.surface(f"{side}_knee").frame)
        ]
        shift = self._base_shift(
            model.joints[hip].idx_q,
            knee_frame.name,
            knee_frame.placement.actInv(np.zeros(3)),
        )
        hip_sign = 1.0 if shift[0] > 0 else -1.0
        sole = robot.surface(f"{side}_foot")
        toe = sole.offset.act(sole.points[int(np.argmax(sole.points[:, 0]))])
        shift = self._base_shift(model.joints[ankle].idx_q, sole.frame, toe)
        ankle_sign = 1.0 if shift[2] > 0 else -1.0
        i = model.joints[knee].idx_q
        up = robot.upper_limits[i] - self.reference[i]
        down = self.reference[i] - robot.lower_limits[i]
        knee_sign = 1.0 if up >= down else -1.0

        def entry(j: int, sign: float) -> tuple[int, int, float]:
            return (model.joints[j].idx_q, model.joints[j].idx_v, sign)

        return _Leg(
            hip=entry(hip, hip_sign),
            knee=entry(knee, knee_sign),
            ankle=entry(ankle, ankle_sign),
            knee_joint=knee,
            foot_joint=foot,
        )

    def _arm(self, side: str) -> list[int]:
        """Joints moving one hand only, from the shoulder to the hand."""
        model = self.model
        hand = self.hand_joints[side]
        other = self.hand_joints["right" if side == "left" else "left"]
        return [
            j for j in model.supports[hand] if j not in model.supports[other]
        ]

    def _shoulder(self, data: pin.Data, side: str) -> tuple[int, float]:
        """Shoulder pitch joint (idx_q) and its flexion sign.

        The first arm joint whose axis is within 37 degrees of the base's
        lateral axis at the reference (romeo's is tilted by 27 degrees);
        a flexion moves the hand tip forward (+x of the base).

        Raises:
            ValueError: If the arm has no such joint.
        """
        model = self.model
        robot = self.robot
        lateral = data.oMi[1].rotation[:, 1]
        hand = robot.surface(f"{side}_hand")
        tip = hand.offset.act(hand.points[0])
        for j in self._arm(side):
            axis = _world_axis(model, data, j)
            if axis is None or abs(float(axis @ lateral)) < 0.8:
                continue
            i = model.joints[j].idx_q
            shift = self._base_shift(i, hand.frame, tip)
            return i, 1.0 if shift[0] > 0 else -1.0
        raise ValueError(f"{robot.name}: no {side} shoulder pitch joint")

    def _elbow(self, side: str) -> tuple[int, float, float]:
        """Elbow joint (idx_q), its straight angle [rad], flexion sign.

        The elbow is the arm joint below the shoulder pitch whose range
        changes the shoulder-to-hand-tip distance most; straight is the
        angle of that range (41 samples, the other joints at the
        reference) where the distance is largest, and the flexion sign
        points from there towards the reference.
        """
        model = self.model
        robot = self.robot
        shoulder_q = self.shoulders[side][0]
        arm = self._arm(side)
        start = next(
            k for k, j in enumerate(arm) if model.joints[j].idx_q == shoulder_q
        )
        hand_surface = robot.surface(f"{side}_hand")
        tip = hand_surface.offset.act(hand_surface.points[0])
        data = model.createData()
        best: tuple[float, int, float] | None = None
        for j in arm[start + 1 :]:
            if model.joints[j].nq != 1:
                continue
            i = model.joints[j].idx_q
            angles = np.linspace(self.lower[i], self.upper[i], 41)
            lengths = []
            for angle in angles:
                q = self.reference.copy()
                q[i] = angle
                pin.framesForwardKinematics(model, data, q)
                shoulder = data.oMi[arm[start]].translation
                frame = data.oMf[model.getFrameId(hand_surface.frame)]
                lengths.append(
                    float(np.linalg.norm(frame.act(tip) - shoulder))
                )
            spread = max(lengths) - min(lengths)
            if best is None or spread > best[0]:
                best = (spread, i, float(angles[int(np.argmax(lengths))]))
        if best is None:
            raise ValueError(f"{robot.name}: no {side} elbow joint")
        _, i, straight = best
        sign = 1.0 if self.reference[i] >= straight else -1.0
        return i, straight, sign

    def _knee_band(
        self, data: pin.Data, leg: _Leg
    ) -> tuple[np.ndarray, np.ndarray]:
        """Shin hull points at most :data:`KNEE_BAND` below the knee."""
        model = self.model
        ankle = next(
            j
            for j in range(1, model.njoints)
            if model.joints[j].idx_q == leg.ankle[0]
        )
        knee = data.oMi[leg.knee_joint]
        down = knee.actInv(data.oMi[ankle].translation)
        down = down / np.linalg.norm(down)
        local, radius = self.hulls[leg.knee_joint]
        keep = local @ down <= KNEE_BAND
        return local[keep], radius[keep]

    def _toe_band(self, side: str, leg: _Leg) -> tuple[np.ndarray, np.ndarray]:
        """Foot hull points in the front :data:`TOE_FRACTION` of the foot."""
        model = self.model
        surface = self.robot.surface(f"{side}_foot")
        frame = model.frames[model.getFrameId(surface.frame)]
        forward = (frame.placement * surface.offset).rotation[:, 0]
        local, radius = self.hulls[leg.foot_joint]
        along = local @ forward
        front = along.max() - TOE_FRACTION * (along.max() - along.min())
        keep = along >= front
        return local[keep], radius[keep]

    # -- templates -----------------------------------------------------------

    def spec(self, variant: str, rng: np.random.Generator) -> KneelSpec:
        """Draw the contacts and the template of a variant.

        Raises:
            ValueError: On an unknown variant.
        """
        if variant not in KNEEL_VARIANTS:
            raise ValueError(
                f"unknown kneeling variant {variant!r}; one of "
                f"{list(KNEEL_VARIANTS)}"
            )
        side = str(rng.choice(["left", "right"]))
        other = "right" if side == "left" else "left"
        q = self.reference.copy()
        for idx_q, _ in self.perturbed:
            q[idx_q] += rng.uniform(-KNEEL_NOISE, KNEEL_NOISE)
        contacts: list[tuple[str, str]] = []
        if variant == "knee_foot":
            self._set_leg(q, side, "kneel", rng)
            self._set_leg(q, other, "stand", rng)
            contacts += [
                (f"{side}_kneecap", "knee"),
                (f"{other}_foot", "catalog"),
            ]
            if rng.uniform() < TOES_PROBABILITY:
                contacts.append((f"{side}_toes", "toes"))
        elif variant == "knees_toes":
            for leg in ("left", "right"):
                self._set_leg(q, leg, "kneel", rng)
            contacts += [
                ("left_kneecap", "knee"),
                ("right_kneecap", "knee"),
                ("left_toes", "toes"),
                ("right_toes", "toes"),
            ]
        else:
            for leg in ("left", "right"):
                self._set_leg(q, leg, "crawl", rng)
                idx_q, sign = self.shoulders[leg]
                q[idx_q] = self.reference[idx_q] + sign * rng.uniform(
                    *_TEMPLATES["crawl"]["shoulder"]
                )
                idx_q, straight, sign = self.elbows[leg]
                q[idx_q] = straight + sign * rng.uniform(
                    *_TEMPLATES["crawl"]["elbow"]
                )
            contacts += [("left_kneecap", "knee"), ("right_kneecap", "knee")]
            if rng.uniform() < TOES_PROBABILITY:
                contacts += [
                    ("left_palm", "catalog"),
                    ("right_palm", "catalog"),
                ]
            else:
                contacts += [("left_fist", "fist"), ("right_fist", "fist")]
            if rng.uniform() < TOES_PROBABILITY:
                contacts += [("left_toes", "toes"), ("right_toes", "toes")]
        q[7:] = np.clip(q[7:], self.lower[7:], self.upper[7:])
        # Start with the base pitched like the template's torso.
        pitch = 0.0
        if variant == "knees_hands":
            pitch = float(rng.uniform(*_CRAWL_PITCH))
        base = pin.XYZQUATToSE3(q[:7])
        lean = pin.SE3(
            pin.utils.rpyToMatrix(0.0, pitch, 0.0) @ base.rotation,
            base.translation,
        )
        q[:7] = pin.SE3ToXYZQUAT(lean)
        return KneelSpec(variant, tuple(contacts), q)

    def other_hands(self, spec: KneelSpec) -> KneelSpec:
        """The same spec with palms and fists swapped."""
        contacts = []
        for name, kind in spec.contacts:
            side, _, part = name.partition("_")
            if part == "palm":
                name, kind = f"{side}_fist", "fist"
            elif part == "fist":
                name, kind = f"{side}_palm", "catalog"
            contacts.append((name, kind))
        return KneelSpec(spec.variant, tuple(contacts), spec.template)

    def _set_leg(
        self, q: np.ndarray, side: str, template: str, rng: np.random.Generator
    ) -> None:
        """Set a leg's pitch joints to flexion angles of a template."""
        leg = self.legs[side]
        ranges = _TEMPLATES[template]
        for key, (idx_q, _, sign) in (
            ("hip", leg.hip),
            ("knee", leg.knee),
            ("ankle", leg.ankle),
        ):
            q[idx_q] = sign * rng.uniform(*ranges[key])

    # -- IK ------------------------------------------------------------------

    def _features(self, spec: KneelSpec) -> tuple[list[_Feature], set[int]]:
        """Contact features and the joints that may touch the floor."""
        model = self.model
        robot = self.robot
        features = []
        touching: set[int] = set()
        for name, kind in spec.contacts:
            side = name.split("_")[0]
            if kind == "catalog":
                surface = robot.surface(name)
                frame = model.frames[model.getFrameId(surface.frame)]
                joint = int(frame.parentJoint)
                local = (
                    surface.points @ surface.offset.rotation.T
                    + surface.offset.translation
                )
                local = local @ frame.placement.rotation.T + (
                    frame.placement.translation
                )
                hand = "palm" in name or "hand" in name
                features.append(
                    _Feature(
                        joint,
                        local,
                        np.zeros(len(local)),
                        "all",
                        HAND_COM_WEIGHT if hand else 1.0,
                    )
                )
                touching |= (
                    _subtree(model, joint) if "foot" not in name else {joint}
                )
            else:
                joint, _, (local, radius) = self._edge(kind, side)
                weight = HAND_COM_WEIGHT if kind == "fist" else 1.0
                features.append(
                    _Feature(joint, local, radius, "lowest", weight)
                )
                touching |= (
                    _subtree(model, joint) if kind == "fist" else {joint}
                )
        return features, touching

    def _edge(
        self, kind: str, side: str
    ) -> tuple[int, str, tuple[np.ndarray, np.ndarray]]:
        """Joint, surface frame and hull points of an edge contact.

        A knee: the shin's points in the knee band, on the knee face's
        frame; the toes: the front of the foot, on the sole's frame; a
        fist: the hand link's hull (not the fingers'), on the hand
        point's frame.
        """
        if kind == "knee":
            leg = self.legs[side]
            frame = self.robot.surface(f"{side}_knee").frame
            return leg.knee_joint, frame, self.bands[("knee", side)]
        if kind == "toes":
            leg = self.legs[side]
            frame = self.robot.surface(f"{side}_foot").frame
            return leg.foot_joint, frame, self.bands[("toes", side)]
        joint = self.hand_joints[side]
        frame = self.robot.surface(f"{side}_hand").frame
        return joint, frame, self.hulls[joint]

    def _heights(
        self, data: pin.Data, joint: int, local: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """World points (n, 3) [m] and heights (n,) [m] of points."""
        placement = data.oMi[joint]
        world = local @ placement.rotation.T + placement.translation
        return world, world @ self.up

    def _height_jacobian(
        self, data: pin.Data, joint: int, world: np.ndarray
    ) -> np.ndarray:
        r"""Jacobian (n, nv) of the heights of world points on a joint.

        .. math::

            \frac{\partial (u^T p)}{\partial v} = u^T J_{lin}
            - (u \times (p - o))^T J_{ang}

        with :math:`J` the joint's ``LOCAL_WORLD_ALIGNED`` Jacobian and
        :math:`o` its origin.
        """
        J = pin.getJointJacobian(
            self.model, data, joint, pin.LOCAL_WORLD_ALIGNED
        )
        lever = world - data.oMi[joint].translation
        cross = np.column_stack(
            [
                self.up[1] * lever[:, 2] - self.up[2] * lever[:, 1],
                self.up[2] * lever[:, 0] - self.up[0] * lever[:, 2],
                self.up[0] * lever[:, 1] - self.up[1] * lever[:, 0],
            ]
        )
        return (self.up @ J[:3])[None, :] - cross @ J[3:]

    def _residuals(
        self,
        q: np.ndarray,
        features: Sequence[_Feature],
        touching: set[int],
        template: np.ndarray,
        weights: tuple[float, float],
        active: Sequence[int] = (),
    ) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Residuals, their Jacobian (optimised rows) and the errors.

        Args:
            q: Configuration (nq,).
            features: Contact features.
            touching: Joints whose hulls may touch the floor.
            template: Template configuration (nq,).
            weights: CoM and posture weights.
            active: Indices into :attr:`self_pairs` of the active pairs.

        Returns:
            r, J, the largest contact height error [m] and the deepest
            floor penetration (hull of touching links, polytopes of the
            others below :data:`FLOOR_CLEARANCE`) or self-distance
            shortfall of an active pair [m].
        """
        model = self.model
        data = model.createData()
        pin.computeJointJacobians(model, data, q)
        w_com, w_reg = weights
        residuals: list[np.ndarray] = []
        jacobians: list[np.ndarray] = []
        anchors: list[np.ndarray] = []
        anchor_jacobians: list[np.ndarray] = []
        contact_error = 0.0
        penetration = 0.0
        for feature in features:
            world, z = self._heights(data, feature.joint, feature.local)
            z = z - feature.radius - feature.height
            if feature.mode == "all":
                rows = np.arange(len(z))
            else:
                rows = np.array([int(np.argmin(z))])
            residuals.append(z[rows])
            jacobians.append(
                self._height_jacobian(data, feature.joint, world[rows])
            )
            contact_error = max(contact_error, float(np.abs(z[rows]).max()))
            # The contact's anchor: the mean of its rows' points (each
            # contact weighs the same in the CoM target).
            J = pin.getJointJacobian(
                model, data, feature.joint, pin.LOCAL_WORLD_ALIGNED
            )
            anchor = world[rows].mean(axis=0)
            lever = anchor - data.oMi[feature.joint].translation
            anchors.append(anchor)
            anchor_jacobians.append(J[:3] - pin.skew(lever) @ J[3:])
        for joint in range(1, model.njoints):
            if joint in touching and joint in self.hulls:
                local, radius = self.hulls[joint]
                margin = 0.0
            elif joint in self.polytopes:
                local = self.polytopes[joint]
                radius = np.zeros(len(local))
                margin = FLOOR_CLEARANCE
            else:
                continue
            world, z = self._heights(data, joint, local)
            gap = z - radius - margin
            below = gap < 0.0
            if np.any(below):
                residuals.append(gap[below])
                jacobians.append(
                    self._height_jacobian(data, joint, world[below])
                )
                penetration = max(penetration, float(-gap[below].min()))
        if len(active):
            rows, distances = self._self_rows(data, q, active)
            residuals.append(distances)
            jacobians.append(rows)
            if len(distances) and float(distances.min()) < 0:
                penetration = max(penetration, float(-distances.min()))
        com = pin.centerOfMass(model, data, q)
        Jcom = pin.jacobianCenterOfMass(model, data, q)
        share = np.array([f.weight for f in features])
        share = share / share.sum()
        mean = np.einsum("k,ki->i", share, np.array(anchors))
        Jmean = np.einsum("k,kij->ij", share, np.array(anchor_jacobians))
        # Horizontal CoM offset (the component orthogonal to up).
        project = np.eye(3) - np.outer(self.up, self.up)
        residuals.append(w_com * project @ (com - mean))
        jacobians.append(w_com * project @ (Jcom - Jmean))
        joint_rows = [v for v in self.rows if v >= 6]
        indices = [self.row_q[v] for v in joint_rows]
        posture = np.zeros((len(joint_rows), model.nv))
        posture[np.arange(len(joint_rows)), joint_rows] = w_reg
        residuals.append(w_reg * (q[indices] - template[indices]))
        jacobians.append(posture)
        r = np.concatenate(residuals)
        J = np.vstack(jacobians)[:, self.rows]
        return r, J, contact_error, penetration

    def _self_rows(
        self, data: pin.Data, q: np.ndarray, active: Sequence[int]
    ) -> tuple[np.ndarray, np.ndarray]:
        r"""Shortfall rows of the active pairs (those too close).

        For a pair (:class:`_Pair`) at signed distance :math:`d` (coal)
        with nearest points :math:`p_1, p_2` and the unit normal
        :math:`n` from the first to the second, the row is
        :math:`\min(0, d - d_t)` with :math:`d_t` the pair's target, and
        its Jacobian :math:`n^T (J_2(p_2) - J_1(p_1))`.

        Returns:
            Jacobian rows (m, nv) and shortfalls (m,) [m] (m <= active).
        """
        model = self.model
        geometry_model = self.robot.collision_model
        geometry_data = pin.GeometryData(geometry_model)
        pin.updateGeometryPlacements(
            model, data, geometry_model, geometry_data
        )
        world = self.bodies.world(q) if self.body_pairs else None
        rows, values = [], []
        for k in active:
            pair = self.self_pairs[k]
            if pair.kind == "mesh":
                Ma, Mb = geometry_data.oMg[pair.a], geometry_data.oMg[pair.b]
                d, p1, p2 = coal_signed_distance(
                    self.robot.hulls[pair.a],
                    coal_transform(Ma),
                    self.robot.hulls[pair.b],
                    coal_transform(Mb),
                )
                centre_a = Ma.act(self.centroids[pair.a])
                centre_b = Mb.act(self.centroids[pair.b])
            else:
                d = float(
                    self.bodies.self_distances(world, [(pair.a, pair.b)])[0]
                )
                p1, p2 = self.bodies.self_closest(world, pair.a, pair.b)
                centre_a = data.oMi[pair.joint_a].act(
                    self.body_centroids[pair.a]
                )
                centre_b = data.oMi[pair.joint_b].act(
                    self.body_centroids[pair.b]
                )
            if d >= pair.target - _DISTANCE_TOLERANCE:
                continue
            if d > 1e-6:
                n = (p2 - p1) / np.linalg.norm(p2 - p1)
            else:  # touching or penetrating: push the centres apart
                n = centre_b - centre_a
                n = n / max(float(np.linalg.norm(n)), 1e-12)
            row = np.zeros(model.nv)
            for sign, point, joint in (
                (-1.0, p1, pair.joint_a),
                (1.0, p2, pair.joint_b),
            ):
                J = pin.getJointJacobian(
                    model, data, joint, pin.LOCAL_WORLD_ALIGNED
                )
                lever = np.asarray(point) - data.oMi[joint].translation
                row += sign * n @ (J[:3] - pin.skew(lever) @ J[3:])
            rows.append(row)
            values.append(d - pair.target)
        if not rows:
            return np.zeros((0, model.nv)), np.zeros(0)
        return np.array(rows), np.array(values)

    def too_close(self, q: np.ndarray, slack: float = 0.0) -> list[int]:
        """Indices into :attr:`self_pairs` closer than their threshold.

        Args:
            q: Configuration (nq,).
            slack: Added to every threshold [m].
        """
        distances = np.asarray(
            check_collisions(self.robot, q).distances, dtype=float
        )
        if self.body_pairs:
            distances = np.concatenate(
                [
                    distances,
                    self.bodies.self_distances(
                        self.bodies.world(q), self.body_pairs
                    ),
                ]
            )
        limit = self.thresholds + slack - _DISTANCE_TOLERANCE
        return [int(k) for k in np.flatnonzero(distances < limit)]

    def solve(
        self,
        spec: KneelSpec,
        *,
        max_iterations: int = 200,
    ) -> tuple[np.ndarray | None, str]:
        """Solve the kneeling IK, with a self-collision active set.

        The two passes run from the template; when they end with a mesh
        pair closer than allowed, the pairs within
        :data:`SELF_ACTIVATION` of their allowed distance join the active
        set and the passes run again from there (at most
        :data:`SELF_ROUNDS` times).

        Args:
            spec: Contacts and template.
            max_iterations: Iterations per pass.

        Returns:
            The witness configuration (nq,), or None; and the reason it is
            None (``""`` on success): ``"kneel IK: contacts not reached"``
            when a pass ends above :data:`IK_TOLERANCE`, ``"self
            collision"`` when the active set did not separate the meshes.
        """
        features, touching = self._features(spec)
        reason = ""
        for weights in _FIRST_PASS_WEIGHTS:
            q = spec.template.copy()
            active: list[int] = []
            for _ in range(SELF_ROUNDS):
                q, error = self._passes(
                    q,
                    spec,
                    features,
                    touching,
                    active,
                    weights,
                    max_iterations,
                )
                if error > IK_TOLERANCE:
                    reason = "kneel IK: contacts not reached"
                    break
                if not self.too_close(q):
                    return q, ""
                added = set(self.too_close(q, SELF_ACTIVATION)) - set(active)
                reason = "self collision"
                if not added:
                    return None, reason
                active = sorted(set(active) | added)
            if reason == "self collision":
                return None, reason
        return None, reason

    def _passes(
        self,
        q: np.ndarray,
        spec: KneelSpec,
        features: Sequence[_Feature],
        touching: set[int],
        active: Sequence[int],
        first_weights: tuple[float, float],
        max_iterations: int,
    ) -> tuple[np.ndarray, float]:
        """The two Levenberg-Marquardt passes from ``q`` (see solve).

        Returns:
            The configuration and its error [m]: the largest contact
            height error, floor penetration or active pair shortfall.
        """
        model = self.model
        error = math.inf
        for polish, weights in enumerate((first_weights, (0.0, 0.0))):
            damping = 1e-3
            r, J, contact, penetration = self._residuals(
                q, features, touching, spec.template, weights, active
            )
            cost = float(r @ r)
            for _ in range(max_iterations):
                if polish and max(contact, penetration) < 0.1 * IK_TOLERANCE:
                    break
                H = J.T @ J
                g = J.T @ r
                step = np.linalg.solve(H + damping * np.eye(len(H)), -g)
                v = np.zeros(model.nv)
                v[self.rows] = step
                candidate = pin.integrate(model, q, v)
                candidate[7:] = np.clip(
                    candidate[7:], self.lower[7:], self.upper[7:]
                )
                r2, J2, contact2, penetration2 = self._residuals(
                    candidate,
                    features,
                    touching,
                    spec.template,
                    weights,
                    active,
                )
                cost2 = float(r2 @ r2)
                if cost2 < cost:
                    converged = cost - cost2 < 1e-10 * max(cost, 1e-12)
                    q, r, J, cost = candidate, r2, J2, cost2
                    contact, penetration = contact2, penetration2
                    damping = max(damping / 3.0, 1e-9)
                    if converged or float(np.linalg.norm(step)) < 1e-10:
                        break
                else:
                    damping *= 4.0
                    if damping > 1e8:
                        break
            error = max(contact, penetration)
        return q, error

    # -- contacts ------------------------------------------------------------

    def targets(
        self,
        spec: KneelSpec,
        q: np.ndarray,
        frictions: Sequence[float],
    ) -> tuple[np.ndarray, tuple[ContactTarget, ...]]:
        """Contact targets at a solved witness, lowest point at height 0.

        Returns:
            The witness shifted along ``up`` so that its lowest contact
            point is at height 0, and its targets.
        """
        model = self.model
        robot = self.robot
        features, _ = self._features(spec)
        data = model.createData()
        pin.framesForwardKinematics(model, data, q)
        lowest = math.inf
        for feature in features:
            _, z = self._heights(data, feature.joint, feature.local)
            lowest = min(lowest, float((z - feature.radius).min()))
        q = q.copy()
        q[:3] -= lowest * self.up
        pin.framesForwardKinematics(model, data, q)
        targets = []
        for (name, kind), mu in zip(spec.contacts, frictions):
            if kind == "catalog":
                targets.append(
                    ContactTarget(
                        robot.surface(name),
                        surface_placement(robot, name, q),
                        float(mu),
                    )
                )
                continue
            side = name.split("_")[0]
            joint, frame_name, band = self._edge(kind, side)
            surface = self._edge_surface(data, name, frame_name, joint, band)
            targets.append(
                ContactTarget(
                    surface,
                    surface_placement(robot, surface, q),
                    float(mu),
                )
            )
        return q, tuple(targets)

    def _edge_surface(
        self,
        data: pin.Data,
        name: str,
        frame_name: str,
        joint: int,
        band: tuple[np.ndarray, np.ndarray],
    ) -> ContactSurface:
        """Custom surface of the hull points of ``joint`` on the floor.

        The surface frame's z axis is ``up`` and its x axis the horizontal
        projection of the link frame's x axis; its points are the hull
        points within :data:`EDGE_GAP` of the floor, projected on it,
        reduced to their extremes along the principal axes of their
        footprint (1, 2 or 4 points).
        """
        model = self.model
        local, radius = band
        world, z = self._heights(data, joint, local)
        z = z - radius
        near = z <= float(z.min()) + EDGE_GAP
        flat = world[near] - np.outer(z[near] + radius[near], self.up)
        frame_id = model.getFrameId(frame_name)
        frame = data.oMf[frame_id]
        x_axis = (
            frame.rotation[:, 0] - (frame.rotation[:, 0] @ self.up) * self.up
        )
        if float(np.linalg.norm(x_axis)) < 1e-6:
            x_axis = (
                frame.rotation[:, 2]
                - (frame.rotation[:, 2] @ self.up) * self.up
            )
        x_axis /= np.linalg.norm(x_axis)
        rotation = np.column_stack(
            [x_axis, np.cross(self.up, x_axis), self.up]
        )
        centre = flat.mean(axis=0)
        planar = (flat - centre) @ rotation[:, :2]
        points = _extreme_points(planar)
        origin = centre + rotation[:, :2] @ points.mean(axis=0)
        points = points - points.mean(axis=0)
        world_surface = pin.SE3(rotation, origin)
        offset = frame.inverse() * world_surface
        return custom_surface(
            self.robot,
            name,
            frame_name,
            offset.translation,
            pin.rpy.matrixToRpy(offset.rotation),
            np.column_stack([points, np.zeros(len(points))]),
            kind="surface",
        )


def _extreme_points(planar: np.ndarray) -> np.ndarray:
    """1 to 4 extreme points (k, 2) [m] of a footprint, counter-clockwise.

    The footprint's principal axes are found from its covariance (SVD);
    the two extremes along an axis are kept when the footprint spans more
    than :data:`_MERGE_DISTANCE` along it, and points closer than that
    are merged; a footprint that spans less along both axes is its mean.
    """
    if len(planar) == 1:
        return planar.copy()
    centred = planar - planar.mean(axis=0)
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    chosen = []
    for axis in axes:
        s = centred @ axis
        if float(s.max() - s.min()) > _MERGE_DISTANCE:
            chosen += [planar[int(np.argmin(s))], planar[int(np.argmax(s))]]
    if not chosen:
        return planar.mean(axis=0, keepdims=True)
    unique: list[np.ndarray] = []
    for p in chosen:
        if all(np.linalg.norm(p - u) > _MERGE_DISTANCE for u in unique):
            unique.append(p)
    points = np.array(unique)
    # Counter-clockwise (seen from +z), like the catalog surfaces.
    offset = points - points.mean(axis=0)
    return points[np.argsort(np.arctan2(offset[:, 1], offset[:, 0]))]
