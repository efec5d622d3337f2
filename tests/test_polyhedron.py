"""Tests of :mod:`robust_region.polyhedron`."""

from __future__ import annotations

import itertools
import logging

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull, QhullError

from robust_region import cdd_backend, conversions, polytope
from robust_region.exceptions import (
    EmptyRegionError,
    GeometryError,
    InvalidInputError,
)
from robust_region.polyhedron import (
    Polyhedron,
    chebyshev_center,
    intersection,
    polyhedron_from_halfspaces,
    polyhedron_from_vertices,
    remove_redundancy,
    symmetric_difference,
    volume,
)

CUBE = np.array(list(itertools.product([0.0, 1.0], repeat=3)))


def sorted_rows(X: np.ndarray, decimals: int = 9) -> np.ndarray:
    X = np.round(np.asarray(X), decimals) + 0.0
    return X[np.lexsort(X.T[::-1])]


def same_halfspaces(A1, b1, A2, b2, tol=1e-9) -> bool:
    H1 = np.hstack([A1, b1[:, None]])
    H2 = np.hstack([A2, b2[:, None]])
    if H1.shape != H2.shape:
        return False
    dist = np.max(np.abs(H1[:, None, :] - H2[None, :, :]), axis=2)
    return bool(np.all(dist.min(axis=1) <= tol)) and bool(
        np.all(dist.min(axis=0) <= tol)
    )


def random_polytope(seed: int, n: int = 20, d: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, d)) * rng.uniform(0.2, 2.0, size=d)


# -- known shapes ------------------------------------------------------------


def test_cube_has_six_merged_facets():
    P = polyhedron_from_vertices(CUBE)
    assert P.A.shape == (6, 3)
    assert len(P.vertices) == 8
    assert P.volume == pytest.approx(1.0)
    assert P.dimension == 3
    assert same_halfspaces(
        P.A,
        P.b,
        np.vstack([np.eye(3), -np.eye(3)]),
        np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0]),
    )
    facets = P.facets()
    assert [len(f) for f in facets] == [4] * 6
    for i, facet in enumerate(facets):
        # Counter-clockwise around the outward normal: positive area.
        pts = P.vertices[facet]
        cross = np.cross(pts[1] - pts[0], pts[2] - pts[0])
        assert cross @ P.A[i] > 0


def test_near_coplanar_points_are_merged_and_not_vertices():
    noisy = np.vstack(
        [
            CUBE,
            [[0.5, 0.5, 1.0 + 1e-12]],  # on the top facet (within tol)
            [[0.5, 0.0, 0.5]],  # on a facet
            [[1.0, 0.5, 1.0]],  # on an edge
            [[0.5, 0.5, 0.5]],  # interior
        ]
    )
    P = polyhedron_from_vertices(noisy, tol=1e-9)
    assert P.A.shape == (6, 3)
    assert sorted_rows(P.vertices, 6).tolist() == sorted_rows(CUBE).tolist()


def test_simplex_volume():
    simplex = np.vstack([np.zeros(3), np.eye(3)])
    P = polyhedron_from_vertices(simplex)
    assert P.volume == pytest.approx(1.0 / 6.0)
    assert volume(P) == P.volume
    assert P.A.shape == (4, 3)


def test_square_in_2d():
    square = np.array([[0, 0], [2, 0], [2, 1], [0, 1], [1, 0]], float)
    P = polyhedron_from_vertices(square)
    assert P.volume == pytest.approx(2.0)
    assert P.A.shape == (4, 2)
    assert len(P.vertices) == 4
    Q = polyhedron_from_halfspaces(P.A, P.b)
    assert Q.volume == pytest.approx(2.0)


def test_arrays_are_read_only():
    P = polyhedron_from_vertices(CUBE)
    for array in (P.A, P.b, P.vertices):
        with pytest.raises(ValueError):
            array[0] = 1.0


def test_constructor_normalises_rows():
    P = Polyhedron(
        np.vstack([2 * np.eye(3), -np.eye(3)]),
        np.array([2.0, 2.0, 2.0, 0.0, 0.0, 0.0]),
        CUBE,
    )
    assert np.allclose(np.linalg.norm(P.A, axis=1), 1.0)
    assert np.allclose(P.b[:3], 1.0)
    assert P.volume == pytest.approx(1.0)


# -- round trips --------------------------------------------------------------


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("d", [2, 3])
def test_round_trip_v_h_v(seed, d):
    points = random_polytope(seed, 25, d)
    P = polyhedron_from_vertices(points)
    Q = polyhedron_from_halfspaces(P.A, P.b)
    assert np.allclose(
        sorted_rows(Q.vertices, 6), sorted_rows(P.vertices, 6), atol=1e-6
    )
    assert Q.volume == pytest.approx(P.volume, rel=1e-9)
    hull = ConvexHull(points)
    assert P.volume == pytest.approx(hull.volume, rel=1e-12)
    assert set(hull.vertices) >= {
        int(np.argmin(np.linalg.norm(points - v, axis=1))) for v in P.vertices
    }


@pytest.mark.parametrize("seed", range(8))
def test_round_trip_h_v_h(seed):
    rng = np.random.default_rng(100 + seed)
    A = rng.normal(size=(30, 3))
    A /= np.linalg.norm(A, axis=1)[:, None]
    b = rng.uniform(0.5, 1.5, size=30)
    P = polyhedron_from_halfspaces(A, b)
    irredundant = np.max(P.vertices @ A.T - b, axis=0) > -1e-9
    assert same_halfspaces(P.A, P.b, A[irredundant], b[irredundant], 1e-7)
    Q = polyhedron_from_vertices(P.vertices)
    assert same_halfspaces(P.A, P.b, Q.A, Q.b, 1e-9)
    A_irr, b_irr = remove_redundancy(A, b)
    assert same_halfspaces(A_irr, b_irr, P.A, P.b, 1e-7)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(5, 40),
    d=st.sampled_from([2, 3]),
)
def test_round_trip_property(seed, n, d):
    points = random_polytope(seed, n, d)
    P = polyhedron_from_vertices(points)
    assert np.all(P.contains(points, tol=1e-9))
    Q = polyhedron_from_halfspaces(P.A, P.b)
    assert Q.volume == pytest.approx(P.volume, rel=1e-8)
    assert len(Q.vertices) == len(P.vertices)
    assert symmetric_difference(P, Q) == pytest.approx(0.0, abs=1e-8)


# -- contains -----------------------------------------------------------------


def test_contains_vectorized():
    P = polyhedron_from_vertices(CUBE)
    rng = np.random.default_rng(0)
    X = rng.uniform(-0.5, 1.5, size=(1000, 3))
    expected = np.all((X >= 0) & (X <= 1), axis=1)
    assert np.array_equal(P.contains(X), expected)
    assert P.contains([0.5, 0.5, 0.5]).shape == (1,)
    assert P.contains([1.0 + 1e-12, 0.5, 0.5])[0]
    assert not P.contains([1.0 + 1e-12, 0.5, 0.5], tol=-1e-6)[0]
    with pytest.raises(InvalidInputError, match=r"expected shape \(N, 3\)"):
        P.contains(np.zeros((2, 2)))


# -- set operations -----------------------------------------------------------


def test_symmetric_difference_identical_and_disjoint():
    P = polyhedron_from_vertices(CUBE)
    assert symmetric_difference(P, P) == pytest.approx(0.0, abs=1e-12)
    far = polyhedron_from_vertices(CUBE + 3.0)
    assert symmetric_difference(P, far) == 1.0
    touching = polyhedron_from_vertices(CUBE + [1.0, 0.0, 0.0])
    assert symmetric_difference(P, touching) == 1.0


@pytest.mark.parametrize(
    "shift", [(0.5, 0.0, 0.0), (0.25, 0.5, 0.1), (0.9, 0.9, 0.9)]
)
def test_symmetric_difference_shifted_cubes(shift):
    P = polyhedron_from_vertices(CUBE)
    Q = polyhedron_from_vertices(CUBE + np.array(shift))
    common = float(np.prod(1.0 - np.abs(shift)))
    assert intersection(P, Q).volume == pytest.approx(common)
    # (1 + 1 - 2 common) / (1 + 1)
    assert symmetric_difference(P, Q) == pytest.approx(1.0 - common)


def test_intersection_dimension_mismatch():
    P = polyhedron_from_vertices(CUBE)
    Q = polyhedron_from_vertices(CUBE[:, :2])
    with pytest.raises(InvalidInputError, match="dimension must be 3"):
        intersection(P, Q)


# -- Chebyshev centre and failures --------------------------------------------


def test_chebyshev_center_box():
    A = np.vstack([np.eye(3), -np.eye(3)])
    b = np.array([2.0, 1.0, 4.0, 0.0, 0.0, 0.0])
    center, radius = chebyshev_center(A, b)
    assert radius == pytest.approx(0.5)
    assert np.all(A @ center + radius <= b + 1e-9)


def test_empty_halfspaces_raise():
    A = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    b = np.array([0.0, -1.0, 1.0, 1.0])  # x <= 0 and x >= 1
    with pytest.raises(EmptyRegionError, match="infeasible"):
        polyhedron_from_halfspaces(A, b)
    with pytest.raises(EmptyRegionError, match="infeasible"):
        chebyshev_center(A, b)


def test_flat_halfspaces_raise():
    A = np.vstack([np.eye(3), -np.eye(3)])
    b = np.array([1.0, 1.0, 0.0, 0.0, 0.0, 0.0])  # 0 <= z <= 0
    with pytest.raises(EmptyRegionError, match="without interior"):
        polyhedron_from_halfspaces(A, b)


def test_unbounded_halfspaces_raise():
    A = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0.0]])
    b = np.ones(4)
    A = np.vstack([A, [0, 0, -1.0]])
    b = np.append(b, 0.0)  # z >= 0 only
    with pytest.raises(GeometryError, match="unbounded"):
        polyhedron_from_halfspaces(A, b)
    with pytest.raises(GeometryError, match="unbounded"):
        chebyshev_center(A[:1], b[:1])


def test_flat_vertices_raise():
    square = np.hstack([CUBE[:4, :2], np.zeros((4, 1))])
    with pytest.raises(EmptyRegionError, match="flat"):
        polyhedron_from_vertices(square)
    with pytest.raises(EmptyRegionError, match="flat"):
        polyhedron_from_vertices(CUBE[:3])
    line = np.outer(np.linspace(0, 1, 10), [1.0, 2.0, 3.0])
    with pytest.raises(EmptyRegionError, match="flat"):
        polyhedron_from_vertices(line)


def test_invalid_inputs_raise():
    with pytest.raises(InvalidInputError, match="expected shape"):
        polyhedron_from_vertices(np.zeros(3))
    with pytest.raises(InvalidInputError, match="finite"):
        polyhedron_from_vertices(np.full((5, 3), np.nan))
    with pytest.raises(InvalidInputError, match=r"b: expected shape \(3,\)"):
        polyhedron_from_halfspaces(np.eye(3), np.ones(2))
    A = np.vstack([np.eye(3), -np.eye(3)])
    b = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError, match="not strictly inside"):
        polyhedron_from_halfspaces(A, b, interior_point=[1.0, 0.5, 0.5])


def test_given_interior_point():
    A = np.vstack([np.eye(3), -np.eye(3)])
    b = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    P = polyhedron_from_halfspaces(A, b, interior_point=[0.9, 0.1, 0.5])
    assert P.volume == pytest.approx(1.0)


# -- fallbacks: never silently wrong ------------------------------------------


def test_cdd_matches_qhull():
    points = random_polytope(3, 30)
    P = polyhedron_from_vertices(points)
    A, b, V = cdd_backend.vertices_to_halfspaces(points, 1e-9)
    assert same_halfspaces(A, b, P.A, P.b, 1e-9)
    assert sorted_rows(V).tolist() == sorted_rows(P.vertices).tolist()
    assert polytope.facet_volume(A, b, V, 1e-9) == pytest.approx(P.volume)
    V2 = cdd_backend.halfspaces_to_vertices(P.A, P.b)
    assert np.allclose(
        sorted_rows(V2, 6), sorted_rows(P.vertices, 6), atol=1e-6
    )


def test_missing_vertex_from_qhull_is_detected(monkeypatch, caplog):
    P = polyhedron_from_vertices(random_polytope(4, 30))
    real = conversions._qhull_halfspaces

    def drop_one(A, b, center):
        return real(A, b, center)[1:]  # a silently missing vertex

    monkeypatch.setattr(conversions, "_qhull_halfspaces", drop_one)
    with caplog.at_level(logging.WARNING, logger="robust_region.conversions"):
        Q = polyhedron_from_halfspaces(P.A, P.b)
    assert "trying cddlib" in caplog.text
    assert "vertices are missing" in caplog.text
    assert Q.volume == pytest.approx(P.volume, rel=1e-9)
    assert len(Q.vertices) == len(P.vertices)


def test_qhull_failure_falls_back_to_cdd(monkeypatch, caplog):
    P = polyhedron_from_vertices(random_polytope(5, 30))

    def fail(*args, **kwargs):
        raise QhullError("QH6154 simulated failure")

    monkeypatch.setattr(conversions, "_qhull_halfspaces", fail)
    with caplog.at_level(logging.WARNING, logger="robust_region.conversions"):
        Q = polyhedron_from_halfspaces(P.A, P.b)
    assert "trying cddlib" in caplog.text
    assert Q.volume == pytest.approx(P.volume, rel=1e-9)

    monkeypatch.setattr(conversions, "_merged_hull", fail)
    with caplog.at_level(logging.WARNING, logger="robust_region.conversions"):
        R = polyhedron_from_vertices(P.vertices)
    assert "qhull failed" in caplog.text
    assert R.volume == pytest.approx(P.volume, rel=1e-9)
    assert same_halfspaces(R.A, R.b, P.A, P.b, 1e-9)


def test_both_backends_wrong_raises(monkeypatch):
    P = polyhedron_from_vertices(random_polytope(6, 30))
    real_qhull = conversions._qhull_halfspaces
    real_cdd = cdd_backend.halfspaces_to_vertices
    monkeypatch.setattr(
        conversions,
        "_qhull_halfspaces",
        lambda A, b, c: real_qhull(A, b, c)[1:],
    )
    monkeypatch.setattr(
        cdd_backend,
        "halfspaces_to_vertices",
        lambda A, b: real_cdd(A, b)[1:],
    )
    with pytest.raises(GeometryError, match="vertices are missing"):
        polyhedron_from_halfspaces(P.A, P.b)


def test_merge_coincident_keeps_the_tighter_of_nearly_equal_planes():
    from robust_region.set_operations import merge_coincident

    rng = np.random.default_rng(3)
    normals = rng.normal(size=(20, 3))
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    offsets = rng.uniform(0.5, 1.0, 20)
    A = np.vstack([normals, normals, 2.0 * normals[:5]])
    b = np.concatenate([offsets, offsets - 1e-8, 2.0 * offsets[:5]])
    A_kept, b_kept = merge_coincident(A, b)
    assert A_kept.shape == (20, 3)
    # Each plane survives once (scaled rows are the same plane), as its
    # tighter copy (offset - 1e-8).
    for n, d in zip(normals, offsets):
        close = np.abs(A_kept - n).max(axis=1) <= 1e-6
        assert close.sum() == 1
        assert b_kept[close][0] == pytest.approx(d - 1e-8, abs=1e-9)
