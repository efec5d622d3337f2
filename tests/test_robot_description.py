"""Robot descriptions from files: iCub, errors, caches, robot_descriptions.

The custom robot is iCub (``robots/descriptions/icub.json``), a humanoid of
example-robot-data that is not in the catalog.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import sys
import types
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import robots
from posegen import ContactTarget, build_posture_problem, solve_posture
from posegen.exceptions import ScenarioError
from posegen.scenario import parse_scenario
from posegen.verify import verify_posture
from robots import (
    InvalidRobotDescriptionError,
    MissingDependencyError,
    RobotDescription,
    RobotModel,
    UnknownFrameError,
    UnknownJointError,
    UnknownRobotError,
    check_collisions,
    load_robot,
    load_robot_description,
    parse_robot_description,
    shipped_descriptions,
    surface_placement,
)
from robots.catalog import get_description
from robots.collision import hull_vertices
from robots.loader import resolve_files, robots_directory
from robots.polytopes import polytope_cache_key
from robots.primitives import cache_key

ICUB_FILE = Path(robots.__file__).parent / "descriptions" / "icub.json"
ICUB_DIR = robots_directory() / "icub_description"
ICUB_URDF = ICUB_DIR / "robots" / "icub_reduced.urdf"
FEET = ("left_foot", "right_foot")
HANDS = ("left_hand", "right_hand")
TOLERANCE = 1e-6  # [m], [rad]


#: A syntactically valid grasp entry (iCub's hand has no bar-sized grip).
ICUB_GRASP = {
    "frame": "l_hand",
    "center": [0.05, 0.0, 0.0],
    "axis": [1, 0, 0],
    "approach": [0, 0, 1],
    "radius": 0.02,
}


@pytest.fixture(scope="module")
def icub() -> RobotModel:
    return load_robot(ICUB_FILE)


def _icub_data() -> dict:
    return json.loads(ICUB_FILE.read_text())


def _write(path: Path, data: dict) -> Path:
    path.write_text(json.dumps(data))
    return path


# --- The shipped iCub description --------------------------------------


def test_icub_is_shipped_and_portable():
    assert shipped_descriptions()["icub"] == ICUB_FILE
    text = ICUB_FILE.read_text()
    # No machine path: the files are package:// URIs of example-robot-data.
    assert "/home/" not in text and "site-packages" not in text
    data = json.loads(text)
    assert data["urdf"].startswith("package://example-robot-data/")
    assert "icub" not in robots.list_robots()


def test_icub_description_fields():
    description = load_robot_description(ICUB_FILE)
    assert description.name == "icub"
    assert description.source == str(ICUB_FILE)
    assert description.base_directory == str(ICUB_FILE.parent.resolve())
    assert [f.name for f in description.feet] == list(FEET)
    assert [h.name for h in description.hands] == list(HANDS)
    assert description.hands[0].distal_axis == (1.0, 0.0, 0.0)
    assert [k.name for k in description.knees] == ["left_knee", "right_knee"]
    # Defaults of the kind: the catalog's knee size and band.
    assert description.knees[0].size == (0.06, 0.04)
    assert description.knees[0].region == (0.0, 0.12)
    assert description.palms == () and description.forearms == ()
    assert description.ignore_up_axis == ("r_shoulder_1",)
    assert set(description.postures) == {"crouching"}


def test_icub_resolved_files():
    files = resolve_files(load_robot_description(ICUB_FILE))
    assert files.urdf == ICUB_URDF.resolve()
    assert files.srdf == (ICUB_DIR / "srdf" / "icub.srdf").resolve()
    # Default package dirs: the URDF's parents, then the share directory.
    assert files.package_dirs[0] == ICUB_URDF.parent.resolve()
    assert robots_directory().parent.parent in files.package_dirs
    assert len(files.urdf_sha256) == 64


def test_icub_loads(icub):
    assert icub.name == "icub"
    assert icub.source == str(ICUB_FILE)
    assert icub.description == load_robot_description(ICUB_FILE)
    assert icub.urdf_path == ICUB_URDF.resolve()
    assert icub.urdf_relpath.startswith("package://example-robot-data/")
    model = icub.model
    assert model.joints[1].shortname() == "JointModelFreeFlyer"
    assert model.nq == 36 and model.nv == 35
    assert set(FEET + HANDS + ("left_knee", "right_knee")) == set(
        icub.surfaces
    )
    assert set(icub.postures) == {"half_sitting", "crouching"}
    assert pin.computeTotalMass(model) == pytest.approx(28.35, abs=0.01)


@pytest.mark.parametrize("posture", ["half_sitting", "crouching"])
def test_icub_postures_flat_within_limits_collision_free(icub, posture):
    q = icub.reference_posture(posture)
    assert np.all(q >= icub.lower_limits) and np.all(q <= icub.upper_limits)
    for foot in FEET:
        placement = surface_placement(icub, foot, q)
        corners = icub.surface(foot).world_points(placement)
        np.testing.assert_allclose(corners[:, 2], 0.0, atol=TOLERANCE)
        np.testing.assert_allclose(
            placement.rotation[:, 2], [0, 0, 1], atol=TOLERANCE
        )
        assert placement.rotation[0, 0] > 0.9  # toes forward
    report = check_collisions(icub, q)
    assert report.is_collision_free(), report.worst


def test_icub_feet_and_hands(icub):
    q = icub.reference_posture()
    left = surface_placement(icub, "left_foot", q)
    right = surface_placement(icub, "right_foot", q)
    assert left.translation[1] > right.translation[1] + 0.1
    for name in FEET:
        surface = icub.surface(name)
        extent = np.ptp(surface.points[:, :2], axis=0)
        assert extent[0] == pytest.approx(0.156, abs=0.002)  # length [m]
        assert extent[1] == pytest.approx(0.061, abs=0.002)  # width [m]
    data = icub.model.createData()
    pin.framesForwardKinematics(icub.model, data, q)
    for name, side in zip(HANDS, "lr", strict=True):
        placement = surface_placement(icub, name, q)
        elbow = data.oMi[icub.model.getJointId(f"{side}_elbow")]
        to_elbow = elbow.translation - placement.translation
        cosine = placement.rotation[:, 2] @ to_elbow
        assert cosine / np.linalg.norm(to_elbow) > 0.9


def _world_boxes(robot: RobotModel, q: np.ndarray) -> dict[str, np.ndarray]:
    """World bounding box (2, 3) of each collision hull [m]."""
    data = robot.model.createData()
    geometry_data = pin.GeometryData(robot.collision_model)
    pin.updateGeometryPlacements(
        robot.model, data, robot.collision_model, geometry_data, q
    )
    boxes = {}
    for k, geometry in enumerate(robot.collision_model.geometryObjects):
        placement = geometry_data.oMg[k]
        world = (
            hull_vertices(geometry) @ placement.rotation.T
            + placement.translation
        )
        boxes[geometry.name] = np.array([world.min(0), world.max(0)])
    return boxes


def test_icub_meshes_upright_and_mirror_symmetric(icub):
    # With the COLLADA up_axis honoured, the legs stand vertically at zero
    # joint angles and every right link mirrors its left one.
    boxes = _world_boxes(icub, pin.neutral(icub.model))
    for link in ("l_upper_leg_0", "l_lower_leg_0"):
        extent = np.ptp(boxes[link], axis=0)
        assert extent[2] > 2.0 * max(extent[0], extent[1]), link
    mirrored = 0
    for name, box in boxes.items():
        if not name.startswith("l_"):
            continue
        right = boxes["r_" + name[2:]]
        mirror = np.array(
            [
                [box[0, 0], -box[1, 1], box[0, 2]],
                [box[1, 0], -box[0, 1], box[1, 2]],
            ]
        )
        np.testing.assert_allclose(mirror, right, atol=1e-3, err_msg=name)
        mirrored += 1
    assert mirrored == 11


def test_icub_without_ignore_up_axis_is_asymmetric(tmp_path):
    data = _icub_data()
    del data["ignore_up_axis"]
    description = parse_robot_description(
        data, base_directory=ICUB_FILE.parent
    )
    robot = load_robot(description)
    boxes = _world_boxes(robot, pin.neutral(robot.model))
    left, right = boxes["l_shoulder_1_0"], boxes["r_shoulder_1_0"]
    # The right shoulder cover ends up in the chest, 4 cm off its mirror.
    assert abs(left[0, 1] + right[1, 1]) > 0.04


# --- The posture generator on the custom robot ---------------------------


def test_icub_double_support_posture(icub):
    q = icub.reference_posture()
    step = pin.SE3(
        pin.utils.rpyToMatrix(0, 0, 0.15), np.array([0.06, 0.01, 0])
    )
    back = pin.SE3(np.eye(3), np.array([-0.02, -0.01, 0.0]))
    targets = [
        ContactTarget(
            icub.surface("left_foot"),
            step * surface_placement(icub, "left_foot", q),
            friction=0.7,
        ),
        ContactTarget(
            icub.surface("right_foot"),
            back * surface_placement(icub, "right_foot", q),
            friction=0.7,
        ),
    ]
    problem = build_posture_problem(icub, targets, collisions=True)
    solution = solve_posture(problem)
    assert solution.status == "Solve_Succeeded"
    verification = verify_posture(solution)
    assert verification.ok, verification.failed
    # Independent checks: the soles are on their targets, the posture is
    # collision free on the hulls and moved away from the reference.
    for target in targets:
        placement = surface_placement(icub, target.surface, solution.q)
        error = pin.log6(target.placement.inverse() * placement).vector
        assert np.linalg.norm(error) < 1e-6
    assert check_collisions(icub, solution.q).is_collision_free()
    assert np.linalg.norm(solution.q[7:] - q[7:]) > 0.05


# --- Validation -----------------------------------------------------------


def _raises(data: dict, key: str, *texts: str, tmp_path: Path):
    path = _write(tmp_path / "robot.json", data)
    with pytest.raises(InvalidRobotDescriptionError) as info:
        load_robot(load_robot_description(path))
    assert info.value.key == key
    message = str(info.value)
    assert str(path) in message and repr(key) in message
    for text in texts:
        assert text in message
    assert isinstance(info.value, robots.RobotsError)
    assert isinstance(info.value, ValueError)
    return info.value


def _change(**changes) -> dict:
    data = _icub_data()
    for dotted, value in changes.items():
        *parents, last = dotted.split("__")
        node = data
        for parent in parents:
            node = node[parent]
        if value is None:
            del node[last]
        else:
            node[last] = value
    return data


@pytest.mark.parametrize(
    ("changes", "key", "texts"),
    [
        ({"feet": None}, "feet", ["missing"]),
        ({"hands__left": None}, "hands.left", ["missing"]),
        ({"hands__right__frame": None}, "hands.right.frame", ["missing"]),
        ({"name": None}, "name", ["missing"]),
        ({"urdf": None}, "urdf", ["missing"]),
        ({"name": "i cub"}, "name", ["'i cub'", "letters"]),
        ({"color": "red"}, "color", ["'red'", "valid keys"]),
        (
            {"hands__left__distal_axis": [1, 1, 0]},
            "hands.left.distal_axis",
            ["[1, 1, 0]", "signed unit axis"],
        ),
        (
            {"hands__left__distal_axis": [1, 0]},
            "hands.left.distal_axis",
            ["[1, 0]", "3 numbers"],
        ),
        (
            {"knees__left__length_axis": [0, 2, 0]},
            "knees.left.length_axis",
            ["[0, 2, 0]", "not parallel"],
        ),
        (
            {"knees__left__outward_axis": [0, 0, 0]},
            "knees.left.outward_axis",
            ["[0, 0, 0]", "non-zero"],
        ),
        (
            {"knees__left__size": [0.05, -0.01]},
            "knees.left.size[1]",
            ["-0.01", "> 0"],
        ),
        (
            {"knees__left__region": [0.1, 0.0]},
            "knees.left.region",
            ["[0.1, 0.0]", "[lower, upper]"],
        ),
        (
            {"knees__right__name": "left_knee"},
            "knees.right.name",
            ["'left_knee'", "knees.left"],
        ),
        (
            {"grasps": {"left": ICUB_GRASP}},
            "grasps.right",
            ["missing"],
        ),
        (
            {
                "grasps": {
                    "left": ICUB_GRASP,
                    "right": ICUB_GRASP | {"radius": 0},
                }
            },
            "grasps.right.radius",
            ["0", "> 0"],
        ),
        (
            {
                "grasps": {
                    "left": ICUB_GRASP | {"axis": [0, 0, 0]},
                    "right": {},
                }
            },
            "grasps.left.axis",
            ["[0, 0, 0]", "non-zero"],
        ),
        (
            {
                "grasps": {
                    "left": ICUB_GRASP | {"approach": [-2, 0, 0]},
                    "right": ICUB_GRASP,
                }
            },
            "grasps.left.approach",
            ["[-2, 0, 0]", "not parallel"],
        ),
        (
            {"grasps": {"left": ICUB_GRASP | {"grip": 1}, "right": {}}},
            "grasps.left.grip",
            ["no such key", "'radius'"],
        ),
        (
            {"standing_joints__l_knee": True},
            "standing_joints.l_knee",
            ["True", "a number"],
        ),
        (
            {"postures__half_sitting": {}},
            "postures.half_sitting",
            ["SRDF or standing_joints"],
        ),
        ({"package_dirs": "meshes"}, "package_dirs", ["'meshes'", "list"]),
        (
            {"package_dirs": ["no_such_dir"]},
            "package_dirs[0]",
            ["'no_such_dir'", "existing directory"],
        ),
        (
            {"robot_descriptions": "icub_description"},
            "urdf",
            ["robot_descriptions module 'icub_description'"],
        ),
        (
            {"urdf": "missing.urdf"},
            "urdf",
            ["'missing.urdf'", "existing file"],
        ),
        (
            {"srdf": "package://example-robot-data/robots/none.srdf"},
            "srdf",
            ["package://example-robot-data/robots/none.srdf", "package"],
        ),
        (
            {"postures__crouching__l_knee": 1.0},
            "postures.crouching.l_knee",
            ["1.0", "joint limits [-2.18166, 0.401426]"],
        ),
    ],
)
def test_invalid_descriptions(changes, key, texts, tmp_path):
    _raises(_change(**changes), key, *texts, tmp_path=tmp_path)


def test_missing_urdf_names_the_resolved_path(tmp_path):
    error = _raises(_change(urdf="urdf/robot.urdf"), "urdf", tmp_path=tmp_path)
    assert str(tmp_path / "urdf" / "robot.urdf") in str(error)
    assert error.value == "urdf/robot.urdf"


@pytest.mark.parametrize(
    ("changes", "frame", "key"),
    [
        ({"feet__left__frame": "l_sole_typo"}, "l_sole_typo", "feet.left"),
        ({"knees__right__frame": "r_shin"}, "r_shin", "knees.right"),
        ({"ignore_up_axis": ["r_shoulder"]}, "r_shoulder", "ignore_up_axis"),
    ],
)
def test_unknown_frame(changes, frame, key, tmp_path):
    path = _write(tmp_path / "robot.json", _change(**changes))
    with pytest.raises(UnknownFrameError) as info:
        load_robot(path)
    message = str(info.value)
    assert info.value.name == frame
    assert f"Unknown frame {frame!r}" in message
    assert key in message and str(path) in message
    assert "'l_sole'" in message  # the valid frames are listed


def test_unknown_joint(tmp_path):
    path = _write(
        tmp_path / "robot.json",
        _change(standing_joints={"l_knee_pitch": -0.3}),
    )
    with pytest.raises(UnknownJointError) as info:
        load_robot(path)
    message = str(info.value)
    assert "Unknown joint 'l_knee_pitch'" in message
    assert "standing_joints" in message and "'l_knee'" in message


@pytest.mark.parametrize(
    ("name", "text", "expected"),
    [
        ("robot.json", "{not json", "valid JSON"),
        ("robot.toml", "name = [", "valid TOML"),
        ("robot.yaml", "name: icub", "ending in .json or .toml"),
        ("absent.json", None, "readable file"),
    ],
)
def test_unreadable_files(name, text, expected, tmp_path):
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    with pytest.raises(InvalidRobotDescriptionError) as info:
        load_robot_description(path)
    assert info.value.key == "<file>"
    assert expected in str(info.value) and str(path) in str(info.value)


def test_toml_description(tmp_path, icub):
    data = _icub_data()
    lines = [
        f"{key} = {json.dumps(data[key])}"
        for key in ("name", "urdf", "srdf", "ignore_up_axis")
    ]
    for group in ("feet", "hands", "knees"):
        for side in ("left", "right"):
            lines.append(f"[{group}.{side}]")
            lines += [
                f"{key} = {json.dumps(value)}"
                for key, value in data[group][side].items()
            ]
    lines.append("[standing_joints]")
    lines += [f"{k} = {v}" for k, v in data["standing_joints"].items()]
    lines.append("[postures.crouching]")
    lines += [f"{k} = {v}" for k, v in data["postures"]["crouching"].items()]
    path = tmp_path / "icub.toml"
    path.write_text("\n".join(lines) + "\n")
    description = load_robot_description(path)
    assert description.key() == icub.description.key()
    assert load_robot(path) is icub


def test_unknown_robot_name():
    with pytest.raises(UnknownRobotError) as info:
        load_robot("asimo")
    message = str(info.value)
    assert "'asimo'" in message and "'talos'" in message
    assert "description file" in message


def test_load_robot_rejects_other_types():
    with pytest.raises(TypeError, match="not int"):
        load_robot(3)  # type: ignore[arg-type]


# --- Caching --------------------------------------------------------------


def test_cached_per_resolved_description(icub, tmp_path):
    assert load_robot(str(ICUB_FILE)) is icub
    assert load_robot(load_robot_description(ICUB_FILE)) is icub
    # A copy elsewhere resolves to the same files: the same robot.
    copy = shutil.copy(ICUB_FILE, tmp_path / "icub.json")
    assert load_robot(copy) is icub
    # Other content: another robot, the catalog robots unaffected.
    other = _write(tmp_path / "other.json", _change(postures={}))
    assert load_robot(other) is not icub
    assert load_robot("talos") is load_robot(
        robots.catalog.get_description("talos")
    )


def test_fit_caches_key_on_urdf_content(icub, tmp_path):
    # Copies of the URDF elsewhere (meshes still found through the
    # example-robot-data package directory), with the same name and
    # geometry: the unchanged copy keys the fit caches as the original
    # (the keys do not depend on where the files are), the copy with one
    # joint limit changed is another robot with other keys.
    text = ICUB_URDF.read_text()
    limit = 'upper="0.401426"'  # the knees
    assert limit in text
    keys = {}
    for label, content in (
        ("same", text),
        ("other", text.replace(limit, 'upper="0.3"', 1)),
    ):
        (tmp_path / label).mkdir()
        urdf = tmp_path / label / "icub_reduced.urdf"
        urdf.write_text(content)
        data = _change(urdf=str(urdf), postures={})
        robot = load_robot(_write(tmp_path / label / "icub.json", data))
        assert robot.name == icub.name and robot is not icub
        assert robot.urdf_path == urdf
        keys[label] = (robot.urdf_sha256, cache_key(robot))
        keys[label] += (polytope_cache_key(robot),)
    assert keys["same"] == (
        icub.urdf_sha256,
        cache_key(icub),
        polytope_cache_key(icub),
    )
    assert all(
        a != b for a, b in zip(keys["other"], keys["same"], strict=True)
    )


# --- robot_descriptions ---------------------------------------------------


@pytest.fixture
def fake_robot_descriptions(monkeypatch):
    """A ``robot_descriptions`` package whose icub module points at
    example-robot-data's iCub."""
    package = types.ModuleType("robot_descriptions")
    package.__path__ = []  # a package
    module = types.ModuleType("robot_descriptions.icub_description")
    module.URDF_PATH = str(ICUB_URDF)
    module.PACKAGE_PATH = str(ICUB_DIR)
    module.REPOSITORY_PATH = str(robots_directory().parent)
    mjcf_only = types.ModuleType("robot_descriptions.mujoco_description")
    mjcf_only.MJCF_PATH = "/nowhere/robot.xml"
    monkeypatch.setitem(sys.modules, "robot_descriptions", package)
    monkeypatch.setitem(sys.modules, module.__name__, module)
    monkeypatch.setitem(sys.modules, mjcf_only.__name__, mjcf_only)
    return module


def test_description_key_robot_descriptions(fake_robot_descriptions, icub):
    data = _change(urdf=None, postures={})
    data["robot_descriptions"] = "icub_description"
    description = parse_robot_description(data)
    assert description.urdf is None
    files = resolve_files(description)
    assert files.urdf == ICUB_URDF
    assert Path(fake_robot_descriptions.PACKAGE_PATH) in files.package_dirs
    robot = load_robot(description)
    assert robot.urdf_path == ICUB_URDF
    assert robot.urdf_relpath == str(ICUB_URDF)
    # The SRDF is still the description's: same reference posture.
    np.testing.assert_allclose(
        robot.reference_posture(), icub.reference_posture(), atol=1e-9
    )


def test_load_robot_robot_descriptions_prefix(fake_robot_descriptions, icub):
    robot = load_robot("robot_descriptions:icub_description")
    assert robot.description.robot_descriptions == "icub_description"
    assert robot.urdf_path == ICUB_URDF and robot.srdf_path is None
    assert set(robot.surfaces) == set(icub.surfaces)
    # No SRDF: half_sitting is built from standing_joints, which copy the
    # SRDF's half_sitting except the torso yaw.
    q = robot.reference_posture()
    assert np.max(np.abs(q[7:] - icub.reference_posture()[7:])) < 0.06
    assert check_collisions(robot, q).is_collision_free()


def test_robot_descriptions_errors(fake_robot_descriptions):
    with pytest.raises(UnknownRobotError) as info:
        load_robot("robot_descriptions:nao_description")
    assert "'nao'" in str(info.value) and "'icub'" in str(info.value)
    for module, text in (
        ("no_such_description", "the name of a robot_descriptions module"),
        ("mujoco_description", "with a URDF_PATH"),
    ):
        data = _change(urdf=None)
        data["robot_descriptions"] = module
        with pytest.raises(InvalidRobotDescriptionError) as error:
            load_robot(parse_robot_description(data))
        assert error.value.key == "robot_descriptions"
        assert repr(module) in str(error.value) and text in str(error.value)


def test_robot_descriptions_missing(monkeypatch):
    monkeypatch.setitem(sys.modules, "robot_descriptions", None)
    data = _change(urdf=None)
    data["robot_descriptions"] = "icub_description"
    for request in (
        parse_robot_description(data),
        "robot_descriptions:icub_description",
    ):
        with pytest.raises(MissingDependencyError) as info:
            load_robot(request)
        message = str(info.value)
        assert "`pip install robot_descriptions`" in message
        assert "'icub_description'" in message
        assert isinstance(info.value, ImportError)


# --- Scenarios ------------------------------------------------------------


def _scenario(robot: str) -> dict:
    return {
        "robot": robot,
        "contacts": [
            {
                "surface": "left_foot",
                "position": [0.0, 0.1, 0.0],
                "rpy": [0, 0, 0],
                "friction": 0.7,
            }
        ],
    }


def test_scenario_robot_description_path(tmp_path, icub):
    shutil.copy(ICUB_FILE, tmp_path / "icub.json")
    scenario = parse_scenario(_scenario("icub.json"), base_directory=tmp_path)
    assert scenario.robot == str(tmp_path / "icub.json")
    assert scenario.load_robot() is icub
    assert scenario.targets()[0].surface is icub.surface("left_foot")
    assert parse_scenario(_scenario("talos")).robot == "talos"


@pytest.mark.parametrize(
    ("robot", "text"),
    [
        ("nao", "unknown robot 'nao'"),
        ("absent.json", "readable file"),
    ],
)
def test_scenario_robot_errors(robot, text, tmp_path):
    with pytest.raises(ScenarioError) as info:
        parse_scenario(_scenario(robot), base_directory=tmp_path)
    assert "robot" in str(info.value) and text in str(info.value)


def test_description_object_round_trip():
    description = load_robot_description(ICUB_FILE)
    assert isinstance(description, RobotDescription)
    assert hash(description.key()) == hash(
        load_robot_description(ICUB_FILE).key()
    )


def test_description_in_code_with_absolute_paths():
    description = dataclasses.replace(
        load_robot_description(ICUB_FILE),
        urdf=str(ICUB_URDF),
        srdf=None,
        base_directory=None,
        source=None,
    )
    files = resolve_files(description)
    assert files.urdf == ICUB_URDF.resolve() and files.srdf is None
    assert files.package_dirs[0] == ICUB_URDF.parent
    with pytest.raises(InvalidRobotDescriptionError) as info:
        resolve_files(dataclasses.replace(description, urdf=None))
    assert info.value.key == "urdf" and "robot description:" in str(info.value)
    relative = dataclasses.replace(description, package_dirs=("meshes",))
    with pytest.raises(InvalidRobotDescriptionError) as info:
        resolve_files(relative)
    assert info.value.key == "package_dirs[0]"
    assert "absolute directory" in str(info.value)


def _talos_document(grasps: dict) -> dict:
    """talos as a description file (feet, point hands and grasps only)."""
    catalog = get_description("talos")
    share = "package://example-robot-data/robots/"
    return {
        "name": "talos_file",
        "urdf": share + catalog.urdf,
        "srdf": share + catalog.srdf,
        "feet": {
            side: {"name": spec.name, "frame": spec.frame}
            for side, spec in zip(("left", "right"), catalog.feet)
        },
        "hands": {
            side: {
                "name": spec.name,
                "frame": spec.frame,
                "distal_axis": list(spec.distal_axis),
            }
            for side, spec in zip(("left", "right"), catalog.hands)
        },
        "grasps": grasps,
    }


def _catalog_grasps() -> dict:
    return {
        side: {
            "frame": spec.frame,
            "center": list(spec.center),
            "axis": list(spec.axis),
            "approach": list(spec.approach),
            "radius": spec.radius,
        }
        for side, spec in zip(
            ("left", "right"), get_description("talos").grasps
        )
    }


def test_description_file_declares_grasps(tmp_path):
    """talos's catalog grasps, written in a description file, give the
    catalog's grasp surfaces: the same contact points and normals, each
    point on the bar (radius from its axis) where a gripper hull touches
    it at the reference posture (coal, on the hulls)."""
    path = _write(tmp_path / "talos.json", _talos_document(_catalog_grasps()))
    robot = load_robot(path)
    catalog = load_robot("talos")
    for name in ("left_grasp", "right_grasp"):
        surface, expected = robot.surface(name), catalog.surface(name)
        assert surface.kind == "grasp" and surface.frame == expected.frame
        np.testing.assert_allclose(surface.points, expected.points, atol=1e-9)
        np.testing.assert_allclose(
            surface.normals, expected.normals, atol=1e-9
        )
        radius = get_description("talos").grasps[0].radius
        assert np.linalg.norm(surface.points[:, 1:], axis=1) == pytest.approx(
            radius, abs=1e-9
        )
        assert len(surface.points) >= 2


def test_description_grasp_no_hull_touches(tmp_path):
    """A bar far from the gripper is a description error naming the key,
    raised when the robot is loaded."""
    grasps = _catalog_grasps()
    grasps["right"]["center"] = [0.0, 0.0, -0.5]
    path = _write(tmp_path / "talos.json", _talos_document(grasps))
    with pytest.raises(InvalidRobotDescriptionError) as info:
        load_robot(path)
    assert info.value.key == "grasps.right.radius"
    message = str(info.value)
    assert str(path) in message and "at least 2 hulls" in message
