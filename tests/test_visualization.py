"""Tests of :mod:`posegen.visualization` (MeshCat scenes and servers)."""

from __future__ import annotations

import importlib.util
import os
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
    polyhedron_edges,
    polyhedron_mesh,
    prism_mesh,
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
