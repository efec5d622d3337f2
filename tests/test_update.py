"""Tests of robust_region.update: recomputing P after contact shifts."""

import numpy as np
import pytest

from robust_region import accelerations as acc
from robust_region.contacts import Contact
from robust_region.examples import random_stance
from robust_region.exceptions import InvalidInputError
from robust_region.feasibility import is_in_equilibrium
from robust_region.region import robust_polyhedron
from robust_region.stance import ComBall, Stance
from robust_region.update import (
    TrackedRegion,
    track_polyhedron,
    update_polyhedron,
)

TOL = 2e-2


def shifted(stance: Stance, index: int, delta) -> Stance:
    """The stance with contact ``index`` moved by ``delta`` [m]."""
    return stance.with_contact_moved(index, delta)


@pytest.fixture(scope="module")
def lozenge(paper):
    return acc.lozenge(0.55, paper.gravity)


@pytest.fixture(scope="module")
def tracked(paper, lozenge):
    return track_polyhedron(paper, lozenge, tol=TOL)


@pytest.fixture(scope="module")
def moved(paper):
    return shifted(paper, 0, [0.004, -0.003, 0.002])


@pytest.fixture(scope="module")
def updated(tracked, moved):
    return update_polyhedron(tracked, moved)


def contains(polyhedron, points, slack):
    return np.all(points @ polyhedron.A.T <= polyhedron.b + slack, axis=1)


def test_tracked_region_is_a_certified_region(tracked):
    assert isinstance(tracked, TrackedRegion)
    assert tracked.update.path == "scratch"
    assert tracked.converged and tracked.relative_gap <= TOL
    record = tracked.record
    # Its directions (the start of a nearby region) are the record's.
    np.testing.assert_array_equal(tracked.directions, record.directions)
    assert np.all(record.upper >= record.lower)
    assert np.all(record.upper - record.lower < 1e-6)
    assert contains(tracked.outer, tracked.inner.vertices, 1e-12).all()
    # The forces certify the points: the force rows of appendix A.
    K = len(tracked.accelerations)
    total = record.forces.sum(axis=2)  # (N, K, 3)
    weight = tracked.stance.mass * np.asarray(tracked.accelerations)
    assert np.allclose(total, -np.broadcast_to(weight, total.shape), atol=1e-6)
    assert record.forces.shape[1] == K


def test_small_shift_reuses_the_directions(tracked, updated):
    report = updated.update
    assert report.path in ("reuse", "refine")
    assert report.reused + report.resolved == len(tracked.record)
    assert report.refined <= 0.1 * len(tracked.record)
    assert updated.converged and updated.relative_gap <= TOL
    assert contains(updated.outer, updated.inner.vertices, 1e-12).all()


def test_inner_vertices_pass_an_independent_socp(updated, moved, lozenge):
    vertices = updated.inner.vertices
    rng = np.random.default_rng(0)
    for v in vertices[rng.choice(len(vertices), 12, replace=False)]:
        assert is_in_equilibrium(moved, v, lozenge)


def test_points_beyond_outer_planes_are_not_robust(updated, moved, lozenge):
    outer = updated.outer
    rng = np.random.default_rng(1)
    for j in rng.choice(len(outer.b), 12, replace=False):
        normal = outer.A[j]
        on = np.abs(outer.vertices @ normal - outer.b[j]) < 1e-7
        centre = outer.vertices[on].mean(axis=0)
        assert not is_in_equilibrium(moved, centre + 1e-3 * normal, lozenge)


def test_agrees_with_scratch_on_the_paper_case(updated, moved, lozenge):
    scratch = robust_polyhedron(moved, lozenge, tol=TOL)
    # Both pairs sandwich the same set: each inner lies in the other outer.
    assert contains(scratch.outer, updated.inner.vertices, 1e-6).all()
    assert contains(updated.outer, scratch.inner.vertices, 1e-6).all()
    gap = max(updated.relative_gap, scratch.relative_gap)
    ratio = updated.measure_inner / scratch.measure_inner
    assert abs(ratio - 1.0) <= gap


@pytest.mark.parametrize("seed", [2, 7, 11])
def test_agrees_with_scratch_on_random_shifts(seed):
    rng = np.random.default_rng(seed)
    stance = random_stance(rng, contacts=(3, 5))
    G = acc.lozenge(0.3, stance.gravity)
    tracked = track_polyhedron(stance, G, tol=0.05)
    index = int(rng.integers(len(stance.contacts)))
    direction = rng.normal(size=3)
    delta = rng.uniform(0.002, 0.015) * direction / np.linalg.norm(direction)
    new = shifted(stance, index, delta)
    updated = update_polyhedron(tracked, new)
    scratch = robust_polyhedron(new, G, tol=0.05)
    assert updated.relative_gap <= 0.05
    assert contains(scratch.outer, updated.inner.vertices, 1e-6).all()
    assert contains(updated.outer, scratch.inner.vertices, 1e-6).all()
    for v in updated.inner.vertices[
        :: max(1, len(updated.inner.vertices) // 4)
    ]:
        assert is_in_equilibrium(new, v, G)


def test_large_shift_falls_back_to_a_full_computation(tracked, paper, lozenge):
    far = shifted(paper, 2, [0.0, 0.3, -0.25])
    result = update_polyhedron(tracked, far, max_refine=0.01)
    assert result.update.path == "full"
    assert "refinement needed more than" in result.update.reason
    assert result.relative_gap <= TOL
    scratch = robust_polyhedron(far, lozenge, tol=TOL)
    assert contains(scratch.outer, result.inner.vertices, 1e-6).all()
    # With the default budget the old directions are refined instead.
    refined = update_polyhedron(tracked, far)
    assert refined.update.path in ("refine", "full")
    assert refined.relative_gap <= TOL


def test_new_contact_set_falls_back(tracked, paper):
    fewer = paper.replace(
        contacts=list(paper.contacts)
        + [Contact((0.1, 0.1, 0.0), (0.0, 0.0, 1.0), 0.5)]
    )
    result = update_polyhedron(tracked, fewer)
    assert result.update.path == "full"
    assert "contact set" in result.update.reason
    # Started from the old directions (all queried), then certified as
    # any tracked region: its inner vertices pass an independent SOCP and
    # it bounds the same set as a computation from the axes.
    assert result.solver_calls >= len(tracked.record)
    assert result.relative_gap <= TOL
    G = acc.lozenge(0.55, paper.gravity)
    for v in result.inner.vertices[:: max(1, len(result.inner.b) // 6)]:
        assert is_in_equilibrium(fewer, v, G)
    scratch = robust_polyhedron(fewer, G, tol=TOL)
    assert contains(scratch.outer, result.inner.vertices, 1e-6).all()
    assert contains(result.outer, scratch.inner.vertices, 1e-6).all()


def test_chained_updates_and_other_units(tracked, paper):
    # A stance 30 m away is solved in other units (origin on a 10 m grid):
    # the certificates are converted, and updates chain.
    offset = np.array([30.0, 0.0, 0.0])
    away = paper.replace(
        contacts=[
            Contact(np.asarray(c.position) + offset, c.normal, c.friction)
            for c in paper.contacts
        ],
        com_ball=ComBall(paper.com_ball.center + offset, 1.0),
    )
    moved = update_polyhedron(tracked, shifted(away, 1, [0.003, 0, 0]))
    assert moved.update.path in ("reuse", "refine")
    assert moved.update.reused + moved.update.resolved == len(tracked.record)
    again = update_polyhedron(moved, shifted(away, 1, [0.006, 0, 0]))
    assert again.update.path in ("reuse", "refine")
    assert again.relative_gap <= TOL
    assert np.allclose(
        moved.inner.vertices.mean(axis=0) - offset,
        tracked.inner.vertices.mean(axis=0),
        atol=0.02,
    )


def test_bad_inputs(tracked, paper, lozenge):
    region = robust_polyhedron(paper, lozenge, tol=0.1)
    with pytest.raises(InvalidInputError, match="TrackedRegion"):
        update_polyhedron(region, paper)
    with pytest.raises(InvalidInputError, match="refine_to"):
        update_polyhedron(tracked, paper, refine_to=0.0)
    with pytest.raises(InvalidInputError, match="max_refine"):
        update_polyhedron(tracked, paper, max_refine=-1.0)
    with pytest.raises(InvalidInputError, match="tol"):
        update_polyhedron(tracked, paper, tol=-1.0)


@pytest.mark.parametrize("drop", ["com_ball", "force_limit", "both"])
def test_stances_without_both_safeguards_are_refused(
    tracked, paper, lozenge, drop
):
    """Without a CoM ball or a force limit the dual bounds are infinite:
    a named error that says so (was a ValueError from qhull about no
    points), for a new region and for an update to such a stance."""
    assert paper.com_ball is not None and paper.force_limit is not None
    changes = {
        "com_ball": {"com_ball": None},
        "force_limit": {"force_limit": None},
        "both": {"com_ball": None, "force_limit": None},
    }[drop]
    bare = paper.replace(**changes)
    with pytest.raises(InvalidInputError) as info:
        track_polyhedron(bare, lozenge, tol=TOL)
    message = str(info.value)
    assert "CoM ball and a force limit" in message
    for name in changes:
        assert name in message
    with pytest.raises(InvalidInputError, match="force limit"):
        update_polyhedron(tracked, bare)
