"""The 2D recursive projection engine on exact support oracles."""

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
