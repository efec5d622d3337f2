import numpy as np

from robust_region.contacts import Contact
from robust_region.equilibrium import (
    contact_matrix,
    contact_rank,
    friction_matrices,
    gravity_matrix,
    gravity_wrench,
    skew,
    stacked_equilibrium,
)


def test_skew(rng):
    a, b = rng.normal(size=(2, 3))
    np.testing.assert_allclose(skew(a) @ b, np.cross(a, b))


def test_equilibrium_residual_matches_newton_euler(paper, rng):
    """A1 f + A2(g) c - T(g) equals the net wrench of forces and weight."""
    f = rng.normal(size=(3, 3)) * 100
    c = rng.normal(size=3)
    g = np.array([0.3, -0.2, -9.81])
    lhs = contact_matrix(paper) @ f.ravel() + gravity_matrix(paper.mass, g) @ c
    lhs -= gravity_wrench(paper.mass, g)
    force = f.sum(axis=0) + paper.mass * g
    moment = sum(np.cross(p, fi) for p, fi in zip(paper.positions, f))
    moment = moment + np.cross(c, paper.mass * g)
    np.testing.assert_allclose(lhs, np.concatenate([force, moment]), atol=1e-9)


def test_friction_matrices(paper):
    B, u = friction_matrices(paper)
    n = paper.normals[0]
    f = 2.0 * n + np.cross(n, [1.0, 0, 0]) * 0.3
    np.testing.assert_allclose(B[:3, :3] @ n, 0, atol=1e-12)
    assert np.isclose(u[:3] @ f, 0.5 * 2.0)


def test_stacked_shapes(paper):
    gs = np.array([[0, 0, -9.81], [1, 0, -9.81]])
    st = stacked_equilibrium(paper, gs)
    assert st.Phi.shape == (12, 18)
    assert st.Psi.shape == (12, 3)
    np.testing.assert_allclose(st.Psi[6:], gravity_matrix(paper.mass, gs[1]))
    assert st.Lambda.shape == (18, 18) and st.Upsilon.shape == (18,)


def test_rank(paper):
    assert contact_rank(paper) == 6
    line = paper.replace(
        contacts=[Contact((x, 0, 0), (0, 0, 1), 0.5) for x in (0.0, 1.0, 2.0)]
    )
    assert contact_rank(line) == 5
