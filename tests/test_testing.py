import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robust_region import accelerations as acc
from robust_region.exceptions import InvalidInputError
from robust_region.stance import Stance
from robust_region.testing import classify_points


@pytest.fixture(scope="module")
def points():
    rng = np.random.default_rng(3)
    return rng.uniform([-0.5, -0.5, -1.2], [0.5, 0.5, 1.2], (400, 3))


def test_methods_agree(paper, points):
    G = acc.lozenge(0.55, paper.gravity)
    naive = classify_points(paper, G, points, method="naive")
    inc = classify_points(paper, G, points, method="incremental")
    prisms = classify_points(paper, G, points, method="prisms")
    assert np.array_equal(naive.mask, inc.mask)
    assert np.array_equal(naive.mask, prisms.mask)
    assert 0 < naive.mask.sum() < len(points)
    assert inc.solver_calls < naive.solver_calls
    assert inc.robust_by_inner + inc.rejected_by_outer == len(points)
    assert "SOCPs" in inc.summary()


def test_ball_applied_to_points(paper):
    G = acc.lozenge(0.55, paper.gravity)
    far = np.array([[0.0, 0.0, 1.5], [0.0, 0.0, -1.2]])
    for method in ("incremental", "prisms", "naive"):
        assert not classify_points(paper, G, far, method=method).mask.any()


def test_empty_region_rejects_everything(paper, points):
    G = acc.lozenge(30.0, paper.gravity)
    for method in ("incremental", "prisms"):
        result = classify_points(paper, G, points, method=method)
        assert not result.mask.any()


def test_bad_input(paper):
    G = acc.lozenge(0.55, paper.gravity)
    with pytest.raises(InvalidInputError, match="points"):
        classify_points(paper, G, np.zeros((3, 2)))
    with pytest.raises(InvalidInputError, match="method"):
        classify_points(paper, G, np.zeros((3, 3)), method="magic")


@settings(
    max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
@given(st.integers(0, 10_000))
def test_property_agreement_away_from_boundary(seed):
    rng = np.random.default_rng(seed)
    n = 4
    positions = np.column_stack(
        [rng.uniform(-0.4, 0.4, (n, 2)), rng.uniform(0, 0.3, n)]
    )
    normals = np.column_stack([rng.uniform(-0.3, 0.3, (n, 2)), np.ones(n)])
    stance = Stance.from_arrays(
        40.0,
        (0, 0, -9.81),
        positions,
        normals,
        0.7,
        com_ball=((0, 0, 0.5), 1.0),
        force_limit=400.0,
    )
    G = acc.lozenge(0.4, stance.gravity)
    pts = rng.uniform([-0.5, -0.5, -0.5], [0.5, 0.5, 1.5], (120, 3))
    inc = classify_points(stance, G, pts)
    naive = classify_points(stance, G, pts, method="naive")
    from robust_region.feasibility import equilibrium_slack

    for i in np.flatnonzero(inc.mask != naive.mask):
        # Disagreements only at the boundary (slack ~ 0).
        assert abs(equilibrium_slack(stance, pts[i], G)) < 1e-6
