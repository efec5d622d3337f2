import math

import pytest

from robust_region import accelerations as acc
from robust_region.feasibility import is_in_equilibrium
from robust_region.margin import (
    robustness_margin,
    signed_distance,
    static_margin,
)
from robust_region.region import static_polygon


def bisection(stance, com, G, hi=20.0, steps=40):
    lo = 0.0
    if not is_in_equilibrium(stance, com):
        return -math.inf
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if is_in_equilibrium(stance, com, G.scaled(mid)):
            lo = mid
        else:
            hi = mid
    return lo


@pytest.mark.parametrize("shape", ["lozenge", "square", "ball"])
def test_margin_matches_bisection(paper, rng, shape):
    make = {
        "lozenge": acc.lozenge,
        "square": acc.square,
        "ball": lambda s, g: acc.ball(s, 8, g),
    }[shape]
    G = make(1.0, paper.gravity)
    for _ in range(3):
        com = rng.uniform([-0.1, -0.1, -0.3], [0.1, 0.1, 0.3])
        m = robustness_margin(paper, com, G)
        assert m == pytest.approx(bisection(paper, com, G), abs=1e-5)


def test_margin_zero_on_boundary_and_minus_inf_outside(paper):
    region = static_polygon(paper, tol=1e-5)
    h = region.height
    v = region.inner.vertices[0]
    G = acc.lozenge(1.0, paper.gravity)
    assert robustness_margin(paper, [v[0], v[1], h], G) == pytest.approx(
        0, abs=1e-5
    )
    centre = region.inner.centroid
    out = centre + 1.02 * (v - centre)
    assert robustness_margin(paper, [out[0], out[1], h], G) == -math.inf
    assert robustness_margin(paper, [0, 0, 5.0], G) == -math.inf  # ball


def test_margin_grows_inward(paper):
    G = acc.lozenge(1.0, paper.gravity)
    values = [
        robustness_margin(paper, [x, 0, 0], G) for x in (-0.25, -0.15, 0.0)
    ]
    assert values[0] < values[1] < values[2]


def test_static_margin(paper):
    region = static_polygon(paper, tol=1e-5)
    centre = region.inner.centroid
    sm = static_margin(paper, [centre[0], centre[1], 0.0])
    assert sm > 0
    assert sm == pytest.approx(signed_distance(region.inner, centre), abs=1e-3)
    assert static_margin(paper, [2.0, 0, 0]) < 0
