"""Tests of the multi-capsule fitting of robots.primitives."""

import numpy as np
import pinocchio as pin
import pytest

from robots import fit_capsules, load_robot
from robots import primitives as P

CONTAINMENT_TOLERANCE = 1e-9  # [m]
REPORT_SPACING = 0.005  # [m], coarser than the default to keep tests fast

#: Bounds on the measured excess of talos's limb objects [m] (measured
#: value plus about 3 mm): the 15 mm target is not reached within 12
#: capsules for most of them.
TALOS_LIMB_BOUNDS = {
    "leg_left_3_link_0": 0.040,  # thigh
    "leg_left_4_link_0": 0.045,  # shin
    "leg_left_5_link_0": 0.018,
    "leg_left_6_link_0": 0.036,  # foot
    "arm_left_4_link_0": 0.025,
    "arm_left_5_link_0": 0.033,  # forearm
    "arm_left_6_link_0": 0.016,
    "arm_left_7_link_0": 0.021,  # wrist
    "gripper_left_base_link_0": 0.018,  # hand
}


@pytest.fixture(scope="module", params=["talos", "g1", "romeo"])
def report(request):
    robot = load_robot(request.param)
    return robot, P.primitive_excess(robot, spacing=REPORT_SPACING)


def test_union_contains_hull(report):
    robot, reports = report
    assert list(reports) == [
        g.name for g in robot.collision_model.geometryObjects
    ]
    for entry in reports.values():
        assert entry.capsules >= 1
        assert entry.capsules <= P.MAX_PARTS
        assert entry.containment <= CONTAINMENT_TOLERANCE, entry.name


def test_excess_finite_and_bounded(report):
    _, reports = report
    for entry in reports.values():
        assert 0.0 <= entry.excess < 0.08, entry.name


def test_talos_limb_excess():
    talos = load_robot("talos")
    reports = P.primitive_excess(talos, spacing=REPORT_SPACING)
    for name, bound in TALOS_LIMB_BOUNDS.items():
        assert reports[name].excess <= bound, (name, reports[name].excess)
        mirror = name.replace("left", "right")
        assert reports[mirror].excess == pytest.approx(
            reports[name].excess, abs=2e-3
        )


def test_talos_capsules_above_floor():
    talos = load_robot("talos")
    q = talos.reference_posture("half_sitting")
    model = talos.model
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    foot_joints = {
        model.frames[model.getFrameId(name)].parentJoint
        for name in ("left_sole_link", "right_sole_link")
    }
    lowest = {}
    for capsule in fit_capsules(talos):
        placement = data.oMi[capsule.parent_joint]
        z = min(placement.act(capsule.a)[2], placement.act(capsule.b)[2])
        z -= capsule.radius
        lowest[capsule.name] = min(lowest.get(capsule.name, np.inf), z)
        if capsule.parent_joint not in foot_joints:
            assert z > 0.0, (capsule.name, capsule.part, z)
    # The shins are above the floor with a margin now.
    assert lowest["leg_left_4_link_0"] > 0.02


def test_capsule_order_and_fields():
    talos = load_robot("talos")
    capsules = fit_capsules(talos)
    keys = [(c.geometry, c.part) for c in capsules]
    assert keys == sorted(keys)
    objects = talos.collision_model.geometryObjects
    for capsule in capsules:
        assert capsule.name == objects[capsule.geometry].name
    assert max(c.part for c in capsules) + 1 <= P.MAX_PARTS
    # Several capsules where one is too fat.
    shin = [c for c in capsules if c.name == "leg_left_4_link_0"]
    assert len(shin) > 1
    assert max(c.radius for c in shin) < 0.1


def test_cache_round_trip(tmp_path, monkeypatch):
    monkeypatch.setenv(P.CACHE_ENVIRONMENT_VARIABLE, str(tmp_path / "c"))
    romeo = load_robot("romeo")
    path = P.cache_path(romeo)
    assert path is not None and path.parent == tmp_path / "c"
    fitted = P.cached_fit_capsules(romeo)
    assert path.exists()
    assert not list(path.parent.glob("*.tmp"))
    key = P.cache_key(romeo)
    loaded = P.load_capsules(path, romeo, key)
    assert loaded is not None and len(loaded) == len(fitted)
    for x, y in zip(fitted, loaded):
        assert (x.name, x.parent_joint, x.part, x.geometry) == (
            y.name,
            y.parent_joint,
            y.part,
            y.geometry,
        )
        np.testing.assert_array_equal(x.a, y.a)
        np.testing.assert_array_equal(x.b, y.b)
        assert x.radius == y.radius
    # Wrong key, truncated file, non-finite values: refit.
    assert P.load_capsules(path, romeo, "0" * 64) is None
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    assert P.load_capsules(path, romeo, key) is None
    refitted = P.cached_fit_capsules(romeo)
    assert len(refitted) == len(fitted)
    assert P.load_capsules(path, romeo, key) is not None
    arrays = dict(np.load(path))
    arrays["radius"][0] = np.nan
    np.savez(path.with_suffix(""), **arrays)  # writes <stem>.npz
    assert P.load_capsules(path, romeo, key) is None


def test_cache_timing(tmp_path, monkeypatch):
    import time

    monkeypatch.setenv(P.CACHE_ENVIRONMENT_VARIABLE, str(tmp_path))
    g1 = load_robot("g1")
    P.cached_fit_capsules(g1)
    start = time.perf_counter()
    P.cached_fit_capsules(g1)
    assert time.perf_counter() - start < 0.05


def test_cache_disabled_and_unwritable(tmp_path, monkeypatch):
    monkeypatch.setenv(P.CACHE_ENVIRONMENT_VARIABLE, "")
    romeo = load_robot("romeo")
    assert P.cache_path(romeo) is None
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.setenv(P.CACHE_ENVIRONMENT_VARIABLE, str(blocker / "sub"))
    path = P.cache_path(romeo)
    assert not P.save_capsules(path, romeo, fit_capsules(romeo), "k")


def test_capsule_surface_points_on_surface():
    a, b = np.zeros(3), np.array([0.0, 0.1, 0.2])
    points = P.capsule_surface_points(a, b, 0.05, 0.004)
    distances = P.segment_distances(points, a, b)
    np.testing.assert_allclose(distances, 0.05, atol=1e-12)
    with pytest.raises(ValueError, match="spacing 0"):
        P.capsule_surface_points(a, b, 0.05, 0.0)


def test_capsule_field_validation():
    with pytest.raises(ValueError, match="part -1"):
        P.Capsule("c", 1, np.zeros(3), np.ones(3), 0.1, part=-1)
    with pytest.raises(ValueError, match="geometry -2"):
        P.Capsule("c", 1, np.zeros(3), np.ones(3), 0.1, geometry=-2)
    capsule = P.Capsule("c", 1, np.zeros(3), np.ones(3), 0.1)
    assert capsule.part == 0 and capsule.geometry is None


def test_fit_parameters_validated():
    romeo = load_robot("romeo")
    with pytest.raises(ValueError, match="target_excess -1"):
        P.fit_robot_capsules(romeo, target_excess=-1.0)
    with pytest.raises(ValueError, match="max_parts 0"):
        P.fit_robot_capsules(romeo, max_parts=0)
