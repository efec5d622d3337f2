"""Tests of :mod:`posegen.visualization` (MeshCat scenes and servers)."""

from __future__ import annotations

import base64
import importlib.util
import os
import re
import socket
import subprocess
import sys
import tempfile
import textwrap
import time
import urllib.request
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

pytest.importorskip("meshcat")

from posegen.exceptions import InvalidInputError, ViewerError  # noqa: E402
from posegen.visualization import (  # noqa: E402
    SceneViewer,
    arrow_mesh,
    cone_mesh,
    export_html,
    export_sequence_html,
    polyhedron_edges,
    polyhedron_mesh,
    prism_mesh,
    sequence_keyframes,
)
from robust_region.polyhedron import polyhedron_from_vertices  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "out"
CHROMIUM = Path("/usr/bin/chromium")


# ---------------------------------------------------------------------------
# Helpers.


def _signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Volume enclosed by a closed, outward-oriented triangle mesh [m^3]."""
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _posture_document(robot, forces: bool = True) -> dict:
    """A posture-v1 dict of talos standing in half-sitting."""
    from robots import surface_placement

    q = robot.postures["half_sitting"]
    data = robot.model.createData()
    com = pin.centerOfMass(robot.model, data, q)
    weight = float(pin.computeTotalMass(robot.model)) * 9.81
    contacts = []
    for name in ("left_foot", "right_foot"):
        surface = robot.surfaces[name]
        placement = surface_placement(robot, surface, q)
        normal = placement.rotation[:, 2]
        points = []
        for p in surface.points:
            point = {
                "world": placement.act(p).tolist(),
                "normal": normal.tolist(),
                "friction": 0.7,
            }
            if forces:
                point["force"] = (weight / 8 * normal).tolist()
            points.append(point)
        contacts.append(
            {"surface": name, "frame": surface.frame, "points": points}
        )
    square = [[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]]
    polygon = {
        "vertices": square,
        "A": [[0, -1], [1, 0], [0, 1], [-1, 0]],
        "b": [0.1] * 4,
    }
    return {
        "format": "posegen/posture-v1",
        "robot": "talos",
        "q": q.tolist(),
        "com": com.tolist(),
        "contacts": contacts,
        "region": {"dimension": 2, "inner": polygon, "outer": polygon},
    }


@pytest.fixture(scope="module")
def talos():
    """The talos model (loaded once)."""
    from robots import load_robot

    return load_robot("talos")


def _process_gone(pid: int) -> bool:
    """True when ``pid`` has exited (absent, or a zombie nobody reaped)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return True
    state = next(
        line.split()[1] for line in status.splitlines() if line[:6] == "State:"
    )
    return state in ("Z", "X")


def _listening_sockets(pid: int) -> list[tuple[str, int]]:
    """(address, port) of the TCP sockets ``pid`` listens on (from /proc)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        with_target = os.readlink(fd)
        if with_target.startswith("socket:["):
            inodes.add(with_target[8:-1])
    found = []
    for table, size in (("tcp", 4), ("tcp6", 16)):
        lines = Path(f"/proc/net/{table}").read_text().splitlines()[1:]
        for line in lines:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if state != "0A" or inode not in inodes:  # 0A: LISTEN
                continue
            address_hex, port_hex = local.split(":")
            raw = bytes.fromhex(address_hex)
            # /proc prints each 32-bit word in host (little-endian) order.
            words = [raw[i : i + 4][::-1] for i in range(0, size, 4)]
            family = socket.AF_INET if size == 4 else socket.AF_INET6
            address = socket.inet_ntop(family, b"".join(words))
            found.append((address, int(port_hex, 16)))
    return found


def _non_loopback_address() -> str | None:
    """An IPv4 address of this machine other than 127.x, if any."""
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        # connect() on UDP sends nothing: it only picks a route.
        probe.connect(("10.255.255.255", 1))
        address = probe.getsockname()[0]
    except OSError:
        return None
    finally:
        probe.close()
    return None if address.startswith("127.") else address


# ---------------------------------------------------------------------------
# Imports.


def test_compute_modules_do_not_import_meshcat():
    """Only posegen.visualization imports meshcat (and never matplotlib)."""
    names = [
        "robust_region",
        "robust_region.region",
        "robust_region.io",
        "robust_region.plotting",
        "posegen",
        "posegen.kinematics",
        "posegen.problem",
        "posegen.solve",
        "posegen.regions",
        "posegen.scenario",
        "posegen.result",
        "posegen.compare",
        "posegen.cli",
        "posegen.demo",
        "robots",
    ]
    present = [n for n in names if importlib.util.find_spec(n) is not None]
    code = textwrap.dedent(
        f"""
        import importlib, sys
        for name in {present!r}:
            importlib.import_module(name)
        bad = sorted(m for m in sys.modules if m.split(".")[0] == "meshcat")
        assert not bad, bad
        assert "posegen.visualization" not in sys.modules
        assert "matplotlib" not in sys.modules, "matplotlib imported"
        """
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr


# ---------------------------------------------------------------------------
# Geometry.


@pytest.mark.parametrize("mu", [0.3, 0.7, 1.2])
def test_cone_mesh_has_friction_half_angle(mu):
    """Rim points make the angle atan(mu) with the normal at its height."""
    apex = np.array([0.1, -0.2, 0.3])
    axis = np.array([0.2, -0.1, 1.0])
    height = 0.08
    vertices, faces = cone_mesh(apex, axis, np.arctan(mu), height)
    np.testing.assert_allclose(vertices[0], apex)
    n = axis / np.linalg.norm(axis)
    rim = vertices[1:] - apex
    np.testing.assert_allclose(rim @ n, height, atol=1e-12)
    lateral = np.linalg.norm(rim - np.outer(rim @ n, n), axis=1)
    np.testing.assert_allclose(lateral / height, mu, rtol=1e-12)
    assert faces.shape == (24, 3) and faces.max() == 24


def test_cone_mesh_rejects_bad_angle():
    """A half-angle of pi/2 or more is not a cone."""
    with pytest.raises(InvalidInputError, match=r"half_angle: must be in"):
        cone_mesh([0, 0, 0], [0, 0, 1], np.pi / 2, 0.1)
    with pytest.raises(InvalidInputError, match=r"axis: expected a non-zero"):
        cone_mesh([0, 0, 0], [0, 0, 0], 0.5, 0.1)


def test_arrow_mesh_ends_at_tip():
    """The arrow spans exactly from its start to start + vector."""
    start = np.array([0.0, 0.1, 0.0])
    vector = np.array([0.03, -0.02, 0.12])
    vertices, faces = arrow_mesh(start, vector)
    u = vector / np.linalg.norm(vector)
    along = (vertices - start) @ u
    assert along.min() == pytest.approx(0.0, abs=1e-12)
    assert along.max() == pytest.approx(np.linalg.norm(vector))
    assert faces.max() < len(vertices)
    with pytest.raises(InvalidInputError, match="vector: expected a non-zero"):
        arrow_mesh(start, np.zeros(3))


def test_prism_mesh_is_closed_and_outward():
    """Signed volume of the prism mesh equals area times height."""
    square = np.array([[0, 0], [2, 0], [2, 1], [0, 1]], dtype=float)
    vertices, faces = prism_mesh(square, 0.5, 2.0)
    assert _signed_volume(vertices, faces) == pytest.approx(2.0 * 1.5)
    with pytest.raises(InvalidInputError, match="z_max: must be greater"):
        prism_mesh(square, 1.0, 1.0)


def test_polyhedron_mesh_and_edges_of_random_polytope(rng):
    """Fan-triangulated facets enclose the polytope's volume, once."""
    P = polyhedron_from_vertices(rng.normal(size=(40, 3)))
    vertices, faces = polyhedron_mesh(P.vertices, P.facets())
    assert _signed_volume(vertices, faces) == pytest.approx(P.volume)
    segments = polyhedron_edges(P.vertices, P.facets())
    # Euler: V - E + F = 2 for the merged facets.
    edges = len(segments) // 2
    assert len(P.vertices) - edges + len(P.facets()) == 2


# ---------------------------------------------------------------------------
# Offline scenes.


def test_scene_rejects_bad_input(talos):
    """Malformed documents and non-loopback hosts raise named errors."""
    with pytest.raises(InvalidInputError, match="host: the viewer only"):
        SceneViewer(talos, host="0.0.0.0")
    with SceneViewer(talos) as viewer:
        with pytest.raises(InvalidInputError, match="posture: expected"):
            viewer.add_posture({"com": [0, 0, 1]})
        with pytest.raises(InvalidInputError, match="q: expected 39 values"):
            viewer.add_robot([0.0, 1.0])
        document = _posture_document(talos)
        document["contacts"][0]["points"][0]["friction"] = 0.0
        with pytest.raises(InvalidInputError, match="friction: must be"):
            viewer.add_contacts(document["contacts"])
    with pytest.raises(ViewerError, match="the viewer is closed"):
        viewer.static_html()


def _screenshot(html: Path, png: Path) -> subprocess.Popen:
    profile = tempfile.mkdtemp(prefix="chromium-")
    return subprocess.Popen(
        [
            str(CHROMIUM),
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={profile}",
            f"--screenshot={png}",
            "--window-size=800,600",
            "--virtual-time-budget=8000",
            html.as_uri(),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def test_exported_html_renders_robot_in_chromium(talos):
    """The HTML export shows the robot in headless Chromium, offline.

    Criterion: the same scene is rendered with and without the robot; at
    least 2% of the pixels of the centre of the image must change.
    """
    if not CHROMIUM.exists():
        pytest.skip(
            f"{CHROMIUM} not found: install it with "
            "`apt-get update && apt-get install -y chromium`"
        )
    OUT.mkdir(exist_ok=True)
    document = _posture_document(talos)
    with_robot = export_html(
        {"static": document}, OUT / "test_viewer.html", robot=talos
    )
    html = with_robot.read_text()
    assert "<script" in html and "http://" not in html[-200000:]
    empty = OUT / "test_viewer_empty.html"
    with SceneViewer(talos) as viewer:
        viewer.add_com(document["com"], name="static")
        viewer.add_contacts(document["contacts"], name="static")
        viewer.add_region(document["region"], name="static", z_range=(0, 1))
        viewer.set_camera(position=(4.0, 0.0, 1.5), target=(0.0, 0.0, 0.7))
        viewer.save_html(empty)
    shots = {
        "robot": OUT / "test_viewer.png",
        "empty": OUT / "test_viewer_empty.png",
    }
    for png in shots.values():
        png.unlink(missing_ok=True)
    jobs = [
        _screenshot(with_robot, shots["robot"]),
        _screenshot(empty, shots["empty"]),
    ]
    for job in jobs:
        assert job.wait(timeout=60) == 0
    import matplotlib.image

    robot, background = (
        matplotlib.image.imread(shots[k])[..., :3] for k in ("robot", "empty")
    )
    assert robot.shape == background.shape == (600, 800, 3)
    centre = (slice(100, 500), slice(250, 550))
    changed = np.abs(robot[centre] - background[centre]).max(axis=2) > 0.1
    assert changed.mean() > 0.02, f"only {changed.mean():.2%} changed"
    assert robot[centre].std() > 0.05


# ---------------------------------------------------------------------------
# Live viewer.


def test_live_server_binds_loopback_only_and_stops():
    """Every listening socket is on 127.0.0.1; close() ends the process."""
    import meshcat.geometry as mg

    with SceneViewer(live=True) as viewer:
        pid = viewer.server_pid
        assert viewer.url is not None and viewer.url.startswith(
            "http://127.0.0.1:"
        )
        viewer.visualizer["box"].set_object(mg.Box([0.1, 0.2, 0.3]))
        sockets = _listening_sockets(pid)
        assert len(sockets) >= 2, sockets  # zmq + web server
        assert all(address == "127.0.0.1" for address, _ in sockets), sockets
        port = int(viewer.url.split(":")[2].split("/")[0])
        assert port in {p for _, p in sockets}
        with urllib.request.urlopen(viewer.url, timeout=10) as response:
            assert response.status == 200
            assert b"meshcat" in response.read().lower()
        other = _non_loopback_address()
        if other is not None:
            with pytest.raises(OSError):
                socket.create_connection((other, port), timeout=2).close()
        html = viewer.static_html()
        assert "MeshCat" in html
    assert _process_gone(pid)
    with pytest.raises(ViewerError, match="closed"):
        viewer.static_html()


def test_live_server_exits_with_its_parent():
    """A server whose client dies without close() does not survive it."""
    code = textwrap.dedent(
        """
        import os
        from posegen.visualization import SceneViewer
        viewer = SceneViewer(live=True)
        print(viewer.server_pid, flush=True)
        os._exit(0)  # no close(), no atexit handlers
        """
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    pid = int(result.stdout.split()[-1])
    deadline = time.monotonic() + 10.0
    while not _process_gone(pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _process_gone(pid), f"meshcat server {pid} survived its parent"


def test_no_meshcat_server_left_behind():
    """No child of this test process still runs a meshcat server."""
    me = str(os.getpid())
    left = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        ppid = stat.rsplit(")", 1)[1].split()[1]
        if ppid == me and b"_serve" in cmdline:
            left.append(int(entry.name))
    assert all(_process_gone(p) for p in left), left


def test_environment_is_drawn(talos):
    """Floor, box and bar of a posture's environment are in the scene."""
    document = _posture_document(talos)
    document["environment"] = [
        {
            "type": "plane",
            "name": "floor",
            "point": [0, 0, 0],
            "normal": [0, 0, 1],
        },
        {
            "type": "box",
            "name": "table",
            "center": [0.6, 0, 0.4],
            "rpy": [0, 0, 0.2],
            "size": [0.5, 1.0, 0.8],
        },
        {
            "type": "bar",
            "name": "rail",
            "a": [0.4, -0.5, 1.0],
            "b": [0.4, 0.5, 1.0],
            "radius": 0.02,
        },
    ]
    with SceneViewer(talos) as viewer:
        viewer.add_posture(document, name="robust")
        tree = viewer.visualizer.window.tree
        node = tree["meshcat"]["robust"]["environment"]
        for name in ("floor", "table", "rail", "rail_a", "rail_b"):
            assert name in node
            assert node[name].object is not None
        # The table is placed where it is: centre and yaw.
        transform = umsgpack.unpackb(node["table"].transform)["matrix"]
        matrix = np.asarray(transform, dtype=float).reshape(4, 4).T
        assert matrix[:3, 3] == pytest.approx([0.6, 0, 0.4])
        assert np.arctan2(matrix[1, 0], matrix[0, 0]) == pytest.approx(0.2)
    with SceneViewer(talos) as viewer:
        with pytest.raises(InvalidInputError, match="size"):
            viewer.add_environment(
                [
                    {
                        "type": "box",
                        "name": "b",
                        "center": [0, 0, 0],
                        "size": [0, 1, 1],
                    }
                ]
            )


# ---------------------------------------------------------------------------
# Posture sequences (animation).

SEQUENCE_LABELS = [
    "standing",
    "hand on rail",
    "lift foot",
    "step up",
    "release hand",
]


def _sequence(robot, rng, count: int = 5) -> list[np.ndarray]:
    """Half-sitting with small joint changes, and a moving free flyer.

    The base translates and yaws (so that the quaternion is interpolated),
    and the right arm and leg, whose meshes are mirrored, move.
    """
    reference = robot.postures["half_sitting"]
    model = robot.model
    configurations = []
    for k in range(count):
        q = reference.copy()
        q[7:] += rng.uniform(-0.1, 0.1, size=model.nq - 7)
        q[7:] = np.clip(
            q[7:], model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
        )
        yaw = pin.utils.rpyToMatrix(0.0, 0.0, 0.15 * k)
        q[:3] += [0.1 * k, 0.02 * k, 0.05 * (k % 2)]
        q[3:7] = pin.Quaternion(yaw @ pin.Quaternion(q[3:7]).matrix()).coeffs()
        configurations.append(q)
    return configurations


def _html_commands(html: str) -> list[dict]:
    """The meshcat commands replayed by a static HTML page, in order."""
    blobs = re.findall(r"base64,([A-Za-z0-9+/=]+)\"", html)
    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in blobs]


def _threejs_decompose(matrix: np.ndarray):
    """three.js ``Matrix4.decompose``: position, rotation and scale."""
    scale = np.linalg.norm(matrix[:3, :3], axis=0)
    if np.linalg.det(matrix[:3, :3]) < 0:
        scale[0] = -scale[0]
    return matrix[:3, 3], matrix[:3, :3] / scale, scale


def _key_value(track: dict, frame: int):
    """Value of a keyframe track at ``frame`` (step interpolation)."""
    values = [key["value"] for key in track["keys"] if key["time"] <= frame]
    return values[-1]


@pytest.fixture(scope="module")
def sequence_html(talos, tmp_path_factory):
    """A 5-posture talos sequence with labels, contacts and a rail."""
    rng = np.random.default_rng(20180201)
    configurations = _sequence(talos, rng)
    contacts = [
        _posture_document(talos, forces=k % 2 == 0)["contacts"][: 1 + k % 2]
        for k in range(5)
    ]
    rail = {
        "type": "bar",
        "name": "rail",
        "a": [0.4, -0.5, 1.0],
        "b": [0.4, 0.5, 1.0],
        "radius": 0.02,
    }
    path = export_sequence_html(
        configurations,
        tmp_path_factory.mktemp("sequence") / "talos_sequence.html",
        robot=talos,
        labels=SEQUENCE_LABELS,
        contacts=contacts,
        environment=[rail],
        frames_per_posture=10,
        transition_frames=8,
    )
    return configurations, path


def test_sequence_keyframes_timeline():
    """Two keyframes per hold, one per transition frame, in order."""
    keyframes = sequence_keyframes(
        5, frames_per_posture=10, transition_frames=8
    )
    assert len(keyframes) == 2 * 5 + 4 * 7
    frames = [kf.frame for kf in keyframes]
    assert frames == sorted(set(frames))
    assert frames[-1] == 5 * 10 + 4 * 8
    holds = [(kf.frame, kf.posture) for kf in keyframes if kf.fraction == 0]
    assert holds == [(f, k) for k in range(5) for f in (18 * k, 18 * k + 10)]
    fractions = [kf.fraction for kf in keyframes if kf.posture == 0][2:]
    assert fractions == pytest.approx(np.arange(1, 8) / 8)
    assert sequence_keyframes(1, frames_per_posture=3) == [
        (0, 0, 0.0),
        (3, 0, 0.0),
    ]
    with pytest.raises(InvalidInputError, match="count: expected an int"):
        sequence_keyframes(0)
    with pytest.raises(
        InvalidInputError, match="transition_frames: expected an int"
    ):
        sequence_keyframes(2, transition_frames=2.5)


def test_sequence_html_has_animation_after_meshes(talos, sequence_html):
    """One set_animation with a clip per mesh node, after the meshes.

    The meshes are in the page once (one set_object per visual geometry)
    and the viewer binds clips to the objects present when the
    animation arrives, so it must come after every set_object.
    """
    _, path = sequence_html
    commands = _html_commands(path.read_text())
    kinds = [c["type"] for c in commands]
    assert kinds.count("set_animation") == 1
    position = kinds.index("set_animation")
    assert position > max(
        i for i, kind in enumerate(kinds) if kind == "set_object"
    )
    animation = commands[position]
    assert animation["options"] == {"play": True, "repetitions": 1}
    visuals = "/meshcat/sequence/robot/visuals/"
    meshes = [
        c["path"]
        for c in commands
        if c["type"] == "set_object" and c["path"].startswith(visuals)
    ]
    names = [g.name for g in talos.visual_model.geometryObjects]
    assert sorted(meshes) == sorted(visuals + n for n in names)
    clips = {a["path"]: a["clip"] for a in animation["animations"]}
    steps = {f"/meshcat/sequence/steps/{k}" for k in range(5)}
    assert set(clips) == {visuals + n for n in names} | steps
    count = len(
        sequence_keyframes(5, frames_per_posture=10, transition_frames=8)
    )
    for name in names:
        tracks = {t["name"]: t for t in clips[visuals + name]["tracks"]}
        assert set(tracks) == {".position", ".quaternion"}
        assert clips[visuals + name]["fps"] == 30.0
        for track in tracks.values():
            assert len(track["keys"]) == count == 2 * 5 + 4 * 7
    # The environment and the labels are drawn once.
    drawn = {c["path"] for c in commands if c["type"] == "set_object"}
    assert "/meshcat/sequence/environment/rail" in drawn
    assert {f"/meshcat/sequence/steps/{k}/label" for k in range(5)} <= drawn


def test_sequence_keyframes_place_meshes_as_pinocchio(talos, sequence_html):
    """At every keyframe, each mesh is where Pinocchio places it.

    The keyframe's position and quaternion are composed with the scale
    three.js decomposes from the node's initial matrix (mirrored right
    limbs included), as the viewer does, and compared to
    ``oMg * diag(meshScale)`` from ``updateGeometryPlacements``: at the
    hold keyframes (the ends of each transition) for the postures
    themselves, in between for ``pinocchio.interpolate``.
    """
    from scipy.spatial.transform import Rotation

    configurations, path = sequence_html
    commands = _html_commands(path.read_text())
    animation = next(c for c in commands if c["type"] == "set_animation")
    clips = {a["path"]: a["clip"] for a in animation["animations"]}
    initial = {
        c["path"]: np.asarray(c["matrix"]).reshape(4, 4).T
        for c in commands
        if c["type"] == "set_transform"
    }
    model, visual_model = talos.model, talos.visual_model
    data, visual_data = model.createData(), pin.GeometryData(visual_model)
    keyframes = sequence_keyframes(
        5, frames_per_posture=10, transition_frames=8
    )
    # Holds are the postures themselves; transitions are checked at
    # every keyframe against pinocchio.interpolate.
    checks = [
        (
            frame,
            configurations[k]
            if u == 0.0
            else pin.interpolate(
                model, configurations[k], configurations[k + 1], u
            ),
        )
        for frame, k, u in keyframes
    ]
    assert sum(u == 0.0 for _, _, u in keyframes) == 10
    mirrored = 0
    for frame, q in checks:
        pin.updateGeometryPlacements(model, data, visual_model, visual_data, q)
        for i, geometry in enumerate(visual_model.geometryObjects):
            node = f"/meshcat/sequence/robot/visuals/{geometry.name}"
            _, _, scale = _threejs_decompose(initial[node])
            tracks = {t["name"]: t for t in clips[node]["tracks"]}
            for track in tracks.values():
                times = [key["time"] for key in track["keys"]]
                assert times == [kf.frame for kf in keyframes]
            position = _key_value(tracks[".position"], frame)
            quaternion = _key_value(tracks[".quaternion"], frame)
            shown = np.eye(4)
            shown[:3, :3] = Rotation.from_quat(quaternion).as_matrix() * scale
            shown[:3, 3] = position
            expected = visual_data.oMg[i].homogeneous @ np.diag(
                [*geometry.meshScale, 1.0]
            )
            np.testing.assert_allclose(shown, expected, atol=1e-9)
            mirrored += int(np.prod(geometry.meshScale) < 0)
    assert mirrored >= 10 * len(checks)


def test_sequence_steps_show_one_posture_at_a_time(sequence_html):
    """During each hold only that posture's contacts and label show."""
    _, path = sequence_html
    commands = _html_commands(path.read_text())
    animation = next(c for c in commands if c["type"] == "set_animation")
    clips = {a["path"]: a["clip"] for a in animation["animations"]}
    keyframes = sequence_keyframes(
        5, frames_per_posture=10, transition_frames=8
    )
    end = keyframes[-1].frame
    for frame, k, fraction in keyframes:
        visible = []
        for j in range(5):
            clip = clips[f"/meshcat/sequence/steps/{j}"]
            (track,) = clip["tracks"]
            assert track["name"] == ".visible"
            # Every clip lasts the whole animation (or it would loop).
            assert track["keys"][-1]["time"] == end
            visible.append(_key_value(track, frame))
        assert visible == [j == k for j in range(5)]
    contacts = [
        c["path"]
        for c in commands
        if c["type"] == "set_object" and "/contacts/" in c["path"]
    ]
    assert any(p.startswith("/meshcat/sequence/steps/1/") for p in contacts)


def test_sequence_rejects_bad_input(talos, rng):
    """Bad configurations, counts and options raise named errors."""
    configurations = _sequence(talos, rng, count=2)
    unnormalized = configurations[1].copy()
    unnormalized[3:7] *= 1.1
    with SceneViewer(talos) as viewer:
        with pytest.raises(
            InvalidInputError, match="configurations: expected at least one"
        ):
            viewer.add_sequence([])
        with pytest.raises(
            InvalidInputError,
            match=r"configurations\[1\]: expected 39 values for talos",
        ):
            viewer.add_sequence([configurations[0], np.zeros(38)])
        with pytest.raises(
            InvalidInputError, match="configurations: expected a sequence"
        ):
            viewer.add_sequence(configurations[0])
        with pytest.raises(
            InvalidInputError, match=r"configurations\[1\]: its quaternions"
        ):
            viewer.add_sequence([configurations[0], unnormalized])
        with pytest.raises(
            InvalidInputError, match="labels: expected one per posture"
        ):
            viewer.add_sequence(configurations, labels=["only one"])
        with pytest.raises(
            InvalidInputError, match="frames_per_posture: expected an int"
        ):
            viewer.add_sequence(configurations, frames_per_posture=0)
        with pytest.raises(InvalidInputError, match="fps: must be positive"):
            viewer.add_sequence(configurations, fps=0.0)
        with pytest.raises(
            InvalidInputError, match="repetitions: expected an int"
        ):
            viewer.add_sequence(configurations, repetitions=0)
        # Nothing was drawn by the rejected calls.
        assert "sequence" not in viewer.visualizer.window.tree["meshcat"]
        viewer.add_sequence(configurations)
        with pytest.raises(InvalidInputError, match="name: already in"):
            viewer.add_sequence(configurations)


def test_sequences_share_one_animation(talos, rng, tmp_path):
    """Two sequences in one scene play from a single set_animation."""
    configurations = _sequence(talos, rng, count=2)
    with SceneViewer(talos) as viewer:
        viewer.add_sequence(configurations, name="first")
        viewer.add_sequence(
            configurations[::-1], name="second", offset=(0, 1, 0)
        )
        html = viewer.save_html(tmp_path / "two.html").read_text()
    commands = _html_commands(html)
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    roots = {a["path"].split("/")[2] for a in animation["animations"]}
    assert roots == {"first", "second"}


@pytest.mark.slow
def test_animated_sequence_renders_its_postures_in_chromium(talos, tmp_path):
    """In Chromium, the animation ends in the last posture, rendered as a
    static scene of that posture is (mirrored meshes included).

    Criterion: the page animating q_a -> q_b differs from the static
    q_b page on fewer than 0.05% of the pixels, and from the static q_a
    page on more than 1%.
    """
    if not CHROMIUM.exists():
        pytest.skip(
            f"{CHROMIUM} not found: install it with "
            "`apt-get update && apt-get install -y chromium`"
        )
    import matplotlib.image

    q_a = talos.postures["half_sitting"].copy()
    q_b = q_a.copy()
    for joint, change in (
        ("arm_right_2_joint", -0.8),
        ("arm_right_4_joint", -0.8),
        ("leg_right_1_joint", 0.4),
    ):
        q_b[talos.model.joints[talos.model.getJointId(joint)].idx_q] += change
    q_b[0] += 0.1
    camera = {"position": (2.0, -2.5, 1.3), "target": (0.0, 0.0, 0.8)}
    pages = {}
    for key, draw in (
        ("a", lambda v: v.add_robot(q_a)),
        ("b", lambda v: v.add_robot(q_b)),
        (
            "animated",
            lambda v: v.add_sequence(
                [q_a, q_b],
                name="posture",
                frames_per_posture=1,
                transition_frames=1,
            ),
        ),
    ):
        with SceneViewer(talos) as viewer:
            draw(viewer)
            viewer.set_camera(**camera)
            pages[key] = viewer.save_html(tmp_path / f"{key}.html")
    # While an animation plays, --virtual-time-budget only runs out with
    # --run-all-compositor-stages-before-draw (the animation lasts 67 ms
    # of the 3 s of virtual time).
    jobs = {
        key: subprocess.Popen(
            [
                str(CHROMIUM),
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--no-first-run",
                "--disable-background-networking",
                f"--user-data-dir={tmp_path / f'profile_{key}'}",
                f"--screenshot={tmp_path / f'{key}.png'}",
                "--window-size=800,600",
                "--run-all-compositor-stages-before-draw",
                "--virtual-time-budget=3000",
                page.as_uri(),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        for key, page in pages.items()
    }
    for job in jobs.values():
        assert job.wait(timeout=120) == 0
    images = {
        key: matplotlib.image.imread(tmp_path / f"{key}.png")[..., :3]
        for key in pages
    }

    def changed(x: str, y: str) -> float:
        difference = np.abs(images[x] - images[y]).max(axis=2)
        return float((difference > 0.02).mean())

    assert changed("a", "b") > 0.01
    assert changed("animated", "b") < 5e-4
    assert changed("animated", "a") > 0.01
