"""Symbolic kinematics of posegen.kinematics against Pinocchio."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from posegen.exceptions import (
    InvalidInputError,
    PosegenError,
    UnknownFrameError,
    UnsupportedJointError,
)
from posegen.kinematics import (
    STANDARD_GRAVITY,
    SymbolicKinematics,
    clear_kinematics_cache,
    symbolic_kinematics,
)

N_CONFIGS = 20
TOL = 1e-10

URDFS = {
    "talos": "talos_data/robots/talos_reduced.urdf",
    "romeo": "romeo_description/urdf/romeo.urdf",
    "icub": "icub_description/robots/icub_reduced.urdf",
    "g1": "g1_description/urdf/g1_29dof_rev_1_0.urdf",
}


def _share_dir() -> Path:
    distribution = importlib.metadata.distribution("example-robot-data")
    for entry in distribution.files or []:
        if str(entry).endswith("share/example-robot-data/package.xml"):
            return Path(str(distribution.locate_file(entry))).parent
    raise FileNotFoundError("example-robot-data share directory not found")


def load_model(name: str) -> pin.Model:
    """Robot model with a free-flyer, from `robots` if ready, else URDF."""
    try:
        from robots import load_robot  # type: ignore[attr-defined]

        model = load_robot(name).model
        if isinstance(model, pin.Model):
            return model
    except Exception:  # the robots package may not be ready yet
        pass
    path = _share_dir() / "robots" / URDFS[name]
    return pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())


def _random_inertia(rng: np.random.Generator) -> pin.Inertia:
    return pin.Inertia(
        float(rng.uniform(0.5, 3.0)),
        rng.uniform(-0.1, 0.1, 3),
        np.diag(rng.uniform(0.01, 0.1, 3)),
    )


def _random_placement(rng: np.random.Generator) -> pin.SE3:
    quat = pin.Quaternion(*rng.normal(size=4)).normalized()
    return pin.SE3(quat.matrix(), rng.uniform(-0.3, 0.3, 3))


def synthetic_model() -> pin.Model:
    """A chain with a free-flyer and every other supported joint type."""
    rng = np.random.default_rng(7)
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    joints = [
        pin.JointModelFreeFlyer(),
        pin.JointModelRX(),
        pin.JointModelRY(),
        pin.JointModelRZ(),
        pin.JointModelRevoluteUnaligned(axis),
        pin.JointModelRUBX(),
        pin.JointModelRUBY(),
        pin.JointModelRUBZ(),
        pin.JointModelRevoluteUnboundedUnaligned(),
        pin.JointModelPX(),
        pin.JointModelPY(),
        pin.JointModelPZ(),
        pin.JointModelPrismaticUnaligned(axis),
    ]
    model = pin.Model()
    model.name = "synthetic"
    parent = 0
    for k, joint in enumerate(joints):
        # Branch once so that the backward pass meets a real tree.
        parent_id = parent if k != 7 else 2
        joint_id = model.addJoint(
            parent_id,
            joint,
            _random_placement(rng) if k else pin.SE3.Identity(),
            f"joint_{k}",
        )
        model.appendBodyToJoint(
            joint_id, _random_inertia(rng), pin.SE3.Identity()
        )
        model.addFrame(
            pin.Frame(
                f"body_{k}",
                joint_id,
                _random_placement(rng),
                pin.FrameType.OP_FRAME,
            )
        )
        parent = joint_id
    model.lowerPositionLimit[:] = -1.0
    model.upperPositionLimit[:] = 1.0
    return model


ROBOTS = ["talos", "romeo", "icub", "g1", "synthetic"]


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request) -> tuple[pin.Model, SymbolicKinematics, list]:
    name = request.param
    model = synthetic_model() if name == "synthetic" else load_model(name)
    kin = symbolic_kinematics(model)
    return model, kin, random_configurations(model, N_CONFIGS)


def random_configurations(model: pin.Model, count: int) -> list[np.ndarray]:
    """Random configurations, the free-flyer position within [-1, 1] m."""
    lower = model.lowerPositionLimit.copy()
    upper = model.upperPositionLimit.copy()
    finite = np.isfinite(lower) & np.isfinite(upper) & (lower < upper)
    lower[~finite], upper[~finite] = -np.pi, np.pi
    for joint in model.joints:
        if joint.shortname() == "JointModelFreeFlyer":
            lower[joint.idx_q : joint.idx_q + 3] = -1.0
            upper[joint.idx_q : joint.idx_q + 3] = 1.0
    pin.seed(0)
    return [pin.randomConfiguration(model, lower, upper) for _ in range(count)]


def point_jacobian_pin(model, data, q, frame_id, local_point) -> np.ndarray:
    """LOCAL_WORLD_ALIGNED linear Jacobian of a point fixed in a frame."""
    jacobian = pin.computeFrameJacobian(
        model, data, q, frame_id, pin.LOCAL_WORLD_ALIGNED
    )
    lever = data.oMf[frame_id].rotation @ local_point
    return jacobian[:3] - pin.skew(lever) @ jacobian[3:]


def test_frame_placements_match_pinocchio(robot):
    model, kin, configs = robot
    outputs = []
    for frame_id in range(model.nframes):
        rotation, position = kin.frame_placement(frame_id)
        outputs += [rotation, position]
    function = kin.function("frames", outputs)
    data = model.createData()
    for q in configs:
        values = function(q)
        pin.framesForwardKinematics(model, data, q)
        for frame_id in range(model.nframes):
            placement = data.oMf[frame_id]
            rotation = values[2 * frame_id].full()
            position = values[2 * frame_id + 1].full().ravel()
            assert np.abs(rotation - placement.rotation).max() < TOL
            assert np.abs(position - placement.translation).max() < TOL


def test_joint_placements_and_offset(robot):
    model, kin, configs = robot
    data = model.createData()
    offset = pin.SE3(
        pin.rpy.rpyToMatrix(0.1, -0.2, 0.3), np.array([0.1, 0.2, -0.3])
    )
    frame_id = model.nframes - 1
    joint_id = model.njoints - 1
    function = kin.function(
        "placements",
        [
            *kin.joint_placement(joint_id),
            *kin.frame_placement(frame_id, offset),
        ],
    )
    for q in configs[:5]:
        r_joint, p_joint, r_frame, p_frame = function(q)
        pin.framesForwardKinematics(model, data, q)
        expected = data.oMf[frame_id] * offset
        assert np.allclose(r_joint.full(), data.oMi[joint_id].rotation, 0, TOL)
        assert np.allclose(
            p_joint.full().ravel(), data.oMi[joint_id].translation, 0, TOL
        )
        assert np.allclose(r_frame.full(), expected.rotation, 0, TOL)
        assert np.allclose(
            p_frame.full().ravel(), expected.translation, 0, TOL
        )


def test_relative_placements_match_pinocchio_and_skip_common_joints(robot):
    model, kin, configs = robot
    rng = np.random.default_rng(7)
    pairs = [
        (int(a), int(b)) for a, b in rng.integers(1, model.njoints, (8, 2))
    ]
    pairs.append((1, model.njoints - 1))  # from the root joint itself
    data = model.createData()
    for a, b in pairs:
        rotation, position = kin.relative_placement(a, b)
        function = kin.function("relative", [rotation, position])
        for q in configs[:5]:
            pin.forwardKinematics(model, data, q)
            expected = data.oMi[a].inverse() * data.oMi[b]
            r, p = function(q)
            assert np.allclose(r.full(), expected.rotation, 0, TOL)
            assert np.allclose(p.full().ravel(), expected.translation, 0, TOL)
        # It depends on the joints of the path between a and b only.
        path = set()
        for joint in (a, b):
            while joint not in (0,):
                path.add(joint)
                joint = model.parents[joint]
        common = set()
        for joint in (a, b):
            above = set()
            while joint != 0:
                above.add(joint)
                joint = model.parents[joint]
            common = above if not common else common & above
        between = path - common
        allowed = {
            i
            for j in between
            for i in range(
                model.joints[j].idx_q,
                model.joints[j].idx_q + model.joints[j].nq,
            )
        }
        jacobian = ca.jacobian(ca.vertcat(rotation[:], position), kin.q)
        pattern = np.asarray(ca.DM(jacobian.sparsity(), 1))
        used = set(np.flatnonzero(pattern.any(axis=0)))
        assert used <= allowed


def test_com_mass_and_gravity_match_pinocchio(robot):
    model, kin, configs = robot
    data = model.createData()
    assert kin.mass == pytest.approx(pin.computeTotalMass(model), abs=1e-12)
    function = kin.function("cg", [kin.com(), kin.generalized_gravity()])
    for q in configs:
        com, gravity = function(q)
        expected_com = pin.centerOfMass(model, data, q)
        expected_gravity = pin.computeGeneralizedGravity(model, data, q)
        assert np.abs(com.full().ravel() - expected_com).max() < TOL
        assert np.abs(gravity.full().ravel() - expected_gravity).max() < TOL


def test_gravity_as_parameter(robot):
    model, kin, configs = robot
    model = model.copy()  # do not alter the shared model's gravity
    data = model.createData()
    g = ca.SX.sym("g", 3)
    function = kin.function(
        "g",
        [kin.generalized_gravity(g)],
        parameters=[g],
        parameter_names=["g"],
    )
    gravity = np.array([1.0, -2.0, -9.0])
    model.gravity.linear = gravity
    for q in configs[:5]:
        expected = pin.computeGeneralizedGravity(model, data, q)
        value = function(q, gravity).full().ravel()
        assert np.abs(value - expected).max() < TOL


def test_point_jacobian_and_static_torques_match_pinocchio(robot):
    model, kin, configs = robot
    data = model.createData()
    rng = np.random.default_rng(1)
    frame_ids = [int(i) for i in rng.choice(model.nframes, 4, replace=False)]
    local_points = [rng.uniform(-0.2, 0.2, 3) for _ in frame_ids]
    forces = ca.SX.sym("f", 3 * len(frame_ids))
    points = list(zip(frame_ids, local_points))
    jacobians = [kin.point_jacobian(f, p) for f, p in points]
    function = kin.function(
        "statics",
        [*jacobians, kin.static_torques(points, forces)],
        parameters=[forces],
    )
    for q in configs:
        force_values = rng.normal(scale=100.0, size=3 * len(frame_ids))
        values = function(q, force_values)
        pin.framesForwardKinematics(model, data, q)
        expected_tau = pin.computeGeneralizedGravity(model, data, q)
        for k, (frame_id, local_point) in enumerate(points):
            expected = point_jacobian_pin(
                model, data, q, frame_id, local_point
            )
            assert np.abs(values[k].full() - expected).max() < TOL
            expected_tau -= expected.T @ force_values[3 * k : 3 * k + 3]
        tau = values[-1].full().ravel()
        assert np.abs(tau - expected_tau).max() < TOL * 100  # [N.m], |f|~100


def test_jacobians_match_finite_differences(robot):
    """d(com)/dq against central differences on q (nq coordinates, the
    quaternion left unnormalised), and point_jacobian against central
    differences on the tangent space (nv coordinates, via pin.integrate)."""
    model, kin, configs = robot
    step = 1e-6
    frame = model.nframes - 1
    local_point = np.array([0.05, -0.1, 0.15])
    com_function = kin.com_function()
    point_function = kin.function(
        "point",
        [
            kin.point_position(frame, local_point),
            kin.point_jacobian(frame, local_point),
        ],
    )
    for q in configs[:3]:
        _, dcom_dq = com_function(q)
        numeric = np.zeros((3, model.nq))
        for i in range(model.nq):
            dq = np.zeros(model.nq)
            dq[i] = step
            plus, _ = com_function(q + dq)
            minus, _ = com_function(q - dq)
            numeric[:, i] = (plus - minus).full().ravel() / (2 * step)
        assert np.abs(dcom_dq.full() - numeric).max() < 1e-6

        _, jacobian = point_function(q)
        numeric = np.zeros((3, model.nv))
        for i in range(model.nv):
            dv = np.zeros(model.nv)
            dv[i] = step
            plus, _ = point_function(pin.integrate(model, q, dv))
            minus, _ = point_function(pin.integrate(model, q, -dv))
            numeric[:, i] = (plus - minus).full().ravel() / (2 * step)
        assert np.abs(jacobian.full() - numeric).max() < 1e-6


def test_configuration_constraints(robot):
    model, kin, configs = robot
    residuals = kin.configuration_constraints()
    expected_count = sum(
        1
        for joint in model.joints
        if joint.shortname() == "JointModelFreeFlyer"
        or joint.shortname().startswith("JointModelRUB")
        or joint.shortname() == "JointModelRevoluteUnboundedUnaligned"
    )
    assert residuals.numel() == expected_count
    function = kin.function("c", [residuals])
    for q in configs[:3]:
        assert np.abs(function(q).full()).max() < 1e-12
        # Expressions are invariant to the scale of the quaternion.
        scaled = q.copy()
        scaled[3:7] *= 2.0
        assert function(scaled).full()[0, 0] == pytest.approx(3.0)
    q_mx = ca.MX.sym("q", model.nq)
    assert isinstance(kin.configuration_constraints(q_mx), ca.MX)
    with pytest.raises(InvalidInputError, match="q: expected"):
        kin.configuration_constraints(ca.SX.sym("q", model.nq + 1))


def test_expressions_invariant_to_quaternion_scale():
    model = load_model("talos")
    kin = symbolic_kinematics(model)
    function = kin.function("com", [kin.com()])
    q = random_configurations(model, 1)[0]
    scaled = q.copy()
    scaled[3:7] *= 0.7
    assert np.allclose(function(q).full(), function(scaled).full(), 0, 1e-14)


def test_cache():
    model = load_model("talos")
    kin = symbolic_kinematics(model)
    assert symbolic_kinematics(model) is kin
    assert symbolic_kinematics(model, use_cache=False) is not kin
    assert symbolic_kinematics(model.copy()) is not kin
    clear_kinematics_cache()
    assert symbolic_kinematics(model) is not kin


def test_default_gravity_is_standard():
    assert np.array_equal(STANDARD_GRAVITY, [0.0, 0.0, -9.81])
    with pytest.raises(ValueError):
        STANDARD_GRAVITY[2] = 0.0


def test_unsupported_joint_raises():
    model = pin.Model()
    model.addJoint(0, pin.JointModelRX(), pin.SE3.Identity(), "hinge")
    model.addJoint(1, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    with pytest.raises(UnsupportedJointError) as info:
        SymbolicKinematics(model)
    assert info.value.joint_name == "ball"
    assert info.value.shortname == "JointModelSpherical"
    assert "Joint 'ball' has unsupported type JointModelSpherical" in str(
        info.value
    )
    assert isinstance(info.value, PosegenError)


def test_unknown_frame_raises_with_valid_names():
    model = load_model("talos")
    kin = symbolic_kinematics(model)
    with pytest.raises(UnknownFrameError) as info:
        kin.frame_placement("left_sole_lnk")
    assert info.value.name == "left_sole_lnk"
    assert info.value.valid == [frame.name for frame in model.frames]
    assert "left_sole_link" in info.value.close
    assert str(info.value).startswith(
        "Unknown frame 'left_sole_lnk': did you mean 'left_sole_link'"
    )
    with pytest.raises(UnknownFrameError, match="valid frames are 'universe'"):
        kin.point_position("zzzzzzzzzzzzzzzz", np.zeros(3))
    with pytest.raises(UnknownFrameError, match="Unknown frame 100000"):
        kin.point_jacobian(100000, np.zeros(3))
    with pytest.raises(UnknownFrameError):
        kin.frame_placement(-1)


def test_invalid_inputs_raise():
    model = load_model("talos")
    kin = symbolic_kinematics(model)
    with pytest.raises(InvalidInputError, match="local_point: expected 3"):
        kin.point_position("left_sole_link", np.zeros(2))
    with pytest.raises(InvalidInputError, match="forces: expected 6 entries"):
        kin.static_torques(
            [
                ("left_sole_link", np.zeros(3)),
                ("right_sole_link", np.zeros(3)),
            ],
            ca.SX.sym("f", 3),
        )
    with pytest.raises(InvalidInputError, match="gravity: expected 3"):
        kin.generalized_gravity(np.zeros(4))
    with pytest.raises(
        InvalidInputError, match=r"joint_id: expected an index"
    ):
        kin.joint_placement(model.njoints)


def test_static_equilibrium_on_feet_has_zero_base_wrench():
    """Forces that balance the weight through the CoM zero the base rows."""
    model = load_model("talos")
    kin = symbolic_kinematics(model)
    q = random_configurations(model, 1)[0]
    com = ca.Function("c", [kin.q], [kin.com()])(q).full().ravel()
    weight = -kin.mass * STANDARD_GRAVITY
    # A force equal and opposite to the total weight, applied at the CoM
    # (as a point fixed in the base frame), balances the whole robot: the
    # free-flyer rows of tau vanish (the joint rows need not).
    rotation, position = ca.Function("b", [kin.q], kin.joint_placement(1))(q)
    local = rotation.full().T @ (com - position.full().ravel())
    tau = kin.static_torques([(model.frames[1].name, local)], weight)
    frame_parent = model.frames[1].parentJoint
    assert frame_parent == 1
    tau_value = ca.Function("t", [kin.q], [tau])(q).full().ravel()
    assert np.abs(tau_value[:6]).max() < 1e-9
