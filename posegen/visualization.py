r"""MeshCat scenes of postures, contacts, forces and CoM regions.

This is the only module of the project that imports :mod:`meshcat`; the
compute code never does. A :class:`SceneViewer` draws, for one or more
``posegen/posture-v1`` documents (plain dicts, so this module does not
depend on the solver's classes):

* the robot in its posture, through Pinocchio's
  :class:`~pinocchio.visualize.MeshcatVisualizer`, every mesh recoloured
  with one colour per posture, and a text label ("static", "robust")
  floating over it;
* each contact surface with its support (the environment objects of the
  document, and a patch under every contact that none of them supports),
  its friction cone (apex at the centre of pressure, axis along the
  normal, half-angle :math:`\arctan \mu`, a fixed height
  :data:`CONE_HEIGHT`) and its resultant force as an arrow whose length
  is :data:`WEIGHT_ARROW_LENGTH` times the force over the total contact
  force (the robot's weight in static equilibrium);
* the CoM as a sphere, its ground projection and the vertical between them;
* the CoM region: a 2D static polygon as a light wireframe prism over a
  translucent footprint, a 3D robust polyhedron :math:`P` as a translucent
  mesh (inner approximation) inside a wireframe (outer approximation),
  clipped above the floor and support surfaces; the whole set is drawn
  too, hidden, and shown by the page's "full P" toggle.

Two postures (e.g. static and robust) go side by side in one scene, each
under its own MeshCat path ``/meshcat/<name>`` shifted by an offset, so
that either can be hidden from the viewer's controls.

A contact sequence (standing, hand on a rail, lift a foot, step up,
release the hand...) is animated by :meth:`SceneViewer.add_sequence` and
:func:`export_sequence_html`: the meshes are loaded once and a meshcat
animation moves them from posture to posture, holding each and blending
consecutive ones along :func:`pinocchio.interpolate`, with each
posture's contacts and label shown while it is held.

Meshes are sent as indexed triangle arrays (float32 vertices, 16-bit
indices when they fit), welded and, by default, simplified by vertex
clustering on a :data:`MESH_RESOLUTION` grid (:func:`simplify_mesh`);
``meshes="collision"`` draws the lighter collision meshes instead. In a
static page every mesh is stored once, however many robots or nodes use
it: a page of the demo, two talos with their regions and contacts, weighs
2.8 MB, of which 1.6 MB of meshes and 0.9 MB of viewer script (1.3 MB
with the collision meshes); meshcat's own export, which inlines each
mesh file once per node, made 22 MB.

Two back ends:

* **offline** (default): the MeshCat commands are recorded in-process in a
  scene tree and :meth:`SceneViewer.static_html` returns a self-contained
  HTML page (the viewer's JavaScript, every mesh once, a title and a
  legend) that opens from a file with no network and no server process;
* **live** (``live=True``): a MeshCat server process is started with both
  its ZeroMQ socket and its web server bound to ``127.0.0.1`` only
  (meshcat 0.3.2's own server listens on all interfaces), and stopped by
  :meth:`SceneViewer.close` or on leaving the ``with`` block. Its meshes
  are sent inline (no shared store); its page (meshcat's) gets the title
  and the legend panel, updated as things are drawn.

Example:
    >>> from posegen.visualization import SceneViewer
    >>> with SceneViewer(title="talos_feet") as viewer:  # doctest: +SKIP
    ...     viewer.add_posture(static_doc, name="static", offset=(0, 0.6, 0))
    ...     viewer.add_posture(robust_doc, name="robust", offset=(0, -0.6, 0))
    ...     viewer.save_html("out/talos_feet.html")
"""

from __future__ import annotations

import atexit
import base64
import contextlib
import hashlib
import html as html_escape
import io
import json
import logging
import os
import select
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

import meshcat
import meshcat.geometry as mg
import meshcat.transformations as mtf
import numpy as np
import numpy.typing as npt
import pinocchio as pin
import umsgpack
from meshcat.animation import Animation, AnimationClip
from meshcat.commands import SetAnimation
from meshcat.servers.tree import SceneTree, walk
from pinocchio.visualize import MeshcatVisualizer

from robust_region.contacts import frame_from_normal

from .exceptions import InvalidInputError, ViewerError

with warnings.catch_warnings():
    # meshcat 0.3.2 imports the deprecated zmq.eventloop.ioloop.
    warnings.simplefilter("ignore", DeprecationWarning)
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

if TYPE_CHECKING:
    from robots import RobotModel
    from robust_region.polyhedron import Polyhedron

__all__ = [
    "ANIMATION_FPS",
    "COLORS",
    "CONE_HEIGHT",
    "FRAMES_PER_POSTURE",
    "Keyframe",
    "LOOPBACK",
    "MESH_RESOLUTION",
    "MeshKind",
    "SceneViewer",
    "TRANSITION_FRAMES",
    "WEIGHT_ARROW_LENGTH",
    "arrow_mesh",
    "clip_halfspaces",
    "cone_mesh",
    "export_html",
    "export_sequence_html",
    "polyhedron_edges",
    "polyhedron_mesh",
    "prism_mesh",
    "sequence_keyframes",
    "simplify_mesh",
]

logger = logging.getLogger(__name__)

#: Which meshes draw a robot: its visual meshes, or its (lighter)
#: collision meshes.
MeshKind = Literal["visual", "collision"]

#: Length of the arrow of a force equal to the total contact force [m]
#: (the weight in static equilibrium): a foot carrying half of the
#: weight gets a 0.4 m arrow, seen from across the room.
WEIGHT_ARROW_LENGTH = 0.8

#: Height of the drawn friction cones along the contact normal [m], one
#: per contact surface: at this height a foot's cone (mu = 0.7) is 0.28 m
#: wide at the top, around the shin.
CONE_HEIGHT = 0.2

#: Default cell size of the vertex clustering that simplifies the meshes
#: [m] (:func:`simplify_mesh`): a vertex moves by at most
#: :math:`\sqrt{3}` times it, 3.5 mm, invisible at the default camera;
#: g1's 290 000 visual triangles become 150 000 (talos: 102 000 and
#: 99 000).
MESH_RESOLUTION = 2e-3

#: Radius of the CoM sphere [m].
COM_RADIUS = 0.03

#: Default height of the prism drawn for a 2D CoM polygon [m], used when
#: the posture has no CoM height to go by.
PRISM_HEIGHT = 1.2

#: Number of vertical edges drawn for a prism's wireframe.
PRISM_VERTICALS = 8

#: The only address the live server binds to.
LOOPBACK = "127.0.0.1"

#: Seconds to wait for the live server to report its URLs.
SERVER_STARTUP_TIMEOUT = 30.0

#: Seconds to wait for the live server to exit after SIGTERM before
#: killing it.
SERVER_STOP_TIMEOUT = 5.0

#: Timeout of a request to the live server [ms].
REQUEST_TIMEOUT_MS = 30_000

#: Default number of frames a posture of a sequence is held.
FRAMES_PER_POSTURE = 30

#: Default number of frames of the transition between two postures of a
#: sequence (one keyframe per frame).
TRANSITION_FRAMES = 30

#: Default frame rate of sequence animations [frames / s].
ANIMATION_FPS = 30.0

#: Largest accepted deviation of a configuration's quaternions from unit
#: norm (Pinocchio's ``isNormalized`` precision).
NORMALIZATION_TOLERANCE = 1e-6

#: Scene path where the animation command is stored. meshcat's viewer
#: ignores the path of ``set_animation`` commands, but its server replays
#: its scene tree depth-first: the animation has to come after the meshes
#: it animates (see :meth:`SceneViewer._send_animation`).
ANIMATION_PATH = "/posegen_animation"

#: Height of a sequence's label texts [m].
LABEL_HEIGHT = 0.12

#: Height of the floating "static" / "robust" labels over the robots [m].
ROBOT_LABEL_HEIGHT = 0.16

#: Height of a robot's label above its highest geometry origin [m] (the
#: head's origin is about 0.2 m under the top of talos' head).
ROBOT_LABEL_CLEARANCE = 0.4

#: Force magnitude under which no arrow is drawn, relative to the total
#: contact force [-].
FORCE_DRAW_THRESHOLD = 1e-3

#: Distance under which a contact point is on a support [m].
SUPPORT_TOLERANCE = 0.01

#: RGBA colours [0-1] per posture name; other names cycle through
#: :data:`PALETTE`.
COLORS: Mapping[str, tuple[float, float, float, float]] = {
    "static": (0.35, 0.55, 0.95, 1.0),
    "robust": (0.95, 0.55, 0.25, 1.0),
}

#: Colours for postures not in :data:`COLORS`.
PALETTE: tuple[tuple[float, float, float, float], ...] = (
    (0.35, 0.55, 0.95, 1.0),
    (0.95, 0.55, 0.25, 1.0),
    (0.40, 0.75, 0.40, 1.0),
    (0.75, 0.40, 0.75, 1.0),
)

#: Colour of the environment objects and support patches (0xRRGGBB).
ENVIRONMENT_COLOR = 0x8B7D6B

#: Sideways shift of the camera of :func:`export_html` [m], to its left,
#: so that the postures stand clear of the legend in the top left.
LEGEND_SHIFT = 0.3

_CONE_COLOR = 0x33AA55
_FORCE_COLOR = 0xDD2222
_COM_COLOR = 0x111111
_INNER_COLOR = 0x22AA88
_OUTER_COLOR = 0x555555
_PRISM_COLOR = 0x5599DD


# ---------------------------------------------------------------------------
# Pure geometry: vertex/face arrays (no meshcat objects).


def _unit(vector: npt.ArrayLike, field: str) -> np.ndarray:
    """``vector`` as a unit 3-vector, or :class:`InvalidInputError`."""
    v = np.asarray(vector, dtype=float).reshape(-1)
    norm = float(np.linalg.norm(v)) if v.shape == (3,) else 0.0
    if v.shape != (3,) or not np.isfinite(norm) or norm <= 0.0:
        raise InvalidInputError(field, vector, "expected a non-zero 3-vector")
    return v / norm


def cone_mesh(
    apex: npt.ArrayLike,
    axis: npt.ArrayLike,
    half_angle: float,
    height: float,
    segments: int = 24,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Lateral surface of a circular cone, as a triangle mesh.

    The cone :math:`\{a + t n + r u : 0 \le t \le h, \|r\| \le t \tan
    \alpha\}` for the friction cone of a contact: apex ``a`` at the
    contact point, axis ``n`` the contact normal and half-angle
    :math:`\alpha = \arctan \mu`.

    Args:
        apex: Apex :math:`a` [m], shape (3,).
        axis: Axis direction :math:`n` (any length), shape (3,).
        half_angle: Half-angle :math:`\alpha` [rad], in (0, pi/2).
        height: Height :math:`h` along the axis [m], positive.
        segments: Number of facets around the axis (>= 3).

    Returns:
        ``(vertices, faces)``: shape (segments + 1, 3) [m] with the apex
        first, and (segments, 3) vertex indices.

    Raises:
        InvalidInputError: Bad angle, height, segment count or axis.
    """
    if not 0.0 < half_angle < np.pi / 2:
        raise InvalidInputError(
            "half_angle", half_angle, "must be in (0, pi/2) [rad]"
        )
    if not height > 0.0:
        raise InvalidInputError("height", height, "must be positive [m]")
    if segments < 3:
        raise InvalidInputError("segments", segments, "must be >= 3")
    a = np.asarray(apex, dtype=float).reshape(3)
    R = frame_from_normal(_unit(axis, "axis"))
    radius = height * np.tan(half_angle)
    theta = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    rim = np.column_stack(
        [
            radius * np.cos(theta),
            radius * np.sin(theta),
            np.full_like(theta, height),
        ]
    )
    vertices = np.vstack([a, a + rim @ R.T])
    index = np.arange(segments)
    faces = np.column_stack(
        [np.zeros(segments, int), 1 + index, 1 + (index + 1) % segments]
    )
    return vertices, faces


def _cylinder(
    start: np.ndarray,
    R: np.ndarray,
    radius: float,
    length: float,
    segments: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-side cylinder along ``R[:, 2]`` from ``start`` (no caps)."""
    theta = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    ring = np.column_stack(
        [radius * np.cos(theta), radius * np.sin(theta), np.zeros(segments)]
    )
    bottom = start + ring @ R.T
    top = bottom + length * R[:, 2]
    vertices = np.vstack([bottom, top])
    i = np.arange(segments)
    j = (i + 1) % segments
    faces = np.vstack(
        [
            np.column_stack([i, j, segments + j]),
            np.column_stack([i, segments + j, segments + i]),
        ]
    )
    return vertices, faces


def arrow_mesh(
    start: npt.ArrayLike,
    vector: npt.ArrayLike,
    radius: float = 0.006,
    head_length: float = 0.025,
    segments: int = 12,
) -> tuple[np.ndarray, np.ndarray]:
    """Arrow from ``start`` to ``start + vector``: a shaft and a cone head.

    When the arrow is shorter than twice the head, the head shrinks to
    half the arrow.

    Args:
        start: Tail [m], shape (3,).
        vector: Tail-to-tip vector [m], shape (3,), non-zero.
        radius: Shaft radius [m]; the head is twice as wide.
        head_length: Length of the head [m].
        segments: Facets around the axis.

    Returns:
        ``(vertices, faces)`` of the arrow, shapes (n, 3) [m] and (m, 3).

    Raises:
        InvalidInputError: Zero or malformed vector.
    """
    s = np.asarray(start, dtype=float).reshape(3)
    v = np.asarray(vector, dtype=float).reshape(-1)
    length = float(np.linalg.norm(v)) if v.shape == (3,) else 0.0
    if not length > 0.0 or not np.isfinite(length):
        raise InvalidInputError(
            "vector", vector, "expected a non-zero 3-vector"
        )
    R = frame_from_normal(v)
    head = min(head_length, 0.5 * length)
    shaft_vertices, shaft_faces = _cylinder(
        s, R, radius, length - head, segments
    )
    # The head is a cone pointing along v: apex at the tip, opening
    # backwards with base radius 2 * radius.
    tip = s + v
    head_vertices, head_faces = cone_mesh(
        tip, -v, np.arctan2(2.0 * radius, head), head, segments
    )
    vertices = np.vstack([shaft_vertices, head_vertices])
    faces = np.vstack([shaft_faces, head_faces + len(shaft_vertices)])
    return vertices, faces


def _fan(index: np.ndarray) -> np.ndarray:
    """Fan triangulation of a convex polygon given by vertex indices."""
    return np.column_stack(
        [np.full(len(index) - 2, index[0]), index[1:-1], index[2:]]
    )


def _polygon_vertices(vertices: npt.ArrayLike) -> np.ndarray:
    """Check and return a (k, 2) polygon, k >= 3."""
    V = np.asarray(vertices, dtype=float)
    if V.ndim != 2 or V.shape[1] != 2 or len(V) < 3:
        raise InvalidInputError(
            "vertices", vertices, "expected a polygon of shape (k >= 3, 2)"
        )
    return V


def prism_mesh(
    vertices: npt.ArrayLike, z_min: float, z_max: float
) -> tuple[np.ndarray, np.ndarray]:
    """Vertical prism over a convex polygon, as a closed triangle mesh.

    Args:
        vertices: Polygon vertices in order (CCW or CW) [m], shape (k, 2).
        z_min: Bottom height [m].
        z_max: Top height [m], greater than ``z_min``.

    Returns:
        ``(vertices, faces)``: shape (2k, 3) [m] (bottom ring then top
        ring) and (4k - 4, 3).

    Raises:
        InvalidInputError: Malformed polygon or empty height range.
    """
    V = _polygon_vertices(vertices)
    if not z_max > z_min:
        raise InvalidInputError(
            "z_max", z_max, f"must be greater than z_min = {z_min} [m]"
        )
    k = len(V)
    bottom = np.column_stack([V, np.full(k, z_min)])
    top = np.column_stack([V, np.full(k, z_max)])
    i = np.arange(k)
    j = (i + 1) % k
    sides = np.vstack(
        [np.column_stack([i, j, k + j]), np.column_stack([i, k + j, k + i])]
    )
    caps = np.vstack([_fan(i[::-1]), _fan(k + i)])
    return np.vstack([bottom, top]), np.vstack([sides, caps])


def prism_edges(
    vertices: npt.ArrayLike,
    z_min: float,
    z_max: float,
    verticals: int | None = None,
) -> np.ndarray:
    """Edges of a vertical prism over a polygon, as segment endpoints.

    Args:
        vertices: Polygon vertices in order [m], shape (k, 2).
        z_min: Bottom height [m].
        z_max: Top height [m].
        verticals: Draw about this many vertical edges (every
            ``k // verticals``-th); None draws all k. Polygons from the
            recursive projection have dozens of vertices, whose verticals
            would hide what is inside.

    Returns:
        Shape (2(2k + v), 3) [m] for v vertical edges: consecutive pairs of
        rows are segments.
    """
    V = _polygon_vertices(vertices)
    k = len(V)
    bottom = np.column_stack([V, np.full(k, z_min)])
    top = np.column_stack([V, np.full(k, z_max)])
    segments = []
    for ring in (bottom, top):
        segments.append(np.stack([ring, np.roll(ring, -1, axis=0)], axis=1))
    step = 1 if verticals is None else max(1, k // max(1, verticals))
    segments.append(np.stack([bottom, top], axis=1)[::step])
    return np.concatenate(segments).reshape(-1, 3)


def polyhedron_mesh(
    vertices: npt.ArrayLike, facets: Sequence[npt.ArrayLike]
) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh of a convex polyhedron from its facet polygons.

    Args:
        vertices: Vertices [m], shape (n, 3).
        facets: Per facet, its vertex indices in cyclic order (as
            returned by :meth:`robust_region.polyhedron.Polyhedron.facets`).
            Facets with fewer than three vertices are skipped.

    Returns:
        ``(vertices, faces)``: the vertices unchanged and a fan
        triangulation of each facet, shape (m, 3).
    """
    V = np.asarray(vertices, dtype=float).reshape(-1, 3)
    indices = [np.asarray(f, dtype=int).reshape(-1) for f in facets]
    triangles = [_fan(f) for f in indices if len(f) >= 3]
    faces = np.vstack(triangles) if triangles else np.zeros((0, 3), dtype=int)
    return V, faces


def polyhedron_edges(
    vertices: npt.ArrayLike, facets: Sequence[npt.ArrayLike]
) -> np.ndarray:
    """Edges of a polyhedron (each once) as segment endpoints.

    Args:
        vertices: Vertices [m], shape (n, 3).
        facets: Per facet, its vertex indices in cyclic order.

    Returns:
        Shape (2e, 3) [m]: consecutive pairs of rows are the e edges.
    """
    V = np.asarray(vertices, dtype=float).reshape(-1, 3)
    edges: set[tuple[int, int]] = set()
    for facet in facets:
        f = np.asarray(facet, dtype=int).reshape(-1).tolist()
        if len(f) < 2:
            continue
        for a, b in zip(f, f[1:] + f[:1]):
            if a != b:
                edges.add((min(a, b), max(a, b)))
    if not edges:
        return np.zeros((0, 3))
    pairs = np.array(sorted(edges))
    return V[pairs].reshape(-1, 3)


def simplify_mesh(
    vertices: npt.ArrayLike,
    faces: npt.ArrayLike,
    resolution: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Weld and optionally simplify a triangle mesh by vertex clustering.

    Vertices are grouped by the cell of a grid of side :math:`h` (the
    ``resolution``) they fall in, :math:`\lfloor v / h \rfloor`, and
    each group is replaced by its mean; triangles whose three vertices
    are not in three different groups disappear. Every vertex moves by at
    most :math:`\sqrt{3} h`. Without a resolution only identical
    vertices are merged (an STL file repeats each vertex in every
    triangle that uses it), which changes no triangle.

    Args:
        vertices: Vertices [m], shape (n, 3).
        faces: Vertex indices of each triangle, shape (m, 3).
        resolution: Grid cell :math:`h` [m], positive, or None to weld
            identical vertices only.

    Returns:
        ``(vertices, faces)``: float32 (n', 3) [m], every vertex used,
        and uint32 (m', 3) with m' <= m, the orientation of the kept
        triangles unchanged.

    Raises:
        InvalidInputError: Malformed arrays, indices out of range or a
            resolution that is not positive.
    """
    V = np.asarray(vertices, dtype=float)
    F = np.asarray(faces)
    if V.ndim != 2 or V.shape[1] != 3 or not np.all(np.isfinite(V)):
        raise InvalidInputError(
            "vertices", V.shape, "expected finite values of shape (n, 3)"
        )
    if (
        F.ndim != 2
        or F.shape[1] != 3
        or not np.issubdtype(F.dtype, np.integer)
    ):
        raise InvalidInputError(
            "faces", F.shape, "expected integers of shape (m, 3)"
        )
    if F.size and (F.min() < 0 or F.max() >= len(V)):
        raise InvalidInputError(
            "faces",
            (int(F.min()), int(F.max())),
            f"indices not in [0, {len(V)})",
        )
    if resolution is None:
        keys: np.ndarray = V
    else:
        if not (np.isfinite(resolution) and resolution > 0.0):
            raise InvalidInputError(
                "resolution", resolution, "must be positive [m] or None"
            )
        keys = np.floor(V / resolution).astype(np.int64)
    if len(V) == 0:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32)
    _, group = np.unique(keys, axis=0, return_inverse=True)
    group = group.reshape(-1)
    count = int(group.max()) + 1
    merged = np.zeros((count, 3))
    np.add.at(merged, group, V)
    merged /= np.bincount(group, minlength=count)[:, None]
    G = group[F]
    keep = (G[:, 0] != G[:, 1]) & (G[:, 1] != G[:, 2]) & (G[:, 0] != G[:, 2])
    G = G[keep]
    used, compact = np.unique(G, return_inverse=True)
    return (
        merged[used].astype(np.float32),
        compact.reshape(-1, 3).astype(np.uint32),
    )


def _obstacle(item: Any) -> Any:
    """An obstacle of :mod:`posegen.environment` from its dict (or itself)."""
    from .environment import Bar, Box, HalfSpace, obstacle_from_dict

    if isinstance(item, (HalfSpace, Box, Bar)):
        return item
    return obstacle_from_dict(item)


def clip_halfspaces(
    environment: Iterable[Any] = (),
    contacts: Sequence[Mapping[str, Any]] = (),
    *,
    vertical: npt.ArrayLike = (0.0, 0.0, 1.0),
) -> tuple[np.ndarray, np.ndarray]:
    r"""Half-spaces :math:`A x \le b` above the floor and the supports.

    The CoM region drawn with a posture is cut by these half-spaces so
    that it does not extend under the ground the robot stands on: each
    ``"plane"`` obstacle of the environment keeps its free side
    :math:`n \cdot x \ge n \cdot p`, and the horizontal plane through the
    lowest contact point (along ``vertical``) keeps what is above it.

    Args:
        environment: Obstacle objects of a posture-v1 document (or
            :mod:`posegen.environment` obstacles, or an ``Environment``).
        contacts: The ``"contacts"`` list of a posture-v1 document.
        vertical: Upward direction (minus gravity's) [-], non-zero.

    Returns:
        ``(A, b)``: unit rows, shape (m, 3), and offsets [m], shape (m,);
        m = 0 when there is neither a plane nor a contact point.

    Raises:
        InvalidInputError: A malformed obstacle, point or vertical.
    """
    from .environment import HalfSpace

    up = _unit(vertical, "vertical")
    rows: list[np.ndarray] = []
    offsets: list[float] = []
    for item in environment:
        obstacle = _obstacle(item)
        if isinstance(obstacle, HalfSpace):
            rows.append(-obstacle.normal)
            offsets.append(-float(obstacle.normal @ obstacle.point))
    points = [
        _vector_field(point, "world", f"contacts[{i}].points[{j}]")
        for i, contact in enumerate(contacts)
        for j, point in enumerate(contact.get("points", []))
    ]
    if points:
        rows.append(-up)
        offsets.append(-min(float(up @ p) for p in points))
    if not rows:
        return np.zeros((0, 3)), np.zeros(0)
    return np.vstack(rows), np.asarray(offsets, dtype=float)


# ---------------------------------------------------------------------------
# Sequences: the timeline of an animation (pure).


class Keyframe(NamedTuple):
    r"""A keyframe of the animation of a posture sequence.

    The robot is in configuration

    .. math::

        q = \operatorname{interpolate}(q_k, q_{k+1}, u)

    at frame ``frame`` (time ``frame / fps`` [s]), with ``k = posture`` and
    ``u = fraction``; ``u = 0`` is posture :math:`q_k` itself.

    Attributes:
        frame: Frame index, from 0.
        posture: Index :math:`k` of the posture held or being left.
        fraction: Interpolation parameter :math:`u` in [0, 1) towards
            posture :math:`k + 1`.
    """

    frame: int
    posture: int
    fraction: float


def _positive_int(value: Any, field: str) -> int:
    """``value`` as an integer >= 1, or :class:`InvalidInputError`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InvalidInputError(field, value, "expected an integer >= 1")
    if value < 1:
        raise InvalidInputError(field, value, "expected an integer >= 1")
    return int(value)


def sequence_keyframes(
    count: int,
    *,
    frames_per_posture: int = FRAMES_PER_POSTURE,
    transition_frames: int = TRANSITION_FRAMES,
) -> list[Keyframe]:
    r"""Keyframes of an animation that holds and blends ``count`` postures.

    Posture :math:`k` is held from frame :math:`s_k = k (H + T)` to
    :math:`s_k + H` (two keyframes, the viewer keeps the pose constant in
    between), then blended into posture :math:`k + 1` with one keyframe
    per frame, at :math:`u = j / T` for :math:`j = 1, \ldots, T - 1`. The
    animation lasts :math:`N H + (N - 1) T` frames and has

    .. math::

        2 N + (N - 1) (T - 1)

    keyframes for :math:`N` postures, :math:`H` hold frames and
    :math:`T` transition frames.

    Args:
        count: Number of postures :math:`N` (>= 1).
        frames_per_posture: Frames :math:`H` each posture is held (>= 1).
        transition_frames: Frames :math:`T` of each transition (>= 1).

    Returns:
        The keyframes, by increasing frame.

    Raises:
        InvalidInputError: A count below one, or non-integer counts.
    """
    count = _positive_int(count, "count")
    hold = _positive_int(frames_per_posture, "frames_per_posture")
    transition = _positive_int(transition_frames, "transition_frames")
    keyframes = []
    for k in range(count):
        start = k * (hold + transition)
        keyframes.append(Keyframe(start, k, 0.0))
        keyframes.append(Keyframe(start + hold, k, 0.0))
        if k + 1 < count:
            keyframes.extend(
                Keyframe(start + hold + j, k, j / transition)
                for j in range(1, transition)
            )
    return keyframes


# ---------------------------------------------------------------------------
# Back ends: in-process recording, live server.


class _ReplySocket:
    """Stands in for the server's ZeroMQ reply socket (keeps the reply)."""

    def __init__(self) -> None:
        self.reply = b""

    def send(self, data: bytes) -> None:
        """Store ``data`` as the reply to the last request."""
        self.reply = data


class _RecordingWindow:
    """In-process stand-in for :class:`meshcat.visualizer.ViewerWindow`.

    It feeds every command to meshcat's own server request handler
    (:meth:`ZMQWebSocketBridge.handle_zmq`, called on this duck-typed
    object), which maintains the scene tree and renders the static HTML
    exactly as a real server would, without a process, socket or port.
    """

    web_url = ""

    def __init__(self) -> None:
        self.tree = SceneTree()
        self.zmq_socket = _ReplySocket()

    def forward_to_websockets(self, frames: Any) -> None:
        """No browser is connected: nothing to forward."""

    def _request(self, frames: list[bytes]) -> bytes:
        ZMQWebSocketBridge.handle_zmq(self, frames)  # type: ignore[arg-type]
        return self.zmq_socket.reply

    def send(self, command: Any) -> None:
        """Apply one MeshCat command to the scene tree."""
        data = command.lower()
        reply = self._request(
            [
                data["type"].encode("utf-8"),
                data["path"].encode("utf-8"),
                umsgpack.packb(data),
            ]
        )
        if reply != b"ok":
            raise ViewerError(f"meshcat rejected a command: {reply!r}")

    def get_scene(self) -> str:
        """Self-contained HTML of the scene."""
        return self._request([b"get_scene"]).decode("utf-8")

    def get_image(self) -> Any:
        """Offline scenes cannot be rendered in-process."""
        raise ViewerError(
            "get_image() needs a live viewer with a connected browser; "
            "use SceneViewer(live=True)"
        )

    def close(self) -> None:
        """Nothing to release."""


def _serve() -> None:
    """Entry point of the live server process (loopback only).

    Runs meshcat's :class:`ZMQWebSocketBridge` with its web server's
    ``listen`` bound to the host given as first argument (meshcat 0.3.2
    calls ``app.listen(port)``, which listens on every interface), prints
    ``zmq_url=`` and ``web_url=`` lines like ``meshcat-server`` does, and
    exits when its parent process dies, so that it can never be orphaned.

    With a second argument, the path of an overlay file written by the
    client (``{"title", "html"}``), meshcat's page gets the scene's legend
    panel, which reads that file from ``/posegen/overlay.json``.
    """
    import tornado.ioloop
    import tornado.web
    from meshcat.servers.zmqserver import (
        VIEWER_HTML,
        VIEWER_ROOT,
        StaticFileHandlerNoCache,
        WebSocketHandler,
    )

    host = sys.argv[1] if len(sys.argv) > 1 else LOOPBACK
    overlay = Path(sys.argv[2]) if len(sys.argv) > 2 else None
    parent = os.getppid()

    class IndexHandler(tornado.web.RequestHandler):
        """meshcat's page with the legend panel added."""

        def get(self) -> None:
            page = (Path(VIEWER_ROOT) / VIEWER_HTML).read_text("utf-8")
            self.set_header("Cache-Control", "no-store")
            self.write(page.replace("</body>", _live_overlay() + "</body>", 1))

    def _live_overlay() -> str:
        """The overlay markup, the panel filled as the file says now."""
        title, html = "", ""
        if overlay is not None:
            try:
                data = json.loads(overlay.read_text("utf-8"))
                title, html = str(data["title"]), str(data["html"])
            except (OSError, ValueError, KeyError, TypeError):
                pass
        head = (
            f"<script>document.title = {_json_script(title)};</script>\n"
            if title
            else ""
        )
        return head + _LIVE_OVERLAY.replace(
            '<div id="posegen-legend" hidden></div>',
            f'<div id="posegen-legend"{"" if html else " hidden"}>'
            f"{html}</div>",
            1,
        )

    class OverlayHandler(tornado.web.RequestHandler):
        """The client's overlay file (404 until it is written)."""

        def get(self) -> None:
            assert overlay is not None
            try:
                text = overlay.read_text("utf-8")
            except OSError:
                raise tornado.web.HTTPError(404) from None
            self.set_header("Content-Type", "application/json")
            self.set_header("Cache-Control", "no-store")
            self.write(text)

    class LoopbackBridge(ZMQWebSocketBridge):
        """meshcat's bridge whose web server listens on ``self.host``."""

        def make_app(self) -> Any:
            if overlay is None:
                app = super().make_app()
            else:  # meshcat 0.3's two routes, after ours
                app = tornado.web.Application(
                    [
                        (r"/static/(?:index\.html)?", IndexHandler),
                        (r"/posegen/overlay\.json", OverlayHandler),
                        (
                            r"/static/(.*)",
                            StaticFileHandlerNoCache,
                            {
                                "path": VIEWER_ROOT,
                                "default_filename": VIEWER_HTML,
                            },
                        ),
                        (r"/", WebSocketHandler, {"bridge": self}),
                    ]
                )
            listen = app.listen

            def bound_listen(port: int, **kwargs: Any) -> Any:
                kwargs.pop("address", None)
                return listen(port, address=self.host, **kwargs)

            app.listen = bound_listen
            return app

    bridge = LoopbackBridge(host=host)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)

    def check_parent() -> None:
        if os.getppid() != parent:
            bridge.ioloop.stop()

    tornado.ioloop.PeriodicCallback(check_parent, 500).start()
    with contextlib.suppress(KeyboardInterrupt):
        bridge.run()


def _read_line(stream: Any, deadline: float) -> str:
    """One line of the server's stdout, or ``""`` at the deadline."""
    fd = stream.fileno()
    data = b""
    while not data.endswith(b"\n"):
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return ""
        ready, _, _ = select.select([fd], [], [], remaining)
        if not ready:
            return ""
        chunk = os.read(fd, 1)
        if not chunk:
            break
        data += chunk
    return data.decode("utf-8").strip()


class _LiveServer:
    """A MeshCat server process bound to the loopback interface.

    Attributes:
        process: The server process.
        zmq_url: ZeroMQ address of the server (``tcp://127.0.0.1:...``).
        web_url: URL of the web viewer (``http://127.0.0.1:.../static/``).
    """

    def __init__(
        self, host: str = LOOPBACK, timeout: float = SERVER_STARTUP_TIMEOUT
    ) -> None:
        self._stderr = tempfile.TemporaryFile()
        self._folder = tempfile.mkdtemp(prefix="posegen-live-")
        self.overlay = Path(self._folder) / "overlay.json"
        code = "from posegen.visualization import _serve; _serve()"
        self.process = subprocess.Popen(
            [sys.executable, "-u", "-c", code, host, str(self.overlay)],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            start_new_session=True,
        )
        atexit.register(self.stop)
        deadline = time.monotonic() + timeout
        urls: dict[str, str] = {}
        while len(urls) < 2:
            line = _read_line(self.process.stdout, deadline)
            if not line:
                error = self._error_output()
                self.stop()
                raise ViewerError(
                    "the meshcat server did not start within "
                    f"{timeout:.0f} s: {error or 'no output'}"
                )
            key, _, value = line.partition("=")
            if key in ("zmq_url", "web_url"):
                urls[key] = value
        self.zmq_url = urls["zmq_url"]
        self.web_url = urls["web_url"]
        logger.info("meshcat server pid %d at %s", self.pid, self.web_url)

    @property
    def pid(self) -> int:
        """Process id of the server."""
        return int(self.process.pid)

    def _error_output(self) -> str:
        self._stderr.seek(0)
        return self._stderr.read().decode("utf-8", "replace").strip()[-2000:]

    def stop(self) -> None:
        """Terminate the server (kill it if it does not exit in time)."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(SERVER_STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
            logger.info("meshcat server pid %d stopped", self.pid)
        if self.process.stdout is not None:
            self.process.stdout.close()
        self._stderr.close()
        shutil.rmtree(self._folder, ignore_errors=True)
        atexit.unregister(self.stop)

    def publish(self, title: str, html: str) -> None:
        """Write the overlay the page's legend panel shows (atomically)."""
        from robust_region.files import write_json

        write_json(self.overlay, {"title": title, "html": html})


def _live_window(server: _LiveServer) -> Any:
    """A meshcat client window connected to ``server``."""
    from meshcat.visualizer import ViewerWindow

    # ViewerWindow prints the URL on stdout; we log it instead.
    with contextlib.redirect_stdout(io.StringIO()):
        window = ViewerWindow(
            zmq_url=server.zmq_url, start_server=False, server_args=[]
        )
    import zmq

    window.zmq_socket.setsockopt(zmq.RCVTIMEO, REQUEST_TIMEOUT_MS)
    window.zmq_socket.setsockopt(zmq.LINGER, 0)
    return window


# ---------------------------------------------------------------------------
# Scenes.


def _hex_color(rgba: Sequence[float] | np.ndarray) -> int:
    """``0xRRGGBB`` of an RGBA colour in [0, 1]."""
    r, g, b = (
        int(round(255 * min(max(float(c), 0.0), 1.0))) for c in rgba[:3]
    )
    return (r << 16) | (g << 8) | b


def _css_color(color: int) -> str:
    """``#rrggbb`` of a ``0xRRGGBB`` colour."""
    return f"#{color:06x}"


class _OrderedMesh(mg.Mesh):  # type: ignore[misc]
    """A mesh with a three.js ``renderOrder`` (higher: drawn later)."""

    def __init__(self, geometry: Any, material: Any, order: int) -> None:
        super().__init__(geometry, material)
        self.order = int(order)

    def lower(self) -> dict[str, Any]:
        """The Object JSON with the render order."""
        data: dict[str, Any] = super().lower()
        data["object"]["renderOrder"] = self.order
        return data


def _mesh(
    vertices: np.ndarray,
    faces: np.ndarray,
    color: int,
    opacity: float = 1.0,
    order: int = 0,
    **properties: Any,
) -> mg.Mesh:
    """A Lambert-shaded triangle mesh (extra three.js material fields).

    ``order`` is three.js' ``renderOrder``: among the translucent objects,
    a higher one is drawn later, over the others when it does not test
    depth.
    """
    material = mg.MeshLambertMaterial(
        color=color, opacity=opacity, transparent=opacity < 1.0, **properties
    )
    geometry = mg.TriangularMeshGeometry(
        vertices, np.asarray(faces, dtype=np.uint32)
    )
    if order:
        return _OrderedMesh(geometry, material, order)
    return mg.Mesh(geometry, material)


def _segments(
    points: np.ndarray,
    color: int,
    linewidth: float = 2.0,
    opacity: float = 1.0,
) -> Any:
    return mg.LineSegments(
        mg.PointsGeometry(np.asarray(points, dtype=np.float32).T),
        mg.LineBasicMaterial(
            color=color,
            linewidth=linewidth,
            opacity=opacity,
            transparent=opacity < 1.0,
        ),
    )


def _vector_field(data: Mapping[str, Any], key: str, where: str) -> np.ndarray:
    """A 3-vector of a posture document, or :class:`InvalidInputError`."""
    if key not in data:
        raise InvalidInputError(where, dict(data), f"missing key {key!r}")
    value = np.asarray(data[key], dtype=float).reshape(-1)
    if value.shape != (3,) or not np.all(np.isfinite(value)):
        raise InvalidInputError(
            f"{where}.{key}", data[key], "expected 3 finite numbers"
        )
    return value


def _dimension(region: Any) -> int:
    """``dimension`` of a region dict or object (0 if absent)."""
    if isinstance(region, Mapping):
        return int(region.get("dimension", 0))
    return int(getattr(region, "dimension", 0))


def _region_set(data: Any, dimension: int) -> Polyhedron:
    """An inner/outer set of a region (dict or object) as a Polyhedron."""
    from robust_region.polyhedron import Polyhedron

    get = data.get if isinstance(data, Mapping) else data.__getattribute__
    try:
        vertices = np.asarray(get("vertices"), dtype=float)
        A = np.asarray(get("A"), dtype=float)
        b = np.asarray(get("b"), dtype=float)
    except (AttributeError, KeyError, TypeError, ValueError) as exn:
        raise InvalidInputError(
            "region", data, f"expected vertices, A and b ({exn})"
        ) from exn
    if vertices.ndim != 2 or vertices.shape[1] != dimension:
        raise InvalidInputError(
            "region.vertices", vertices, f"expected shape (n, {dimension})"
        )
    return Polyhedron(A, b, vertices)


def _clipped(
    polyhedron: Polyhedron, A: np.ndarray, b: np.ndarray
) -> Polyhedron | None:
    """``polyhedron`` cut by :math:`A x \\le b`; None when nothing is left.

    Returns the polyhedron itself when no vertex violates a row.
    """
    from robust_region.exceptions import EmptyRegionError, GeometryError
    from robust_region.polyhedron import polyhedron_from_halfspaces

    if len(A) == 0 or np.all(polyhedron.vertices @ A.T <= b + 1e-9):
        return polyhedron
    try:
        return polyhedron_from_halfspaces(
            np.vstack([polyhedron.A, A]), np.concatenate([polyhedron.b, b])
        )
    except (EmptyRegionError, GeometryError) as exn:
        logger.info("the clipped region is empty (%s)", exn)
        return None


# -- meshes ------------------------------------------------------------------

#: Prefix of the strings that stand for a stored array in the commands of
#: a static page (resolved by the page's script, see :func:`_page`).
_BLOB_PREFIX = "posegen-blob:"

#: Mesh arrays by (file, scale, resolution): both robots of a scene, and
#: every scene of a process, read and simplify each file once.
_MESH_CACHE: dict[
    tuple[str, tuple[float, ...], float | None], tuple[np.ndarray, np.ndarray]
] = {}


def _read_binary_stl(path: str) -> np.ndarray | None:
    """Triangle soup of a binary STL file, (3m, 3) [file units], or None.

    None for any other file (ASCII STL, another format, unreadable): the
    caller then takes the triangles from the loaded coal geometry.
    """
    try:
        data = Path(path).read_bytes()
    except OSError:
        return None
    if len(data) < 84:
        return None
    count = int(np.frombuffer(data, "<u4", 1, 80)[0])
    if len(data) != 84 + 50 * count:
        return None
    record = np.dtype(
        [("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("flags", "<u2")]
    )
    triangles = np.frombuffer(data, record, count, 84)["vertices"]
    return triangles.reshape(-1, 3).astype(float)


def _geometry_arrays(
    geometry_object: pin.GeometryObject, resolution: float | None
) -> tuple[np.ndarray, np.ndarray] | None:
    """Mesh of a geometry object in its file's frame, unscaled (cached).

    MeshcatVisualizer puts the geometry's ``meshScale`` in the node's
    transform, so the mesh is sent unscaled, as the file has it. A binary
    STL file is read directly; any other mesh (COLLADA, OBJ...) comes
    from the coal geometry Pinocchio loaded, whose vertices are scaled
    (and brought to z-up, see :mod:`robots.collada`): they are divided by
    the scale.

    Returns:
        ``(vertices, faces)`` from :func:`simplify_mesh`, or None when the
        object has no triangle mesh.
    """
    scale = tuple(float(s) for s in np.asarray(geometry_object.meshScale))
    key = (str(geometry_object.meshPath), scale, resolution)
    if key in _MESH_CACHE:
        return _MESH_CACHE[key]
    soup = None
    if key[0].lower().endswith(".stl"):
        soup = _read_binary_stl(key[0])
    if soup is not None:
        vertices, faces = soup, np.arange(len(soup)).reshape(-1, 3)
    else:
        geometry = geometry_object.geometry
        if not (hasattr(geometry, "tri_indices") and geometry.num_tris > 0):
            return None
        divisor = np.where(np.asarray(scale) == 0.0, 1.0, scale)
        vertices = np.asarray(geometry.vertices(), dtype=float) / divisor
        faces = np.array(
            [
                [int(t[0]), int(t[1]), int(t[2])]
                for t in map(geometry.tri_indices, range(geometry.num_tris))
            ]
        )
    result = simplify_mesh(vertices, faces, resolution)
    _MESH_CACHE[key] = result
    return result


class _CompactMesh(mg.Geometry):  # type: ignore[misc]
    """An indexed triangle mesh whose arrays may live in a shared store.

    With a store (offline scenes), each array is stored once, as base64
    under a key made of its type and SHA-1, and the command carries the
    string ``posegen-blob:<key>`` in its place; the static page's script
    puts the array back before the viewer reads the command (see
    :func:`_page`). Without one (live scenes) the arrays are inline, as
    meshcat's :class:`~meshcat.geometry.TriangularMeshGeometry` sends
    them.
    """

    def __init__(
        self,
        vertices: np.ndarray,
        faces: np.ndarray,
        store: dict[str, str] | None,
    ) -> None:
        super().__init__()
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float32)
        self.faces = np.ascontiguousarray(faces, dtype=np.uint32)
        self.store = store

    def _attribute(self, array: np.ndarray, item_size: int) -> dict[str, Any]:
        kind = {
            np.dtype(np.float32): ("Float32Array", 0x17),
            np.dtype(np.uint16): ("Uint16Array", 0x13),
            np.dtype(np.uint32): ("Uint32Array", 0x16),
        }[array.dtype]
        data = array.tobytes()
        value: Any
        if self.store is None:
            value = umsgpack.Ext(kind[1], data)
        else:
            key = f"{kind[0]}-{hashlib.sha1(data).hexdigest()}"
            if key not in self.store:
                self.store[key] = base64.b64encode(data).decode("ascii")
            value = _BLOB_PREFIX + key
        return {
            "itemSize": item_size,
            "type": kind[0],
            "array": value,
            "normalized": False,
        }

    def lower(self, object_data: Any) -> dict[str, Any]:
        """three.js BufferGeometry JSON of the mesh."""
        faces = self.faces.reshape(-1)
        # 16-bit indices halve the index array; the page's script builds
        # them, meshcat's own decoder (live scenes) only knows 32 bits.
        if self.store is not None and len(self.vertices) <= 0xFFFF:
            faces = faces.astype(np.uint16)
        return {
            "uuid": self.uuid,
            "type": "BufferGeometry",
            "data": {
                "attributes": {
                    "position": self._attribute(self.vertices.reshape(-1), 3)
                },
                "index": self._attribute(faces, 1),
            },
        }


class _RobotVisualizer(MeshcatVisualizer):  # type: ignore[misc]
    """Pinocchio's MeshcatVisualizer sending compact, shared meshes.

    Only the loading of mesh files changes (Pinocchio 3 and 4 call
    :meth:`loadMeshFromFile` from :meth:`loadViewerGeometryObject` for
    every geometry with a mesh file): the mesh becomes a
    :class:`_CompactMesh` with a flat-shaded Phong material of the
    requested colour (an STL file has one normal per triangle; flat
    shading of the welded mesh looks the same). Primitives and node
    placements are Pinocchio's.
    """

    def __init__(
        self,
        model: pin.Model,
        geometry_model: pin.GeometryModel,
        *,
        resolution: float | None,
        store: dict[str, str] | None,
    ) -> None:
        super().__init__(model, None, geometry_model)
        self._resolution = resolution
        self._store = store
        self._color: Sequence[float] | None = None

    def loadViewerGeometryObject(  # noqa: N802 (Pinocchio's name)
        self,
        geometry_object: pin.GeometryObject,
        geometry_type: pin.GeometryType,
        color: Sequence[float] | None = None,
    ) -> None:
        """Load one geometry, remembering its colour for the mesh."""
        self._color = color
        super().loadViewerGeometryObject(geometry_object, geometry_type, color)

    def loadMeshFromFile(  # noqa: N802 (Pinocchio's name)
        self, geometry_object: pin.GeometryObject
    ) -> Any:
        """A compact mesh object, or Pinocchio's loader for other files."""
        arrays = _geometry_arrays(geometry_object, self._resolution)
        if arrays is None:
            return super().loadMeshFromFile(geometry_object)
        rgba = (
            np.asarray(geometry_object.meshColor, dtype=float)
            if self._color is None
            else np.asarray(self._color, dtype=float)
        )
        material = mg.MeshPhongMaterial(
            color=_hex_color(rgba),
            opacity=float(rgba[3]),
            flatShading=True,
        )
        return mg.Mesh(_CompactMesh(*arrays, self._store), material)


# -- text --------------------------------------------------------------------


class _SpriteMaterial(mg.GenericMaterial):  # type: ignore[misc]
    _type = "SpriteMaterial"


class _Sprite(mg.Object):  # type: ignore[misc]
    """A three.js Sprite: a textured rectangle that always faces the camera.

    Its size is in world units [m], set by the object's matrix (a sprite
    ignores its geometry; none is sent).
    """

    _type = "Sprite"

    def __init__(self, material: Any, width: float, height: float) -> None:
        super().__init__(mg.Box([width, height, 0.0]), material)
        self.size = (float(width), float(height))

    def lower(self) -> dict[str, Any]:
        """The Object JSON without a geometry, scaled to its size."""
        data: dict[str, Any] = super().lower()
        data["geometries"] = []
        data["object"].pop("geometry")
        data["object"]["matrix"] = (
            np.diag([self.size[0], self.size[1], 1.0, 1.0])
            .reshape(-1)
            .tolist()
        )
        data["object"]["renderOrder"] = 10
        return data


def _text_sprite(
    text: str,
    height: float,
    background: int = 0x282828,
    foreground: str = "white",
) -> _Sprite:
    """A label: ``text`` on a rounded box, drawn over everything.

    Args:
        text: The label.
        height: Height of the box [m]; the width follows the text.
        background: Box colour ``0xRRGGBB`` (drawn at 85 % opacity).
        foreground: Text colour (a Pillow colour name or ``#rrggbb``).

    Returns:
        The sprite, with a PNG texture.
    """
    # Pillow comes with matplotlib, a dependency of the project.
    from PIL import Image, ImageDraw, ImageFont

    font = ImageFont.load_default(size=48)
    left, top, right, bottom = ImageDraw.Draw(
        Image.new("RGBA", (1, 1))
    ).textbbox((0, 0), text, font=font)
    margin = 14
    size = (int(right - left) + 2 * margin, int(bottom - top) + 2 * margin)
    image = Image.new("RGBA", size, (0, 0, 0, 0))
    draw = ImageDraw.Draw(image)
    r, g, b = (
        (background >> 16) & 255,
        (background >> 8) & 255,
        background & 255,
    )
    draw.rounded_rectangle(
        (0, 0, size[0] - 1, size[1] - 1), radius=12, fill=(r, g, b, 217)
    )
    draw.text((margin - left, margin - top), text, font=font, fill=foreground)
    buffer = io.BytesIO()
    image.save(buffer, format="PNG")
    texture = mg.ImageTexture(image=mg.PngImage(buffer.getvalue()))
    material = _SpriteMaterial(
        map=texture, transparent=True, depthTest=False, depthWrite=False
    )
    return _Sprite(material, height * size[0] / size[1], height)


class _SetAnimationAt(SetAnimation):
    """meshcat's ``set_animation`` command, stored at ``holder``.

    meshcat's :class:`~meshcat.commands.SetAnimation` is always stored at
    the root of the server's scene tree, which is replayed first, before
    the meshes that the animation's clips bind to.
    """

    __slots__ = ["holder"]

    def __init__(
        self, animation: Animation, holder: str, play: bool, repetitions: int
    ) -> None:
        super().__init__(animation, play=play, repetitions=repetitions)
        self.holder = holder

    def lower(self) -> dict[str, Any]:
        """The command as meshcat's, with the holder's path."""
        data: dict[str, Any] = super().lower()
        data["path"] = self.holder
        return data


def _scale_correction(scale: npt.ArrayLike) -> np.ndarray:
    r"""Rotation that the viewer adds to a mesh scaled by ``scale``.

    MeshcatVisualizer sets the matrix :math:`[R \operatorname{diag}(s),
    p]` and three.js decomposes it (``Matrix4.decompose``) into a
    position, a quaternion and the scale :math:`(\pm|s_x|, |s_y|,
    |s_z|)`, the x scale taking the sign of the determinant. The
    quaternion is then that of :math:`R C` with this diagonal rotation
    :math:`C`, not that of :math:`R` when a mesh is mirrored (talos' right
    limbs have :math:`s = (1, -1, 1)`, hence :math:`C = \operatorname{diag}
    (-1, -1, 1)`).

    Args:
        scale: Mesh scale :math:`s`, shape (3,), no zero.

    Returns:
        :math:`C`, shape (3, 3), diagonal with entries in {-1, 1}.
    """
    signs = np.sign(np.asarray(scale, dtype=float).reshape(3))
    signs[signs == 0.0] = 1.0
    if np.prod(signs) < 0.0:
        signs[0] = -signs[0]
    return np.diag(signs)


def _configurations(
    configurations: Sequence[npt.ArrayLike], robot: RobotModel
) -> list[np.ndarray]:
    """Check the configurations of a sequence (sizes, finite, unit quats).

    Raises:
        InvalidInputError: An empty sequence or a malformed configuration.
    """
    if isinstance(configurations, np.ndarray) and configurations.ndim == 1:
        # A single configuration: its numbers are not postures.
        raise InvalidInputError(
            "configurations",
            configurations,
            "expected a sequence of configurations, got one",
        )
    checked = [np.asarray(q, dtype=float).reshape(-1) for q in configurations]
    if not checked:
        raise InvalidInputError(
            "configurations", configurations, "expected at least one"
        )
    nq = robot.model.nq
    for i, q in enumerate(checked):
        field = f"configurations[{i}]"
        if q.shape != (nq,):
            raise InvalidInputError(
                field, q, f"expected {nq} values for {robot.name}"
            )
        if not np.all(np.isfinite(q)):
            raise InvalidInputError(field, q, "expected finite values")
        if not pin.isNormalized(robot.model, q, NORMALIZATION_TOLERANCE):
            raise InvalidInputError(
                field, q, "its quaternions do not have unit norm"
            )
    return checked


def _robot_clips(
    visualizer: MeshcatVisualizer,
    robot: RobotModel,
    configurations: Sequence[np.ndarray],
    keyframes: Sequence[Keyframe],
    fps: float,
) -> dict[Any, AnimationClip]:
    """Position and quaternion tracks of every geometry node drawn.

    At each keyframe the configuration is interpolated on the
    configuration manifold (:func:`pinocchio.interpolate`, which moves a
    free flyer along an SE(3) geodesic), and each geometry's placement is
    the one MeshcatVisualizer would display (see
    :func:`_scale_correction` for mirrored meshes).

    Args:
        visualizer: The visualizer that loaded the meshes (node paths;
            its ``visual_model`` is the geometry drawn, visual or
            collision).
        robot: The robot model.
        configurations: Postures :math:`q_k`, checked.
        keyframes: Timeline from :func:`sequence_keyframes`.
        fps: Frame rate [frames / s].

    Returns:
        An animation clip per node path.
    """
    model = robot.model
    data = model.createData()
    geometries = list(visualizer.visual_model.geometryObjects)
    corrections = [_scale_correction(g.meshScale) for g in geometries]
    # MeshcatVisualizer shifts planes and half-spaces by d n.
    shifts = [
        float(g.geometry.d) * np.asarray(g.geometry.n, dtype=float)
        if type(g.geometry).__name__ in ("Plane", "Halfspace")
        else np.zeros(3)
        for g in geometries
    ]
    clips = {}
    paths = []
    for g in geometries:
        node = visualizer.getViewerNodeName(g, pin.GeometryType.VISUAL)
        path = visualizer.viewer[node].path
        paths.append(path)
        clips[path] = AnimationClip(fps=fps, name=g.name)
    previous: list[np.ndarray | None] = [None] * len(geometries)
    for frame, k, u in keyframes:
        q = configurations[k]
        if u > 0.0:
            q = pin.interpolate(model, q, configurations[k + 1], u)
        pin.forwardKinematics(model, data, q)
        for i, g in enumerate(geometries):
            placement = data.oMi[g.parentJoint] * g.placement
            rotation = placement.rotation
            position = placement.translation + rotation @ shifts[i]
            quaternion = pin.Quaternion(rotation @ corrections[i]).coeffs()
            # q and -q are the same rotation: keep the track continuous.
            last = previous[i]
            if last is not None and float(quaternion @ last) < 0.0:
                quaternion = -quaternion
            previous[i] = quaternion
            clip = clips[paths[i]]
            clip.set_property(frame, "position", "vector3", position.tolist())
            clip.set_property(
                frame, "quaternion", "quaternion", quaternion.tolist()
            )
    return clips


class SceneViewer:
    """A MeshCat scene of postures and CoM regions, offline or live.

    Use it as a context manager, or call :meth:`close`: a live viewer's
    server process is stopped there.

    Attributes:
        live: Whether a server process backs the scene.
        visualizer: The root :class:`meshcat.Visualizer` (``/meshcat``).
        title: Title of the static page (its ``<title>`` and heading).
        show_legend: Whether the page (static or live) shows the title and
            legend.
        meshes: Which meshes draw the robots.
        mesh_resolution: Cell of the mesh simplification [m], or None.
        postures: Names of the postures and sequences drawn, in order.
    """

    def __init__(
        self,
        robot: RobotModel | None = None,
        *,
        live: bool = False,
        host: str = LOOPBACK,
        startup_timeout: float = SERVER_STARTUP_TIMEOUT,
        meshes: MeshKind = "visual",
        mesh_resolution: float | None = MESH_RESOLUTION,
        title: str | None = None,
        legend: bool = True,
    ) -> None:
        """Create an empty scene.

        Args:
            robot: Model drawn for every posture; if None, each posture's
                ``"robot"`` name is loaded with :func:`robots.load_robot`.
            live: Start a MeshCat server (on ``host``) for a browser.
            host: Address the live server binds to. Only loopback
                addresses are accepted.
            startup_timeout: Seconds to wait for the server to start.
            meshes: ``"visual"`` draws the robots' visual meshes,
                ``"collision"`` their collision meshes (talos: 0.8 MB of
                STL files instead of 5.1 MB; coarser, but the shape the
                collision checks see).
            mesh_resolution: Cell of the vertex clustering that
                simplifies every mesh [m] (:func:`simplify_mesh`); None
                sends the meshes as they are (welded only).
            title: Title of the static page; defaults to "posegen
                viewer".
            legend: Put the title and the legend over the page (the
                static page, or the live server's); False leaves the page
                to the scene alone.

        Raises:
            InvalidInputError: A non-loopback ``host``, an unknown mesh
                kind or a resolution that is not positive.
            ViewerError: The server did not start.
        """
        if not (host.startswith("127.") or host == "::1"):
            raise InvalidInputError(
                "host", host, "the viewer only binds to loopback addresses"
            )
        if meshes not in ("visual", "collision"):
            raise InvalidInputError(
                "meshes", meshes, "expected 'visual' or 'collision'"
            )
        if mesh_resolution is not None and not (
            np.isfinite(mesh_resolution) and mesh_resolution > 0.0
        ):
            raise InvalidInputError(
                "mesh_resolution",
                mesh_resolution,
                "must be positive [m] or None",
            )
        self.live = live
        self.meshes: MeshKind = meshes
        self.mesh_resolution = mesh_resolution
        self.title = title if title is not None else "posegen viewer"
        self.show_legend = legend
        self._robots: dict[str, RobotModel] = {}
        if robot is not None:
            self._robots[robot.name] = robot
        self._default_robot = robot
        self._server: _LiveServer | None = None
        self._closed = False
        if live:
            self._server = _LiveServer(host, startup_timeout)
            try:
                window = _live_window(self._server)
            except Exception as exn:
                self._server.stop()
                raise ViewerError(f"cannot connect to meshcat: {exn}") from exn
        else:
            window = _RecordingWindow()
        self._window = window
        self.visualizer = meshcat.Visualizer(window=window)
        # Legend (key -> (CSS colour, swatch, text)): over the static
        # page, or published to the live page as entries are added.
        self._legend: dict[str, tuple[str, str, str]] = {}
        self._publish()
        self.postures: list[str] = []
        # Mesh arrays of the static page, each once (base64 by key); the
        # live viewer gets them inline.
        self._store: dict[str, str] | None = None if live else {}
        # (clipped, whole) scene paths of the regions cut by the floor.
        self._region_toggles: list[tuple[str, str]] = []
        # The clips of every sequence, sent as one animation: meshcat's
        # viewer plays only the last ``set_animation`` it received.
        self._animation = Animation()

    # -- life cycle ---------------------------------------------------------

    def __enter__(self) -> SceneViewer:
        """Return the viewer itself."""
        return self

    def __exit__(self, *exc_info: object) -> None:
        """Close the viewer (stop the live server)."""
        self.close()

    def close(self) -> None:
        """Release the client socket and stop the live server, if any.

        Idempotent.
        """
        if self._closed:
            return
        self._closed = True
        socket = getattr(self._window, "zmq_socket", None)
        if self.live and socket is not None:
            socket.close(linger=0)
        if self._server is not None:
            self._server.stop()

    @property
    def url(self) -> str | None:
        """URL of the live web viewer (None offline)."""
        return None if self._server is None else self._server.web_url

    @property
    def server_pid(self) -> int | None:
        """Process id of the live server (None offline)."""
        return None if self._server is None else self._server.pid

    @property
    def legend(self) -> list[tuple[str, str, str]]:
        """Legend entries of what was drawn: (CSS colour, swatch, text).

        The swatch is ``"fill"``, ``"line"`` or ``"outline"``. Robots come
        first, in the order drawn, then the regions, the contacts, the CoM
        and the environment.
        """
        order = ("robot:", "polygon", "polyhedron", "forces", "cones", "com")
        rank = {
            key: next(
                (i for i, p in enumerate(order) if key.startswith(p)),
                len(order),
            )
            for key in self._legend
        }
        keys = sorted(self._legend, key=rank.__getitem__)  # stable
        return [self._legend[key] for key in keys]

    @property
    def mesh_store(self) -> Mapping[str, str]:
        """Arrays of the meshes drawn, each once: base64 by key (offline).

        Empty for a live viewer, whose meshes are sent inline.
        """
        return {} if self._store is None else dict(self._store)

    def _check_open(self) -> None:
        if self._closed:
            raise ViewerError("the viewer is closed")

    def _note(self, key: str, color: int, swatch: str, text: str) -> None:
        """Add a legend entry (the first one of each key is kept)."""
        if key not in self._legend:
            self._legend[key] = (_css_color(color), swatch, text)
            self._publish()

    def _legend_panel(self) -> str:
        """The legend panel's inside ("" without a legend)."""
        if not self.show_legend:
            return ""
        return _legend_html(self.title, self.legend, False)

    def _publish(self) -> None:
        """Show the title and legend on the live page (no-op offline)."""
        if self._server is not None and not self._closed:
            self._server.publish(self.title, self._legend_panel())

    # -- content ------------------------------------------------------------

    def _robot(self, name: str | None) -> RobotModel:
        if name is None:
            if self._default_robot is None:
                raise InvalidInputError(
                    "posture", name, "no 'robot' name and no robot given"
                )
            return self._default_robot
        if name not in self._robots:
            from robots import load_robot

            self._robots[name] = load_robot(name)
        return self._robots[name]

    def add_robot(
        self,
        q: npt.ArrayLike,
        *,
        name: str = "posture",
        robot: RobotModel | None = None,
        color: Sequence[float] | None = None,
    ) -> float:
        """Draw the robot's meshes in configuration ``q``.

        Args:
            q: Configuration in Pinocchio order, shape (nq,).
            name: Scene path ``/meshcat/<name>/robot``.
            robot: Model; defaults to the viewer's robot.
            color: RGBA in [0, 1] for every mesh; None keeps the URDF
                colours.

        Returns:
            Height of the highest geometry origin of the posture [m] (in
            the posture's frame), where a label can go above.

        Raises:
            InvalidInputError: ``q`` of the wrong size.
        """
        self._check_open()
        model = robot if robot is not None else self._robot(None)
        q_ = np.asarray(q, dtype=float).reshape(-1)
        if q_.shape != (model.model.nq,):
            raise InvalidInputError(
                "q", q, f"expected {model.model.nq} values for {model.name}"
            )
        visualizer = self._load_robot(q_, name, model, color)
        return max(float(M.translation[2]) for M in visualizer.visual_data.oMg)

    def _load_robot(
        self,
        q: np.ndarray,
        name: str,
        robot: RobotModel,
        color: Sequence[float] | None,
    ) -> _RobotVisualizer:
        """Load the meshes under ``<name>/robot``, placed at ``q``."""
        geometry = (
            robot.visual_model
            if self.meshes == "visual"
            else robot.collision_model
        )
        visualizer = _RobotVisualizer(
            robot.model,
            geometry,
            resolution=self.mesh_resolution,
            store=self._store,
        )
        visualizer.initViewer(viewer=self.visualizer[name])
        visualizer.loadViewerModel(
            rootNodeName="robot",
            visual_color=None if color is None else list(color),
        )
        visualizer.display(q)
        return visualizer

    def add_label(
        self,
        text: str,
        position: npt.ArrayLike,
        *,
        name: str = "posture",
        key: str = "label",
        color: int = 0x282828,
        height: float = ROBOT_LABEL_HEIGHT,
    ) -> None:
        """Draw a text label that faces the camera, over everything.

        Args:
            text: The label.
            position: Centre of the label in the frame of ``name`` [m].
            name: Scene path ``/meshcat/<name>/<key>``.
            key: Sub-path of the label.
            color: Background ``0xRRGGBB`` (white text).
            height: Height of the label [m].

        Raises:
            InvalidInputError: Empty text or a height that is not positive.
        """
        self._check_open()
        if not str(text):
            raise InvalidInputError("text", text, "expected a non-empty text")
        if not height > 0.0:
            raise InvalidInputError("height", height, "must be positive [m]")
        node = self.visualizer[name][key]
        node.set_object(_text_sprite(str(text), height, color))
        node.set_transform(
            mtf.translation_matrix(
                np.asarray(position, dtype=float).reshape(3)
            )
        )

    def add_contacts(
        self,
        contacts: Sequence[Mapping[str, Any]],
        *,
        name: str = "posture",
        force_scale: float | None = None,
        cone_height: float = CONE_HEIGHT,
        resultant: bool = True,
    ) -> int:
        r"""Draw contact points, friction cones and force arrows.

        With ``resultant`` (the default) each contact surface gets one
        cone and one arrow, at its centre of pressure :math:`\sum_j
        (f_j \cdot n)^+ p_j / \sum_j (f_j \cdot n)^+` (the mean point
        without forces): the resultant :math:`\sum_j f_j` of its point
        forces, and the cone of its mean normal and smallest friction.
        Otherwise every point gets its own. Arrows are drawn over the
        robot (no depth test), so that the ones that go up through a leg
        stay visible.

        Args:
            contacts: The ``"contacts"`` list of a posture-v1 document:
                each with ``"surface"`` and ``"points"``, each point with
                ``"world"`` [m], ``"normal"``, ``"friction"`` and
                optionally ``"force"`` [N].
            name: Scene path ``/meshcat/<name>/contacts``.
            force_scale: Arrow length per newton [m/N]; None draws the
                total contact force (the weight, in static equilibrium)
                :data:`WEIGHT_ARROW_LENGTH` long.
            cone_height: Height of the friction cones [m], positive.
            resultant: One cone and arrow per surface, or per point.

        Returns:
            The number of contact points drawn.

        Raises:
            InvalidInputError: Missing or malformed fields, a negative
                force scale or a cone height that is not positive.
        """
        self._check_open()
        if force_scale is not None and not (
            np.isfinite(force_scale) and force_scale >= 0.0
        ):
            raise InvalidInputError(
                "force_scale", force_scale, "must be >= 0 [m/N] or None"
            )
        if not cone_height > 0.0:
            raise InvalidInputError(
                "cone_height", cone_height, "must be positive [m]"
            )
        surfaces = []
        for i, contact in enumerate(contacts):
            surface = str(contact.get("surface", f"contact_{i}"))
            points = []
            for j, point in enumerate(contact.get("points", [])):
                where = f"contacts[{i}].points[{j}]"
                p = _vector_field(point, "world", where)
                n = _unit(_vector_field(point, "normal", where), where)
                mu = float(point.get("friction", np.nan))
                if not mu > 0.0:
                    raise InvalidInputError(
                        f"{where}.friction", mu, "must be positive"
                    )
                f = (
                    None
                    if point.get("force") is None
                    else _vector_field(point, "force", where)
                )
                points.append((p, n, mu, f))
            if points:
                surfaces.append((surface, points))
        forces = [f for _, pts in surfaces for *_, f in pts if f is not None]
        total = (
            float(np.linalg.norm(np.sum(forces, axis=0))) if forces else 0.0
        )
        if force_scale is None:
            scale = WEIGHT_ARROW_LENGTH / total if total > 0.0 else 0.0
            scale_text = (
                f"contact forces ({WEIGHT_ARROW_LENGTH:g} m = the total, "
                f"{total:.0f} N)"
            )
        else:
            scale = float(force_scale)
            scale_text = f"contact forces ({1e3 * scale:g} mm per N)"
        threshold = FORCE_DRAW_THRESHOLD * max(total, 1e-9) * scale
        root = self.visualizer[name]["contacts"]
        count = 0
        for surface, points in surfaces:
            for j, (p, *_) in enumerate(points):
                node = root[surface][str(j)]["point"]
                node.set_object(
                    mg.Sphere(0.01), mg.MeshLambertMaterial(color=0x000000)
                )
                node.set_transform(mtf.translation_matrix(p))
                count += 1
            if resultant:
                groups = [(root[surface], points)]
            else:
                groups = [
                    (root[surface][str(j)], [point])
                    for j, point in enumerate(points)
                ]
            for node, group in groups:
                apex, normal, mu, force = _resultant(group)
                node["cone"].set_object(
                    _mesh(
                        *cone_mesh(apex, normal, np.arctan(mu), cone_height),
                        _CONE_COLOR,
                        opacity=0.3,
                        depthWrite=False,
                    )
                )
                if force is not None and scale * np.linalg.norm(force) > max(
                    threshold, 1e-4
                ):
                    node["force"].set_object(
                        _mesh(
                            *arrow_mesh(
                                apex,
                                scale * force,
                                radius=0.012,
                                head_length=0.06,
                            ),
                            _FORCE_COLOR,
                            opacity=0.95,
                            order=5,  # over the regions, under the labels
                            depthTest=False,
                        )
                    )
        if count:
            self._note(
                "cones",
                _CONE_COLOR,
                "fill",
                f"friction cones (atan \u03bc, {cone_height:g} m high)",
            )
        if forces:
            self._note("forces", _FORCE_COLOR, "line", scale_text)
        return count

    def add_supports(
        self,
        contacts: Sequence[Mapping[str, Any]],
        environment: Iterable[Any] = (),
        *,
        name: str = "posture",
        color: int = ENVIRONMENT_COLOR,
    ) -> list[str]:
        """Draw a support patch under each contact nothing else supports.

        A contact is supported when an obstacle of ``environment`` is
        within :data:`SUPPORT_TOLERANCE` of one of its points, or has a
        face in the contact's plane
        (:func:`posegen.environment.supporting_obstacles`); the others (a
        hand on a wall the scenario does not model) get the slab of
        :func:`posegen.environment.support_patch` under their points, so
        that the robot is not seen pushing on air.

        Args:
            contacts: The ``"contacts"`` list of a posture-v1 document.
            environment: Its obstacle objects.
            name: Scene path ``/meshcat/<name>/environment/<surface>_patch``.
            color: ``0xRRGGBB``.

        Returns:
            The surfaces that got a patch.

        Raises:
            InvalidInputError: Malformed contacts or obstacles.
        """
        from .environment import (
            Environment,
            support_patch,
            supporting_obstacles,
        )

        self._check_open()
        world = Environment(tuple(_obstacle(item) for item in environment))
        drawn = []
        material = mg.MeshLambertMaterial(color=color)
        for i, contact in enumerate(contacts):
            surface = str(contact.get("surface", f"contact_{i}"))
            items = contact.get("points", [])
            if not items:
                continue
            P = np.vstack(
                [
                    _vector_field(p, "world", f"contacts[{i}].points[{j}]")
                    for j, p in enumerate(items)
                ]
            )
            normal = _unit(
                np.mean(
                    [
                        _vector_field(p, "normal", f"contacts[{i}].points")
                        for p in items
                    ],
                    axis=0,
                ),
                f"contacts[{i}].normal",
            )
            if len(world) and supporting_obstacles(
                world, P, normal, SUPPORT_TOLERANCE
            ):
                continue
            R = frame_from_normal(normal)
            centre = P.mean(axis=0)
            patch = support_patch(
                f"{surface}_patch", pin.SE3(R, centre), (P - centre) @ R
            )
            node = self.visualizer[name]["environment"][patch.name]
            self._draw_obstacle(node, patch, material)
            drawn.append(surface)
        if drawn:
            self._note(
                "environment",
                color,
                "fill",
                "environment and contact supports",
            )
        return drawn

    def add_com(self, com: npt.ArrayLike, *, name: str = "posture") -> None:
        """Draw the CoM, its ground projection and the vertical between.

        Args:
            com: CoM position [m], shape (3,).
            name: Scene path ``/meshcat/<name>/com``.
        """
        self._check_open()
        c = np.asarray(com, dtype=float).reshape(3)
        node = self.visualizer[name]["com"]
        node["sphere"].set_object(
            mg.Sphere(COM_RADIUS), mg.MeshLambertMaterial(color=_COM_COLOR)
        )
        node["sphere"].set_transform(mtf.translation_matrix(c))
        ground = np.array([c[0], c[1], 0.0])
        node["projection"].set_object(
            mg.Cylinder(0.002, COM_RADIUS),
            mg.MeshLambertMaterial(color=_COM_COLOR),
        )
        # meshcat cylinders are along y: rotate them upright.
        node["projection"].set_transform(
            mtf.translation_matrix(ground)
            @ mtf.rotation_matrix(np.pi / 2, [1.0, 0.0, 0.0])
        )
        node["vertical"].set_object(
            _segments(np.array([c, ground]), _COM_COLOR, 1.0)
        )
        self._note("com", _COM_COLOR, "fill", "CoM and its vertical")

    def add_region(
        self,
        region: Any,
        *,
        name: str = "posture",
        z_range: tuple[float, float] | None = None,
        key: str = "region",
        clip: tuple[npt.ArrayLike, npt.ArrayLike] | None = None,
    ) -> None:
        r"""Draw a CoM region: a 2D prism or a 3D polyhedron.

        A 2D region is drawn light, not to hide the legs: its outer
        polygon as the wireframe of a vertical prism (top, bottom and a
        few vertical edges) over its inner polygon filled on the floor. A
        3D region is its inner approximation as a translucent mesh inside
        the wireframe of its outer one; cut by ``clip``, the cut sets are
        drawn under ``<key>`` and the whole ones under ``<key>_full``,
        hidden (the static page's "show all of P" box and the viewer's
        controls show them).

        Args:
            region: A ``robust_region/region-v1`` dict or a
                :class:`robust_region.region.Region`.
            name: Scene path ``/meshcat/<name>/<key>``.
            z_range: Bottom and top of a 2D prism [m]; defaults to
                ``(0, PRISM_HEIGHT)``.
            key: Sub-path, e.g. ``"region"`` or ``"static_polygon"``.
            clip: Half-spaces ``(A, b)``, :math:`A x \le b` [m], that a 3D
                region is cut by (see :func:`clip_halfspaces`); None draws
                it whole.

        Raises:
            InvalidInputError: Malformed region or half-spaces.
        """
        self._check_open()
        get = (
            region.get
            if isinstance(region, Mapping)
            else lambda k, d=None: getattr(region, k, d)
        )
        dimension = _dimension(region)
        if dimension not in (2, 3):
            raise InvalidInputError(
                "region.dimension", dimension, "expected 2 or 3"
            )
        node = self.visualizer[name][key]
        inner = _region_set(get("inner"), dimension)
        outer = _region_set(get("outer"), dimension)
        if dimension == 2:
            z0, z1 = z_range if z_range is not None else (0.0, PRISM_HEIGHT)
            footprint = _ordered(inner.vertices)
            k = len(footprint)
            node["inner"].set_object(
                _mesh(
                    np.column_stack([footprint, np.full(k, z0 + 0.004)]),
                    _fan(np.arange(k)),
                    _PRISM_COLOR,
                    0.3,
                    depthWrite=False,
                )
            )
            node["outer"].set_object(
                _segments(
                    prism_edges(
                        _ordered(outer.vertices), z0, z1, PRISM_VERTICALS
                    ),
                    _PRISM_COLOR,
                    opacity=0.6,
                )
            )
            self._note(
                "polygon",
                _PRISM_COLOR,
                "outline",
                "static polygon (footprint, wireframe prism)",
            )
            return
        clipped = False
        if clip is not None:
            A = np.atleast_2d(np.asarray(clip[0], dtype=float))
            b = np.asarray(clip[1], dtype=float).reshape(-1)
            if A.size == 0:
                A, b = np.zeros((0, 3)), np.zeros(0)
            if A.shape[1] != 3 or len(A) != len(b):
                raise InvalidInputError(
                    "clip", clip, "expected A (m, 3) and b (m,)"
                )
            cut_inner = _clipped(inner, A, b)
            cut_outer = _clipped(outer, A, b)
            clipped = cut_inner is not inner or cut_outer is not outer
        if clipped:
            self._draw_polyhedra(node, cut_inner, cut_outer)
            whole = self.visualizer[name][f"{key}_full"]
            self._draw_polyhedra(whole, inner, outer)
            whole.set_property("visible", False)
            self._region_toggles.append(
                (node.path.lower(), whole.path.lower())
            )
        else:
            self._draw_polyhedra(node, inner, outer)
        self._note(
            "polyhedron",
            _INNER_COLOR,
            "fill",
            "robust polyhedron P (inner solid, outer edges)"
            + (", above the floor" if clipped else ""),
        )

    def _draw_polyhedra(
        self, node: Any, inner: Polyhedron | None, outer: Polyhedron | None
    ) -> None:
        """Inner set as a translucent mesh, outer set as edges."""
        if inner is not None:
            node["inner"].set_object(
                _mesh(
                    *polyhedron_mesh(inner.vertices, inner.facets(tol=1e-6)),
                    _INNER_COLOR,
                    0.45,
                )
            )
        if outer is not None:
            node["outer"].set_object(
                _segments(
                    polyhedron_edges(outer.vertices, outer.facets(tol=1e-6)),
                    _OUTER_COLOR,
                )
            )

    def add_posture(
        self,
        posture: Mapping[str, Any],
        *,
        name: str = "posture",
        offset: npt.ArrayLike = (0.0, 0.0, 0.0),
        color: Sequence[float] | None = None,
        show_region: bool = True,
        static_polygon: Any = None,
        force_scale: float | None = None,
        cone_height: float = CONE_HEIGHT,
        label: str | None = None,
        supports: bool = True,
        clip_region: bool = True,
    ) -> None:
        """Draw a whole posture-v1 document under ``/meshcat/<name>``.

        The robot, a label over it, its CoM, its contacts, the document's
        environment, a patch under every contact it does not support, its
        region (3D: clipped above the floor and the lowest contact, the
        whole set hidden) and the optional static polygon.

        Args:
            posture: ``posegen/posture-v1`` dict: ``"robot"``, ``"q"``,
                ``"com"``, ``"contacts"`` and optionally ``"region"`` and
                ``"environment"``.
            name: Scene path; hide it in the viewer's controls to toggle
                the posture.
            offset: Translation of the whole posture in the scene [m], to
                put several side by side.
            color: RGBA of the robot meshes; defaults to
                ``COLORS[name]`` or the next colour of the palette.
            show_region: Draw the document's ``"region"``.
            static_polygon: Optional extra 2D region (dict or Region)
                drawn as a prism under ``<name>/static_polygon``, unless
                the document's own region, drawn, is already 2D.
            force_scale: Arrow length per newton [m/N]; None scales the
                total contact force to :data:`WEIGHT_ARROW_LENGTH`.
            cone_height: Friction cone height [m].
            label: Text over the robot; defaults to ``name``; ``""``
                draws none.
            supports: Draw support patches under unsupported contacts
                (see :meth:`add_supports`).
            clip_region: Cut a 3D region by :func:`clip_halfspaces`.

        Raises:
            InvalidInputError: Missing or malformed fields.
        """
        self._check_open()
        if not isinstance(posture, Mapping) or "q" not in posture:
            raise InvalidInputError(
                "posture", posture, "expected a posture-v1 dict with 'q'"
            )
        if name in self.postures:
            raise InvalidInputError("name", name, "already in the scene")
        if color is None:
            color = COLORS.get(
                name, PALETTE[len(self.postures) % len(PALETTE)]
            )
        robot = self._robot(posture.get("robot"))
        com = _vector_field(posture, "com", "posture")
        contacts = posture.get("contacts", [])
        environment = posture.get("environment") or []
        top = self.add_robot(posture["q"], name=name, robot=robot, color=color)
        text = name if label is None else label
        self._note(
            f"robot:{name}",
            _hex_color(color),
            "fill",
            f"{text} posture" if text else f"posture {name}",
        )
        if text:
            self.add_label(
                text,
                [com[0], com[1], top + ROBOT_LABEL_CLEARANCE],
                name=name,
                color=_hex_color(_darker(color)),
            )
        self.add_com(com, name=name)
        self.add_contacts(
            contacts,
            name=name,
            force_scale=force_scale,
            cone_height=cone_height,
        )
        if environment:
            self.add_environment(environment, name=name)
        if supports:
            self.add_supports(contacts, environment, name=name)
        z_range = (0.0, float(com[2]) + 0.2)
        region = posture.get("region")
        if show_region and region is not None:
            self.add_region(
                region,
                name=name,
                z_range=z_range,
                clip=(
                    clip_halfspaces(environment, contacts)
                    if clip_region
                    else None
                ),
            )
        region_2d = region is not None and _dimension(region) == 2
        if static_polygon is not None and not (show_region and region_2d):
            self.add_region(
                static_polygon,
                name=name,
                z_range=z_range,
                key="static_polygon",
            )
        self.visualizer[name].set_transform(
            mtf.translation_matrix(np.asarray(offset, dtype=float))
        )
        self.postures.append(name)

    @staticmethod
    def _draw_obstacle(node: Any, obstacle: Any, material: Any) -> None:
        """Draw one obstacle of :mod:`posegen.environment` at ``node``."""
        from .environment import Bar, Box, HalfSpace

        if isinstance(obstacle, HalfSpace):
            rotation = frame_from_normal(obstacle.normal)
            centre = obstacle.point - 0.013 * obstacle.normal
            node.set_object(mg.Box([2.0, 2.0, 0.02]), material)
        elif isinstance(obstacle, Box):
            rotation, centre = obstacle.rotation, obstacle.center
            node.set_object(mg.Box(obstacle.size.tolist()), material)
        else:
            assert isinstance(obstacle, Bar)
            axis = obstacle.b - obstacle.a
            # meshcat cylinders lie along their local y axis.
            z = frame_from_normal(axis)
            rotation = np.column_stack([z[:, 0], z[:, 2], -z[:, 1]])
            centre = 0.5 * (obstacle.a + obstacle.b)
            node.set_object(
                mg.Cylinder(obstacle.length, obstacle.radius), material
            )
        transform = np.eye(4)
        transform[:3, :3] = rotation
        transform[:3, 3] = centre
        node.set_transform(transform)

    def add_environment(
        self,
        obstacles: Iterable[Any],
        *,
        name: str = "posture",
        color: int = ENVIRONMENT_COLOR,
        opacity: float = 0.7,
    ) -> None:
        """Draw the obstacles a posture avoids under ``<name>/environment``.

        Half-spaces are drawn as a 2 m square slab 2 cm thick whose top is
        3 mm under their plane (so that it does not flicker against the
        scene's ground slab), boxes as boxes, bars as cylinders with
        spherical caps.

        Args:
            obstacles: Obstacle objects of a posture-v1 document (see
                :func:`posegen.environment.obstacle_from_dict`), or
                :mod:`posegen.environment` obstacles (an ``Environment``).
            name: Posture the obstacles belong to.
            color: ``0xRRGGBB``.
            opacity: In [0, 1].

        Raises:
            InvalidInputError: On a malformed obstacle.
        """
        from .environment import Bar

        self._check_open()
        material = mg.MeshLambertMaterial(
            color=color, opacity=opacity, transparent=opacity < 1.0
        )
        drawn = 0
        for item in obstacles:
            obstacle = _obstacle(item)
            root = self.visualizer[f"{name}/environment"]
            self._draw_obstacle(root[obstacle.name], obstacle, material)
            if isinstance(obstacle, Bar):
                for end, point in (("a", obstacle.a), ("b", obstacle.b)):
                    cap = root[f"{obstacle.name}_{end}"]
                    cap.set_object(mg.Sphere(obstacle.radius), material)
                    cap.set_transform(mtf.translation_matrix(point))
            drawn += 1
        if drawn:
            self._note(
                "environment",
                color,
                "fill",
                "environment and contact supports",
            )

    def add_sequence(
        self,
        configurations: Sequence[npt.ArrayLike],
        *,
        name: str = "sequence",
        robot: RobotModel | None = None,
        color: Sequence[float] | None = None,
        labels: Sequence[str] | None = None,
        contacts: Sequence[Sequence[Mapping[str, Any]]] | None = None,
        environment: Iterable[Any] | None = None,
        offset: npt.ArrayLike = (0.0, 0.0, 0.0),
        frames_per_posture: int = FRAMES_PER_POSTURE,
        transition_frames: int = TRANSITION_FRAMES,
        fps: float = ANIMATION_FPS,
        repetitions: int = 1,
        play: bool = True,
        label_position: npt.ArrayLike = (0.0, 0.0, 2.0),
        force_scale: float | None = None,
        cone_height: float = CONE_HEIGHT,
    ) -> list[Keyframe]:
        r"""Animate the robot through a sequence of postures.

        The visual meshes are loaded once, under ``/meshcat/<name>/robot``
        and placed in the first posture; a meshcat animation then moves
        every mesh node (the node paths of
        :class:`~pinocchio.visualize.MeshcatVisualizer`): each posture is
        held ``frames_per_posture`` frames, and consecutive postures are
        blended over ``transition_frames`` frames along
        :func:`pinocchio.interpolate` (see :func:`sequence_keyframes`).
        The keyframes store only node positions and quaternions, so that
        the page grows by about 125 bytes per mesh and keyframe (0.8 MB
        for talos' 52 meshes and five postures at the default frame
        counts, 126 keyframes), not by a copy of the meshes per posture.

        Each posture's contacts and label go under
        ``/meshcat/<name>/steps/<k>``, shown from the frame the posture is
        reached until the next one is. The environment is drawn once.

        The animation plays when the page (or live viewer) loads; its
        "Animations" folder in the controls pauses, resets and scrubs it.
        Clips of several sequences of one viewer play together.

        Args:
            configurations: Postures :math:`q_k` in Pinocchio order, each
                of shape (nq,), at least one.
            name: Scene path ``/meshcat/<name>``, not already used.
            robot: Model; defaults to the viewer's robot.
            color: RGBA in [0, 1] for every mesh; None keeps the URDF
                colours.
            labels: One text per posture (e.g. ``"lift right foot"``),
                drawn at ``label_position``, facing the camera.
            contacts: Per posture, a ``"contacts"`` list of a posture-v1
                document (see :meth:`add_contacts`).
            environment: Obstacles of a posture-v1 document, drawn once
                (see :meth:`add_environment`).
            offset: Translation of the whole sequence in the scene [m].
            frames_per_posture: Frames each posture is held (>= 1).
            transition_frames: Frames of each transition (>= 1).
            fps: Frame rate [frames / s], positive.
            repetitions: Number of times the animation plays (>= 1).
            play: Start playing when the scene loads.
            label_position: Centre of the labels in the sequence's frame
                [m], shape (3,).
            force_scale: Contact force arrow length per newton [m/N];
                None scales each posture's total contact force to
                :data:`WEIGHT_ARROW_LENGTH`.
            cone_height: Friction cone height [m].

        Returns:
            The keyframes of the animation; the hold frames of posture
            ``k`` are the keyframes with ``posture == k`` and
            ``fraction == 0``.

        Raises:
            InvalidInputError: No configuration, a malformed one, labels
                or contacts not one per posture, bad frame counts, frame
                rate or repetitions, a name already in the scene, or
                malformed contacts or obstacles.
        """
        self._check_open()
        if name in self.postures:
            raise InvalidInputError("name", name, "already in the scene")
        model = robot if robot is not None else self._robot(None)
        postures = _configurations(configurations, model)
        keyframes = sequence_keyframes(
            len(postures),
            frames_per_posture=frames_per_posture,
            transition_frames=transition_frames,
        )
        if not (np.isfinite(fps) and fps > 0.0):
            raise InvalidInputError("fps", fps, "must be positive [1/s]")
        repetitions = _positive_int(repetitions, "repetitions")
        for field, items in (("labels", labels), ("contacts", contacts)):
            if items is not None and len(items) != len(postures):
                raise InvalidInputError(
                    field,
                    items,
                    f"expected one per posture ({len(postures)})",
                )
        visualizer = self._load_robot(postures[0], name, model, color)
        self._note(
            f"robot:{name}",
            _hex_color(color if color is not None else PALETTE[0]),
            "fill",
            f"{name}: the robot through {len(postures)} postures",
        )
        clips = _robot_clips(
            visualizer, model, postures, keyframes, float(fps)
        )
        if labels is not None or contacts is not None:
            clips.update(
                self._add_steps(
                    name,
                    keyframes,
                    float(fps),
                    labels=labels,
                    contacts=contacts,
                    label_position=label_position,
                    force_scale=force_scale,
                    cone_height=cone_height,
                )
            )
        if environment:
            self.add_environment(environment, name=name)
        self.visualizer[name].set_transform(
            mtf.translation_matrix(np.asarray(offset, dtype=float))
        )
        self._animation.clips.update(clips)
        self._send_animation(play, repetitions)
        self.postures.append(name)
        return keyframes

    def _add_steps(
        self,
        name: str,
        keyframes: Sequence[Keyframe],
        fps: float,
        *,
        labels: Sequence[str] | None,
        contacts: Sequence[Sequence[Mapping[str, Any]]] | None,
        label_position: npt.ArrayLike,
        force_scale: float | None,
        cone_height: float,
    ) -> dict[Any, AnimationClip]:
        """Draw per-posture contacts and labels; visibility clips.

        Returns:
            A clip per ``<name>/steps/<k>`` node, toggling its
            ``visible`` property.
        """
        count = keyframes[-1].posture + 1
        # Frame where each posture is reached, and the last frame: every
        # clip ends there, or the mixer would loop it on its own.
        reached = [
            next(kf.frame for kf in keyframes if kf.posture == k)
            for k in range(count)
        ]
        end = keyframes[-1].frame
        position = np.asarray(label_position, dtype=float).reshape(3)
        clips = {}
        for k in range(count):
            step = f"{name}/steps/{k}"
            if contacts is not None:
                self.add_contacts(
                    contacts[k],
                    name=step,
                    force_scale=force_scale,
                    cone_height=cone_height,
                )
            if labels is not None:
                self.add_label(
                    str(labels[k]), position, name=step, height=LABEL_HEIGHT
                )
            node = self.visualizer[step]
            node.set_property("visible", k == 0)
            clip = AnimationClip(fps=fps, name=f"step {k}")
            clip.set_property(0, "visible", "boolean", k == 0)
            if k > 0:
                clip.set_property(reached[k], "visible", "boolean", True)
            if k + 1 < count:
                clip.set_property(reached[k + 1], "visible", "boolean", False)
            clip.set_property(end, "visible", "boolean", k + 1 == count)
            clips[node.path] = clip
        return clips

    def _send_animation(self, play: bool, repetitions: int) -> None:
        """Send the viewer's animation, to be replayed after the meshes.

        meshcat's viewer binds each clip to the object at its path when
        the animation arrives, and ``set_object`` replaces that object: an
        animation received before the meshes would move detached
        placeholders. The server replays its scene tree depth-first in
        insertion order, so the animation is stored at a top-level node
        that is deleted and created again on every call, to come last.
        """
        holder = self.visualizer[ANIMATION_PATH]
        holder.delete()
        self.visualizer.window.send(
            _SetAnimationAt(
                self._animation, holder.path.lower(), play, repetitions
            )
        )

    def set_camera(
        self,
        position: npt.ArrayLike = (3.0, -2.0, 1.6),
        target: npt.ArrayLike = (0.0, 0.0, 0.8),
    ) -> None:
        """Look at ``target`` from ``position`` (world frame, z up) [m].

        meshcat 0.3.2's orbit controls always look at the origin (its
        viewer has no ``set_target`` command and ignores transforms of
        ``/Cameras/default``), so the scene (``/meshcat`` and the axes) is
        shifted by ``-target`` and the camera is placed at
        ``position - target``. meshcat's default grid (20 m wide, seen
        nearly edge-on from a robot's height) is replaced by a 4 m ground
        slab at z = 0 (:meth:`add_ground`), which reads better.

        Args:
            position: Camera position [m].
            target: Point looked at [m].
        """
        self._check_open()
        t = np.asarray(target, dtype=float).reshape(3)
        p = np.asarray(position, dtype=float).reshape(3) - t
        shift = mtf.translation_matrix(-t)
        for path in ("/meshcat", "/Axes"):
            self.visualizer[path].set_transform(shift)
        self.add_ground()
        # The camera node is in three.js's y-up frame: (x, y, z) of the
        # world is (x, z, -y) there.
        self.visualizer["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(p[0]), float(p[2]), float(-p[1])]
        )

    def add_ground(self, size: float = 4.0, height: float = 0.0) -> None:
        """Draw a translucent ground slab instead of meshcat's grid.

        Args:
            size: Side of the square slab [m].
            height: Ground height [m] (world frame).
        """
        self._check_open()
        self.visualizer["/Grid"].set_property("visible", False)
        ground = self.visualizer["/meshcat/ground"]
        ground.set_object(
            mg.Box([size, size, 0.002]),
            mg.MeshLambertMaterial(
                color=0xCCCCCC, opacity=0.6, transparent=True
            ),
        )
        ground.set_transform(mtf.translation_matrix([0, 0, height - 0.001]))

    # -- output -------------------------------------------------------------

    # -- output -------------------------------------------------------------

    def static_html(self) -> str:
        """Self-contained HTML page of the scene (opens from a file).

        Offline, the page is this module's (:func:`_page`): the scene's
        title, a legend of what was drawn, a "show all of P" box when a
        region was clipped, and every mesh array once. Live, it is the
        server's (meshcat's page, inline meshes) with the scene's title
        and legend (no "show all of P" box).

        Returns:
            The page: about 0.9 MB of viewer script plus, offline, 1.6 MB
            of talos meshes however many talos are drawn, about 0.1 MB
            per posture of contacts, regions and placements, and about
            0.8 MB for the animation of a 5-posture talos sequence at the
            default frame counts.

        Raises:
            ViewerError: The viewer is closed or the server does not
                answer.
        """
        self._check_open()
        if isinstance(self._window, _RecordingWindow):
            return _page(
                self.title,
                self.legend if self.show_legend else None,
                self._region_toggles,
                _tree_commands(self._window.tree),
                self._store or {},
            )
        try:
            page = str(self.visualizer.static_html())
        except Exception as exn:  # zmq.Again on a dead server, etc.
            raise ViewerError(f"cannot export the scene: {exn}") from exn
        panel = self._legend_panel()
        if panel:
            page = page.replace(
                "</body>",
                f"<style>{_LEGEND_STYLE}</style>\n"
                f'<div id="posegen-legend">{panel}</div>\n</body>',
                1,
            )
        return page.replace(
            "<title>MeshCat</title>",
            f"<title>{html_escape.escape(self.title)}</title>",
            1,
        )

    def save_html(self, path: str | Path) -> Path:
        """Write :meth:`static_html` to ``path`` (parents created).

        Args:
            path: Output file.

        Returns:
            The path written.
        """
        from robust_region.files import write_text

        out = Path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        write_text(out, self.static_html())  # atomic: a temporary, renamed
        logger.info("wrote %s (%.1f MB)", out, out.stat().st_size / 1e6)
        return out

    def wait_for_browser(self) -> None:
        """Block until a browser connects to the live viewer.

        Raises:
            ViewerError: Offline viewer, or no browser within the request
                timeout.
        """
        self._check_open()
        if not self.live:
            raise ViewerError("wait_for_browser() needs a live viewer")
        try:
            self.visualizer.wait()
        except Exception as exn:
            raise ViewerError(f"no browser connected: {exn}") from exn


# ---------------------------------------------------------------------------
# Helpers of the scene's content.


def _resultant(
    points: Sequence[tuple[np.ndarray, np.ndarray, float, np.ndarray | None]],
) -> tuple[np.ndarray, np.ndarray, float, np.ndarray | None]:
    r"""Centre of pressure, normal, friction and resultant of a surface.

    Args:
        points: ``(position [m], unit normal, friction, force [N] or
            None)`` of each point.

    Returns:
        ``(centre, normal, friction, force)``: the centre of pressure
        :math:`\sum_j (f_j \cdot n)^+ p_j / \sum_j (f_j \cdot n)^+` (the
        mean point when no point pushes), the normalised mean normal, the
        smallest friction coefficient and :math:`\sum_j f_j` (None when no
        point has a force).
    """
    P = np.vstack([p for p, *_ in points])
    normal = np.mean([n for _, n, _, _ in points], axis=0)
    normal = normal / np.linalg.norm(normal)
    friction = min(mu for _, _, mu, _ in points)
    forces = [f for *_, f in points if f is not None]
    if not forces:
        return P.mean(axis=0), normal, friction, None
    pushes = np.array(
        [
            max(float(f @ normal), 0.0) if f is not None else 0.0
            for *_, f in points
        ]
    )
    centre = (
        pushes @ P / pushes.sum() if pushes.sum() > 0.0 else P.mean(axis=0)
    )
    return centre, normal, friction, np.sum(forces, axis=0)


def _ordered(vertices: np.ndarray) -> np.ndarray:
    """Vertices of a convex polygon sorted counter-clockwise."""
    V = np.asarray(vertices, dtype=float)
    centre = V.mean(axis=0)
    return V[np.argsort(np.arctan2(V[:, 1] - centre[1], V[:, 0] - centre[0]))]


def _darker(rgba: Sequence[float], factor: float = 0.75) -> tuple[float, ...]:
    """A darker shade of an RGBA colour, for white text on it."""
    return tuple(factor * float(c) for c in rgba[:3]) + (1.0,)


def _tree_commands(tree: Any) -> list[bytes]:
    """The msgpack commands that rebuild a scene tree, in meshcat's order.

    Depth-first, each node's object, then its properties, transform and
    animation, as meshcat's server replays its tree (``get_scene``).
    """
    commands: list[bytes] = []
    for node in walk(tree):
        if node.object is not None:
            commands.append(node.object)
        commands.extend(node.properties)
        if node.transform is not None:
            commands.append(node.transform)
        if node.animation is not None:
            commands.append(node.animation)
    return commands


def _json_script(value: Any) -> str:
    """JSON for a ``<script type="application/json">`` element."""
    return json.dumps(value, separators=(",", ":")).replace("</", "<\\/")


#: Script of the static page: stored arrays back into the commands, then
#: every command in order (synchronously, unlike meshcat's page, which
#: fetches each command from a data URL and handles it when it resolves).
_PAGE_SCRIPT = """
(function () {
  var blobs = JSON.parse(
    document.getElementById("posegen-blobs").textContent);
  var commands = JSON.parse(
    document.getElementById("posegen-commands").textContent);
  var toggles = JSON.parse(
    document.getElementById("posegen-toggles").textContent);
  var prefix = "posegen-blob:";
  var types = {Float32Array: Float32Array, Uint16Array: Uint16Array,
               Uint32Array: Uint32Array};
  var arrays = {};
  function bytes(text) {
    var raw = atob(text), out = new Uint8Array(raw.length);
    for (var i = 0; i < raw.length; i++) out[i] = raw.charCodeAt(i);
    return out;
  }
  function resolve(attribute) {
    if (!attribute || typeof attribute.array !== "string" ||
        attribute.array.indexOf(prefix) !== 0) return;
    var key = attribute.array.slice(prefix.length);
    if (!(key in arrays)) {
      arrays[key] = new types[attribute.type](bytes(blobs[key]).buffer);
    }
    attribute.array = arrays[key];
  }
  var handle = viewer.handle_command.bind(viewer);
  viewer.handle_command = function (cmd) {
    if (cmd.type === "set_object" && cmd.object && cmd.object.geometries) {
      cmd.object.geometries.forEach(function (geometry) {
        var data = geometry.data;
        if (!data) return;
        for (var name in (data.attributes || {})) {
          resolve(data.attributes[name]);
        }
        resolve(data.index);
      });
    }
    handle(cmd);
  };
  commands.forEach(function (command) {
    viewer.handle_command_bytearray(bytes(command));
  });
  var box = document.getElementById("posegen-full-region");
  if (box) {
    box.addEventListener("change", function () {
      toggles.forEach(function (pair) {
        viewer.handle_command({type: "set_property", path: pair[0],
                               property: "visible", value: !box.checked});
        viewer.handle_command({type: "set_property", path: pair[1],
                               property: "visible", value: box.checked});
      });
    });
  }
})();
"""

_LEGEND_STYLE = """
#posegen-legend {
  position: absolute; top: 6px; left: 6px; max-width: 255px;
  padding: 5px 8px; border-radius: 5px; z-index: 10;
  background: rgba(255, 255, 255, 0.85); color: #111;
  font: 11px/1.3 sans-serif;
}
#posegen-legend h1 { font-size: 12px; margin: 0 0 4px 0; }
#posegen-legend ul { list-style: none; margin: 0; padding: 0; }
#posegen-legend .swatch {
  display: inline-block; width: 12px; height: 12px; margin-right: 6px;
  vertical-align: -2px; border-radius: 2px;
}
#posegen-legend .line { height: 4px; vertical-align: 2px; }
#posegen-legend .outline {
  width: 8px; height: 8px; border: 2px solid; background: none;
}
#posegen-legend label { display: block; margin-top: 4px; }
#posegen-legend .hint { margin-top: 3px; color: #555; font-size: 10px; }
"""

_PAGE_STYLE = (
    """
body { margin: 0; }
#meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }
"""
    + _LEGEND_STYLE
)


def _legend_html(
    title: str, legend: Sequence[tuple[str, str, str]], toggle: bool
) -> str:
    """The inside of the legend panel: heading, entries, hints.

    Args:
        title: Heading.
        legend: (CSS colour, swatch kind, text) entries.
        toggle: Add the "show all of P" box.
    """
    items = []
    for color, swatch, text in legend:
        style = (
            f"border-color: {color}"
            if swatch == "outline"
            else f"background: {color}"
        )
        items.append(
            f'<li><span class="swatch {swatch}" style="{style}"></span>'
            f"{html_escape.escape(text)}</li>"
        )
    box = (
        '<label><input type="checkbox" id="posegen-full-region"> '
        "show all of P (also under the floor)</label>"
        if toggle
        else ""
    )
    return (
        f"<h1>{html_escape.escape(title)}</h1>"
        f"<ul>{''.join(items)}</ul>{box}"
        '<div class="hint">drag: rotate, scroll: zoom; Open Controls: '
        "hide parts</div>"
    )


#: Added to meshcat's page by the live server: the legend panel, filled
#: from ``/posegen/overlay.json`` (written by the client) every second.
_LIVE_OVERLAY = (
    f"<style>{_LEGEND_STYLE}</style>\n"
    '<div id="posegen-legend" hidden></div>\n'
    """<script>
(function () {
  var panel = document.getElementById("posegen-legend"), last = null;
  function poll() {
    fetch("/posegen/overlay.json", {cache: "no-store"})
      .then(function (r) { return r.ok ? r.text() : null; })
      .then(function (text) {
        if (text === null || text === last) { return; }
        last = text;
        var data = JSON.parse(text);
        if (data.title) { document.title = data.title; }
        panel.innerHTML = data.html || "";
        panel.hidden = !data.html;
      })
      .catch(function () {});
  }
  poll();
  setInterval(poll, 1000);
})();
</script>
"""
)


def _page(
    title: str,
    legend: Sequence[tuple[str, str, str]] | None,
    toggles: Sequence[tuple[str, str]],
    commands: Sequence[bytes],
    blobs: Mapping[str, str],
) -> str:
    """The static page of an offline scene.

    Args:
        title: Page title and legend heading.
        legend: (CSS colour, swatch kind, text) entries; None draws no
            legend panel (nor the "show all of P" box).
        toggles: (clipped, whole) scene paths switched by the "show all
            of P" box (no box without them).
        commands: meshcat commands (msgpack), replayed in order.
        blobs: Stored mesh arrays (base64 by key) the commands refer to.

    Returns:
        The HTML text.
    """
    from meshcat.servers.zmqserver import VIEWER_ROOT

    script = (Path(VIEWER_ROOT) / "main.min.js").read_text(encoding="utf-8")
    legend_html = (
        '<div id="posegen-legend">'
        f"{_legend_html(title, legend, bool(toggles))}</div>"
        if legend is not None
        else ""
    )
    encoded = [base64.b64encode(c).decode("ascii") for c in commands]
    return (
        "<!DOCTYPE html>\n<html>\n<head>\n<meta charset=utf-8>\n"
        f"<title>{html_escape.escape(title)}</title>\n"
        f"<style>{_PAGE_STYLE}</style>\n</head>\n<body>\n"
        f'<div id="meshcat-pane"></div>\n{legend_html}\n'
        f"<script>{script}</script>\n"
        '<script type="application/json" id="posegen-blobs">'
        f"{_json_script(dict(blobs))}</script>\n"
        '<script type="application/json" id="posegen-commands">'
        f"{_json_script(encoded)}</script>\n"
        '<script type="application/json" id="posegen-toggles">'
        f"{_json_script([list(t) for t in toggles])}</script>\n"
        "<script>\nvar viewer = new MeshCat.Viewer("
        'document.getElementById("meshcat-pane"));\n'
        f"{_PAGE_SCRIPT}</script>\n</body>\n</html>\n"
    )


def _default_title(path: Path, postures: Mapping[str, Any]) -> str:
    """``"<scene>: static and robust postures of talos"`` for a page.

    The scene is the file's stem, or its folder's name for a file named
    ``viewer.html`` or ``index.html`` (the demo writes
    ``<scenario>/viewer.html``).
    """
    scene = path.stem
    if scene in ("viewer", "index") and path.parent.name:
        scene = path.parent.name
    robots = {str(p.get("robot")) for p in postures.values() if p.get("robot")}
    names = list(postures)
    kinds = (
        ", ".join(names[:-1]) + " and " + names[-1]
        if len(names) > 1
        else "".join(names)
    )
    robot = f" of {robots.pop()}" if len(robots) == 1 else ""
    return f"{scene}: {kinds} posture{'s' if len(names) > 1 else ''}{robot}"


def export_html(
    postures: Mapping[str, Mapping[str, Any]],
    path: str | Path,
    *,
    robot: RobotModel | None = None,
    spacing: float = 1.2,
    static_polygon: Any = None,
    title: str | None = None,
    meshes: MeshKind = "visual",
    mesh_resolution: float | None = MESH_RESOLUTION,
) -> Path:
    """Write one HTML scene with several postures side by side along y.

    Each posture gets its label over the robot ("static", "robust"), and
    the page a title and a legend. With talos' visual meshes the page of
    two postures weighs about 2.8 MB (meshcat's own export: 22 MB).

    Args:
        postures: Posture-v1 documents by scene name (e.g. ``"static"``
            and ``"robust"``), placed from +y to -y in this order.
        path: Output HTML file.
        robot: Model of the postures' robot (loaded by name if None).
        spacing: Distance between consecutive postures along y [m].
        static_polygon: Optional 2D region drawn as a prism with every
            posture.
        title: Page title; defaults to the scene (file stem, or folder
            of a ``viewer.html``), the postures and the robot.
        meshes: ``"visual"`` or ``"collision"`` meshes (see
            :class:`SceneViewer`).
        mesh_resolution: Mesh simplification cell [m], or None.

    Returns:
        The path written.
    """
    out = Path(path)
    with SceneViewer(
        robot,
        meshes=meshes,
        mesh_resolution=mesh_resolution,
        title=title if title is not None else _default_title(out, postures),
    ) as viewer:
        count = len(postures)
        for i, (name, posture) in enumerate(postures.items()):
            y = spacing * ((count - 1) / 2 - i)
            viewer.add_posture(
                posture,
                name=name,
                offset=(0.0, y, 0.0),
                static_polygon=static_polygon,
            )
        # Looking at the middle of the postures from the front right,
        # shifted so that they stand right of the legend (top left).
        position = np.array([1.5 + 0.35 * count, -1.0 - 0.35 * count, 1.45])
        target = np.array([0.0, 0.0, 0.8])
        right = np.cross(target - position, [0.0, 0.0, 1.0])
        shift = -LEGEND_SHIFT * right / np.linalg.norm(right)
        viewer.set_camera(position=position + shift, target=target + shift)
        return viewer.save_html(out)


def export_sequence_html(
    configurations: Sequence[npt.ArrayLike],
    path: str | Path,
    *,
    robot: RobotModel,
    labels: Sequence[str] | None = None,
    contacts: Sequence[Sequence[Mapping[str, Any]]] | None = None,
    environment: Sequence[Mapping[str, Any]] | None = None,
    frames_per_posture: int = FRAMES_PER_POSTURE,
    transition_frames: int = TRANSITION_FRAMES,
    fps: float = ANIMATION_FPS,
    repetitions: int = 1,
    title: str | None = None,
    meshes: MeshKind = "visual",
    mesh_resolution: float | None = MESH_RESOLUTION,
) -> Path:
    """Write one HTML page animating the robot through a posture sequence.

    See :meth:`SceneViewer.add_sequence`. The page is self-contained,
    with the meshes once: about 3.4 MB for talos and five postures at the
    default frame counts.

    Args:
        configurations: Postures in Pinocchio order, each of shape (nq,).
        path: Output HTML file.
        robot: Model of the robot.
        labels: One text per posture.
        contacts: Per posture, a ``"contacts"`` list of a posture-v1
            document.
        environment: Obstacles of a posture-v1 document, drawn once.
        frames_per_posture: Frames each posture is held (>= 1).
        transition_frames: Frames of each transition (>= 1).
        fps: Frame rate [frames / s].
        repetitions: Number of times the animation plays (>= 1).
        title: Page title; defaults to the file's stem and the robot.
        meshes: ``"visual"`` or ``"collision"`` meshes.
        mesh_resolution: Mesh simplification cell [m], or None.

    Returns:
        The path written.

    Raises:
        InvalidInputError: See :meth:`SceneViewer.add_sequence`.
    """
    out = Path(path)
    with SceneViewer(
        robot,
        meshes=meshes,
        mesh_resolution=mesh_resolution,
        title=(
            title
            if title is not None
            else f"{out.stem}: {len(configurations)} postures of {robot.name}"
        ),
    ) as viewer:
        viewer.add_sequence(
            configurations,
            robot=robot,
            labels=labels,
            contacts=contacts,
            environment=environment,
            frames_per_posture=frames_per_posture,
            transition_frames=transition_frames,
            fps=fps,
            repetitions=repetitions,
        )
        viewer.set_camera(position=(2.6, -1.6, 1.5), target=(0.0, 0.0, 0.6))
        return viewer.save_html(out)
