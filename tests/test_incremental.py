"""The incremental geometry of Algorithm 1 equals a rebuild from scratch.

At every iteration of :class:`~robust_region.projection3d.
RecursiveProjection3D`, on random stances (robust-equilibrium SOCPs) and
on analytic oracles:

* the inner hull (:mod:`robust_region.inner_hull`, beneath-beyond) is the
  polytope :func:`~robust_region.polyhedron.polyhedron_from_vertices`
  computes with qhull from all support points;
* the outer approximation (:mod:`robust_region.outer_approximation`,
  clipped plane by plane) is the one
  :func:`~robust_region.polyhedron.polyhedron_from_halfspaces` enumerates
  from all planes;
* the cached uncertainty volumes (eq. 20, invalidated and refreshed
  lazily) are those computed from the two rebuilt polytopes.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robust_region import accelerations as acc
from robust_region.examples import random_stance
from robust_region.exceptions import InfeasibleError
from robust_region.inner_hull import DegenerateUpdate, IncrementalHull
from robust_region.polyhedron import (
    Polyhedron,
    polyhedron_from_halfspaces,
    polyhedron_from_vertices,
)
from robust_region.projection3d import RecursiveProjection3D
from robust_region.socp import build_support_problem
from robust_region.solver import SupportOracle
from robust_region.uncertainty import uncertainty_volumes

#: Distance [m] within which two descriptions of a boundary agree (qhull's
#: vertex enumeration of nearly parallel planes is good to ~1e-8 m).
GEOMETRY_TOL = 1e-7


def same_polytope(P: Polyhedron, Q: Polyhedron, tol: float) -> None:
    """Assert that two polytopes are the same set, up to ``tol`` [m].

    Each one's vertices are in the other, the volumes agree, and every
    facet plane of each supports the other (its highest vertex is on it).
    Facet lists are not compared one to one: qhull may split a facet
    into nearly coplanar ones that the incremental faces keep merged.
    """
    assert np.all(P.contains(Q.vertices, tol=tol))
    assert np.all(Q.contains(P.vertices, tol=tol))
    scale = P.volume ** (2.0 / 3.0)
    assert P.volume == pytest.approx(Q.volume, rel=1e-9, abs=tol * scale)
    for X, Y in ((P, Q), (Q, P)):
        top = (Y.vertices @ X.A.T - X.b).max(axis=0)
        assert np.abs(top).max() <= tol


def check_against_rebuild(engine: RecursiveProjection3D) -> None:
    """The engine's state equals the one rebuilt from its points/planes."""
    inner = polyhedron_from_vertices(engine.points)
    outer = polyhedron_from_halfspaces(
        engine.directions,
        engine.offsets,
        interior_point=engine.points.mean(axis=0),
    )
    same_polytope(engine.inner, inner, GEOMETRY_TOL)
    same_polytope(engine.outer, outer, GEOMETRY_TOL)
    # Inner vertices are support points; inner within outer.
    points = engine.points
    distance = np.abs(engine.inner.vertices[:, None] - points[None]).sum(2)
    assert distance.min(axis=1).max() == 0.0
    assert np.all(engine.outer.contains(engine.inner.vertices, tol=1e-9))
    cached = engine.uncertainty_volumes()
    area = engine.outer_volume ** (2.0 / 3.0)  # [m^2], the scale of caps
    # On the rebuilt outer polytope (its vertices are good to ~1e-8 m)...
    rebuilt = uncertainty_volumes(engine.inner, outer, eps=engine.coplanar_tol)
    assert np.allclose(
        cached.volumes, rebuilt, rtol=1e-6, atol=GEOMETRY_TOL * area
    )
    # ... and on the engine's own outer polytope: the lazy cache is up to
    # date, up to the slivers of vertices within coplanar_tol of a plane
    # (which the two computations may count differently).
    tol = engine.coplanar_tol
    own = uncertainty_volumes(
        engine.inner, engine.outer, eps=tol, incidence_tol=tol
    )
    assert np.allclose(cached.volumes, own, rtol=1e-9, atol=10 * tol * area)


def stance_oracle(seed: int) -> RecursiveProjection3D:
    """Algorithm 1 on the first stance from ``seed`` with a robust region."""
    rng = np.random.default_rng(seed)
    for _ in range(20):
        stance = random_stance(rng)
        problem = build_support_problem(stance, acc.lozenge(0.5).accelerations)
        try:
            return RecursiveProjection3D(SupportOracle(problem))
        except InfeasibleError:
            continue
    raise AssertionError("no random stance with a robust region")


@settings(max_examples=4, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**31 - 1), steps=st.integers(20, 30))
def test_random_stances_match_rebuild_at_every_iteration(seed, steps):
    engine = stance_oracle(seed)
    check_against_rebuild(engine)
    for _ in range(steps):
        engine.step()
        check_against_rebuild(engine)
    assert engine.fallbacks == {"inner": 0, "outer": 0}


def polytope_oracle(V: np.ndarray):
    """Support function of conv(V)."""

    def support(d: np.ndarray) -> np.ndarray:
        return V[np.argmax(V @ d)].copy()

    return support


@settings(max_examples=6, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**31 - 1),
    kind=st.sampled_from(["sphere", "grid", "noisy"]),
)
def test_analytic_oracles_match_rebuild(seed, kind):
    """Curved, coplanar (grid) and noisy support points."""
    rng = np.random.default_rng(seed)
    if kind == "grid":
        grid = np.array(
            [[x, y, z] for x in (0, 1, 2) for y in (0, 1, 2) for z in (0, 1)],
            float,
        )
        support = polytope_oracle(grid * rng.uniform(0.5, 2.0, size=3))
    else:
        center = rng.normal(size=3)
        noise = 1e-8 if kind == "noisy" else 0.0

        def support(d: np.ndarray) -> np.ndarray:
            return center + d + rng.normal(scale=noise, size=3)

    engine = RecursiveProjection3D(support)
    for _ in range(40):
        if engine.converged:
            break
        if rng.uniform() < 0.2:
            engine.step(rng.normal(size=3))  # a tester's direction
        else:
            engine.step()
        check_against_rebuild(engine)


def test_degenerate_update_falls_back_to_a_rebuild(monkeypatch):
    """A failed incremental update is replaced by qhull, with the same
    result."""
    engine = stance_oracle(3)
    real = IncrementalHull.add
    calls = {"n": 0}

    def sometimes(self, index, point):
        calls["n"] += 1
        if calls["n"] % 3 == 0:
            raise DegenerateUpdate("simulated")
        return real(self, index, point)

    monkeypatch.setattr(IncrementalHull, "add", sometimes)
    for _ in range(9):
        engine.step()
        check_against_rebuild(engine)
    assert engine.fallbacks["inner"] == 3
