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


# -- bounded memory and a budget that grows (issue 13, item 4) ----------------


def test_chunks_do_not_change_the_result(paper, points):
    G = acc.lozenge(0.55, paper.gravity)
    whole = classify_points(paper, G, points, chunk_size=10**6)
    for size in (1, 7, 64):
        chunked = classify_points(paper, G, points, chunk_size=size)
        assert np.array_equal(chunked.mask, whole.mask)
        assert chunked.solver_calls == whole.solver_calls
        assert chunked.stages == whole.stages


def test_same_mask_as_one_socp_per_point(paper, points):
    # The chunked classifier against independent fixed-CoM SOCPs.
    G = acc.lozenge(0.55, paper.gravity)
    naive = classify_points(paper, G, points, method="naive")
    chunked = classify_points(paper, G, points, chunk_size=16)
    assert np.array_equal(chunked.mask, naive.mask)


def test_points_are_not_copied(paper):
    # The classifier reads a float64 array in place (no second copy).
    from robust_region.testing import _as_points

    array = np.zeros((5, 3))
    assert _as_points(array) is array
    assert _as_points(np.zeros(3)).shape == (1, 3)


def test_budget_grows_with_undecided_points(paper):
    G = acc.lozenge(0.55, paper.gravity)
    rng = np.random.default_rng(5)
    pts = rng.uniform([-0.5, -0.5, -1.2], [0.5, 0.5, 1.2], (3000, 3))
    fixed = classify_points(paper, G, pts, max_iter=10, budget_per_point=0)
    assert fixed.rejected_at_max_iter > 0
    assert fixed.solver_calls <= 6 + 10
    grown = classify_points(paper, G, pts, max_iter=10, chunk_size=100)
    assert grown.rejected_at_max_iter == 0
    assert grown.robust_by_inner + grown.rejected_by_outer == len(pts)
    reference = classify_points(paper, G, pts)
    assert np.array_equal(grown.mask, reference.mask)


def test_bad_chunk_and_budget(paper):
    G = acc.lozenge(0.55, paper.gravity)
    pts = np.zeros((3, 3))
    with pytest.raises(InvalidInputError, match="chunk_size"):
        classify_points(paper, G, pts, chunk_size=0)
    with pytest.raises(InvalidInputError, match="budget_per_point"):
        classify_points(paper, G, pts, budget_per_point=-1.0)
    with pytest.raises(InvalidInputError, match="non-finite"):
        classify_points(paper, G, np.full((2, 3), np.nan))
