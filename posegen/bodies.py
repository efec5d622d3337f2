r"""The robot's collision bodies in the NLP: capsules or outer polytopes.

Two conservative stand-ins for each link's collision mesh can be
constrained:

``"capsules"`` (:func:`robots.fit_capsules`)
    Several capsules per collision object whose union contains its convex
    hull. Capsule-capsule distances are closed-form
    (:func:`posegen.collision.capsule_distance_sx`); a capsule against a
    half-space gives two end-sphere rows. Capsules bulge past flat faces:
    talos's shin capsules exceed the shin hull by about 40 mm.
``"polytopes"`` (:func:`robots.polytopes.fit_polytopes`)
    One convex polytope per collision object, the intersection of support
    half-spaces of its hull (so it contains the hull), refined until it
    exceeds the hull by at most about 10 mm, with a few dozen vertices
    :math:`v_i`. Two convex bodies are at least :math:`\delta` apart iff a
    plane :math:`(w, \beta)`, :math:`\|w\| \le 1`, separates them with
    margins, which is smooth (bilinear) in :math:`(q, w, \beta)`:

    .. math::

        w^T v_i(q) - \beta \ge \delta_1 \;\forall i \in A, \qquad
        \beta - w^T u_k(q) \ge \delta_2 \;\forall k \in B, \qquad
        1 - \|w\|^2 \ge 0

    with :math:`\delta_1 + \delta_2 = \delta`. The plane of a self pair
    is expressed in the joint frame of body :math:`A`: :math:`A`'s rows are
    then linear in :math:`(w, \beta)` with constant coefficients, and
    :math:`B`'s vertices :math:`u_k(q)` are placed by
    :meth:`~posegen.kinematics.SymbolicKinematics.relative_placement`,
    which depends only on the joints between the two bodies (not on the
    free flyer): a sparser Jacobian and Hessian than world-frame rows
    (talos's robust problem: 14,000 fewer Jacobian non-zeros, a quarter of
    the Hessian's). Against a half-space
    :math:`n^T x \le h` each vertex gives :math:`n^T v_i(q) - h \ge
    \delta`, exactly.

A :class:`BodySet` hides the difference from :mod:`posegen.problem`: the
symbolic rows of a self pair or of a body-obstacle pair, whether the pair
needs a separating plane, the numeric distances (for the active sets) and
the closest points (to initialise the planes).

*Touch rows* (polytopes only, :func:`touch_rows`) keep a link
in contact out of the obstacle supporting its contact while letting it
touch it, to within an allowance :math:`a`. They use the vertices
:math:`v_i(q)` of a *touch polytope* (:meth:`PolytopeSet.touch_vertices`:
the body's polytope cut by the support half-space of its collision
geometry in the contact's normal direction, so that it is tight there).
Against a half-space, or the plane :math:`n^T x = h` of a box's face
(the box lies below it),

.. math::

    n^T v_i(q) - h \ge -a,

exact and linear in the vertices. Against a bar, whose complement is not
convex (vertices outside it do not keep an edge out of it), a separating
plane, shared by the bodies of a contact (:func:`touch_bar_rows`), with
the bar's generators
:math:`g_j` (its axis ends) and radius :math:`r`:

.. math::

    w^T v_i(q) - \beta \ge -a, \qquad
    \beta - w^T g_j - r \ge 0, \qquad 1 - \|w\|^2 \ge 0,

so the bar is at least :math:`r / \|w\| - r \ge 0` behind the plane and
the polytope at most :math:`a / \|w\|` in front of it: it enters the bar
by at most :math:`(a - r)/\|w\| + r \le a` for :math:`a \le r`. Capsules
exceed the hulls by 20-60 mm past flat faces, so a capsule cannot touch a
support where its hull does: capsule sets have no touch rows.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import casadi as ca
import coal
import numpy as np
import pinocchio as pin
from scipy.spatial import ConvexHull

from robots import RobotModel, capsule_pairs, fit_capsules
from robots.polytopes import polytope_vertices

from .collision import (
    capsule_distance_sx,
    capsule_halfspace_clearances_sx,
    separating_plane_rows_sx,
)
from .distances import (
    capsule_obstacle_distance,
    capsule_pair_distances,
    capsule_world_segments,
    coal_signed_distance,
    coal_transform,
    environment_distances,
)
from .environment import (
    Bar,
    Box,
    HalfSpace,
    Obstacle,
    box_face_vertices,
)
from .exceptions import InvalidInputError
from .kinematics import SymbolicKinematics
from .meshes import _geometry_vertices, points_sphere

CollisionGeometry = Literal["capsules", "polytopes"]

#: Valid values of ``collision_geometry``.
COLLISION_GEOMETRIES: tuple[str, ...] = ("capsules", "polytopes")


@dataclass(frozen=True)
class Rows:
    """Constraint rows ``lower <= expr`` of one pair, with labels.

    Attributes:
        expr: Column of expressions (SX).
        lower: Lower bounds (same size) [m or -].
        labels: One label per row.
    """

    expr: ca.SX
    lower: np.ndarray
    labels: tuple[str, ...]


def _obstacle_generators(
    obstacle: Obstacle, symbols: Mapping[str, ca.SX] | None = None
) -> tuple[Any, Any]:
    """Points and radius whose Minkowski sum is a box or bar obstacle.

    With ``symbols`` (the obstacle's NLP parameters, see
    :meth:`posegen.blocks.BuildContext.obstacle`), the symbols.
    """
    if isinstance(obstacle, Box):
        if symbols is not None:
            return symbols["vertices"], 0.0
        return obstacle.vertices, 0.0
    if isinstance(obstacle, Bar):
        if symbols is not None:
            return symbols["ends"], symbols["radius"]
        return np.array([obstacle.a, obstacle.b]), obstacle.radius
    raise InvalidInputError("obstacle", obstacle, "expected a box or a bar")


def _half_space(
    obstacle: HalfSpace, symbols: Mapping[str, ca.SX] | None
) -> tuple[Any, Any]:
    """Normal and offset of a half-space (its NLP parameters if given)."""
    if symbols is not None:
        return symbols["normal"], symbols["offset"]
    return ca.DM(np.asarray(obstacle.normal, dtype=float)), obstacle.offset


class BodySet:
    """Collision bodies of a robot, as the NLP sees them.

    Attributes:
        kind: ``"capsules"`` or ``"polytopes"``.
        robot: The robot.
        bodies: The capsules or polytopes (each with ``name``,
            ``parent_joint``).
    """

    kind: str

    #: Whether the bodies have touch polytopes (:meth:`touch_vertices`,
    #: for :func:`touch_rows`).
    has_touch_rows: bool = False

    def __init__(self, robot: RobotModel, bodies: Sequence[Any]) -> None:
        self.robot = robot
        self.bodies = tuple(bodies)

    def __len__(self) -> int:
        return len(self.bodies)

    def parent_joint(self, k: int) -> int:
        """Joint carrying body ``k``."""
        return int(self.bodies[k].parent_joint)

    def label(self, k: int) -> str:
        """Name of body ``k``."""
        part = getattr(self.bodies[k], "part", None)
        name = self.bodies[k].name
        return name if part is None else f"{name}#{part}"

    def pair_label(self, a: int, b: int) -> str:
        """Name of a pair of bodies."""
        return f"{self.label(a)} / {self.label(b)}"

    def self_pairs(self) -> tuple[tuple[int, int], ...]:
        """Body index pairs of the robot's collision pairs."""
        raise NotImplementedError

    def self_needs_plane(self) -> bool:
        """Whether a self pair's rows use a separating plane."""
        raise NotImplementedError

    def self_rows(
        self,
        kin: SymbolicKinematics,
        a: int,
        b: int,
        margin: float,
        plane: ca.SX | None,
    ) -> Rows:
        """Rows keeping bodies ``a`` and ``b`` ``margin`` apart [m]."""
        raise NotImplementedError

    def obstacle_rows(
        self,
        kin: SymbolicKinematics,
        k: int,
        obstacle: Obstacle,
        margin: float,
        plane: ca.SX | None,
        symbols: Mapping[str, ca.SX] | None = None,
    ) -> Rows:
        """Rows keeping body ``k`` ``margin`` away from ``obstacle``.

        Args:
            kin: Symbolic kinematics.
            k: Body index.
            obstacle: The obstacle.
            margin: Minimum distance [m].
            plane: Separating-plane variable (4, 1) for boxes and bars.
            symbols: The obstacle's NLP parameters (default: its numbers
                as constants).
        """
        raise NotImplementedError

    def touch_vertices(self, k: int, direction: np.ndarray) -> np.ndarray:
        """Vertices (n, 3) of body ``k``'s touch polytope, joint frame [m].

        Args:
            k: Body index.
            direction: Unit contact normal (3,) in the body's joint frame
                [-], from the support into the robot.

        Raises:
            InvalidInputError: For a body set without touch rows.
        """
        raise InvalidInputError(
            "collision_geometry", self.kind, "has no touch rows"
        )

    def world(self, q: np.ndarray) -> Any:
        """Numeric world placement of every body at ``q``."""
        raise NotImplementedError

    def self_distances(
        self,
        world: Any,
        pairs: Sequence[tuple[int, int]],
        below: float | None = None,
    ) -> np.ndarray:
        """Signed distances [m] of body pairs (negative: overlap).

        Args:
            world: :meth:`world` at the configuration.
            pairs: Body index pairs.
            below: If given, a distance may be replaced by a lower bound
                of it when that bound is at least ``below`` [m] (a pair
                known to be that far apart is not measured exactly).
        """
        raise NotImplementedError

    def obstacle_distances(
        self,
        world: Any,
        obstacles: Sequence[Obstacle],
        pairs: Sequence[tuple[int, int]],
        below: float | None = None,
    ) -> np.ndarray:
        """Signed distances [m] of ``(body, obstacle)`` pairs.

        ``below`` as in :meth:`self_distances`.
        """
        raise NotImplementedError

    def self_closest(
        self, world: Any, a: int, b: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Closest points (world) [m] of bodies ``a`` and ``b``."""
        raise NotImplementedError

    def obstacle_closest(
        self, world: Any, k: int, obstacle: Obstacle
    ) -> tuple[np.ndarray, np.ndarray]:
        """Closest points (world) [m] of body ``k`` and an obstacle."""
        raise NotImplementedError


class CapsuleSet(BodySet):
    """The robot's fitted capsules (see :func:`robots.fit_capsules`)."""

    kind = "capsules"

    def self_pairs(self) -> tuple[tuple[int, int], ...]:  # noqa: D102
        return capsule_pairs(self.robot)

    def self_needs_plane(self) -> bool:  # noqa: D102
        return False

    def self_rows(self, kin, a, b, margin, plane):  # noqa: D102
        expr = capsule_distance_sx(kin, self.bodies[a], self.bodies[b])
        return Rows(expr, np.array([margin]), (self.pair_label(a, b),))

    def obstacle_rows(  # noqa: D102
        self, kin, k, obstacle, margin, plane, symbols=None
    ):
        where = f"{self.label(k)} / {obstacle.name}"
        capsule = self.bodies[k]
        if isinstance(obstacle, HalfSpace):
            normal, offset = _half_space(obstacle, symbols)
            expr = capsule_halfspace_clearances_sx(
                kin, capsule, normal, offset
            )
            return Rows(
                expr, np.full(2, margin), (f"{where} end a", f"{where} end b")
            )
        assert plane is not None
        points, radius = _obstacle_generators(obstacle, symbols)
        expr = separating_plane_rows_sx(
            kin, capsule, points, radius, plane[:3], plane[3]
        )
        size = int(expr.numel())
        lower = np.zeros(size)
        lower[:2] = margin
        labels = (
            (f"{where} end a", f"{where} end b")
            + tuple(f"{where} obstacle side {i}" for i in range(size - 3))
            + (f"{where} plane norm",)
        )
        return Rows(expr, lower, labels)

    def world(self, q):  # noqa: D102
        return capsule_world_segments(self.robot.model, self.bodies, q)

    def self_distances(self, world, pairs, below=None):  # noqa: D102
        A, B, radii = world  # closed form: always exact
        return capsule_pair_distances(A, B, radii, list(pairs))

    def obstacle_distances(  # noqa: D102
        self, world, obstacles, pairs, below=None
    ):
        A, B, radii = world
        return environment_distances(A, B, radii, obstacles, list(pairs))

    def self_closest(self, world, a, b):  # noqa: D102
        A, B, radii = world
        ends = [(A[a], B[a]), (A[b], B[b])]
        # Closest points of the segments, then out to the surfaces.
        s = np.linspace(0.0, 1.0, 41)[:, None]
        p = ends[0][0] + s * (ends[0][1] - ends[0][0])
        r = ends[1][0] + s * (ends[1][1] - ends[1][0])
        d = np.linalg.norm(p[:, None] - r[None], axis=2)
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)
        u = r[j] - p[i]
        u = u / max(float(np.linalg.norm(u)), 1e-12)
        return p[i] + radii[a] * u, r[j] - radii[b] * u

    def obstacle_closest(self, world, k, obstacle):  # noqa: D102
        A, B, radii = world
        _, on_body, on_obstacle = capsule_obstacle_distance(
            A[k], B[k], float(radii[k]), obstacle
        )
        return on_body, on_obstacle


class PolytopeSet(BodySet):
    """One outer polytope per collision object (:mod:`robots.polytopes`)."""

    kind = "polytopes"
    has_touch_rows = True

    def __init__(self, robot: RobotModel, bodies: Sequence[Any]) -> None:
        super().__init__(robot, bodies)
        self._convex = [_convex(np.asarray(b.vertices)) for b in self.bodies]
        # Bounding spheres in the joint frames (distance lower bounds).
        spheres = [
            points_sphere(np.asarray(b.vertices, dtype=float))
            for b in self.bodies
        ]
        self._centres = np.array([c for c, _ in spheres]).reshape(-1, 3)
        self._radii = np.array([r for _, r in spheres], dtype=float)

    def self_pairs(self) -> tuple[tuple[int, int], ...]:  # noqa: D102
        index = {
            g.name: k
            for k, g in enumerate(self.robot.collision_model.geometryObjects)
        }
        by_geometry = {int(b.geometry): k for k, b in enumerate(self.bodies)}
        return tuple(
            (by_geometry[index[a]], by_geometry[index[b]])
            for a, b in self.robot.collision_pairs
        )

    def self_needs_plane(self) -> bool:  # noqa: D102
        return True

    def _heights_sx(
        self, kin: SymbolicKinematics, k: int, w: Any, offset: Any
    ) -> ca.SX:
        r"""Heights :math:`w^T v_i(q) - \beta` of body ``k``'s vertices (n, 1).

        See :func:`_joint_heights_sx`.
        """
        return _joint_heights_sx(
            kin, self.parent_joint(k), self.bodies[k].vertices, w, offset
        )

    def touch_vertices(  # noqa: D102
        self, k: int, direction: np.ndarray
    ) -> np.ndarray:
        d = np.asarray(direction, dtype=float).reshape(3)
        d = d / np.linalg.norm(d)
        body = self.bodies[k]
        vertices = np.asarray(body.vertices, dtype=float)
        geometry_object = self.robot.collision_model.geometryObjects[
            int(body.geometry)
        ]
        lowest = _lowest_along(
            self.robot.hulls[int(body.geometry)],
            geometry_object.placement,
            d,
        )
        if lowest is None or float((vertices @ d).min()) >= lowest - 1e-9:
            return vertices
        hull = ConvexHull(vertices)
        normals = np.vstack([hull.equations[:, :3], -d])
        offsets = np.append(-hull.equations[:, 3], -lowest)
        interior = _interior_point(
            self.robot.hulls[int(body.geometry)], geometry_object.placement
        )
        try:
            return polytope_vertices(normals, offsets, interior)
        except ValueError:  # degenerate geometry: the uncut polytope
            return vertices

    def self_rows(self, kin, a, b, margin, plane):  # noqa: D102
        # The plane is in body a's joint frame: a's rows are linear in
        # (w, beta) with constant coefficients, b's depend on the joints
        # between the two bodies only.
        assert plane is not None
        w, beta = plane[:3], plane[3]
        where = self.pair_label(a, b)
        R, p = kin.relative_placement(
            self.parent_joint(a), self.parent_joint(b)
        )
        local_a = ca.DM(np.asarray(self.bodies[a].vertices, dtype=float))
        local_b = ca.DM(np.asarray(self.bodies[b].vertices, dtype=float))
        expr = ca.vertcat(
            local_a @ w - beta,
            -(local_b @ (R.T @ w) + (ca.dot(w, p) - beta)),
            1.0 - ca.sumsqr(w),
        )
        na = len(self.bodies[a].vertices)
        nb = len(self.bodies[b].vertices)
        lower = np.concatenate([np.full(na + nb, 0.5 * margin), np.zeros(1)])
        labels = (
            tuple(f"{where} vertex {self.label(a)}[{i}]" for i in range(na))
            + tuple(f"{where} vertex {self.label(b)}[{i}]" for i in range(nb))
            + (f"{where} plane norm",)
        )
        return Rows(expr, lower, labels)

    def obstacle_rows(  # noqa: D102
        self, kin, k, obstacle, margin, plane, symbols=None
    ):
        n = len(self.bodies[k].vertices)
        where = f"{self.label(k)} / {obstacle.name}"
        vertex_labels = tuple(f"{where} vertex {i}" for i in range(n))
        if isinstance(obstacle, HalfSpace):
            normal, offset = _half_space(obstacle, symbols)
            expr = self._heights_sx(kin, k, normal, offset)
            return Rows(expr, np.full(n, margin), vertex_labels)
        assert plane is not None
        w, beta = plane[:3], plane[3]
        points, radius = _obstacle_generators(obstacle, symbols)
        generators = (
            points
            if isinstance(points, ca.SX)
            else ca.DM(np.asarray(points, dtype=float))
        )
        side = [
            beta - ca.dot(w, generators[i, :].T) - radius
            for i in range(generators.shape[0])
        ]
        expr = ca.vertcat(
            self._heights_sx(kin, k, w, beta), *side, 1.0 - ca.sumsqr(w)
        )
        lower = np.concatenate([np.full(n, margin), np.zeros(len(side) + 1)])
        labels = (
            vertex_labels
            + tuple(f"{where} obstacle side {i}" for i in range(len(side)))
            + (f"{where} plane norm",)
        )
        return Rows(expr, lower, labels)

    def world(self, q):  # noqa: D102
        model = self.robot.model
        data = model.createData()
        pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
        return [
            coal_transform(data.oMi[self.parent_joint(k)])
            for k in range(len(self.bodies))
        ]

    def _world_centres(self, world: Any) -> np.ndarray:
        """World centres (n, 3) [m] of the bodies' bounding spheres."""
        rotations = np.array([t.getRotation() for t in world])
        translations = np.array([t.getTranslation() for t in world])
        return (
            np.einsum("kij,kj->ki", rotations, self._centres) + translations
        ).reshape(-1, 3)

    def self_distances(self, world, pairs, below=None):  # noqa: D102
        out = np.zeros(len(pairs))
        measure = np.ones(len(pairs), dtype=bool)
        if below is not None and len(pairs):
            centres = self._world_centres(world)
            a, b = np.asarray(pairs, dtype=int).T
            out = np.linalg.norm(centres[a] - centres[b], axis=1) - (
                self._radii[a] + self._radii[b]
            )
            measure = out < below
        for row in np.flatnonzero(measure):
            a, b = pairs[row]
            out[row] = coal_signed_distance(
                self._convex[a], world[a], self._convex[b], world[b]
            )[0]
        return out

    def obstacle_distances(  # noqa: D102
        self, world, obstacles, pairs, below=None
    ):
        out = np.zeros(len(pairs))
        centres = None if below is None else self._world_centres(world)
        for row, (k, o) in enumerate(pairs):
            obstacle = obstacles[o]
            if centres is not None:
                # A point's distance to a convex obstacle is 1-Lipschitz.
                bound = float(
                    obstacle.signed_distance(centres[k : k + 1])[0]
                    - self._radii[k]
                )
                if bound >= below:
                    out[row] = bound
                    continue
            if isinstance(obstacle, HalfSpace):
                v = self._world_vertices(world, k)
                out[row] = float(obstacle.signed_distance(v).min())
            else:
                shape, placement = obstacle.coal_geometry()
                out[row] = coal_signed_distance(
                    self._convex[k],
                    world[k],
                    shape,
                    coal_transform(placement),
                )[0]
        return out

    def _world_vertices(self, world: Any, k: int) -> np.ndarray:
        transform = world[k]
        local = np.asarray(self.bodies[k].vertices, dtype=float)
        return local @ np.asarray(transform.getRotation()).T + np.asarray(
            transform.getTranslation()
        )

    def self_closest(self, world, a, b):  # noqa: D102
        _, p1, p2 = coal_signed_distance(
            self._convex[a], world[a], self._convex[b], world[b]
        )
        return p1, p2

    def obstacle_closest(self, world, k, obstacle):  # noqa: D102
        if isinstance(obstacle, HalfSpace):
            v = self._world_vertices(world, k)
            i = int(np.argmin(obstacle.signed_distance(v)))
            height = float(obstacle.signed_distance(v[i : i + 1])[0])
            return v[i], v[i] - height * obstacle.normal
        shape, placement = obstacle.coal_geometry()
        _, p1, p2 = coal_signed_distance(
            self._convex[k], world[k], shape, coal_transform(placement)
        )
        return p1, p2


def _joint_heights_sx(
    kin: SymbolicKinematics,
    joint: int,
    vertices: np.ndarray,
    w: Any,
    offset: Any,
) -> ca.SX:
    r"""Heights :math:`w^T v_i(q) - \beta` of joint-frame points (n, 1).

    Computed as :math:`V (R^T w) + w^T p - \beta` with the local vertices
    :math:`V` (n, 3) numeric and the joint placement :math:`(R, p)`: a few
    SX nodes per vertex instead of a world vertex each (smaller
    derivatives, faster solver creation).
    """
    R, p = kin.joint_placement(joint)
    local = ca.DM(np.asarray(vertices, dtype=float))
    return local @ (R.T @ w) + (ca.dot(w, p) - offset)


def touch_rows(
    kin: SymbolicKinematics,
    joint: int,
    vertices: np.ndarray,
    obstacle: HalfSpace | Box,
    face: int | None,
    allowance: float,
    label: str,
    symbols: Mapping[str, ca.SX] | None = None,
) -> Rows:
    r"""Rows keeping touch vertices on or above a planar support surface.

    :math:`n^T v_i(q) - h \ge -a` for the plane :math:`n^T x = h` of a
    half-space or of a box's face (see the module docstring).

    Args:
        kin: Symbolic kinematics.
        joint: Joint carrying the vertices.
        vertices: Touch vertices (n, 3) in the joint frame [m].
        obstacle: The supporting half-space or box.
        face: Its face (:func:`posegen.environment.support_face`).
        allowance: Largest depth :math:`a` [m] below the plane.
        label: What the vertices belong to (row labels).
        symbols: The obstacle's NLP parameters (default: its numbers as
            constants).

    Returns:
        One row per vertex.

    Raises:
        InvalidInputError: For a bar (see :func:`touch_bar_rows`).
    """
    if isinstance(obstacle, Bar):
        raise InvalidInputError(
            "obstacle",
            obstacle.name,
            "a bar's touch rows need a separating plane (touch_bar_rows)",
        )
    local = np.asarray(vertices, dtype=float)
    normal, offset = _support_plane(obstacle, face, symbols)
    where = f"{label} / {obstacle.name}"
    return Rows(
        _joint_heights_sx(kin, joint, local, normal, offset),
        np.full(len(local), -float(allowance)),
        tuple(f"{where} touch vertex {i}" for i in range(len(local))),
    )


def touch_bar_rows(
    kin: SymbolicKinematics,
    members: Sequence[tuple[int, np.ndarray, float, str]],
    obstacle: Bar,
    plane: ca.SX,
    symbols: Mapping[str, ca.SX] | None = None,
) -> Rows:
    r"""Rows keeping touch vertices out of a bar, one plane for all.

    The separating-plane rows of the module docstring, the vertices of
    every member on one side of the plane :math:`(w, \beta)` to within
    their allowances and the bar on the other: one plane per contact and
    bar, the contact's links held as one convex body (four variables in
    all).

    Args:
        kin: Symbolic kinematics.
        members: ``(joint, touch vertices (n, 3) in its frame [m],
            allowance [m], label)`` of each member.
        obstacle: The bar.
        plane: Separating-plane variable ``(w, beta)`` (4, 1).
        symbols: The bar's NLP parameters (default: its numbers as
            constants).

    Returns:
        One row per vertex, one per bar end, and the norm row.
    """
    w, beta = plane[:3], plane[3]
    heights = []
    lower = []
    labels: list[str] = []
    for joint, vertices, allowance, label in members:
        local = np.asarray(vertices, dtype=float)
        heights.append(_joint_heights_sx(kin, joint, local, w, beta))
        lower.append(np.full(len(local), -float(allowance)))
        where = f"{label} / {obstacle.name}"
        labels += [f"{where} touch vertex {i}" for i in range(len(local))]
    ends, radius = _obstacle_generators(obstacle, symbols)
    generators = ends if isinstance(ends, ca.SX) else ca.DM(np.asarray(ends))
    side = [
        beta - ca.dot(w, generators[i, :].T) - radius
        for i in range(generators.shape[0])
    ]
    labels += [f"{obstacle.name} touch side {i}" for i in range(len(side))]
    labels.append(f"{obstacle.name} touch plane norm")
    return Rows(
        ca.vertcat(*heights, *side, 1.0 - ca.sumsqr(w)),
        np.concatenate([*lower, np.zeros(len(side) + 1)]),
        tuple(labels),
    )


def _support_plane(
    obstacle: Obstacle, face: int | None, symbols: Mapping[str, ca.SX] | None
) -> tuple[Any, Any]:
    r"""Outward unit normal :math:`n` and offset :math:`h` of a face.

    A half-space's plane, or the plane of face ``face`` of a box (see
    :func:`posegen.environment.box_face_vertices`) computed from its
    corners :math:`c_j` (the NLP parameters if given): with :math:`\bar
    c_+` and :math:`\bar c_-` the centres of the face and of the opposite
    face, :math:`n = (\bar c_+ - \bar c_-) / \|\bar c_+ - \bar c_-\|`
    and :math:`h = n^T \bar c_+`.
    """
    if isinstance(obstacle, HalfSpace):
        return _half_space(obstacle, symbols)
    if not isinstance(obstacle, Box) or face is None:
        raise InvalidInputError(
            "obstacle", obstacle, "expected a half-space or a box face"
        )
    corners = (
        symbols["vertices"]
        if symbols is not None
        else ca.DM(np.asarray(obstacle.vertices, dtype=float))
    )
    on, off = box_face_vertices(face)
    centre = ca.sum1(ca.vertcat(*(corners[j, :] for j in on))).T / 4.0
    opposite = ca.sum1(ca.vertcat(*(corners[j, :] for j in off))).T / 4.0
    normal = (centre - opposite) / ca.norm_2(centre - opposite)
    return normal, ca.dot(normal, centre)


def _lowest_along(
    geometry: coal.CollisionGeometry, placement: pin.SE3, direction: np.ndarray
) -> float | None:
    r""":math:`\min_x d^T x` [m] over a geometry placed in a joint frame.

    Exact for the hull's vertices (meshes, convex polytopes, boxes) and
    in closed form for spheres, capsules and cylinders; None for another
    shape.
    """
    rotation = np.asarray(placement.rotation, dtype=float)
    local = rotation.T @ direction
    shift = float(direction @ np.asarray(placement.translation, dtype=float))
    points = _geometry_vertices(geometry)
    if points is not None:
        return shift + float((points @ local).min())
    if isinstance(geometry, coal.Sphere):
        return shift - float(geometry.radius) * float(np.linalg.norm(local))
    if isinstance(geometry, (coal.Capsule, coal.Cylinder)):
        radius = float(geometry.radius)
        half = float(geometry.halfLength)
        axial = half * abs(float(local[2]))
        if isinstance(geometry, coal.Capsule):
            return shift - radius * float(np.linalg.norm(local)) - axial
        return shift - radius * float(np.linalg.norm(local[:2])) - axial
    return None


def _interior_point(
    geometry: coal.CollisionGeometry, placement: pin.SE3
) -> np.ndarray:
    """A point inside a geometry (its hull vertices' mean), joint frame."""
    points = _geometry_vertices(geometry)
    centre = np.zeros(3) if points is None else points.mean(axis=0)
    return np.asarray(placement.act(centre), dtype=float)


def _convex(vertices: np.ndarray) -> Any:
    """The coal convex hull of points (n, 3) [m]."""
    points = coal.StdVec_Vec3s()
    for v in np.asarray(vertices, dtype=float):
        points.append(v)
    return coal.Convex.convexHull(points, False, "")


@functools.lru_cache(maxsize=None)
def body_set(robot: RobotModel, kind: str) -> BodySet:
    """The collision bodies of a robot (cached per robot and kind).

    Args:
        robot: The robot.
        kind: ``"capsules"`` or ``"polytopes"``.

    Raises:
        InvalidInputError: On an unknown kind.
    """
    if kind == "capsules":
        return CapsuleSet(robot, fit_capsules(robot))
    if kind == "polytopes":
        from robots.polytopes import fit_polytopes

        return PolytopeSet(robot, fit_polytopes(robot))
    raise InvalidInputError(
        "collision_geometry", kind, "expected 'capsules' or 'polytopes'"
    )


__all__ = [
    "COLLISION_GEOMETRIES",
    "BodySet",
    "CapsuleSet",
    "PolytopeSet",
    "Rows",
    "body_set",
    "touch_bar_rows",
    "touch_rows",
]
