import numpy as np
import pytest

from robust_region.contacts import Contact
from robust_region.equilibrium import (
    contact_matrix,
    contact_rank,
    friction_matrices,
    gravity_matrix,
    gravity_wrench,
    normalized_contact_matrix,
    skew,
    stacked_equilibrium,
    stance_units,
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


def _translated(stance, offset):
    return stance.replace(
        contacts=[
            Contact(c.position + offset, c.normal, c.friction)
            for c in stance.contacts
        ],
        com_ball=None,
    )


def test_stance_units_snap(paper):
    """Ordinary stances keep SI lengths; far or tiny ones are re-centred
    and re-scaled by powers of ten."""
    units = stance_units(paper)
    assert units.length == 1.0 and not units.origin.any()
    assert units.weight == paper.weight and units.acceleration == 9.81
    far = stance_units(_translated(paper, np.array([1e5, -2e5, 3e4])))
    assert far.length == 1.0
    np.testing.assert_allclose(far.origin, [1e5, -2e5, 3e4], atol=10.0)
    small = paper.replace(
        contacts=[
            Contact(1e-3 * c.position, c.normal, c.friction)
            for c in paper.contacts
        ],
        com_ball=None,
    )
    assert stance_units(small).length == pytest.approx(1e-3)


def test_normalized_contact_matrix_is_a_row_transformation(paper):
    """hat A1 = D M A1: moments about p (M), moment rows over l (D)."""
    far = _translated(paper, np.array([1e4, 2e4, -3e4]))
    far = far.replace(
        contacts=[
            Contact(10 * c.position, c.normal, c.friction)
            for c in far.contacts
        ]
    )
    units = stance_units(far)
    M = np.eye(6)
    M[3:, :3] = -skew(units.origin)
    expected = M @ contact_matrix(far)
    expected[3:] /= units.length
    np.testing.assert_allclose(
        normalized_contact_matrix(far, units), expected, atol=1e-9
    )


def test_rank_is_translation_invariant(paper):
    """Far stances keep their rank (a stance 1e5 m away was rank 4)."""
    line = paper.replace(
        contacts=[Contact((x, 0, 0), (0, 0, 1), 0.5) for x in (0.0, 1.0, 2.0)]
    )
    for offset in (1e3, 1e5, 9e5):
        shift = np.array([offset, -offset, offset])
        assert contact_rank(_translated(paper, shift)) == 6
        assert contact_rank(_translated(line, shift)) == 5
