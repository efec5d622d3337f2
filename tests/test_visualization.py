"""Tests of :mod:`posegen.visualization` (MeshCat scenes and servers)."""

from __future__ import annotations

import base64
import importlib.util
import json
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
    COLORS,
    CONE_HEIGHT,
    ROBOT_LABEL_CLEARANCE,
    WEIGHT_ARROW_LENGTH,
    SceneViewer,
    arrow_mesh,
    clip_halfspaces,
    cone_mesh,
    export_html,
    export_sequence_html,
    polyhedron_edges,
    polyhedron_mesh,
    prism_mesh,
    sequence_keyframes,
    simplify_mesh,
)
from robust_region.polyhedron import polyhedron_from_vertices  # noqa: E402

CHROMIUM = Path("/usr/bin/chromium")

#: The size a scenario's page of the demo must not exceed [bytes].
PAGE_BUDGET = 5_000_000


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


FLOOR = {
    "type": "plane",
    "name": "floor",
    "point": [0, 0, 0],
    "normal": [0, 0, 1],
}


def _tall_region(com) -> dict:
    """A 3D region like the demo's P: a spindle from z = -1 to 1.6 m.

    Its lower third is under the floor (z = 0), as the robust polyhedra
    of the demo's scenarios are.
    """
    rng = np.random.default_rng(7)
    theta = rng.uniform(0, 2 * np.pi, 80)
    z = rng.uniform(-1.0, 1.6, 80)
    radius = 0.15 * (1 - np.abs(z - 0.3) / 1.4)
    points = np.column_stack(
        [
            com[0] + radius * np.cos(theta),
            com[1] + radius * np.sin(theta),
            z,
        ]
    )
    points = np.vstack(
        [points, [[com[0], com[1], -1.0], [com[0], com[1], 1.6]]]
    )
    outer = polyhedron_from_vertices(points)
    inner = polyhedron_from_vertices(
        0.9 * (outer.vertices - outer.centroid) + outer.centroid
    )
    return {"dimension": 3, "inner": inner, "outer": outer}


def _hand_contact(robot) -> dict:
    """A right-hand point contact on a wall nothing models, 1 m high."""
    return {
        "surface": "right_hand",
        "points": [
            {
                "world": [0.5, -0.45, 1.0],
                "normal": [1.0, 0.0, 0.0],
                "friction": 0.5,
                "force": [60.0, 0.0, 0.0],
            }
        ],
    }


def _demo_like_postures(robot) -> tuple[dict, dict, dict]:
    """Static and robust documents as the demo has them, and the polygon.

    Both stand on the floor with a hand on an unmodelled wall; the robust
    one carries a 3D region P reaching under the floor.
    """
    static = _posture_document(robot)
    static["contacts"].append(_hand_contact(robot))
    static["environment"] = [FLOOR]
    robust = json.loads(json.dumps(static))
    robust["region"] = _tall_region(robust["com"])
    polygon = static["region"]
    return static, robust, polygon


def _page_element(html: str, identifier: str):
    """The JSON content of the page's ``<script id=identifier>``."""
    match = re.search(
        rf'<script type="application/json" id="{identifier}">(.*?)</script>',
        html,
        re.S,
    )
    assert match, f"no {identifier} in the page"
    return json.loads(match.group(1))


def _html_commands(html: str) -> list[dict]:
    """The meshcat commands replayed by a static HTML page, in order."""
    return [
        umsgpack.unpackb(base64.b64decode(blob))
        for blob in _page_element(html, "posegen-commands")
    ]


def _stored_array(html: str, attribute: dict) -> np.ndarray:
    """The array a page command refers to (``posegen-blob:<key>``)."""
    key = attribute["array"].removeprefix("posegen-blob:")
    dtype = {
        "Float32Array": np.float32,
        "Uint16Array": np.uint16,
        "Uint32Array": np.uint32,
    }[attribute["type"]]
    blobs = _page_element(html, "posegen-blobs")
    return np.frombuffer(base64.b64decode(blobs[key]), dtype=dtype)


def _objects(commands: list[dict]) -> dict[str, dict]:
    """The last set_object of each path."""
    return {
        c["path"]: c["object"] for c in commands if c["type"] == "set_object"
    }


def _mesh_arrays(html: str, obj: dict) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) and faces (m, 3) of a BufferGeometry object.

    Resolves stored arrays and meshcat's inline ones alike.
    """
    (geometry,) = obj["geometries"]
    data = geometry["data"]

    def array(attribute, dtype):
        value = attribute["array"]
        if isinstance(value, str):
            return _stored_array(html, attribute)
        raw = value.data if hasattr(value, "data") else value
        return np.frombuffer(raw, dtype=dtype)

    vertices = array(data["attributes"]["position"], np.float32).reshape(-1, 3)
    faces = array(data["index"], np.uint32).reshape(-1, 3)
    return vertices, faces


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


def _cube_soup() -> np.ndarray:
    """The 12 outward triangles of the unit cube as an STL has them."""
    V = np.array(
        [[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float
    )
    hull = polyhedron_from_vertices(V)
    _, faces = polyhedron_mesh(hull.vertices, hull.facets())
    return hull.vertices[faces].reshape(-1, 3)


def test_simplify_mesh_welds_an_stl_soup_without_changing_it():
    """36 repeated corners become 8; the same 12 oriented triangles."""
    soup = _cube_soup()
    vertices, faces = simplify_mesh(soup, np.arange(36).reshape(-1, 3))
    assert vertices.dtype == np.float32 and faces.dtype == np.uint32
    assert vertices.shape == (8, 3) and faces.shape == (12, 3)
    assert np.array_equal(vertices[faces].reshape(-1, 3), soup)
    assert _signed_volume(vertices.astype(float), faces) == pytest.approx(1)


def test_simplify_mesh_clusters_within_its_resolution(rng):
    """A fine sphere loses triangles; no vertex moves by more than sqrt(3) h.

    Each kept triangle's corners are cluster means of its original
    corners, so every new vertex is within sqrt(3) h of an old one, and
    the enclosed volume stays within 3 % of the sphere's.
    """
    from scipy.spatial import ConvexHull

    points = rng.normal(size=(3000, 3))
    points /= np.linalg.norm(points, axis=1)[:, None]
    hull = ConvexHull(points)
    faces = hull.simplices.copy()
    # Orient outward (the hull's simplices are not oriented).
    normals = np.cross(
        points[faces[:, 1]] - points[faces[:, 0]],
        points[faces[:, 2]] - points[faces[:, 0]],
    )
    flip = np.einsum("ij,ij->i", normals, points[faces[:, 0]]) < 0
    faces[flip] = faces[flip][:, ::-1]
    h = 0.1
    vertices, simplified = simplify_mesh(points, faces, h)
    assert len(simplified) < 0.5 * len(faces)
    distance = np.min(
        np.linalg.norm(vertices[:, None, :] - points[None, :, :], axis=2),
        axis=1,
    )
    assert distance.max() <= np.sqrt(3) * h
    volume = _signed_volume(vertices.astype(float), simplified)
    assert volume == pytest.approx(_signed_volume(points, faces), rel=0.03)
    # Every vertex is used.
    assert np.array_equal(np.unique(simplified), np.arange(len(vertices)))


def test_simplify_mesh_rejects_bad_input():
    """Bad shapes, indices and resolutions raise named errors."""
    soup = _cube_soup()
    faces = np.arange(36).reshape(-1, 3)
    with pytest.raises(
        InvalidInputError, match="vertices: .*shape \\(n, 3\\)"
    ):
        simplify_mesh(soup[:, :2], faces)
    with pytest.raises(InvalidInputError, match="faces: .*integers"):
        simplify_mesh(soup, faces.astype(float))
    with pytest.raises(InvalidInputError, match=r"faces: .*not in \[0, 36\)"):
        simplify_mesh(soup, faces + 1)
    with pytest.raises(InvalidInputError, match="resolution: must be pos"):
        simplify_mesh(soup, faces, 0.0)


def test_clip_halfspaces_keep_above_floor_and_lowest_contact():
    """One row per plane (its free side) and one at the lowest contact."""
    slope = {
        "type": "plane",
        "name": "slope",
        "point": [0, 0, 0.1],
        "normal": [0, 0.6, 0.8],
    }
    contacts = [
        {"points": [{"world": [0, 0, 0.2]}, {"world": [0.1, 0, 0.05]}]}
    ]
    A, b = clip_halfspaces([FLOOR, slope], contacts)
    assert A.shape == (3, 3) and b.shape == (3,)
    above = np.array([[0, 0, 0.5], [0.2, 0.3, 0.3]])
    below = np.array([[0, 0, -0.1], [0, -1.0, 0.5], [0, 0, 0.04]])
    assert np.all(above @ A.T <= b)
    assert np.all(np.any(below @ A.T > b, axis=1))
    empty_A, empty_b = clip_halfspaces()
    assert empty_A.shape == (0, 3) and empty_b.shape == (0,)
    with pytest.raises(InvalidInputError, match="normal"):
        clip_halfspaces([{**FLOOR, "normal": [0, 0, 0]}])


def test_compact_mesh_inline_for_live_and_stored_offline():
    """Live scenes get meshcat's inline arrays; offline ones one key each."""
    from posegen.visualization import _CompactMesh

    vertices = np.arange(12, dtype=np.float32).reshape(4, 3)
    faces = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)
    inline = _CompactMesh(vertices, faces, None).lower({})
    position = inline["data"]["attributes"]["position"]
    assert position["type"] == "Float32Array" and position["itemSize"] == 3
    assert isinstance(position["array"], umsgpack.Ext)
    assert position["array"].type == 0x17
    assert position["array"].data == vertices.tobytes()
    assert inline["data"]["index"]["array"].type == 0x16  # Uint32Array
    store: dict[str, str] = {}
    first = _CompactMesh(vertices, faces, store).lower({})
    second = _CompactMesh(vertices.copy(), faces.copy(), store).lower({})
    assert len(store) == 2  # the positions and the indices, once
    for lowered in (first, second):
        index = lowered["data"]["index"]
        assert index["type"] == "Uint16Array"
        key = index["array"].removeprefix("posegen-blob:")
        assert (
            base64.b64decode(store[key]) == faces.astype(np.uint16).tobytes()
        )
    assert first["uuid"] != second["uuid"]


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


@pytest.fixture(scope="module")
def demo_page(talos, tmp_path_factory):
    """The demo's page of a scenario: S and R, P, polygon, hand patch."""
    static, robust, polygon = _demo_like_postures(talos)
    path = tmp_path_factory.mktemp("demo") / "talos_feet_hand" / "viewer.html"
    export_html(
        {"static": static, "robust": robust},
        path,
        robot=talos,
        static_polygon=polygon,
    )
    return path, path.read_text()


def test_demo_page_is_within_budget_with_each_mesh_once(talos, demo_page):
    """<= 5 MB; both robots' nodes refer to one stored copy of each mesh.

    Every stored array is referred to by both robots (the same model), and
    the page is smaller than twice a one-robot page's mesh store.
    """
    path, html = demo_page
    assert path.stat().st_size <= PAGE_BUDGET, path.stat().st_size
    commands = _html_commands(html)
    blobs = _page_element(html, "posegen-blobs")
    references: dict[str, set[str]] = {key: set() for key in blobs}
    meshes = 0
    for c in commands:
        if c["type"] != "set_object" or "/robot/visuals/" not in c["path"]:
            continue
        for geometry in c["object"]["geometries"]:
            data = geometry.get("data", {})
            for attribute in [*data.get("attributes", {}).values()]:
                key = attribute["array"].removeprefix("posegen-blob:")
                references[key].add(c["path"].split("/")[2])
                meshes += 1
            if "index" in data:
                key = data["index"]["array"].removeprefix("posegen-blob:")
                references[key].add(c["path"].split("/")[2])
    files = {
        g.meshPath
        for g in talos.visual_model.geometryObjects
        if g.meshPath.lower().endswith(".stl")
    }
    assert meshes == 2 * sum(
        g.meshPath.lower().endswith(".stl")
        for g in talos.visual_model.geometryObjects
    )
    assert len(blobs) == 2 * len(files)  # positions and indices, once
    assert all(users == {"static", "robust"} for users in references.values())
    stored = sum(len(b) for b in blobs.values())
    assert stored > 0.5 * path.stat().st_size  # the meshes, not duplicated


def test_stored_mesh_is_the_stl_file(talos, tmp_path):
    """Without simplification a node's triangles are its file's, exactly."""
    from posegen.visualization import _read_binary_stl

    with SceneViewer(talos, mesh_resolution=None) as viewer:
        viewer.add_robot(talos.postures["half_sitting"], name="static")
        html = viewer.static_html()
    objects = _objects(_html_commands(html))
    geometry = next(
        g
        for g in talos.visual_model.geometryObjects
        if g.meshPath.lower().endswith(".stl")
    )
    vertices, faces = _mesh_arrays(
        html, objects[f"/meshcat/static/robot/visuals/{geometry.name}"]
    )
    soup = _read_binary_stl(geometry.meshPath)
    assert np.array_equal(
        vertices[faces].reshape(-1, 3), soup.astype(np.float32)
    )
    material = objects[f"/meshcat/static/robot/visuals/{geometry.name}"][
        "materials"
    ][0]
    assert material["flatShading"] is True
    assert material["color"] == 0xFFFFFF or isinstance(material["color"], int)


def test_collision_meshes_are_lighter(talos):
    """meshes="collision" draws the collision geometry, a smaller page."""
    sizes = {}
    for kind in ("visual", "collision"):
        with SceneViewer(talos, meshes=kind) as viewer:
            viewer.add_robot(talos.postures["half_sitting"], name="r")
            html = viewer.static_html()
        sizes[kind] = len(html)
        paths = {
            c["path"].rsplit("/", 1)[1]
            for c in _html_commands(html)
            if c["type"] == "set_object" and "/robot/visuals/" in c["path"]
        }
        model = (
            talos.visual_model if kind == "visual" else talos.collision_model
        )
        assert paths == {g.name for g in model.geometryObjects}
    assert sizes["collision"] < 0.7 * sizes["visual"]
    with pytest.raises(InvalidInputError, match="meshes: expected 'visual'"):
        SceneViewer(talos, meshes="hull")
    with pytest.raises(InvalidInputError, match="mesh_resolution: must be"):
        SceneViewer(talos, mesh_resolution=-1e-3)


def test_demo_page_title_legend_and_labels(demo_page):
    """The scenario names the page; the legend says what each colour is."""
    _, html = demo_page
    title = "talos_feet_hand: static and robust postures of talos"
    assert f"<title>{title}</title>" in html
    assert "<title>MeshCat</title>" not in html
    legend = re.search(
        r'<div id="posegen-legend">(.*?)</div></div>', html, re.S
    )
    assert legend, "no legend"
    text = re.sub(r"<[^>]+>", "|", legend.group(1))
    for words in (
        "static posture",
        "robust posture",
        "static polygon",
        "robust polyhedron P",
        "contact forces",
        "friction cones",
        "environment",
        "show all of P",
    ):
        assert words in text, words
    # The legend's swatches have the robots' colours.
    for name in ("static", "robust"):
        r, g, b = (round(255 * c) for c in COLORS[name][:3])
        assert f"background: #{r:02x}{g:02x}{b:02x}" in legend.group(1)
    objects = _objects(_html_commands(html))
    for name in ("static", "robust"):
        label = objects[f"/meshcat/{name}/label"]
        assert label["object"]["type"] == "Sprite"
        assert label["materials"][0]["depthTest"] is False


def test_labels_float_over_the_robots(talos):
    """Each label sits above its robot's highest geometry origin."""
    document = _posture_document(talos)
    with SceneViewer(talos) as viewer:
        viewer.add_posture(document, name="static", offset=(0, 0.6, 0))
        viewer.add_posture(
            document, name="robust", label="R", offset=(0, -0.6, 0)
        )
        commands = _html_commands(viewer.static_html())
    transforms = {
        c["path"]: np.asarray(c["matrix"]).reshape(4, 4).T
        for c in commands
        if c["type"] == "set_transform"
    }
    data = talos.model.createData()
    geometry_data = pin.GeometryData(talos.visual_model)
    pin.updateGeometryPlacements(
        talos.model,
        data,
        talos.visual_model,
        geometry_data,
        talos.postures["half_sitting"],
    )
    top = max(M.translation[2] for M in geometry_data.oMg)
    for name in ("static", "robust"):
        position = transforms[f"/meshcat/{name}/label"][:3, 3]
        assert position[2] == pytest.approx(top + ROBOT_LABEL_CLEARANCE)
        assert position[:2] == pytest.approx(document["com"][:2])
    sprites = _objects(commands)
    assert sprites["/meshcat/robust/label"]["object"]["type"] == "Sprite"
    with SceneViewer(talos) as viewer:
        with pytest.raises(InvalidInputError, match="text: expected a non"):
            viewer.add_label("", [0, 0, 0])


def test_region_is_clipped_above_the_floor_with_a_hidden_whole(demo_page):
    """P's drawn inner set is above z = 0; the whole P is there, hidden.

    The page's "show all of P" box switches the two (its pairs are in the
    page), and the inner set drawn hidden is the whole spindle, down to
    z = -1 m.
    """
    _, html = demo_page
    commands = _html_commands(html)
    objects = _objects(commands)
    cut, _ = _mesh_arrays(html, objects["/meshcat/robust/region/inner"])
    whole, _ = _mesh_arrays(html, objects["/meshcat/robust/region_full/inner"])
    assert cut[:, 2].min() >= -1e-6
    assert cut[:, 2].max() == pytest.approx(whole[:, 2].max(), abs=1e-3)
    assert whole[:, 2].min() < -0.8
    hidden = [
        c
        for c in commands
        if c["type"] == "set_property"
        and c["path"] == "/meshcat/robust/region_full"
    ]
    assert hidden and hidden[-1]["property"] == "visible"
    assert hidden[-1]["value"] is False
    assert _page_element(html, "posegen-toggles") == [
        ["/meshcat/robust/region", "/meshcat/robust/region_full"]
    ]
    assert 'id="posegen-full-region"' in html
    # The static polygon is a light wireframe prism over its footprint.
    prism = objects["/meshcat/static/region/outer"]
    assert prism["object"]["type"] == "LineSegments"
    assert prism["materials"][0]["opacity"] < 1.0


def test_region_above_the_floor_is_not_cut(talos):
    """A region entirely above the floor is drawn once, with no toggle."""
    document = _posture_document(talos)
    region = _tall_region(document["com"])
    lifted = {
        "dimension": 3,
        **{
            key: polyhedron_from_vertices(region[key].vertices + [0, 0, 1.1])
            for key in ("inner", "outer")
        },
    }
    document["region"] = lifted
    document["environment"] = [FLOOR]
    with SceneViewer(talos) as viewer:
        viewer.add_posture(document, name="robust")
        html = viewer.static_html()
    objects = _objects(_html_commands(html))
    assert "/meshcat/robust/region/inner" in objects
    assert "/meshcat/robust/region_full/inner" not in objects
    assert _page_element(html, "posegen-toggles") == []
    assert 'id="posegen-full-region"' not in html


def test_forces_scale_with_the_weight_and_cones_have_a_fixed_height(talos):
    """Each surface's arrow is 0.8 m x its share of the total force.

    The two feet carry half of the weight each (0.4 m arrows, from the
    centre of pressure along the resultant); their cones are CONE_HEIGHT
    high along the normal with the half-angle atan(mu).
    """
    document = _posture_document(talos)
    with SceneViewer(talos) as viewer:
        count = viewer.add_contacts(document["contacts"], name="static")
        html = viewer.static_html()
    assert count == 8
    objects = _objects(_html_commands(html))
    for contact in document["contacts"]:
        root = f"/meshcat/static/contacts/{contact['surface']}"
        points = np.array([p["world"] for p in contact["points"]])
        normal = np.asarray(contact["points"][0]["normal"])
        arrow, _ = _mesh_arrays(html, objects[f"{root}/force"])
        along = (arrow - points.mean(axis=0)) @ normal
        assert along.max() == pytest.approx(WEIGHT_ARROW_LENGTH / 2, rel=1e-4)
        assert along.min() == pytest.approx(0.0, abs=1e-4)
        cone, _ = _mesh_arrays(html, objects[f"{root}/cone"])
        apex = cone[0]
        assert apex == pytest.approx(points.mean(axis=0), abs=1e-6)
        height = (cone[1:] - apex) @ normal
        assert height == pytest.approx(
            np.full(len(height), CONE_HEIGHT), rel=1e-5
        )
        radius = np.linalg.norm(
            (cone[1:] - apex) - np.outer(height, normal), axis=1
        )
        assert radius == pytest.approx(
            np.full(len(radius), 0.7 * CONE_HEIGHT), rel=1e-4
        )
        assert objects[f"{root}/force"]["materials"][0]["depthTest"] is False
        assert objects[f"{root}/force"]["object"]["renderOrder"] > 0
    with SceneViewer(talos) as viewer:
        viewer.add_contacts(
            document["contacts"], name="static", force_scale=1e-3
        )
        viewer.add_contacts(
            document["contacts"], name="per_point", resultant=False
        )
        html = viewer.static_html()
    objects = _objects(_html_commands(html))
    arrow, _ = _mesh_arrays(
        html, objects["/meshcat/static/contacts/left_foot/force"]
    )
    weight = 8 * np.linalg.norm(document["contacts"][0]["points"][0]["force"])
    assert np.ptp(arrow[:, 2]) == pytest.approx(1e-3 * weight / 2, rel=1e-3)
    assert "/meshcat/per_point/contacts/left_foot/3/force" in objects
    with SceneViewer(talos) as viewer:
        with pytest.raises(InvalidInputError, match="force_scale: must be"):
            viewer.add_contacts(document["contacts"], force_scale=-1.0)
        with pytest.raises(InvalidInputError, match="cone_height: must be"):
            viewer.add_contacts(document["contacts"], cone_height=0.0)


def test_unsupported_contacts_get_a_patch(talos):
    """The hand on an unmodelled wall gets a slab; feet on the floor none."""
    static, _, _ = _demo_like_postures(talos)
    with SceneViewer(talos) as viewer:
        drawn = viewer.add_supports(static["contacts"], static["environment"])
        assert drawn == ["right_hand"]
        assert viewer.add_supports(static["contacts"][:2], [FLOOR]) == []
        assert viewer.add_supports(static["contacts"][:2]) == [
            "left_foot",
            "right_foot",
        ]
        tree = viewer.visualizer.window.tree
        commands = _html_commands(viewer.static_html())
    node = tree["meshcat"]["posture"]["environment"]
    assert node["right_hand_patch"].object is not None
    transforms = {
        c["path"]: np.asarray(c["matrix"]).reshape(4, 4).T
        for c in commands
        if c["type"] == "set_transform"
    }
    matrix = transforms["/meshcat/posture/environment/right_hand_patch"]
    # The slab is behind the hand (-x of the contact normal), facing it.
    assert matrix[:3, 3] == pytest.approx([0.5 - 0.015, -0.45, 1.0])
    assert matrix[:3, 2] == pytest.approx([1.0, 0.0, 0.0])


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


def _project(
    points: np.ndarray,
    position: np.ndarray,
    target: np.ndarray,
    size: tuple[int, int] = (800, 600),
    fov: float = 75.0,
) -> np.ndarray:
    """Pixels (column, row) of world points in meshcat's default camera.

    The camera is at ``position`` looking at ``target`` with z up (see
    :meth:`SceneViewer.set_camera`), with meshcat's vertical field of
    view of 75 degrees over a ``size`` = (width, height) window.
    """
    forward = target - position
    forward = forward / np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right = right / np.linalg.norm(right)
    up = np.cross(right, forward)
    relative = np.atleast_2d(points) - position
    depth = relative @ forward
    scale = np.tan(np.radians(fov) / 2)
    width, height = size
    x = (relative @ right) / (depth * scale * width / height)
    y = (relative @ up) / (depth * scale)
    return np.column_stack([(x + 1) / 2 * width, (1 - y) / 2 * height])


def _is_brown(rgb: np.ndarray) -> np.ndarray:
    """The environment's colour 0x8B7D6B, shaded: r > g > b, warm."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return (r - b > 0.06) & (r >= g - 0.01) & (g >= b - 0.01)


def test_exported_html_renders_scene_in_chromium(talos, tmp_path):
    """The page shows the robot, the table, the label and the legend.

    Pages rendered in headless Chromium, offline: the posture with a
    table beside it and its "static" label ("scene"), the posture alone
    without a label ("bare"), and its contacts and region without the
    robot ("empty"). Criteria, at the pixels the camera projects each
    object to:

    * robot: at least 2 % of the centre pixels differ between "bare" and
      "empty";
    * table: the centre of its top face is the environment's brown in
      "scene" and not in "bare";
    * label: the label's box holds white text pixels and the darkened
      robot colour behind them in "scene", neither in "bare";
    * legend: the top-left panel is light and holds the static robot's
      swatch colour.
    """
    if not CHROMIUM.exists():
        pytest.skip(
            f"{CHROMIUM} not found: install it with "
            "`apt-get update && apt-get install -y chromium`"
        )
    import matplotlib.image

    document = _posture_document(talos)
    table = {
        "type": "box",
        "name": "table",
        "center": [0.5, 0.8, 0.35],
        "rpy": [0, 0, 0],
        "size": [0.5, 0.5, 0.7],
    }
    camera = {
        "position": np.array([3.0, -2.0, 1.6]),
        "target": np.array([0.0, 0.0, 0.7]),
    }
    scene = dict(document, environment=[table])
    pages = {}
    with SceneViewer(talos, title="scene") as viewer:
        top = viewer.add_robot(document["q"], name="static")
    for key, draw in (
        ("scene", lambda v: v.add_posture(scene, name="static")),
        ("bare", lambda v: v.add_posture(document, name="static", label="")),
        (
            "empty",
            lambda v: [
                v.add_com(document["com"], name="static"),
                v.add_contacts(document["contacts"], name="static"),
                v.add_region(document["region"], name="static"),
            ],
        ),
    ):
        with SceneViewer(talos, title=key) as viewer:
            draw(viewer)
            viewer.set_camera(**camera)
            pages[key] = viewer.save_html(tmp_path / f"{key}.html")
    html = pages["scene"].read_text()
    assert "<script" in html and "http://" not in html[-200000:]
    shots = {key: tmp_path / f"{key}.png" for key in pages}
    jobs = [_screenshot(pages[key], shots[key]) for key in pages]
    for job in jobs:
        assert job.wait(timeout=120) == 0
    images = {
        key: matplotlib.image.imread(png)[..., :3]
        for key, png in shots.items()
    }
    assert all(image.shape == (600, 800, 3) for image in images.values())

    # The robot.
    centre = (slice(100, 500), slice(250, 550))
    changed = (
        np.abs(images["bare"][centre] - images["empty"][centre]).max(axis=2)
        > 0.1
    )
    assert changed.mean() > 0.02, f"only {changed.mean():.2%} changed"
    assert images["bare"][centre].std() > 0.05

    # The table: the centre of its top face, a 7 x 7 pixel window.
    ((column, row),) = _project(np.array([0.5, 0.8, 0.7]), **camera).round()
    column, row = int(column), int(row)
    assert 320 < column < 780 and 250 < row < 580  # clear of the legend
    window = (slice(row - 3, row + 4), slice(column - 3, column + 4))
    assert _is_brown(images["scene"][window]).mean() > 0.9
    assert _is_brown(images["bare"][window]).mean() < 0.1

    # The label: white text on the darkened robot colour.
    label = np.array([*document["com"][:2], top + ROBOT_LABEL_CLEARANCE])
    (lc, lr), (_, lr_top) = _project(
        np.vstack([label, label + [0, 0, 0.08]]), **camera
    )
    half = max(int(lr - lr_top), 4)
    box = (
        slice(int(lr) - half, int(lr) + half),
        slice(int(lc) - 3 * half, int(lc) + 3 * half),
    )
    dark = np.array(COLORS["static"][:3]) * 0.75

    def shares(image: np.ndarray) -> tuple[float, float]:
        pixels = image[box].reshape(-1, 3)
        white = (pixels.min(axis=1) > 0.85).mean()
        background = (np.abs(pixels - dark).max(axis=1) < 0.1).mean()
        return float(white), float(background)

    white, background = shares(images["scene"])
    assert white > 0.01 and background > 0.2, (white, background)
    white, background = shares(images["bare"])
    assert white < 0.002 and background < 0.01, (white, background)

    # The legend: a light panel, top left, with the static swatch.
    panel = images["scene"][10:120, 10:200].reshape(-1, 3)
    assert (panel.min(axis=1) > 0.85).mean() > 0.6
    swatch = np.abs(panel - np.array(COLORS["static"][:3])).max(axis=1) < 0.06
    assert swatch.sum() >= 50


@pytest.mark.slow
def test_full_region_box_shows_the_whole_region_in_chromium(
    demo_page, tmp_path
):
    """Ticking "show all of P" draws the part of P under the floor.

    The demo page is rendered as written and with its box clicked by a
    script: the pixels under the floor where the whole P reaches (z down
    to -1 m) change, and the rest of the page hardly does.
    """
    if not CHROMIUM.exists():
        pytest.skip(
            f"{CHROMIUM} not found: install it with "
            "`apt-get update && apt-get install -y chromium`"
        )
    import matplotlib.image

    path, html = demo_page
    clicked = tmp_path / "clicked.html"
    clicked.write_text(
        html.replace(
            "</body>",
            "<script>document.getElementById('posegen-full-region')"
            ".click();</script></body>",
        )
    )
    shots = {
        "as_written": tmp_path / "page.png",
        "clicked": tmp_path / "c.png",
    }
    jobs = [
        _screenshot(path, shots["as_written"]),
        _screenshot(clicked, shots["clicked"]),
    ]
    for job in jobs:
        assert job.wait(timeout=120) == 0
    images = {k: matplotlib.image.imread(v)[..., :3] for k, v in shots.items()}
    difference = np.abs(images["clicked"] - images["as_written"]).max(axis=2)
    # Seen through the translucent floor, the lower part of P is faint.
    changed = difference > 0.02
    assert changed.mean() > 0.002, f"{changed.mean():.3%} changed"
    # The change is P's lower part, under the robots' feet (the lower
    # part of the image), not the part above the floor.
    rows, _ = np.nonzero(changed)
    assert np.median(rows) > 350, np.median(rows)


def test_live_viewer_sends_meshes_inline(talos):
    """A live scene gets the meshes inline (no store) and its title."""
    with SceneViewer(talos, live=True, title="live <test>") as viewer:
        viewer.add_robot(talos.postures["half_sitting"], name="static")
        assert viewer.mesh_store == {}
        html = viewer.static_html()
    assert "<title>live &lt;test&gt;</title>" in html
    blobs = re.findall(r"base64,([A-Za-z0-9+/=]+)\"", html)
    commands = [umsgpack.unpackb(base64.b64decode(blob)) for blob in blobs]
    meshes = [
        c
        for c in commands
        if c["type"] == "set_object" and "/robot/visuals/" in c["path"]
    ]
    assert len(meshes) == len(talos.visual_model.geometryObjects)
    stl = next(
        c
        for c in meshes
        if c["object"]["geometries"][0]["type"] == "BufferGeometry"
    )
    vertices, faces = _mesh_arrays(html, stl["object"])
    assert len(vertices) > 100 and faces.max() < len(vertices)
    assert "posegen-blob:" not in html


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
        # An Environment of obstacle objects draws the same nodes.
        from posegen.environment import environment_from_list

        viewer.add_environment(
            environment_from_list(document["environment"]), name="objects"
        )
        objects = tree["meshcat"]["objects"]["environment"]
        for name in ("floor", "table", "rail", "rail_a", "rail_b"):
            ours, theirs = (
                umsgpack.unpackb(n[name].object)["object"]
                for n in (objects, node)
            )
            assert (
                ours["geometries"][0]["type"]
                == theirs["geometries"][0]["type"]
            )
            assert (
                umsgpack.unpackb(objects[name].transform)["matrix"]
                == umsgpack.unpackb(node[name].transform)["matrix"]
            )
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
        with SceneViewer(talos, legend=False) as viewer:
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


def test_live_page_shows_the_title_and_legend(talos, tmp_path):
    """The live server's page gets the legend panel, filled as drawn.

    Checked in Chromium on the live page itself (its pixels, on load: the
    server fills the panel in; later entries come by polling), and on the
    overlay it serves; the export of a live scene carries the panel too.
    """
    import matplotlib.image

    if not CHROMIUM.exists():
        pytest.skip(
            f"{CHROMIUM} not found: install it with "
            "`apt-get install chromium` (make test does)"
        )
    with SceneViewer(talos, live=True, title="live <legend>") as viewer:
        base = viewer.url.rsplit("/static/", 1)[0]
        with urllib.request.urlopen(base + "/posegen/overlay.json") as r:
            empty = json.loads(r.read())
        assert empty["title"] == "live <legend>"
        assert "<li>" not in empty["html"]
        viewer.add_posture(_posture_document(talos), name="static")
        with urllib.request.urlopen(base + "/posegen/overlay.json") as r:
            overlay = json.loads(r.read())
        assert "static" in overlay["html"] and "<li>" in overlay["html"]
        assert "live &lt;legend&gt;" in overlay["html"]
        with urllib.request.urlopen(viewer.url) as response:
            page = response.read().decode()
        assert 'id="posegen-legend"' in page and "overlay.json" in page
        png = tmp_path / "live.png"
        profile = tempfile.mkdtemp(prefix="chromium-")
        subprocess.run(
            [
                str(CHROMIUM),
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--no-first-run",
                f"--user-data-dir={profile}",
                f"--screenshot={png}",
                "--window-size=800,600",
                # The page keeps its websocket open, so virtual time never
                # runs out; the shot is taken on load, with the panel that
                # the server filled in.
                "--timeout=8000",
                viewer.url,
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            timeout=120,
            check=True,
        )
        exported = viewer.static_html()
    assert 'id="posegen-legend"' in exported
    assert overlay["html"] in exported
    image = matplotlib.image.imread(png)[..., :3]
    panel = image[6:80, 6:200].reshape(-1, 3)
    assert (panel.min(axis=1) > 0.85).mean() > 0.5
    swatch = np.abs(panel - np.array(COLORS["static"][:3])).max(axis=1)
    assert (swatch < 0.06).sum() >= 50
