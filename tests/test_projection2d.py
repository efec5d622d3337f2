"""The 2D recursive projection engine on exact support oracles."""

import time

import numpy as np
import pytest

from robust_region.exceptions import EmptyRegionError
from robust_region.polygon import Polygon
from robust_region.projection2d import RecursiveProjection2D


def polygon_oracle(vertices):
    V = np.asarray(vertices, dtype=float)
    return lambda d: V[np.argmax(V @ d)]


def test_converges_to_a_polygon_exactly():
    rng = np.random.default_rng(0)
    truth = Polygon.from_vertices(rng.normal(size=(12, 2)))
    engine = RecursiveProjection2D(polygon_oracle(truth.vertices))
    engine.run(tol=0.0, max_iter=200)
    assert engine.inner_area == pytest.approx(truth.area, rel=1e-12)
    assert engine.outer_area == pytest.approx(truth.area, rel=1e-9)


def test_initial_directions_sharing_a_corner():
    """Two of the three initial directions find the same vertex."""
    triangle = [(0.0, 0.0), (1.0, 0.05), (1.0, -0.05)]
    engine = RecursiveProjection2D(polygon_oracle(triangle))
    engine.run(tol=0.0, max_iter=50)
    assert engine.inner_area == pytest.approx(0.05, rel=1e-12)


def test_flat_region_raises():
    segment = [(0.0, 0.0), (1.0, 1.0)]
    with pytest.raises(EmptyRegionError, match="flat"):
        RecursiveProjection2D(polygon_oracle(segment))


def test_areas_monotone_and_bracketing():
    theta = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    disc = np.column_stack([np.cos(theta), np.sin(theta)])
    engine = RecursiveProjection2D(polygon_oracle(disc))
    inner, outer = [], []
    for _ in range(30):
        engine.step()
        inner.append(engine.inner_area)
        outer.append(engine.outer_area)
    assert np.all(np.diff(inner) >= -1e-15)
    assert np.all(np.diff(outer) <= 1e-15)
    true_area = Polygon.from_vertices(disc).area
    assert inner[-1] <= true_area <= outer[-1]


def disc_oracle(d):
    return np.asarray(d, dtype=float) / np.linalg.norm(d)


def test_run_reports_why_it_stopped():
    engine = RecursiveProjection2D(disc_oracle)
    assert engine.run(tol=0.0, max_iter=5) == "max_iter"
    assert engine.iterations == 5
    assert engine.run(tol=1e-2) == "tol"
    assert engine.relative_gap <= 1e-2
    assert engine.run(tol=0.0, abs_tol=1.0) == "abs_tol"
    before = engine.iterations
    assert engine.run(tol=0.0, max_iter=10**9, time_limit=0.0) == (
        "time_limit"
    )
    assert engine.iterations == before


def test_run_time_limit_and_progress_callback():
    engine = RecursiveProjection2D(disc_oracle)
    gaps = []
    start = time.perf_counter()
    reason = engine.run(
        tol=0.0, max_iter=10**9, time_limit=0.05, on_step=gaps.append
    )
    assert reason == "time_limit"
    assert time.perf_counter() - start < 0.05 + 0.5
    assert len(gaps) == engine.iterations > 0
    assert gaps[-1] == pytest.approx(engine.relative_gap)
    assert engine.inner_area <= np.pi <= engine.outer_area


def test_refine_splits_the_triangle_of_a_direction():
    engine = RecursiveProjection2D(disc_oracle)
    area = engine.outer_area - engine.inner_area
    assert engine.refine(np.array([1.0, 1.0]))
    assert engine.iterations == 1
    assert engine.outer_area - engine.inner_area < area
    # A polygon's edge is exact: its triangle has no area, no query.
    square = RecursiveProjection2D(
        polygon_oracle([(1, 1), (-1, 1), (-1, -1), (1, -1)])
    )
    square.run(tol=0.0, max_iter=20)
    calls = square.support_calls
    assert not square.refine(np.array([1.0, 0.0]))
    assert square.support_calls == calls
