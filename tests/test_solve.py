"""Postures verified independently (Pinocchio, coal, clarabel SOCP)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from posegen.compare import compare_scenario
from posegen.exceptions import PostureSolveError
from posegen.problem import ContactTarget, build_posture_problem
from posegen.scenario import load_scenario, parse_scenario
from posegen.solve import solve_posture
from robots import check_collisions, load_robot
from robust_region.contacts import Contact
from robust_region.feasibility import is_in_equilibrium
from robust_region.stance import Stance

EXAMPLES = Path(__file__).resolve().parents[1] / "posegen" / "scenarios"
NAMES = ("talos_feet", "talos_feet_hand", "talos_foot_hand")


#: Scenarios on the other catalog robots, with other placements.
OTHER_ROBOTS = {
    "g1_step_yawed": {
        "robot": "g1",
        "contacts": [
            {
                "surface": "left_foot",
                "position": [0.0, 0.12, 0.0],
                "rpy": [0, 0, 0],
                "friction": 0.7,
            },
            {
                "surface": "right_foot",
                "position": [0.15, -0.12, 0.05],
                "rpy": [0, 0, 0.2],
                "friction": 0.7,
            },
        ],
        "robust": {"lozenge": 2.0},
        "collisions": True,
    },
    "romeo_feet_hand": {
        "robot": "romeo",
        "contacts": [
            {
                "surface": "left_foot",
                "position": [0.0, 0.1, 0.0],
                "rpy": [0, 0, 0],
                "friction": 0.7,
            },
            {
                "surface": "right_foot",
                "position": [0.1, -0.1, 0.0],
                "rpy": [0, 0, 0],
                "friction": 0.7,
            },
            {
                "surface": "right_hand",
                "position": [0.45, -0.3, 0.9],
                "rpy": [0, -1.5708, 0],
                "friction": 0.5,
            },
        ],
        "robust": {"lozenge": 3.0},
        "collisions": False,
    },
}


@pytest.fixture(scope="module")
def comparisons():
    out = {
        name: compare_scenario(load_scenario(EXAMPLES / f"{name}.json"))
        for name in NAMES
    }
    for name, data in OTHER_ROBOTS.items():
        out[name] = compare_scenario(parse_scenario(data, name=name))
    return out


def _postures(comparisons):
    for name, comparison in comparisons.items():
        yield name, "S", comparison.static
        yield name, "R", comparison.robust


def _points(solution):
    """(frame id, world point, local point, target) per contact point."""
    model = solution.problem.robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, solution.q)
    rows = []
    for target in solution.problem.targets:
        frame_id = model.getFrameId(target.surface.frame)
        offset = target.surface.offset
        for p_surface, p_target in zip(
            target.surface.points, target.world_points
        ):
            local = offset.act(np.asarray(p_surface))
            rows.append(
                (frame_id, data.oMf[frame_id].act(local), target, p_target)
            )
    return data, rows


def _torques(solution):
    """tau = g(q) - sum J^T f with Pinocchio frame Jacobians."""
    model = solution.problem.robot.model
    data = model.createData()
    q = solution.q
    tau = pin.computeGeneralizedGravity(model, data, q).copy()
    pin.framesForwardKinematics(model, data, q)
    _, rows = _points(solution)
    for (frame_id, world, _, _), force in zip(rows, solution.forces):
        J = pin.computeFrameJacobian(
            model, data, q, frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        lever = world - data.oMf[frame_id].translation
        tau -= (J[:3] - pin.skew(lever) @ J[3:]).T @ force
    return tau


def test_contacts_at_targets(comparisons):
    for name, kind, solution in _postures(comparisons):
        data, rows = _points(solution)
        for frame_id, world, target, p_target in rows:
            assert np.linalg.norm(world - p_target) <= 1e-6, (name, kind)
            if target.surface.kind == "surface":
                placement = data.oMf[frame_id] * target.surface.offset
                error = placement.rotation.T @ target.placement.rotation
                assert np.linalg.norm(pin.log3(error)) <= 1e-6


def test_joint_limits(comparisons):
    for _, _, solution in _postures(comparisons):
        robot = solution.problem.robot
        q = solution.q
        assert abs(np.linalg.norm(q[3:7]) - 1) <= 1e-8
        assert np.all(q[7:] >= robot.lower_limits[7:] - 1e-8)
        assert np.all(q[7:] <= robot.upper_limits[7:] + 1e-8)


def test_whole_body_equilibrium_and_torques(comparisons):
    for name, kind, solution in _postures(comparisons):
        problem = solution.problem
        weight = problem.mass * np.linalg.norm(problem.gravity)
        tau = _torques(solution)
        assert np.max(np.abs(tau[:6])) <= 1e-6 * weight, (name, kind)
        robot = problem.robot
        effort = robot.effort_limits
        mask = robot.actuated & np.isfinite(effort)
        assert np.all(np.abs(tau[mask]) <= effort[mask] * (1 + 1e-6))


def test_friction(comparisons):
    for _, _, solution in _postures(comparisons):
        _, rows = _points(solution)
        for (_, _, target, _), force in zip(rows, solution.forces):
            n = target.normal
            fn = n @ force
            ft = np.linalg.norm(force - fn * n)
            assert fn >= -1e-6
            assert ft <= target.friction * fn + 1e-6


def test_no_penetration_on_real_geometry(comparisons):
    for name, kind, solution in _postures(comparisons):
        report = check_collisions(solution.problem.robot, solution.q)
        assert not report.penetrations(-0.005), (name, kind, report.worst)


def test_com_in_region(comparisons):
    for _, _, solution in _postures(comparisons):
        region = solution.problem.com_region
        com = solution.com
        model = solution.problem.robot.model
        data = model.createData()
        assert np.allclose(pin.centerOfMass(model, data, solution.q), com)
        assert np.all(region.H @ com <= region.b + 1e-6)


def _real_stance(solution):
    _, rows = _points(solution)
    contacts = [
        Contact(world, target.normal, target.friction)
        for _, world, target, _ in rows
    ]
    return Stance(solution.problem.mass, solution.problem.gravity, contacts)


def test_robust_posture_is_robust(comparisons):
    for name, comparison in comparisons.items():
        solution = comparison.robust
        G = comparison.scenario.accelerations()
        stance = _real_stance(solution)
        assert is_in_equilibrium(stance, solution.com, G), name
        assert is_in_equilibrium(stance, comparison.static.com), name


def test_robust_margin_larger(comparisons):
    for name, comparison in comparisons.items():
        static = comparison.static_metrics.margin
        robust = comparison.robust_metrics.margin
        # A static posture may already be robust (then both are the same
        # posture); the robust one is never less robust.
        assert static <= robust + 1e-6, name
        assert robust >= comparison.scenario.robust.get("lozenge", 0) - 1e-3


def test_table(comparisons):
    text = comparisons["talos_feet"].markdown()
    assert "robustness margin" in text
    assert text.count("\n") == 15


def test_direct_mode_is_robust():
    scenario = load_scenario(EXAMPLES / "talos_feet_hand.json")
    problem = scenario.build(
        robust=True, formulation="direct", collisions=False
    )
    solution = solve_posture(problem)
    assert problem.com_region is None
    assert solution.force_sets.shape == (4, 9, 3)
    stance = _real_stance(solution)
    assert is_in_equilibrium(stance, solution.com, scenario.accelerations())
    weight = problem.mass * 9.81
    assert np.max(np.abs(_torques(solution)[:6])) <= 1e-6 * weight


def _unreachable_hand():
    """Talos on its left foot with the right hand 2.5 m ahead."""
    robot = load_robot("talos")
    targets = [
        ContactTarget(robot.surface("left_foot"), pin.SE3.Identity(), 0.7),
        ContactTarget(
            robot.surface("right_hand"),
            pin.SE3(np.eye(3), np.array([2.5, 0.0, 1.0])),
            0.5,
        ),
    ]
    return build_posture_problem(
        robot, targets, formulation="direct", ground=False
    )


def test_unreachable_contact_raises():
    problem = _unreachable_hand()
    with pytest.raises(PostureSolveError) as info:
        solve_posture(problem, max_iter=60)
    error = info.value
    assert error.worst_group == "contact"
    assert error.status in str(error)
    assert error.status != "Solve_Succeeded"
    assert error.iterations > 0
    assert "violated: contact" in str(error)
    # Where: the unreachable hand, not the feet.
    group, value, where = error.details[0]
    assert group == "contact" and where.startswith("right_hand position")
    assert value > 0.3  # [m]: the hand stops about 0.5 m short
    # The elastic re-solve names the groups that must be relaxed.
    assert error.relaxation is not None
    assert error.relaxation["contact"] > 0.1  # [m]
    assert "elastic re-solve: feasible only by relaxing" in str(error)


def test_failure_carries_problem_and_last_iterate():
    """A failed solve's error holds the problem and IPOPT's last point,
    whose violation (recomputed here) is the one the error reports."""
    problem = _unreachable_hand()
    with pytest.raises(PostureSolveError) as info:
        solve_posture(problem, max_iter=40, diagnose=False)
    error = info.value
    assert error.problem is not None and error.x is not None
    assert error.x.shape == (error.problem.nx,)
    group, value, _ = error.details[0]
    assert error.problem.violations(error.x)[group] == pytest.approx(value)


def _casadi_openblas():
    import ctypes

    import casadi

    path = Path(casadi.__file__).parent / "libcasadi-tp-openblas.so.0"
    if not path.exists():
        pytest.skip(f"no {path.name}: CasADi built without its OpenBLAS")
    return ctypes.CDLL(str(path))


def test_ipopt_blas_threads_limited_unless_the_user_chose(monkeypatch):
    """CasADi's bundled OpenBLAS (IPOPT's MUMPS) runs on one thread once
    IPOPT is loaded, read back from OpenBLAS itself; a thread count the
    user set in the environment is left alone."""
    import casadi as ca

    from posegen import solve as solve_module

    x = ca.SX.sym("x")
    solve_module._ipopt(
        "probe", {"x": x, "f": (x - 1) ** 2}, {"print_level": 0, "sb": "yes"}
    )
    library = _casadi_openblas()
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
        monkeypatch.delenv(name, raising=False)
    library.openblas_set_num_threads(2)
    if library.openblas_get_num_threads() != 2:
        pytest.skip("OpenBLAS caps its threads at the one core here")
    monkeypatch.setattr(solve_module, "_BLAS_LIMITED", [False])
    solve_module._limit_ipopt_blas_threads()
    assert library.openblas_get_num_threads() == 1
    library.openblas_set_num_threads(2)
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    monkeypatch.setattr(solve_module, "_BLAS_LIMITED", [False])
    solve_module._limit_ipopt_blas_threads()
    assert library.openblas_get_num_threads() == 2
    library.openblas_set_num_threads(1)


def test_far_start_uses_ipopt_own_start_and_keeps_user_options():
    """A round starting far from feasible gets IPOPT's own start and
    barrier (FAR_START_OPTIONS), only for the keys left at their
    defaults; a near start keeps the warm options."""
    from posegen import solve as solve_module

    scenario = load_scenario(EXAMPLES / "talos_feet.json")
    problem = scenario.build(robust=False)
    defaults = dict(solve_module.DEFAULT_IPOPT_OPTIONS)
    near = solve_posture(problem).x  # a solution: no violation
    assert solve_module._far_start(problem, near, defaults) == defaults
    far_q = np.array(problem.reference)
    far_q[2] -= 0.5  # the base 0.5 m lower: feet 0.5 m below their targets
    far = problem.initial_guess(far_q, None, None)
    assert max(problem.violations(far).values()) > 0.4
    options = solve_module._far_start(problem, far, defaults)
    for key, value in solve_module.FAR_START_OPTIONS.items():
        assert options[key] == value
    mine = {**defaults, "mu_init": 1e-3}
    kept = solve_module._far_start(problem, far, mine)
    assert kept["mu_init"] == 1e-3 and kept["mu_strategy"] == "monotone"


def test_blockwise_derivatives_equal_casadis_own():
    """The jac_g and hess_lag given to nlpsol are CasADi's derivatives."""
    import casadi as ca

    from posegen.solve import _derivatives, _nlp

    problem = load_scenario(EXAMPLES / "talos_feet_hand.json").build(
        robust=True
    )
    nlp = _nlp(problem)
    blocks = [(a, b) for _, a, b in problem.groups]
    assert len(blocks) > 10  # several groups: the blocks are exercised
    ours = _derivatives(nlp, blocks)
    x, p, f, g = nlp["x"], nlp["p"], nlp["f"], nlp["g"]
    sigma, lam = ca.SX.sym("s"), ca.SX.sym("l", g.numel())
    reference = ca.Function(
        "reference",
        [x, p, sigma, lam],
        [
            ca.jacobian(g, x),
            ca.hessian(sigma * f + ca.dot(lam, g), x)[0],
        ],
    )
    rng = np.random.default_rng(5)
    x0 = problem.initial_guess()
    for _ in range(3):
        xv = x0 + 0.05 * rng.normal(size=x0.size)
        lv = rng.normal(size=g.numel())
        sv = float(rng.uniform(0.5, 2.0))
        jacobian, hessian = (
            np.asarray(ca.DM(m).full())
            for m in reference(xv, problem.p_value, sv, lv)
        )
        g_ours, jac_ours = ours["jac_g"](xv, problem.p_value)
        (hess_ours,) = [ours["hess_lag"](xv, problem.p_value, sv, lv)]
        assert np.allclose(
            np.asarray(g_ours).ravel(), problem.constraint_values(xv)
        )
        assert np.allclose(jac_ours.full(), jacobian, rtol=1e-12, atol=1e-12)
        assert np.allclose(
            hess_ours.full(), np.triu(hessian), rtol=1e-12, atol=1e-12
        )
