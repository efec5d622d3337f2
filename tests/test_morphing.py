"""Tests of robust_region.morphing (section VIII-B, Figs. 11-12)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from robust_region import accelerations as acc
from robust_region.exceptions import InvalidInputError
from robust_region.feasibility import equilibrium_slack, is_in_equilibrium
from robust_region.morphing import (
    barycentre,
    edge_intersections,
    interpolate_keypoints,
    minkowski_combination,
    morph_directions,
    morph_polyhedra,
    ray_cast,
    support_function,
)
from robust_region.polyhedron import (
    polyhedron_from_vertices,
    symmetric_difference,
)
from robust_region.region import robust_polyhedron

METHODS = {
    "paper": morph_polyhedra,
    "minkowski": minkowski_combination,
}


def cube(half: float, center=(0.0, 0.0, 0.0)):
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))
    return polyhedron_from_vertices(half * corners + np.asarray(center))


@pytest.fixture(scope="module")
def lozenges(paper):
    """Inner/outer P for lozenges gm = 0.55, 1.05, 1.55 m/s^2."""
    return {
        gm: robust_polyhedron(paper, acc.lozenge(gm, paper.gravity))
        for gm in (0.55, 1.05, 1.55)
    }


@pytest.fixture(scope="module")
def morphs(lozenges):
    P0, P1 = lozenges[0.55].inner, lozenges[1.55].inner
    return {name: f(P0, P1, 0.5) for name, f in METHODS.items()}


@pytest.mark.parametrize("name", sorted(METHODS))
@pytest.mark.parametrize("lam", [0.0, 1.0])
def test_endpoints_reproduce_inputs(lozenges, name, lam):
    P0, P1 = lozenges[0.55].inner, lozenges[1.55].inner
    morph = METHODS[name](P0, P1, lam)
    expected = P0 if lam == 0.0 else P1
    assert symmetric_difference(morph, expected) < 1e-6
    assert morph.volume == pytest.approx(expected.volume, rel=1e-6)


@pytest.mark.parametrize("lam", [0.3, 0.5, 0.8])
def test_minkowski_support_function_is_linear(lozenges, rng, lam):
    P0, P1 = lozenges[0.55].inner, lozenges[1.55].inner
    directions = rng.normal(size=(200, 3))
    morph = minkowski_combination(P0, P1, lam)
    expected = (1 - lam) * support_function(P0, directions) + lam * (
        support_function(P1, directions)
    )
    np.testing.assert_allclose(
        support_function(morph, directions), expected, atol=1e-9
    )


@pytest.mark.parametrize("name", sorted(METHODS))
def test_concentric_cubes_morph_to_a_cube(name):
    morph = METHODS[name](cube(1.0), cube(2.0), 0.25)
    assert symmetric_difference(morph, cube(1.25)) < 1e-9


def test_paper_morph_interpolates_centres():
    morph = morph_polyhedra(cube(1.0), cube(1.0, (2.0, 0.0, 0.0)), 0.5)
    assert symmetric_difference(morph, cube(1.0, (1.0, 0.0, 0.0))) < 1e-9


def test_paper_morph_is_inside_minkowski(morphs):
    # Theorem: each morph vertex is (1-l) x0 + l x1 with x_i in P_i.
    paper, minkowski = morphs["paper"], morphs["minkowski"]
    assert np.all(minkowski.contains(paper.vertices, 1e-9))


def test_minkowski_is_not_inside_paper_morph(morphs):
    # Checked, not assumed: on the paper's case the inclusion is strict.
    paper, minkowski = morphs["paper"], morphs["minkowski"]
    excess = np.max(minkowski.vertices @ paper.A.T - paper.b, axis=1)
    assert excess.max() > 1e-2
    assert minkowski.volume > 1.05 * paper.volume


def test_upper_keypoint_is_conservative(paper, lozenges):
    # Linear in (f, s) at fixed c: robust at s0 and s1 => robust between.
    # With nested G this makes P(1.55) a subset of P(1.05).
    G = acc.lozenge(1.05, paper.gravity)
    vertices = lozenges[1.55].inner.vertices
    assert all(is_in_equilibrium(paper, v, G) for v in vertices)


def _worst_vertex(paper, morph, exact, gm):
    excess = np.max(morph.vertices @ exact.outer.A.T - exact.outer.b, axis=1)
    worst = morph.vertices[np.argmax(excess)]
    G = acc.lozenge(gm, paper.gravity)
    return float(excess.max()), worst, equilibrium_slack(paper, worst, G)


def test_minkowski_combination_is_not_conservative(paper, lozenges, morphs):
    # The brief's conjecture (Minkowski inside the true P_lambda) fails:
    # the moment c x (g + s d_k) is bilinear in (c, s).
    excess, worst, slack = _worst_vertex(
        paper, morphs["minkowski"], lozenges[1.05], 1.05
    )
    assert excess > 1e-2  # [m] outside the exact outer approximation
    assert slack < -1e-3  # certified non-robust, far beyond SLACK_TOL
    vertices = morphs["minkowski"].vertices
    G = acc.lozenge(1.05, paper.gravity)
    robust = [is_in_equilibrium(paper, v, G) for v in vertices[::10]]
    assert 0 < sum(robust) < len(robust)
    assert morphs["minkowski"].volume > lozenges[1.05].outer.volume


def test_paper_morph_is_optimistic(paper, lozenges, morphs, rng):
    exact = lozenges[1.05]
    morph = morphs["paper"]
    excess, worst, slack = _worst_vertex(paper, morph, exact, 1.05)
    assert excess > 1e-3
    assert slack < -1e-4
    # Random points of morph minus exact outer are non-robust.
    lower, upper = morph.vertices.min(0), morph.vertices.max(0)
    X = rng.uniform(lower, upper, size=(20000, 3))
    X = X[morph.contains(X) & ~exact.outer.contains(X, 1e-6)][:10]
    assert len(X) == 10
    G = acc.lozenge(1.05, paper.gravity)
    assert not any(is_in_equilibrium(paper, x, G) for x in X)


def test_ray_cast_hits_the_boundary(lozenges, rng):
    P = lozenges[0.55].inner
    origin = barycentre(P)
    points = ray_cast(P, origin, rng.normal(size=(100, 3)))
    gap = np.max(points @ P.A.T - P.b, axis=1)
    np.testing.assert_allclose(gap, 0.0, atol=1e-12)
    with pytest.raises(InvalidInputError, match="not strictly inside"):
        ray_cast(P, [5.0, 0.0, 0.0], [[1.0, 0.0, 0.0]])


def test_barycentres():
    box = polyhedron_from_vertices(
        np.vstack([cube(1.0).vertices, [[1.0, 1.0, 0.0], [1.0, 0.0, 1.0]]])
    )
    np.testing.assert_allclose(barycentre(box), 0.0, atol=1e-12)
    np.testing.assert_allclose(barycentre(box, "vertex"), 0.0, atol=1e-12)
    wedge = polyhedron_from_vertices(
        [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    )
    np.testing.assert_allclose(barycentre(wedge), 0.25, atol=1e-12)
    with pytest.raises(InvalidInputError, match="center: expected one of"):
        barycentre(wedge, "mass")


def test_edge_intersections_of_crossing_arcs():
    a = np.array([[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]])
    b = np.array([[[1.0, 1.0, 1.0], [1.0, 1.0, -1.0]]]) / np.sqrt(3)
    hits = edge_intersections(a, b)
    np.testing.assert_allclose(hits, [[2**-0.5, 2**-0.5, 0.0]], atol=1e-12)
    far = np.array([[[-1.0, 1.0, 1.0], [-1.0, 1.0, -1.0]]]) / np.sqrt(3)
    assert edge_intersections(a, far).shape == (0, 3)


def test_morph_directions_contain_both_vertex_sets(lozenges):
    P0, P1 = lozenges[0.55].inner, lozenges[1.55].inner
    U = morph_directions(P0, P1)
    assert len(U) > len(P0.vertices) + len(P1.vertices)
    np.testing.assert_allclose(np.linalg.norm(U, axis=1), 1.0)


def test_interpolate_keypoints(lozenges):
    scales = [0.55, 1.55]
    polyhedra = [lozenges[0.55].inner, lozenges[1.55].inner]
    directions = np.random.default_rng(0).normal(size=(50, 3))
    for method, f in METHODS.items():
        morph = interpolate_keypoints(scales, polyhedra, 1.05, method=method)
        direct = f(*polyhedra, 0.5)
        np.testing.assert_allclose(
            support_function(morph, directions),
            support_function(direct, directions),
            atol=1e-12,
        )
    end = interpolate_keypoints(scales, polyhedra, 1.55, method="paper")
    assert symmetric_difference(end, polyhedra[1]) < 1e-6
    with pytest.raises(InvalidInputError, match="must be in"):
        interpolate_keypoints(scales, polyhedra, 2.0)
    with pytest.raises(InvalidInputError, match="must be increasing"):
        interpolate_keypoints(scales[::-1], polyhedra, 1.0)
    with pytest.raises(InvalidInputError, match="one per polyhedron"):
        interpolate_keypoints([0.55], polyhedra[:1], 0.55)
    with pytest.raises(InvalidInputError, match="expected 'minkowski'"):
        interpolate_keypoints(scales, polyhedra, 1.0, method="linear")


def test_invalid_lambda_and_dimensions():
    square = polyhedron_from_vertices([[0, 0], [1, 0], [1, 1], [0, 1]])
    with pytest.raises(InvalidInputError, match=r"lam: must be in \[0, 1\]"):
        minkowski_combination(cube(1.0), cube(2.0), 1.5)
    with pytest.raises(InvalidInputError, match="dimension must be 3"):
        minkowski_combination(cube(1.0), square, 0.5)
    with pytest.raises(InvalidInputError, match="only dimension 3"):
        morph_polyhedra(square, square, 0.5)
    # The Minkowski combination works in 2D too.
    half = minkowski_combination(square, square, 0.5)
    assert half.volume == pytest.approx(1.0)
