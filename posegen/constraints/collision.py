r"""What the collision blocks share: margins, pair selection, planes.

Bodies are the conservative shapes of :mod:`posegen.bodies` (outer
polytopes by default, or capsules) standing for the links' meshes. The
blocks are :class:`~posegen.constraints.self_collision.SelfCollision`
(group ``collision``) and :class:`~posegen.constraints.
environment_collision.EnvironmentCollision` (group ``environment``).

Only pairs close at the reference posture are constrained at first
(:func:`select_self_pairs`, :func:`environment_candidates`); the others
are *candidates*, checked at the solution and added by
:func:`posegen.solve.solve_posture` when needed. Separating planes start
through the closest points (:func:`initial_planes`).

A contact link and the links just below it (:data:`CONTACT_NEIGHBOURHOOD`)
are not kept apart from the obstacles that support the contact: they may
touch them. They may not go *into* them either: :func:`touch_pairs` keeps
each of their polytopes on or above the obstacle's support surface, to
within :data:`~posegen.environment.TOUCH_ALLOWANCE` (touch rows, see
:mod:`posegen.bodies`), constrained from the start.
"""

from __future__ import annotations

import logging
import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
import pinocchio as pin
from scipy.spatial import ConvexHull, QhullError

from robots import RobotModel
from robots.surfaces import descendant_joints

from ..blocks import BuildContext, Rows
from ..bodies import (
    COLLISION_GEOMETRIES,
    BodySet,
    CollisionGeometry,
    body_set,
)
from ..bodies import Rows as BodyRows
from ..environment import (
    TOUCH_ALLOWANCE,
    Bar,
    Box,
    Environment,
    HalfSpace,
    Obstacle,
    face_plane,
    support_face,
    supporting_obstacles,
)
from ..exceptions import InvalidInputError

if TYPE_CHECKING:
    from ..contacts import ContactTarget

logger = logging.getLogger(__name__)

#: Default minimum distance between two bodies of the robot [m]. The
#: bodies contain the links' meshes (polytopes exceed them by about 10 mm,
#: capsules by 20-60 mm), so the meshes are at least this far apart; a
#: larger margin only adds to that excess. Measured on talos's 35 witness
#: scenarios (seed 0, polytopes): 10 mm verified 29/35 static and 22/30
#: robust postures, 5 mm 33/35 and 28/30, 2 mm 35/35 and 30/30.
DEFAULT_COLLISION_MARGIN: float = 0.002

#: Default activation distance of capsule pairs [m]: only pairs closer
#: than this at the reference posture enter the NLP at first; the others
#: are checked at the solution and added if needed (see
#: :func:`posegen.solve.solve_posture`).
DEFAULT_COLLISION_ACTIVATION: float = 0.04

#: Default activation distance of capsule-obstacle pairs [m] (see
#: :data:`DEFAULT_COLLISION_ACTIVATION`).
DEFAULT_ENVIRONMENT_ACTIVATION: float = 0.1

#: Pairs closer than the margin plus this at the reference posture [m]
#: are relaxed (see :func:`select_self_pairs`).
RELAXED_BAND: float = 0.002

#: Polytope pairs closer than this at the reference posture [m] are not
#: constrained (a separating plane would be active there); the mesh check
#: of the returned posture still covers them.
PLANE_RELAX_MIN: float = 0.004

#: Smallest distance [m] a separating plane certifies (see
#: :class:`SelfCollision`).
PLANE_MIN_MARGIN: float = 1e-3

#: Links below a contact link within this distance [m] of the contact
#: (all of their hull at the reference posture), e.g. a gripper's
#: fingers beyond its palm, share the contact link's exemption from the
#: obstacles supporting the contact (they may touch them, see
#: :func:`touch_pairs`); farther ones (a foot below a knee contact) do
#: not.
CONTACT_NEIGHBOURHOOD: float = 0.15

#: Default collision bodies of the NLP (see :mod:`posegen.bodies`).
#: Chosen by measurement on the witness suite (30 scenarios, seed 1, 2
#: cores, all fixes of this version): polytopes solved and verified 30/30
#: static and 25/25 robust postures (median IPOPT time 0.27 s / 0.36 s);
#: capsules 24/30 and 19/25 (0.11 s / 0.16 s), failing where their
#: 20-60 mm excess over flat link faces (talos shin, thigh, pelvis) made
#: witness postures infeasible.
DEFAULT_COLLISION_GEOMETRY: CollisionGeometry = "polytopes"

#: How much closer than at the reference posture a pair of capsules that
#: already overlap there may get [m].
RELAXED_SLACK: float = 0.01


def _obstacle_centre(obstacle: Obstacle) -> np.ndarray:
    """A point inside an obstacle [m]."""
    if isinstance(obstacle, Box):
        return np.array(obstacle.center)
    if isinstance(obstacle, Bar):
        return 0.5 * (obstacle.a + obstacle.b)
    return np.array(obstacle.point) - obstacle.normal


def _plane_lower(size: int) -> np.ndarray:
    """Lower bounds of separating-plane variables (``w`` in [-1, 1])."""
    bounds = np.full(size, -1.0)
    bounds[3::4] = -np.inf
    return bounds


def initial_planes(
    bodies: BodySet,
    environment: Environment,
    separating: Sequence[tuple[str, int, int]],
    q: np.ndarray,
) -> np.ndarray:
    """Separating planes ``(w, beta)`` at ``q``, stacked (4 n,).

    Each plane is normal to the segment between the two closest points
    and passes through the second body's (or the obstacle's) closest
    point; for overlapping bodies, the normal points from the second
    body's centre to the first's.
    """
    if not separating:
        return np.zeros(0)
    world = bodies.world(q)
    planes = []
    for group, a, b in separating:
        if group == "environment":
            obstacle = environment.obstacles[b]
            p1, p2 = bodies.obstacle_closest(world, a, obstacle)
            centre2 = _obstacle_centre(obstacle)
        else:
            p1, p2 = bodies.self_closest(world, a, b)
            centre2 = p2
        w = p1 - p2
        norm = float(np.linalg.norm(w))
        if norm < 1e-6:  # touching or overlapping: any outward guess
            w = p1 - centre2
            norm = float(np.linalg.norm(w))
        w = w / max(norm, 1e-12)
        beta = (
            float(w @ p2)
            if group == "environment"
            else float(w @ (0.5 * (p1 + p2)))
        )
        if group != "environment":
            # Self planes are in body a's joint frame (see
            # PolytopeSet.self_rows): w^T x - beta = w_a^T y - beta_a.
            rotation = np.asarray(world[a].getRotation())
            translation = np.asarray(world[a].getTranslation())
            beta -= float(w @ translation)
            w = rotation.T @ w
        planes.append(np.append(w, beta))
    return np.concatenate(planes)


#: Per robot, the contact neighbourhood of each surface (it depends on
#: the robot's reference posture and the surface only, not on where the
#: contact is): ``with_parameters`` checks the touch rows at each move.
_NEIGHBOURHOODS: weakref.WeakKeyDictionary[
    RobotModel, dict[tuple[str, bytes], frozenset[int]]
] = weakref.WeakKeyDictionary()


def _contact_neighbourhood(
    robot: RobotModel, target: ContactTarget, root: int
) -> frozenset[int]:
    """The contact link's joint and the nearby joints below it.

    A joint below ``root`` is included when every hull vertex of its
    collision geometry, at the reference posture, lies within
    :data:`CONTACT_NEIGHBOURHOOD` of the contact surface's origin.
    Cached per robot and surface.
    """
    from robots import surface_placement

    from ..meshes import hull_world_points

    surface = target.surface
    key = (surface.frame, surface.offset.homogeneous.tobytes())
    cache = _NEIGHBOURHOODS.setdefault(robot, {})
    if key in cache:
        return cache[key]
    q = robot.reference_posture()
    origin = surface_placement(robot, surface, q).translation
    hulls = hull_world_points(robot, q)
    joints = {root}
    for joint in descendant_joints(robot.model, root) - {root}:
        near = all(
            np.linalg.norm(points - origin, axis=1).max()
            <= CONTACT_NEIGHBOURHOOD
            for parent, points in hulls
            if parent == joint
        )
        if near:
            joints.add(joint)
    cache[key] = frozenset(joints)
    return cache[key]


def environment_candidates(
    robot: RobotModel,
    targets: Sequence[ContactTarget],
    environment: Environment,
    bodies: BodySet | None = None,
) -> list[tuple[int, int]]:
    """``(body, obstacle)`` pairs that must stay apart.

    Every body avoids every obstacle, except that the bodies of a
    contact link (the surface frame's parent joint and the joints below
    it, e.g. the gripper fingers beyond a palm) may touch the obstacles
    that support that contact (:func:`posegen.environment.
    supporting_obstacles`): they are kept on or above those obstacles'
    support surfaces by the touch rows of :func:`touch_pairs` instead.
    The returned posture's meshes are checked against every obstacle
    anyway (:mod:`posegen.verify`).

    Args:
        robot: The robot.
        targets: Contact targets.
        environment: The obstacles.
        bodies: The collision bodies (default:
            :data:`DEFAULT_COLLISION_GEOMETRY`).

    Returns:
        Index pairs into ``bodies`` and ``environment.obstacles``.
    """
    if bodies is None:
        bodies = body_set(robot, DEFAULT_COLLISION_GEOMETRY)
    model = robot.model
    exempt: set[tuple[int, int]] = set()
    for target in targets:
        supports = supporting_obstacles(
            environment, target.world_points, target.normal
        )
        root = model.frames[model.getFrameId(target.surface.frame)].parentJoint
        for joint in _contact_neighbourhood(robot, target, root):
            exempt.update((joint, o) for o in supports)
    return [
        (k, o)
        for k in range(len(bodies))
        for o in range(len(environment))
        if (bodies.parent_joint(k), o) not in exempt
    ]


@dataclass(frozen=True)
class TouchPair:
    """A link in contact kept on or above a supporting obstacle.

    Attributes:
        joint: Joint carrying the link(s).
        obstacle: Obstacle index.
        face: The obstacle's support face
            (:func:`posegen.environment.support_face`; None for a bar).
        allowance: Largest depth [m] of the touch vertices into the
            obstacle.
        target: Index of the contact target.
        contact: Name of the contact surface.
        label: What the vertices belong to: the joint's name.
        vertices: Touch vertices (n, 3) in the joint frame [m], read-only:
            the extreme points of the touch polytopes
            (:meth:`posegen.bodies.BodySet.touch_vertices`) of the bodies
            on the joint.
    """

    joint: int
    obstacle: int
    face: int | None
    allowance: float
    target: int
    contact: str
    label: str
    vertices: np.ndarray = field(compare=False, repr=False)

    def __post_init__(self) -> None:
        vertices = np.array(self.vertices, dtype=float)
        vertices.setflags(write=False)
        object.__setattr__(self, "vertices", vertices)
        check_margin("allowance", self.allowance)


def _constant_heights(
    target: ContactTarget, obstacle: Obstacle, face: int | None
) -> bool:
    """Whether the contact fixes the heights of its link above a surface.

    A ``"fixed"`` contact fixes the link's placement; a ``"normal"`` one
    fixes it up to a rotation about the contact normal, which leaves the
    heights above a plane normal to it unchanged.
    """
    if target.kind == "fixed":
        return True
    if target.kind != "normal" or not isinstance(obstacle, (HalfSpace, Box)):
        return False
    normal, _ = face_plane(obstacle, 0 if face is None else face)
    return bool(abs(float(normal @ target.normal)) >= 1.0 - 1e-9)


def touch_pairs(
    robot: RobotModel,
    targets: Sequence[ContactTarget],
    environment: Environment,
    bodies: BodySet | None = None,
    *,
    allowance: float = TOUCH_ALLOWANCE,
) -> list[TouchPair]:
    r"""Bodies in contact kept on or above the obstacles supporting them.

    For each contact, each obstacle supporting it
    (:func:`posegen.environment.supporting_obstacles`) has a support
    surface (:func:`posegen.environment.support_face`: a plane or a bar's
    cylinder; coplanar supports count once), and each joint of the
    contact link and of the links just below it
    (:data:`CONTACT_NEIGHBOURHOOD`) gets rows keeping its *touch vertices*
    on or above that surface, less an allowance
    (:func:`posegen.bodies.touch_rows`, :func:`posegen.bodies.
    touch_bar_rows`). The touch vertices are the extreme points of the
    joint's bodies' polytopes, each cut by the support half-space of its
    collision geometry along the contact normal :math:`n` (the surface z
    axis, in the joint frame at the reference posture): a cut polytope
    still contains its geometry, and its lowest point along :math:`n` is
    the geometry's.

    * The contact link's own joint (rigidly attached to the surface):
      under a ``"fixed"`` contact, or a ``"normal"`` one on a plane
      normal to the contact's, its heights above the surface are fixed by
      the contact, so it gets no rows (the surface construction puts the
      link's geometry above the contact plane, and the mesh check of the
      result covers the rest). Otherwise (a ``"point"`` contact, whose
      orientation is free) its allowance is :math:`a + \max(0, \delta)`,
      with :math:`\delta` the depth of its touch vertices below the
      surface plane when the surface frame lies on the support (z axis
      along the normal): 0 when the contact point lies on the plane
      supporting the geometry along :math:`n` (catalog point hands), so
      that touching stays feasible.
    * A joint below it (fingers below a palm), which may move, gets the
      allowance :math:`a`.

    Capsule sets have no touch rows: their bodies stay exempt.

    Args:
        robot: The robot.
        targets: Contact targets.
        environment: The obstacles.
        bodies: The collision bodies (default:
            :data:`DEFAULT_COLLISION_GEOMETRY`).
        allowance: :math:`a` [m] >= 0.

    Returns:
        The pairs, by contact, then joint, then obstacle.

    Raises:
        InvalidInputError: If ``allowance`` is negative or not finite.
    """
    check_margin("touch_allowance", allowance)
    if bodies is None:
        bodies = body_set(robot, DEFAULT_COLLISION_GEOMETRY)
    if not bodies.has_touch_rows:
        return []
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.reference_posture())
    pairs: list[TouchPair] = []
    for index, target in enumerate(targets):
        supports = _support_surfaces(environment, target)
        if not supports:
            continue
        frame_id = model.getFrameId(target.surface.frame)
        root = model.frames[frame_id].parentJoint
        surface = data.oMf[frame_id] * target.surface.offset
        for joint in sorted(_contact_neighbourhood(robot, target, root)):
            members = [
                k
                for k in range(len(bodies))
                if bodies.parent_joint(k) == joint
            ]
            rigid = joint == root
            wanted = [
                (o, face)
                for o, face in supports
                if not (
                    rigid
                    and _constant_heights(
                        target, environment.obstacles[o], face
                    )
                )
            ]
            if not members or not wanted:
                continue
            placement = data.oMi[joint]
            direction = placement.rotation.T @ surface.rotation[:, 2]
            vertices = _extreme_points(
                np.vstack(
                    [bodies.touch_vertices(k, direction) for k in members]
                )
            )
            depth = 0.0
            if rigid:
                origin = placement.actInv(surface.translation)
                depth = max(
                    0.0, -float(((vertices - origin) @ direction).min())
                )
            for o, face in wanted:
                pairs.append(
                    TouchPair(
                        joint=joint,
                        obstacle=o,
                        face=face,
                        allowance=allowance + depth,
                        target=index,
                        contact=target.surface.name,
                        label=str(model.names[joint]),
                        vertices=vertices,
                    )
                )
    return pairs


def _extreme_points(points: np.ndarray) -> np.ndarray:
    """The vertices of the convex hull of points (n, 3) [m].

    The lowest point of a union along any direction is one of them, so
    the touch rows of a joint's bodies need no others.
    """
    try:
        return points[ConvexHull(points).vertices]
    except QhullError:  # flat or degenerate: keep them all
        return points


def _support_surfaces(
    environment: Environment, target: ContactTarget
) -> list[tuple[int, int | None]]:
    """``(obstacle, face)`` of the distinct support surfaces of a contact.

    Planes equal to within 1e-9 (the patch under a foot and the slope it
    is on) are listed once: the same rows twice would be degenerate.
    """
    points = target.world_points
    out: list[tuple[int, int | None]] = []
    planes: list[np.ndarray] = []
    for o in supporting_obstacles(environment, points, target.normal):
        obstacle = environment.obstacles[o]
        face = support_face(obstacle, points, target.normal)
        if face is not None and isinstance(obstacle, (HalfSpace, Box)):
            normal, offset = face_plane(obstacle, face)
            plane = np.append(normal, offset)
            if any(np.allclose(plane, p, atol=1e-9) for p in planes):
                continue
            planes.append(plane)
        out.append((o, face))
    return out


def select_self_pairs(
    bodies: BodySet,
    q_reference: np.ndarray,
    margin: float,
    pairs: Sequence[tuple[int, int]] | None,
    activation: float | None,
) -> tuple[
    list[tuple[int, int]],
    list[tuple[int, int]],
    list[tuple[int, int, float]],
]:
    """Body pairs to constrain, measured numerically at the reference.

    Pairs on the same joint (constant distance) are skipped. Pairs closer
    than ``margin`` at the reference posture (conservative bodies overlap
    there although the real geometry does not: the robot's collision
    pairs exclude hulls that touch at the reference), or within
    :data:`RELAXED_BAND` of it, are *relaxed*: capsules may not get closer
    than there less :data:`RELAXED_SLACK`; polytopes, which need a
    separating plane, keep half the distance they have if it exceeds
    :data:`PLANE_RELAX_MIN` and are otherwise left to the mesh check of
    the result. No constraint is thus active at the reference posture.

    Args:
        bodies: The collision bodies.
        q_reference: Reference configuration (nq,).
        margin: Minimum distance [m].
        pairs: Candidate pairs; default all of ``bodies.self_pairs()``.
        activation: Only pairs closer than this at the reference [m] are
            constrained (None: all kept pairs).

    Returns:
        Kept pairs (candidates), relaxed pairs, and the constrained pairs
        with their minimum distances [m].
    """
    listed = bodies.self_pairs() if pairs is None else pairs
    candidates = [
        (a, b)
        for a, b in listed
        if bodies.parent_joint(a) != bodies.parent_joint(b)
    ]
    values = bodies.self_distances(bodies.world(q_reference), candidates)
    limit = np.inf if activation is None else max(activation, margin)
    # Pairs within RELAXED_BAND of the margin would be (nearly) active
    # at the robot's own reference posture: relax them too.
    near = margin + RELAXED_BAND
    kept = [p for p, d in zip(candidates, values) if d >= near]
    relaxed = [i for i, d in enumerate(values) if d < near]
    constrained = [
        (*candidates[i], margin)
        for i, d in enumerate(values)
        if near <= d < limit
    ]
    for i in relaxed:
        bound = float(values[i]) - RELAXED_SLACK
        if bodies.self_needs_plane():
            if values[i] <= PLANE_RELAX_MIN:
                continue  # left to the mesh check of the result
            bound = 0.5 * float(values[i])
        constrained.append((*candidates[i], bound))
    logger.info(
        "collision pairs (%s): %d kept (%d constrained at first), %d "
        "relaxed (closer than %.3f m at the reference posture), %d on a "
        "single joint skipped",
        bodies.kind,
        len(kept),
        len(constrained),
        len(relaxed),
        margin,
        len(listed) - len(candidates),
    )
    return kept, [candidates[i] for i in relaxed], constrained


def lower_bounded(group: str, body_rows: BodyRows) -> Rows:
    """Rows ``lower <= expr`` of a body pair (no upper bound)."""
    return Rows.make(
        group, body_rows.expr, body_rows.lower, np.inf, body_rows.labels
    )


def plane_variable(ctx: BuildContext, group: str, a: int, b: int) -> ca.SX:
    """A separating-plane variable ``(w, beta)``, ``w`` in [-1, 1]^3."""
    return ctx.variable(
        ("plane", group, a, b), 4, _plane_lower(4), -_plane_lower(4)
    )


def check_geometry(geometry: str) -> None:
    """Raise unless ``geometry`` is a known collision geometry."""
    if geometry not in COLLISION_GEOMETRIES:
        raise InvalidInputError(
            "collision_geometry",
            geometry,
            f"expected one of {', '.join(COLLISION_GEOMETRIES)}",
        )


def check_margin(key: str, value: float) -> None:
    """Raise unless a margin is finite and >= 0 [m]."""
    if not (math.isfinite(value) and value >= 0):
        raise InvalidInputError(key, value, "expected a finite value >= 0")
