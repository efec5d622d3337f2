"""Tests of robust_region.certificates: checks of SOCP solutions."""

import numpy as np
import pytest

from robust_region import accelerations as acc
from robust_region.certificates import (
    certify,
    convert_state,
    support_layout,
)
from robust_region.contacts import Contact
from robust_region.equilibrium import stance_units
from robust_region.exceptions import InvalidInputError
from robust_region.socp import build_support_problem
from robust_region.solver import SupportOracle
from robust_region.stance import ComBall
from robust_region.update import _Support


@pytest.fixture(scope="module")
def solved(paper):
    G = acc.lozenge(0.55, paper.gravity)
    problem = build_support_problem(paper, G.accelerations)
    support = _Support(problem, {})
    rng = np.random.default_rng(2)
    directions = rng.normal(size=(12, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    for d in directions:
        support.solve(d)
    return problem, G, support.arrays()


def test_certify_accepts_clarabel_solutions(solved):
    problem, _, (d, x, s, z) = solved
    layout = support_layout(problem)
    found = certify(problem, layout, d, x, z)
    assert found.feasible.all()
    assert np.all(found.upper >= found.lower)
    assert np.all(found.upper - found.lower < 1e-6)
    oracle = SupportOracle(problem)
    exact = np.array([oracle(v) @ v for v in d])
    assert np.allclose(found.lower, exact, atol=1e-6)


def test_dual_bound_is_valid_for_any_candidate(solved):
    # Weak duality: random (projected) duals still bound the support.
    problem, _, (d, x, s, z) = solved
    layout = support_layout(problem)
    rng = np.random.default_rng(3)
    noisy = z + rng.normal(scale=0.3, size=z.shape)
    found = certify(problem, layout, d, x, noisy)
    oracle = SupportOracle(problem)
    exact = np.array([oracle(v) @ v for v in d])
    assert np.all(found.upper >= exact - 1e-9)
    assert np.all(found.upper > found.lower + 1e-3)


def test_certify_rejects_infeasible_forces(solved):
    problem, _, (d, x, s, z) = solved
    layout = support_layout(problem)
    bad = x.copy()
    bad[:, :3] += 0.5 * d  # CoMs half a metre outside their support plane
    assert not certify(problem, layout, d, bad, z).feasible.any()


def test_certificates_of_another_stance(paper, solved):
    # Old solutions checked for a moved contact: whatever passes is right.
    problem, G, (d, x, s, z) = solved
    contacts = list(paper.contacts)
    c = contacts[0]
    contacts[0] = Contact(
        np.asarray(c.position) + [0.003, 0.0, -0.002], c.normal, c.friction
    )
    moved = paper.replace(contacts=contacts)
    new = build_support_problem(moved, G.accelerations)
    layout = support_layout(new)
    x0, s0, z0 = convert_state(
        layout, stance_units(paper), stance_units(moved), x, s, z
    )
    found = certify(new, layout, d, x0, z0)
    oracle = SupportOracle(new)
    exact = np.array([oracle(v) @ v for v in d])
    assert np.all(found.upper >= exact - 1e-7)
    feasible = found.feasible
    assert np.all(found.lower[feasible] <= exact[feasible] + 1e-7)


def test_convert_state_across_units(paper):
    # A stance whose contacts' centre sits just below 5 m (origin of the
    # units 0 m) and the same after a 1 nm shift (origin 10 m): the
    # converted certificates still prove the (almost) same support.
    G = acc.lozenge(0.55, paper.gravity)
    offset = np.array([5.0 - 2e-10 - 0.2, 0.0, 0.0])
    near = paper.replace(
        contacts=[
            Contact(np.asarray(c.position) + offset, c.normal, c.friction)
            for c in paper.contacts
        ],
        com_ball=ComBall(paper.com_ball.center + offset, 1.0),
    )
    contacts = list(near.contacts)
    p3 = contacts[2]
    contacts[2] = Contact(
        np.asarray(p3.position) + [1e-9, 0, 0], p3.normal, p3.friction
    )
    across = near.replace(contacts=contacts)
    assert stance_units(near).origin[0] == 0.0
    assert stance_units(across).origin[0] == 10.0
    problem = build_support_problem(near, G.accelerations)
    support = _Support(problem, {})
    rng = np.random.default_rng(4)
    for d in rng.normal(size=(8, 3)):
        support.solve(d / np.linalg.norm(d))
    d, x, s, z = support.arrays()
    new = build_support_problem(across, G.accelerations)
    layout = support_layout(new)
    x1, s1, z1 = convert_state(
        layout, stance_units(near), stance_units(across), x, s, z
    )
    found = certify(new, layout, d, x1, z1)
    assert found.feasible.all()
    assert np.all(found.upper - found.lower < 1e-6)
    raw = certify(new, layout, d, x, z)
    assert not raw.feasible.any()
    assert np.all(raw.upper - raw.lower > 1.0)


def test_layout_rejects_other_problems(paper):
    problem = build_support_problem(paper, height=0.5)
    with pytest.raises(InvalidInputError, match="3D stacked"):
        support_layout(problem)


def test_convert_state_rejects_another_weight(paper, solved):
    problem, _, (d, x, s, z) = solved
    layout = support_layout(problem)
    heavier = paper.replace(mass=2 * paper.mass)
    with pytest.raises(InvalidInputError, match="weight"):
        convert_state(
            layout, stance_units(paper), stance_units(heavier), x, s, z
        )
