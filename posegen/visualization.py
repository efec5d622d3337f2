r"""MeshCat scenes of postures, contacts, forces and CoM regions.

This is the only module of the project that imports :mod:`meshcat`; the
compute code never does. A :class:`SceneViewer` draws, for one or more
``posegen/posture-v1`` documents (plain dicts, so this module does not
depend on the solver's classes):

* the robot in its posture, through Pinocchio's
  :class:`~pinocchio.visualize.MeshcatVisualizer` with the visual meshes,
  every mesh recoloured with one colour per posture;
* each contact point with its linearised-free friction cone (apex at the
  point, axis along the normal, half-angle :math:`\arctan \mu`, height
  :data:`CONE_HEIGHT`) and its contact force as an arrow of
  :data:`FORCE_SCALE` metres per newton;
* the CoM as a sphere, its ground projection and the vertical between them;
* the CoM region: a 2D static polygon as a vertical prism, a 3D robust
  polyhedron :math:`P` as a translucent mesh (inner approximation) inside a
  wireframe (outer approximation).

Two postures (e.g. static and robust) go side by side in one scene, each
under its own MeshCat path ``/meshcat/<name>`` shifted by an offset, so
that either can be hidden from the viewer's controls.

A contact sequence (standing, hand on a rail, lift a foot, step up,
release the hand...) is animated by :meth:`SceneViewer.add_sequence` and
:func:`export_sequence_html`: the meshes are loaded once and a meshcat
animation moves them from posture to posture, holding each and blending
consecutive ones along :func:`pinocchio.interpolate`, with each
posture's contacts and label shown while it is held.

Two back ends:

* **offline** (default): the MeshCat commands are recorded in-process in a
  scene tree and :meth:`SceneViewer.static_html` returns a self-contained
  HTML page (the viewer's JavaScript and every mesh inlined) that opens
  from a file with no network and no server process;
* **live** (``live=True``): a MeshCat server process is started with both
  its ZeroMQ socket and its web server bound to ``127.0.0.1`` only
  (meshcat 0.3.2's own server listens on all interfaces), and stopped by
  :meth:`SceneViewer.close` or on leaving the ``with`` block.

Example:
    >>> from posegen.visualization import SceneViewer
    >>> with SceneViewer() as viewer:  # doctest: +SKIP
    ...     viewer.add_posture(static_doc, name="static", offset=(0, 0.6, 0))
    ...     viewer.add_posture(robust_doc, name="robust", offset=(0, -0.6, 0))
    ...     viewer.save_html("out/talos_feet.html")
"""

from __future__ import annotations

import atexit
import contextlib
import io
import logging
import os
import select
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import meshcat
import meshcat.geometry as mg
import meshcat.transformations as mtf
import numpy as np
import numpy.typing as npt
import pinocchio as pin
import umsgpack
from meshcat.animation import Animation, AnimationClip
from meshcat.commands import SetAnimation
from meshcat.servers.tree import SceneTree
from pinocchio.visualize import MeshcatVisualizer

from robust_region.contacts import frame_from_normal

from .exceptions import InvalidInputError, ViewerError

with warnings.catch_warnings():
    # meshcat 0.3.2 imports the deprecated zmq.eventloop.ioloop.
    warnings.simplefilter("ignore", DeprecationWarning)
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

if TYPE_CHECKING:
    from robots import RobotModel

__all__ = [
    "ANIMATION_FPS",
    "COLORS",
    "CONE_HEIGHT",
    "FORCE_SCALE",
    "FRAMES_PER_POSTURE",
    "Keyframe",
    "LOOPBACK",
    "SceneViewer",
    "TRANSITION_FRAMES",
    "arrow_mesh",
    "cone_mesh",
    "export_html",
    "export_sequence_html",
    "polyhedron_edges",
    "polyhedron_mesh",
    "prism_mesh",
    "sequence_keyframes",
]

logger = logging.getLogger(__name__)

#: Length of a force arrow per newton of force [m/N] (1 mm per N: the
#: weight of a 90 kg robot spread on 8 foot corners gives 11 cm arrows).
FORCE_SCALE = 1e-3

#: Height of the drawn friction cones along the contact normal [m].
CONE_HEIGHT = 0.08

#: Radius of the CoM sphere [m].
COM_RADIUS = 0.03

#: Default height of the prism drawn for a 2D CoM polygon [m], used when
#: the posture has no CoM height to go by.
PRISM_HEIGHT = 1.2

#: Number of vertical edges drawn for a prism's wireframe.
PRISM_VERTICALS = 12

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

_CONE_COLOR = 0x33AA55
_FORCE_COLOR = 0xDD2222
_COM_COLOR = 0x111111
_INNER_COLOR = 0x22AA88
_OUTER_COLOR = 0x555555
_PRISM_COLOR = 0x3388DD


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
    """
    import tornado.ioloop

    host = sys.argv[1] if len(sys.argv) > 1 else LOOPBACK
    parent = os.getppid()

    class LoopbackBridge(ZMQWebSocketBridge):
        """meshcat's bridge whose web server listens on ``self.host``."""

        def make_app(self) -> Any:
            app = super().make_app()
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
        code = "from posegen.visualization import _serve; _serve()"
        self.process = subprocess.Popen(
            [sys.executable, "-u", "-c", code, host],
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
        atexit.unregister(self.stop)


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


def _hex_color(rgba: Sequence[float]) -> int:
    """``0xRRGGBB`` of an RGBA colour in [0, 1]."""
    r, g, b = (int(round(255 * min(max(c, 0.0), 1.0))) for c in rgba[:3])
    return (r << 16) | (g << 8) | b


def _mesh(
    vertices: np.ndarray,
    faces: np.ndarray,
    color: int,
    opacity: float = 1.0,
) -> mg.Mesh:
    material = mg.MeshLambertMaterial(
        color=color, opacity=opacity, transparent=opacity < 1.0
    )
    return mg.Mesh(
        mg.TriangularMeshGeometry(
            vertices, np.asarray(faces, dtype=np.uint32)
        ),
        material,
    )


def _segments(points: np.ndarray, color: int, linewidth: float = 2.0) -> Any:
    return mg.LineSegments(
        mg.PointsGeometry(np.asarray(points, dtype=np.float32).T),
        mg.LineBasicMaterial(color=color, linewidth=linewidth),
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


def _region_set(data: Any, dimension: int) -> tuple[np.ndarray, Any]:
    """Vertices and facets (3D) of an inner/outer set of a region."""
    if isinstance(data, Mapping):
        vertices = np.asarray(data["vertices"], dtype=float)
        A = np.asarray(data["A"], dtype=float)
        b = np.asarray(data["b"], dtype=float)
    else:
        vertices = np.asarray(data.vertices, dtype=float)
        A = np.asarray(data.A, dtype=float)
        b = np.asarray(data.b, dtype=float)
    if vertices.ndim != 2 or vertices.shape[1] != dimension:
        raise InvalidInputError(
            "region.vertices", vertices, f"expected shape (n, {dimension})"
        )
    if dimension == 2:
        return vertices, None
    from robust_region.polyhedron import Polyhedron

    return vertices, Polyhedron(A, b, vertices).facets(tol=1e-6)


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


def _label_mesh(text: str, height: float = LABEL_HEIGHT) -> mg.Mesh:
    """A flat box textured with ``text`` (white on dark grey).

    Its text reads on the box's +z face, left to right along +x and up
    along +y.

    Args:
        text: The label.
        height: Height of the box [m]; the width follows the text.

    Returns:
        The textured mesh.
    """
    # Pillow comes with matplotlib, a dependency of the project.
    from PIL import Image, ImageDraw, ImageFont

    font = ImageFont.load_default(size=48)
    left, top, right, bottom = ImageDraw.Draw(
        Image.new("RGBA", (1, 1))
    ).textbbox((0, 0), text, font=font)
    margin = 12
    size = (int(right - left) + 2 * margin, int(bottom - top) + 2 * margin)
    image = Image.new("RGBA", size, (40, 40, 40, 200))
    ImageDraw.Draw(image).text(
        (margin - left, margin - top), text, font=font, fill="white"
    )
    buffer = io.BytesIO()
    image.save(buffer, format="PNG")
    texture = mg.ImageTexture(image=mg.PngImage(buffer.getvalue()))
    width = height * size[0] / size[1]
    return mg.Mesh(
        mg.Box([width, height, 0.002]),
        mg.MeshBasicMaterial(map=texture, transparent=True),
    )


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
    """Position and quaternion tracks of every visual geometry node.

    At each keyframe the configuration is interpolated on the
    configuration manifold (:func:`pinocchio.interpolate`, which moves a
    free flyer along an SE(3) geodesic), and each geometry's placement is
    the one MeshcatVisualizer would display (see
    :func:`_scale_correction` for mirrored meshes).

    Args:
        visualizer: The visualizer that loaded the meshes (node paths).
        robot: The robot model.
        configurations: Postures :math:`q_k`, checked.
        keyframes: Timeline from :func:`sequence_keyframes`.
        fps: Frame rate [frames / s].

    Returns:
        An animation clip per node path.
    """
    model = robot.model
    data = model.createData()
    geometries = list(robot.visual_model.geometryObjects)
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
    """

    def __init__(
        self,
        robot: RobotModel | None = None,
        *,
        live: bool = False,
        host: str = LOOPBACK,
        startup_timeout: float = SERVER_STARTUP_TIMEOUT,
    ) -> None:
        """Create an empty scene.

        Args:
            robot: Model drawn for every posture; if None, each posture's
                ``"robot"`` name is loaded with :func:`robots.load_robot`.
            live: Start a MeshCat server (on ``host``) for a browser.
            host: Address the live server binds to. Only loopback
                addresses are accepted.
            startup_timeout: Seconds to wait for the server to start.

        Raises:
            InvalidInputError: A non-loopback ``host``.
            ViewerError: The server did not start.
        """
        if not (host.startswith("127.") or host == "::1"):
            raise InvalidInputError(
                "host", host, "the viewer only binds to loopback addresses"
            )
        self.live = live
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
        self.postures: list[str] = []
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

    def _check_open(self) -> None:
        if self._closed:
            raise ViewerError("the viewer is closed")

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
    ) -> None:
        """Draw the robot's visual meshes in configuration ``q``.

        Args:
            q: Configuration in Pinocchio order, shape (nq,).
            name: Scene path ``/meshcat/<name>/robot``.
            robot: Model; defaults to the viewer's robot.
            color: RGBA in [0, 1] for every mesh; None keeps the URDF
                colours.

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
        self._load_robot(q_, name, model, color)

    def _load_robot(
        self,
        q: np.ndarray,
        name: str,
        robot: RobotModel,
        color: Sequence[float] | None,
    ) -> MeshcatVisualizer:
        """Load the visual meshes under ``<name>/robot``, placed at ``q``."""
        visualizer = MeshcatVisualizer(robot.model, None, robot.visual_model)
        visualizer.initViewer(viewer=self.visualizer[name])
        visualizer.loadViewerModel(
            rootNodeName="robot",
            visual_color=None if color is None else list(color),
        )
        visualizer.display(q)
        return visualizer

    def add_contacts(
        self,
        contacts: Sequence[Mapping[str, Any]],
        *,
        name: str = "posture",
        force_scale: float = FORCE_SCALE,
        cone_height: float = CONE_HEIGHT,
    ) -> int:
        """Draw contact points, friction cones and force arrows.

        Args:
            contacts: The ``"contacts"`` list of a posture-v1 document:
                each with ``"surface"`` and ``"points"``, each point with
                ``"world"`` [m], ``"normal"``, ``"friction"`` and
                optionally ``"force"`` [N].
            name: Scene path ``/meshcat/<name>/contacts``.
            force_scale: Arrow length per newton [m/N].
            cone_height: Height of the friction cones [m].

        Returns:
            The number of contact points drawn.

        Raises:
            InvalidInputError: Missing or malformed fields.
        """
        self._check_open()
        count = 0
        root = self.visualizer[name]["contacts"]
        for i, contact in enumerate(contacts):
            surface = str(contact.get("surface", f"contact_{i}"))
            for j, point in enumerate(contact.get("points", [])):
                where = f"contacts[{i}].points[{j}]"
                p = _vector_field(point, "world", where)
                n = _vector_field(point, "normal", where)
                mu = float(point.get("friction", np.nan))
                if not mu > 0.0:
                    raise InvalidInputError(
                        f"{where}.friction", mu, "must be positive"
                    )
                node = root[surface][str(j)]
                node["point"].set_object(
                    mg.Sphere(0.008), mg.MeshLambertMaterial(color=0x000000)
                )
                node["point"].set_transform(mtf.translation_matrix(p))
                node["cone"].set_object(
                    _mesh(
                        *cone_mesh(p, n, np.arctan(mu), cone_height),
                        _CONE_COLOR,
                        opacity=0.35,
                    )
                )
                force = point.get("force")
                if force is not None:
                    f = _vector_field(point, "force", where)
                    if np.linalg.norm(f) * force_scale > 1e-4:
                        node["force"].set_object(
                            _mesh(
                                *arrow_mesh(p, force_scale * f), _FORCE_COLOR
                            )
                        )
                count += 1
        return count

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

    def add_region(
        self,
        region: Any,
        *,
        name: str = "posture",
        z_range: tuple[float, float] | None = None,
        key: str = "region",
    ) -> None:
        """Draw a CoM region: a 2D prism or a 3D polyhedron.

        The inner approximation is a translucent mesh, the outer one a
        wireframe.

        Args:
            region: A ``robust_region/region-v1`` dict or a
                :class:`robust_region.region.Region`.
            name: Scene path ``/meshcat/<name>/<key>``.
            z_range: Bottom and top of a 2D prism [m]; defaults to
                ``(0, PRISM_HEIGHT)``.
            key: Sub-path, e.g. ``"region"`` or ``"static_polygon"``.

        Raises:
            InvalidInputError: Malformed region.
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
        inner_vertices, inner_facets = _region_set(get("inner"), dimension)
        outer_vertices, outer_facets = _region_set(get("outer"), dimension)
        if dimension == 2:
            z0, z1 = z_range if z_range is not None else (0.0, PRISM_HEIGHT)
            node["inner"].set_object(
                _mesh(*prism_mesh(inner_vertices, z0, z1), _PRISM_COLOR, 0.25)
            )
            node["outer"].set_object(
                _segments(
                    prism_edges(outer_vertices, z0, z1, PRISM_VERTICALS),
                    _OUTER_COLOR,
                )
            )
            return
        node["inner"].set_object(
            _mesh(
                *polyhedron_mesh(inner_vertices, inner_facets),
                _INNER_COLOR,
                0.35,
            )
        )
        node["outer"].set_object(
            _segments(
                polyhedron_edges(outer_vertices, outer_facets), _OUTER_COLOR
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
        force_scale: float = FORCE_SCALE,
        cone_height: float = CONE_HEIGHT,
    ) -> None:
        """Draw a whole posture-v1 document under ``/meshcat/<name>``.

        Args:
            posture: ``posegen/posture-v1`` dict: ``"robot"``, ``"q"``,
                ``"com"``, ``"contacts"`` and optionally ``"region"``.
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
            force_scale: Arrow length per newton [m/N].
            cone_height: Friction cone height [m].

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
        self.add_robot(posture["q"], name=name, robot=robot, color=color)
        com = _vector_field(posture, "com", "posture")
        self.add_com(com, name=name)
        self.add_contacts(
            posture.get("contacts", []),
            name=name,
            force_scale=force_scale,
            cone_height=cone_height,
        )
        environment = posture.get("environment")
        if environment:
            self.add_environment(environment, name=name)
        z_range = (0.0, float(com[2]) + 0.2)
        region = posture.get("region")
        if show_region and region is not None:
            self.add_region(region, name=name, z_range=z_range)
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

    def add_environment(
        self,
        obstacles: Sequence[Mapping[str, Any]],
        *,
        name: str = "posture",
        color: int = 0x8B7D6B,
        opacity: float = 0.7,
    ) -> None:
        """Draw the obstacles a posture avoids under ``<name>/environment``.

        Half-spaces are drawn as a 2 m square slab 2 cm thick whose top is
        3 mm under their plane (so that it does not flicker against the
        scene's ground slab), boxes as boxes, bars as cylinders with
        spherical caps.

        Args:
            obstacles: Obstacle objects of a posture-v1 document (see
                :func:`posegen.environment.obstacle_from_dict`).
            name: Posture the obstacles belong to.
            color: ``0xRRGGBB``.
            opacity: In [0, 1].

        Raises:
            InvalidInputError: On a malformed obstacle.
        """
        from .environment import Bar, Box, HalfSpace, obstacle_from_dict

        self._check_open()
        material = mg.MeshLambertMaterial(
            color=color, opacity=opacity, transparent=opacity < 1.0
        )
        for item in obstacles:
            obstacle = obstacle_from_dict(item)
            node = self.visualizer[f"{name}/environment/{obstacle.name}"]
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
                for end, point in (("a", obstacle.a), ("b", obstacle.b)):
                    cap = self.visualizer[
                        f"{name}/environment/{obstacle.name}_{end}"
                    ]
                    cap.set_object(mg.Sphere(obstacle.radius), material)
                    cap.set_transform(mtf.translation_matrix(point))
            transform = np.eye(4)
            transform[:3, :3] = rotation
            transform[:3, 3] = centre
            node.set_transform(transform)

    def add_sequence(
        self,
        configurations: Sequence[npt.ArrayLike],
        *,
        name: str = "sequence",
        robot: RobotModel | None = None,
        color: Sequence[float] | None = None,
        labels: Sequence[str] | None = None,
        contacts: Sequence[Sequence[Mapping[str, Any]]] | None = None,
        environment: Sequence[Mapping[str, Any]] | None = None,
        offset: npt.ArrayLike = (0.0, 0.0, 0.0),
        frames_per_posture: int = FRAMES_PER_POSTURE,
        transition_frames: int = TRANSITION_FRAMES,
        fps: float = ANIMATION_FPS,
        repetitions: int = 1,
        play: bool = True,
        label_position: npt.ArrayLike = (0.0, 0.0, 2.0),
        force_scale: float = FORCE_SCALE,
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
        counts, 126 keyframes), not by a copy of the meshes (10.6 MB) per
        posture.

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
                drawn at ``label_position`` facing +x.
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
            force_scale: Contact force arrow length per newton [m/N].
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
        force_scale: float,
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
        placement = np.eye(4)
        # Text on the label's +z face, turned to face +x, z up.
        placement[:3, :3] = np.array(
            [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
        )
        placement[:3, 3] = np.asarray(label_position, dtype=float).reshape(3)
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
                label = self.visualizer[step]["label"]
                label.set_object(_label_mesh(str(labels[k])))
                label.set_transform(placement)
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

    def static_html(self) -> str:
        """Self-contained HTML page of the scene (opens from a file).

        Returns:
            The page; about 11 MB per talos robot drawn, plus about 0.8 MB
            for the animation of a 5-posture talos sequence at the default
            frame counts.
        """
        self._check_open()
        try:
            return str(self.visualizer.static_html())
        except Exception as exn:  # zmq.Again on a dead server, etc.
            raise ViewerError(f"cannot export the scene: {exn}") from exn

    def save_html(self, path: str | Path) -> Path:
        """Write :meth:`static_html` to ``path`` (parents created).

        Args:
            path: Output file.

        Returns:
            The path written.
        """
        out = Path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(self.static_html(), encoding="utf-8")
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


def export_html(
    postures: Mapping[str, Mapping[str, Any]],
    path: str | Path,
    *,
    robot: RobotModel | None = None,
    spacing: float = 1.2,
    static_polygon: Any = None,
) -> Path:
    """Write one HTML scene with several postures side by side along y.

    Args:
        postures: Posture-v1 documents by scene name (e.g. ``"static"``
            and ``"robust"``), placed from +y to -y in this order.
        path: Output HTML file.
        robot: Model of the postures' robot (loaded by name if None).
        spacing: Distance between consecutive postures along y [m].
        static_polygon: Optional 2D region drawn as a prism with every
            posture.

    Returns:
        The path written.
    """
    with SceneViewer(robot) as viewer:
        count = len(postures)
        for i, (name, posture) in enumerate(postures.items()):
            y = spacing * ((count - 1) / 2 - i)
            viewer.add_posture(
                posture,
                name=name,
                offset=(0.0, y, 0.0),
                static_polygon=static_polygon,
            )
        viewer.set_camera(
            position=(2.2 + 0.4 * count, -1.2 - 0.4 * count, 1.5),
            target=(0.0, 0.0, 0.6),
        )
        return viewer.save_html(path)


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
) -> Path:
    """Write one HTML page animating the robot through a posture sequence.

    See :meth:`SceneViewer.add_sequence`. The page is self-contained,
    with the meshes once: 12.4 MB for talos and five postures at the
    default frame counts, against 11.5 MB for one static posture.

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

    Returns:
        The path written.

    Raises:
        InvalidInputError: See :meth:`SceneViewer.add_sequence`.
    """
    with SceneViewer(robot) as viewer:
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
        return viewer.save_html(path)
