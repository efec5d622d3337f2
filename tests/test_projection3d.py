"""Tests of :mod:`robust_region.projection3d` with analytic oracles."""

from __future__ import annotations

import logging
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robust_region.exceptions import (
    EmptyRegionError,
    GeometryError,
    InvalidInputError,
)
from robust_region.outer_approximation import OuterApproximation
from robust_region.polyhedron import (
    polyhedron_from_vertices,
    symmetric_difference,
)
from robust_region.projection3d import RecursiveProjection3D

logger = logging.getLogger(__name__)


def polytope_oracle(V: np.ndarray):
    """Support function of conv(V): argmax over the vertices."""

    def support(d: np.ndarray) -> np.ndarray:
        return V[np.argmax(V @ d)].copy()

    return support


def ellipsoid_oracle(M: np.ndarray, center: np.ndarray):
    """Support of {center + M u : |u| <= 1}: c + M M^T d / |M^T d|."""
    Q = M @ M.T

    def support(d: np.ndarray) -> np.ndarray:
        return center + Q @ d / np.sqrt(d @ Q @ d)

    return support


def in_ellipsoid(M, center, X, tol=1e-9):
    U = np.linalg.solve(M, (np.atleast_2d(X) - center).T)
    return np.linalg.norm(U, axis=0) <= 1.0 + tol


def random_ellipsoid(seed: int):
    rng = np.random.default_rng(seed)
    Rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    M = Rot @ np.diag(rng.uniform(0.2, 1.5, size=3))
    return M, rng.normal(size=3)


def check_cache(rp: RecursiveProjection3D) -> None:
    cached = rp.uncertainty_volumes()
    fresh = rp.recompute_uncertainty_volumes()
    assert np.allclose(cached.normals, rp.inner.A, rtol=0, atol=1e-15)
    assert np.allclose(cached.volumes, fresh.volumes, rtol=1e-7, atol=1e-9)


# -- known polytope: exact convergence ----------------------------------------


@pytest.mark.parametrize("seed", range(4))
def test_polytope_oracle_converges_exactly(seed):
    rng = np.random.default_rng(seed)
    V = rng.normal(size=(25, 3)) * [1.0, 0.5, 2.0]
    truth = polyhedron_from_vertices(V)
    rp = RecursiveProjection3D(polytope_oracle(V))
    rp.run(tol=0.0, max_iter=500)
    assert rp.converged
    assert rp.gap == pytest.approx(0.0, abs=1e-9)
    assert rp.inner.volume == pytest.approx(truth.volume, rel=1e-12)
    assert rp.outer.volume == pytest.approx(truth.volume, rel=1e-9)
    assert symmetric_difference(rp.inner, truth) == pytest.approx(
        0.0, abs=1e-9
    )
    key = np.lexsort(truth.vertices.T)
    assert np.allclose(
        rp.inner.vertices[np.lexsort(rp.inner.vertices.T)],
        truth.vertices[key],
    )
    # Converged: further steps do nothing and do not call the oracle.
    calls = rp.support_calls
    rp.step()
    assert rp.support_calls == calls
    # No direction was ever repeated.
    D = rp.directions
    G = D @ D.T - 2.0 * np.eye(len(D))
    assert G.max() < 1.0 - 1e-9


def test_polytope_2d():
    rng = np.random.default_rng(7)
    V = rng.normal(size=(15, 2))
    truth = polyhedron_from_vertices(V)
    rp = RecursiveProjection3D(polytope_oracle(V), dimension=2)
    rp.run(tol=0.0)
    assert rp.converged
    assert rp.inner.volume == pytest.approx(truth.volume)
    assert rp.outer.volume == pytest.approx(truth.volume)


# -- smooth worst case: the ellipsoid -----------------------------------------


def test_ellipsoid_sandwich_and_monotonicity():
    M, center = random_ellipsoid(1)
    rng = np.random.default_rng(2)
    surface = rng.normal(size=(3000, 3))
    surface /= np.linalg.norm(surface, axis=1)[:, None]
    surface = center + surface @ M.T  # boundary points of the truth
    samples = center + rng.uniform(-2, 2, size=(3000, 3)) @ M.T
    rp = RecursiveProjection3D(ellipsoid_oracle(M, center))
    true_volume = 4.0 / 3.0 * np.pi * abs(np.linalg.det(M))
    previous = (rp.inner_volume, rp.outer_volume, rp.gap)
    for _ in range(60):
        rp.step()
        v_in, v_out, gap = rp.inner_volume, rp.outer_volume, rp.gap
        assert v_in >= previous[0] - 1e-12
        assert v_out <= previous[1] + 1e-12
        assert gap <= previous[2] + 1e-12
        assert v_in <= true_volume <= v_out
        # inner within truth within outer, checked by sampling
        assert np.all(in_ellipsoid(M, center, rp.inner.vertices))
        inside_inner = rp.inner.contains(samples)
        assert np.all(in_ellipsoid(M, center, samples[inside_inner]))
        assert np.all(rp.outer.contains(surface, tol=1e-9))
        assert np.all(rp.outer.contains(rp.inner.vertices, tol=1e-9))
        previous = (v_in, v_out, gap)
    assert rp.relative_gap < 0.2
    assert [h.iterations for h in rp.history] == list(range(1, 61))
    assert rp.history[-1].outer_volume == rp.outer_volume
    check_cache(rp)
    D = rp.directions
    G = D @ D.T - 2.0 * np.eye(len(D))
    assert G.max() < 1.0 - 1e-9


def test_run_stops_at_tolerance():
    M, center = random_ellipsoid(3)
    rp = RecursiveProjection3D(ellipsoid_oracle(M, center))
    rp.run(tol=0.05)
    assert rp.relative_gap <= 0.05
    before = rp.iterations
    rp.run(tol=0.05)
    assert rp.iterations == before
    rp.run(tol=0.0, abs_tol=0.0, max_iter=3)
    assert rp.iterations == before + 3
    assert set(rp.timings) == {
        "init",
        "support",
        "volume",
        "invalidate",
        "hull",
    }
    assert all(v >= 0.0 for v in rp.timings.values())


def test_timing_50_iterations_ellipsoid():
    """Not an assertion on speed: logs the geometry time."""
    M, center = random_ellipsoid(4)
    best = np.inf
    for _ in range(3):
        start = time.perf_counter()
        rp = RecursiveProjection3D(ellipsoid_oracle(M, center))
        for _ in range(50):
            rp.step()
        total = time.perf_counter() - start
        best = min(best, total - rp.timings["support"])
    logger.info("50 iterations: geometry %.1f ms", best * 1e3)
    assert rp.iterations == 50


# -- properties ---------------------------------------------------------------


@settings(max_examples=20, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    kind=st.sampled_from(["ellipsoid", "polytope"]),
    steps=st.integers(1, 40),
)
def test_invariants_property(seed, kind, steps):
    rng = np.random.default_rng(seed)
    if kind == "ellipsoid":
        M, center = random_ellipsoid(seed)
        support = ellipsoid_oracle(M, center)
    else:
        V = rng.normal(size=(int(rng.integers(5, 40)), 3))
        support = polytope_oracle(V)
    rp = RecursiveProjection3D(support)
    last_in, last_out = rp.inner_volume, rp.outer_volume
    for _ in range(steps):
        if rng.uniform() < 0.2:
            rp.step(rng.normal(size=3))  # explicit (tester) direction
        else:
            rp.step()
        assert rp.inner_volume >= last_in - 1e-12
        assert rp.outer_volume <= last_out * (1 + 1e-12)
        last_in, last_out = rp.inner_volume, rp.outer_volume
    assert np.all(rp.outer.contains(rp.points, tol=1e-9))
    assert np.all(rp.outer.contains(rp.inner.vertices, tol=1e-9))
    assert rp.inner_volume <= rp.outer_volume * (1 + 1e-12)
    check_cache(rp)
    D = rp.directions
    G = D @ D.T - 2.0 * np.eye(len(D))
    assert G.max() < 1.0 - 1e-12  # no direction repeated


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_no_stall_on_coplanar_polytope(seed):
    """Many coplanar vertices: the loop must finish with zero gap."""
    rng = np.random.default_rng(seed)
    grid = np.array(
        [[x, y, z] for x in (0, 1, 2) for y in (0, 1, 2) for z in (0, 1)],
        float,
    )
    V = grid * rng.uniform(0.5, 2.0, size=3)
    rp = RecursiveProjection3D(polytope_oracle(V))
    rp.run(tol=0.0, max_iter=200)
    assert rp.converged
    assert rp.iterations < 50
    assert rp.gap == pytest.approx(0.0, abs=1e-9)
    assert rp.inner.A.shape[0] == 6


# -- inexact oracle -----------------------------------------------------------


def test_noisy_oracle_keeps_sandwich(caplog):
    M, center = random_ellipsoid(5)
    exact = ellipsoid_oracle(M, center)
    rng = np.random.default_rng(0)

    def noisy(d: np.ndarray) -> np.ndarray:
        return exact(d) + rng.normal(scale=1e-8, size=3)

    rp = RecursiveProjection3D(noisy)
    rp.run(tol=0.0, max_iter=60)
    assert np.all(rp.outer.contains(rp.points, tol=1e-9))
    check_cache(rp)


def test_inconsistent_oracle_relaxes_planes(caplog):
    """An oracle giving a non-maximizer first: the plane is moved out."""
    V = np.vstack([np.zeros(3), np.eye(3), np.ones(3)])
    calls = {"n": 0}

    def liar(d: np.ndarray) -> np.ndarray:
        calls["n"] += 1
        if calls["n"] == 1:  # +x: returns (1, 0, 0) instead of (1, 1, 1)...
            return np.array([0.5, 0.0, 0.0])  # ...and even less
        return V[np.argmax(V @ d)]

    with caplog.at_level(logging.WARNING):
        rp = RecursiveProjection3D(liar)
        rp.run(tol=0.0)
    assert "relaxing" in caplog.text
    assert np.all(rp.outer.contains(rp.points, tol=1e-9))
    truth = polyhedron_from_vertices(V)
    assert rp.inner.volume == pytest.approx(truth.volume)
    check_cache(rp)


# -- errors -------------------------------------------------------------------


def test_flat_oracle_raises():
    """A disc in the plane z = 0.3 has no 3D interior."""

    def disc(d: np.ndarray) -> np.ndarray:
        horizontal = np.array([d[0], d[1], 0.0])
        norm = np.linalg.norm(horizontal)
        point = horizontal / norm if norm > 0 else np.array([1.0, 0, 0])
        return point + [0.0, 0.0, 0.3]

    with pytest.raises(EmptyRegionError, match="flat or degenerate"):
        RecursiveProjection3D(disc)


def test_point_oracle_raises():
    with pytest.raises(EmptyRegionError, match="no 3D interior"):
        RecursiveProjection3D(lambda d: np.array([1.0, 2.0, 3.0]))


def test_thin_vertex_found_by_plane_normal():
    """The 6 axis queries hit a flat set; the normal queries fix it."""
    flat = np.array([[1, 0, 1], [-1, 0, -1], [0, 1, 0], [0, -1, 0]], float)
    apex = np.array([[0.35, 0.0, 0.25]])  # only extreme along (1, 0, -1)
    V = np.vstack([flat, apex])
    oracle = polytope_oracle(V)
    for d in np.vstack([np.eye(3), -np.eye(3)]):
        assert oracle(d) @ [1, 0, -1] == 0.0  # axis queries are flat
    rp = RecursiveProjection3D(oracle)
    assert rp.support_calls == 8
    rp.run(tol=0.0)
    assert rp.inner.volume == pytest.approx(polyhedron_from_vertices(V).volume)


def test_unbounded_init_directions_raise():
    M, center = random_ellipsoid(6)
    with pytest.raises(GeometryError, match="do not bound the region"):
        RecursiveProjection3D(
            ellipsoid_oracle(M, center),
            init_directions=[[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, 0, 1]],
        )


def test_invalid_inputs_raise():
    M, center = random_ellipsoid(7)
    rp = RecursiveProjection3D(ellipsoid_oracle(M, center))
    with pytest.raises(InvalidInputError, match="direction: expected"):
        rp.step([0.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError, match="init_directions"):
        RecursiveProjection3D(
            ellipsoid_oracle(M, center), init_directions=np.eye(3)
        )
    with pytest.raises(InvalidInputError, match="support\\(direction\\)"):
        RecursiveProjection3D(lambda d: np.zeros(2))
    with pytest.raises(InvalidInputError, match="dimension"):
        RecursiveProjection3D(ellipsoid_oracle(M, center), dimension=4)


def test_oracle_exception_propagates():
    class Boom(RuntimeError):
        pass

    def boom(d: np.ndarray) -> np.ndarray:
        raise Boom("solver failed")

    with pytest.raises(Boom, match="solver failed"):
        RecursiveProjection3D(boom)


def test_custom_init_directions():
    M, center = random_ellipsoid(8)
    tetra = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1.0]])
    rp = RecursiveProjection3D(
        ellipsoid_oracle(M, center), init_directions=tetra
    )
    assert rp.support_calls == 4
    assert rp.outer.A.shape == (4, 3)
    rp.run(tol=0.1)
    assert rp.relative_gap <= 0.1
    check_cache(rp)


# -- fallbacks ----------------------------------------------------------------


def test_inconsistent_incremental_outer_is_rebuilt(monkeypatch, caplog):
    M, center = random_ellipsoid(9)
    rp = RecursiveProjection3D(ellipsoid_oracle(M, center))
    real = OuterApproximation.clip

    def corrupt(self, normal, offset, eps):
        removed = real(self, normal, offset, eps)
        if removed is not None:
            self.vertices[self.fresh] *= 0.5  # silently wrong
        return removed

    monkeypatch.setattr(OuterApproximation, "clip", corrupt)
    with caplog.at_level(logging.INFO, logger="robust_region.projection3d"):
        for _ in range(5):
            rp.step()
    assert caplog.text.count("rebuilding from all") == 5  # every time
    assert rp.fallbacks["outer"] == 5
    assert np.all(rp.outer.contains(rp.points, tol=1e-9))
    check_cache(rp)


def test_rebuild_failure_raises(monkeypatch):
    M, center = random_ellipsoid(10)
    rp = RecursiveProjection3D(ellipsoid_oracle(M, center))

    def broken(*args, **kwargs):
        raise GeometryError("simulated inconsistency")

    monkeypatch.setattr(OuterApproximation, "clip", broken)
    monkeypatch.setattr(OuterApproximation, "from_halfspaces", broken)
    with pytest.raises(GeometryError, match="simulated inconsistency"):
        rp.step()


def test_run_reports_why_it_stopped():
    M, c = random_ellipsoid(3)
    rp = RecursiveProjection3D(ellipsoid_oracle(M, c))
    assert rp.run(tol=0.0, max_iter=4) == "max_iter"
    assert rp.iterations == 4
    assert rp.run(tol=0.2) == "tol"
    assert rp.relative_gap <= 0.2
    assert rp.run(tol=0.0, abs_tol=1e3) == "abs_tol"
    before = rp.iterations
    assert rp.run(tol=0.0, time_limit=-1.0) == "time_limit"
    assert rp.iterations == before
    V = np.random.default_rng(0).normal(size=(10, 3))
    exact = RecursiveProjection3D(polytope_oracle(V))
    # Converged: the gap is 0 (up to rounding, when no volume is left).
    assert exact.run(tol=0.0, max_iter=500) in {"tol", "exact"}
    assert exact.converged


def test_run_time_limit_keeps_the_sandwich():
    M, c = random_ellipsoid(4)
    rp = RecursiveProjection3D(ellipsoid_oracle(M, c))
    gaps = []
    start = time.perf_counter()
    reason = rp.run(
        tol=0.0, max_iter=10**9, time_limit=0.1, on_step=gaps.append
    )
    assert reason == "time_limit"
    assert time.perf_counter() - start < 0.1 + 0.5
    assert len(gaps) == rp.iterations > 0
    assert gaps[-1] == pytest.approx(rp.relative_gap)
    assert np.all(in_ellipsoid(M, c, rp.inner.vertices, tol=1e-9))
    assert rp.outer.contains(rp.inner.vertices, tol=1e-9).all()
