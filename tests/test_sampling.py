"""Tests of robust_region.sampling (validation by sampling, Fig. 8)."""

from __future__ import annotations

import numpy as np
import pytest

from robust_region import accelerations as acc
from robust_region.exceptions import InvalidInputError, TooFewSamplesError
from robust_region.feasibility import equilibrium_slack, is_in_equilibrium
from robust_region.region import robust_polyhedron
from robust_region.sampling import (
    SamplingResult,
    naive_classify,
    naive_slacks,
    sample_validation,
)


@pytest.fixture(scope="module")
def lozenge_region(paper):
    return robust_polyhedron(paper, acc.lozenge(1.55, paper.gravity))


def test_naive_matches_is_in_equilibrium(paper, rng):
    G = acc.ball(1.0, 8, paper.gravity)
    points = rng.uniform(-0.6, 0.6, size=(40, 3))
    points[0] = [0.0, 0.0, 2.0]  # outside the CoM ball
    mask = naive_classify(paper, points, G)
    expected = [is_in_equilibrium(paper, p, G) for p in points]
    assert mask.tolist() == expected
    assert not mask[0]
    assert 0 < mask.sum() < len(mask)


def test_naive_slacks_match_fresh_problems(paper, rng):
    G = acc.ball(0.8, 4, paper.gravity)
    points = rng.uniform(-0.3, 0.3, size=(10, 3))
    slacks = naive_slacks(paper, points, G)
    for point, slack in zip(points, slacks, strict=True):
        reference = equilibrium_slack(paper, point, G)
        if np.isfinite(reference):
            assert slack == pytest.approx(reference, abs=1e-7)
        else:
            assert slack == -np.inf


def test_naive_defaults_to_static(paper):
    mask = naive_classify(paper, [[0.0, 0.0, 0.0], [0.0, 0.9, 0.0]])
    assert mask.tolist() == [
        is_in_equilibrium(paper, [0.0, 0.0, 0.0]),
        is_in_equilibrium(paper, [0.0, 0.9, 0.0]),
    ]


def test_sample_validation_certifies_region(paper, lozenge_region):
    G = acc.lozenge(1.55, paper.gravity)
    result = sample_validation(paper, lozenge_region, G, 800, rng=7)
    assert isinstance(result, SamplingResult)
    assert result.n_samples == 800
    # Same G for P and for the test: the region must pass both checks.
    assert result.n_robust_outside_outer == 0
    assert result.n_inner_not_robust == 0
    assert np.all(lozenge_region.outer.contains(result.points[result.mask]))
    inside = lozenge_region.inner.contains(result.points, -1e-6)
    assert inside.sum() > 50
    assert np.all(result.mask[inside])
    # The hull of the robust samples is inside P and close to it.
    assert np.all(lozenge_region.outer.contains(result.hull.vertices, 1e-6))
    assert result.hull.volume <= lozenge_region.outer.volume
    assert 0.0 < result.delta < 0.15
    assert 0.0 < result.delta_outer < 0.15
    lower, upper = result.box
    assert np.all(result.points >= lower) and np.all(result.points <= upper)
    assert result.n_solved <= result.n_samples
    assert result.time_s > 0.0


def test_sample_validation_is_seeded(paper, lozenge_region):
    G = acc.lozenge(1.55, paper.gravity)
    first = sample_validation(paper, lozenge_region.inner, G, 50, rng=3)
    second = sample_validation(paper, lozenge_region.inner, G, 50, rng=3)
    np.testing.assert_array_equal(first.points, second.points)
    np.testing.assert_array_equal(first.mask, second.mask)
    assert first.delta == second.delta


def test_sample_validation_rejects_bad_sizes(paper, lozenge_region):
    G = acc.lozenge(1.55, paper.gravity)
    with pytest.raises(InvalidInputError, match="n_samples: must be >= 4"):
        sample_validation(paper, lozenge_region, G, 2)
    with pytest.raises(InvalidInputError, match="must be an integer"):
        sample_validation(paper, lozenge_region, G, 10.5)
    with pytest.raises(InvalidInputError, match="box_margin"):
        sample_validation(paper, lozenge_region, G, 10, box_margin=-1.0)
    with pytest.raises(InvalidInputError, match="a 3D Region or a Polyhedron"):
        sample_validation(paper, object(), G, 10)
    with pytest.raises(InvalidInputError, match="expected shape"):
        naive_classify(paper, np.zeros((3, 2)))


def test_sample_validation_too_few_robust(paper, lozenge_region):
    huge = acc.lozenge(30.0, paper.gravity)  # no CoM is robust to it
    with pytest.raises(TooFewSamplesError, match="only 0 of 20 samples"):
        sample_validation(paper, lozenge_region, huge, 20, rng=0)


def test_incremental_tester_agrees_with_the_naive_one():
    """sample_validation's certified incremental route gives the same
    decisions as one SOCP per sample (independent routes)."""
    from robust_region import accelerations as acc
    from robust_region.examples import paper_stance
    from robust_region.region import robust_polyhedron
    from robust_region.sampling import sample_validation

    stance = paper_stance()
    G = acc.ball(1.5, 8, stance.gravity)
    region = robust_polyhedron(stance, G, tol=3e-2)
    test = acc.ball(1.5, 18, stance.gravity)
    naive = sample_validation(stance, region, test, 300, rng=3)
    fast = sample_validation(
        stance, region, test, 300, rng=3, method="incremental"
    )
    np.testing.assert_array_equal(naive.points, fast.points)
    assert fast.n_undecided == 0
    disagree = np.count_nonzero(naive.mask != fast.mask)
    assert disagree <= 1, disagree  # only at the solvers' tolerance
    assert fast.n_solved < naive.n_solved
