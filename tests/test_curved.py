"""Regions bounded by the CoM ball: exact volumes, clipping, certificates.

Independent routes: closed-form volumes (ball, cap, box), polytopes
inscribed in and circumscribing the ball with many directions (qhull),
sampling, and one fixed-CoM SOCP per tested point
(:func:`~robust_region.feasibility.is_in_equilibrium`), never the engine's
own values.
"""

import math

import numpy as np
import pytest
from scipy.spatial import ConvexHull, HalfspaceIntersection

from robust_region import accelerations as acc
from robust_region import examples
from robust_region.accelerations import sphere_points
from robust_region.curved import (
    Ball,
    ball_deficits,
    ball_points_for,
    clip_to_ball,
    clipped_volume,
)
from robust_region.exceptions import (
    EmptyRegionError,
    InvalidInputError,
    NoEquilibriumError,
)
from robust_region.feasibility import is_in_equilibrium
from robust_region.polyhedron import polyhedron_from_vertices
from robust_region.projection3d import RecursiveProjection3D
from robust_region.region import robust_polyhedron
from robust_region.stance import ComBall

UNIT = Ball.checked((0.0, 0.0, 0.0), 1.0)


def box(low, high):
    """Axis-aligned box as a polytope."""
    corners = [
        [x, y, z]
        for x in (low[0], high[0])
        for y in (low[1], high[1])
        for z in (low[2], high[2])
    ]
    return polyhedron_from_vertices(np.array(corners, dtype=float))


def cap(height, radius=1.0):
    """Volume of a spherical cap of ``height`` [m^3]."""
    return math.pi * height**2 * (3.0 * radius - height) / 3.0


def fine_bounds(polytope, ball, directions=20000):
    """V(X cap K_M) <= V(X cap B) <= V(X cap T_M), M directions (qhull)."""
    U = sphere_points(directions)
    sphere = ConvexHull(ball.center + ball.radius * U)
    own = np.column_stack([polytope.A, -polytope.b])
    interior = None
    for w in np.linspace(0.0, 1.0, 21):
        q = (1 - w) * polytope.centroid + w * ball.center
        if np.all(own[:, :3] @ q + own[:, 3] < -1e-6) and (
            np.linalg.norm(q - ball.center) < 0.99 * ball.radius
        ):
            interior = q
            break
    assert interior is not None
    inner = HalfspaceIntersection(np.vstack([own, sphere.equations]), interior)
    tangent = np.column_stack([U, -(U @ ball.center + ball.radius)])
    outer = HalfspaceIntersection(np.vstack([own, tangent]), interior)
    return (
        ConvexHull(inner.intersections).volume,
        ConvexHull(outer.intersections).volume,
    )


# -- exact volume of a polytope cut by a ball ---------------------------------


@pytest.mark.parametrize(
    ("low", "high", "expected"),
    [
        ((-2, -2, -2), (2, 2, 2), 4 * math.pi / 3),  # ball inside
        ((-0.3, -0.3, -0.3), (0.3, 0.3, 0.3), 0.6**3),  # box inside
        ((-2, -2, -2), (2, 2, 0.3), 4 * math.pi / 3 - cap(0.7)),
        ((-2, -2, -2), (2, 2, 0.0), 2 * math.pi / 3),  # centre on a facet
        ((-2, -2, -2), (2, 2, -0.5), cap(0.5)),  # centre outside
        ((0.5, -2, -2), (2, 2, 2), cap(0.5)),
        ((1.5, -2, -2), (2, 2, 2), 0.0),  # disjoint
    ],
)
def test_clipped_volume_closed_forms(low, high, expected):
    assert clipped_volume(box(low, high), UNIT) == pytest.approx(
        expected, rel=1e-12, abs=1e-14
    )


@pytest.mark.parametrize("seed", range(6))
def test_clipped_volume_between_fine_ball_polytopes(seed):
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(30, 3)) * 0.8 + rng.normal(size=3) * 0.4
    polytope = polyhedron_from_vertices(points)
    ball = Ball.checked(rng.normal(size=3) * 0.2, 0.6 + 0.6 * rng.random())
    exact = clipped_volume(polytope, ball)
    low, high = fine_bounds(polytope, ball)
    assert low <= exact <= high
    assert high - low <= 2e-3 * high  # the bracket is tight: a real test


def test_deficit_is_zero_inside_and_additive():
    """A triangle inside the ball has no deficit; splitting one keeps it."""
    n = np.array([[0.0, 0.0, 1.0]])
    inside = np.array([[[0, 0, 0.5], [0.3, 0, 0.5], [0, 0.3, 0.5]]])
    assert ball_deficits(inside, n, np.array([0.5]), UNIT)[0] == 0.0
    big = np.array([[[-2, -2, 0.4], [2, -2, 0.4], [0, 3, 0.4]]], dtype=float)
    whole = ball_deficits(big, n, np.array([0.4]), UNIT)[0]
    a, b, c = big[0]
    m = (a + b) / 2
    halves = np.array([[a, m, c], [m, b, c]])
    split = ball_deficits(halves, np.repeat(n, 2, 0), np.full(2, 0.4), UNIT)
    assert whole > 0.0
    assert split.sum() == pytest.approx(whole, rel=1e-12)


def test_ball_validation_and_sizes():
    with pytest.raises(InvalidInputError, match="ball.radius") as info:
        Ball.checked((0, 0, 0), -1.0)
    assert info.value.field == "ball.radius"
    with pytest.raises(InvalidInputError, match="ball.center"):
        Ball.checked((0, 0), 1.0)
    # The closed-form support function: the largest d^T c on the sphere.
    ball = Ball.checked((0.2, -0.1, 0.5), 0.7)
    d = np.array([[1.0, 2.0, -2.0]])
    sphere = ball.center + ball.radius * sphere_points(20000)
    assert ball.support(d)[0] == pytest.approx((sphere @ d[0]).max(), 1e-4)
    # More room, fewer directions; none needed for a region off the sphere.
    assert ball_points_for(1e-3, 1.0, UNIT) > ball_points_for(1e-2, 1.0, UNIT)
    assert ball_points_for(1e-2, 0.1, UNIT) < ball_points_for(1e-2, 1.0, UNIT)
    assert ball_points_for(1e-2, 0.0, UNIT) == 64


# -- the engine with a clipping ball (analytic oracle) ------------------------


def polytope_oracle(vertices):
    """Exact support function of conv(vertices)."""
    return lambda d: vertices[int(np.argmax(vertices @ d))]


def test_engine_clipped_volumes_match_an_independent_computation():
    """The kept deficits equal qhull + ball_deficits at every step."""
    rng = np.random.default_rng(7)
    points = rng.normal(size=(200, 3))
    points *= 1.3 / np.linalg.norm(points, axis=1, keepdims=True)
    points[:, 0] = np.minimum(points[:, 0] + 0.4, 0.9)  # partly in the ball
    ball = Ball.checked((0.1, -0.05, 0.0), 1.0)
    engine = RecursiveProjection3D(polytope_oracle(points), ball=ball)
    for _ in range(40):
        engine.step()
        inner, outer = engine.clipped_volumes()
        assert inner == pytest.approx(clipped_volume(engine.inner, ball), 1e-9)
        assert outer == pytest.approx(clipped_volume(engine.outer, ball), 1e-9)
        assert inner <= outer + 1e-12
    truth = clipped_volume(polyhedron_from_vertices(points), ball)
    assert engine.clipped_volumes()[0] <= truth <= engine.clipped_volumes()[1]


def test_engine_ball_needs_3d():
    with pytest.raises(InvalidInputError, match="ball"):
        RecursiveProjection3D(
            lambda d: d, dimension=2, ball=Ball.checked((0, 0, 0), 1.0)
        )


def test_clip_to_ball_brackets_the_curved_set():
    """inner' within inner cap B, outer' a true outer bound of outer cap B."""
    rng = np.random.default_rng(3)
    ball = Ball.checked((0.0, 0.0, 0.0), 1.0)
    points = rng.normal(size=(300, 3))
    points *= 1.6 / np.linalg.norm(points, axis=1, keepdims=True)
    points[:, 2] = np.minimum(points[:, 2], 0.4)  # a flat side in the ball
    engine = RecursiveProjection3D(polytope_oracle(points), ball=ball)
    engine.run(tol=2e-3, max_iter=400)
    inner, outer = engine.inner, engine.outer
    pair = clip_to_ball(
        inner,
        engine.inner_triangles(),
        outer,
        engine.outer_edges(),
        ball,
        2000,
    )
    exact_in, exact_out = (
        clipped_volume(inner, ball),
        clipped_volume(outer, ball),
    )
    assert pair.inner.volume <= exact_in <= exact_out <= pair.outer.volume
    # The ball polytopes add about C / M of the sphere's share each.
    assert pair.outer.volume - exact_out < 2e-3 * ball.volume
    assert exact_in - pair.inner.volume < 4e-3 * ball.volume
    # Inner vertices: in the inner approximation and in the ball.
    assert np.all(inner.contains(pair.inner.vertices, tol=1e-8))
    assert np.all(np.linalg.norm(pair.inner.vertices, axis=1) <= 1 + 1e-9)
    # Outer: consistent H/V pair, containing outer cap B (sampled).
    assert np.all(pair.outer.contains(pair.outer.vertices, tol=1e-9))
    assert ConvexHull(pair.outer.vertices).volume == pytest.approx(
        pair.outer.volume, rel=1e-9
    )
    samples = rng.uniform(-1, 1, size=(50_000, 3))
    kept = samples[np.linalg.norm(samples, axis=1) <= 1.0]
    kept = kept[outer.contains(kept)]
    assert np.all(pair.outer.contains(kept, tol=1e-12))
    assert np.all(pair.outer.contains(pair.inner.vertices, tol=1e-9))


# -- robust regions bounded by the CoM ball -----------------------------------


def check_certificates(stance, region, G, rng, count=5, beyond=1.02):
    """Inner vertices robust (one SOCP each), points beyond outer not."""
    V = region.inner.vertices
    for v in V[rng.choice(len(V), size=min(count, len(V)), replace=False)]:
        assert is_in_equilibrium(stance, v, G)
    centre = V.mean(axis=0)
    W = region.outer.vertices
    for w in W[rng.choice(len(W), size=min(count, len(W)), replace=False)]:
        assert not is_in_equilibrium(stance, centre + beyond * (w - centre), G)
    # Sampled points: inner ones are robust, those outside the outer one
    # (and in the ball, else the test is trivial) are not.
    lo, hi = W.min(axis=0), W.max(axis=0)
    points = rng.uniform(lo - 0.05, hi + 0.05, size=(4000, 3))
    inside = points[region.inner.contains(points)][:count]
    ball = stance.com_ball
    outside = points[
        ~region.outer.contains(points)
        & (np.linalg.norm(points - ball.center, axis=1) <= ball.radius)
    ][:count]
    for p in inside:
        assert is_in_equilibrium(stance, p, G)
    for p in outside:
        assert not is_in_equilibrium(stance, p, G)


#: Iterations to a 1 % gap measured on 30 random CoM-ball stances
#: (examples.random_stance) and 20 random bilateral grasps: at most 136
#: and 128 (medians 28 and 2); the bound keeps a factor of 2.
ITERATIONS_AT_1PCT = 300


@pytest.mark.parametrize("kind", ["random", "bilateral"])
@pytest.mark.parametrize("seed", [11, 12])
def test_ball_bounded_random_stances(kind, seed):
    rng = np.random.default_rng(seed)
    tried = 0
    while True:
        tried += 1
        stance = (
            examples.random_stance(rng)
            if kind == "random"
            else examples.random_grasp_stance(rng)
        )
        G = acc.lozenge(0.5, stance.gravity)
        try:
            region = robust_polyhedron(stance, G, tol=1e-2)
            break
        except NoEquilibriumError:  # a legitimate outcome: draw again
            assert tried < 10
    assert region.converged and region.relative_gap <= 1e-2
    assert region.iterations <= ITERATIONS_AT_1PCT
    assert np.all(region.outer.contains(region.inner.vertices, tol=1e-7))
    check_certificates(stance, region, G, rng)


def test_grasp_reaches_1pct_within_the_default_budget(rng):
    """The bilateral grasp: 965 SOCPs before, now a handful."""
    stance = examples.grasp_stance()
    G = acc.lozenge(0.55, stance.gravity)
    region = robust_polyhedron(stance, G, tol=1e-2)
    assert region.converged and region.relative_gap <= 1e-2
    assert region.solver_calls <= 40  # measured 11
    # The region is the whole CoM ball (every sphere point is robust), so
    # both approximations bracket the ball's volume.
    ball = stance.com_ball
    volume = 4 * math.pi * ball.radius**3 / 3
    assert region.measure_inner <= volume <= region.measure_outer
    check_certificates(stance, region, G, rng)
    # The returned outer H-representation contains the curved set: every
    # sampled robust CoM (here: of the ball) satisfies it.
    points = ball.center + ball.radius * sphere_points(500)
    assert np.all(region.outer.contains(points, tol=1e-9))


def test_empty_cut_by_the_ball_raises():
    """Q meets the relaxed ball but not the CoM ball: no equilibrium."""
    feet = examples.flat_feet_stance()
    stance = feet.replace(com_ball=ComBall((0.6, 0.0, 0.8), 0.35))
    G = acc.static(stance.gravity)
    with pytest.raises(NoEquilibriumError, match="no static equilibrium"):
        robust_polyhedron(stance, G)


def test_region_inside_the_ball_is_unchanged(rng):
    """A ball that never binds: the pair is the engine's own."""
    paper = examples.paper_stance()
    stance = paper.replace(com_ball=ComBall((0.0, 0.0, 0.0), 5.0))
    G = acc.lozenge(0.55, stance.gravity)
    region = robust_polyhedron(stance, G, tol=1e-2)
    assert region.converged
    assert np.all(np.linalg.norm(region.outer.vertices, axis=1) < 5.0)
    check_certificates(stance, region, G, rng, count=3)


def test_flat_region_in_the_ball_is_an_error():
    with pytest.raises(EmptyRegionError):
        clip_to_ball(
            box((0, 0, 0), (1, 1, 1)),
            np.zeros((0, 3, 3)),
            box((-3, -3, -3), (3, 3, 3)),
            np.zeros((0, 2, 3)),
            Ball.checked((5.0, 5.0, 5.0), 0.5),
            200,
        )


#: Found by tests/test_cli_properties.py on the CLI: an axis-aligned
#: stance whose cut vertices came out 8e-10 m beyond a plane (a check at
#: 1e-9 of the radius raised GeometryError), and a stance whose budget
#: stop was reported as not converged although the returned pair met tol.
AXIS_ALIGNED = {
    "mass": 1.0,
    "gravity": [0.0, 0.0, -2.0],
    "contacts": [
        {"position": p, "normal": [0.0, 0.0, 1.0], "friction": 1.0}
        for p in ([0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.375, 0.0])
    ],
    "com_ball": {"center": [1 / 6, 0.125, 0.5], "radius": 0.5},
}
BUDGET_STOP = {
    "mass": 1.0,
    "gravity": [0.0, 0.0, -2.0],
    "contacts": [
        {"position": [0.0, 0.0, 0.0], "normal": [0, 0, 1], "friction": 1.0},
        {"position": [-0.25, 0.0, 0.0], "normal": [0, 0, 1], "friction": 1},
        {
            "position": [0.0, 0.5, 0.25],
            "normal": [0.2590347239999257, 0.4034226801113349, 0.87758256189],
            "friction": 1.0,
        },
    ],
    "com_ball": {"center": [-1 / 12, 1 / 6, 7 / 12], "radius": 1.0},
}


@pytest.fixture(params=["curved", "auto"])
def curved_path(request, monkeypatch):
    """Force the curved-boundary path, or let the region choose."""
    import robust_region.region

    if request.param == "curved":
        monkeypatch.setattr(robust_region.region, "CURVED_MIN_SHARE", 0.0)
    return request.param


def test_axis_aligned_stance_cut_by_the_ball(curved_path):
    from robust_region.io import stance_from_dict

    stance = stance_from_dict(AXIS_ALIGNED)
    G = acc.lozenge(0.25, stance.gravity)
    region = robust_polyhedron(stance, G)
    assert region.converged and region.relative_gap <= 1e-2
    check_certificates(stance, region, G, np.random.default_rng(0))


@pytest.mark.parametrize("max_iter", [7, 8, 9, 10])
def test_converged_means_the_returned_gap_meets_tol(max_iter, curved_path):
    from robust_region.io import stance_from_dict

    stance = stance_from_dict(BUDGET_STOP)
    G = acc.lozenge(0.25, stance.gravity)
    region = robust_polyhedron(stance, G, tol=0.05, max_iter=max_iter)
    gap = (region.outer.volume - region.inner.volume) / region.inner.volume
    assert region.converged == (gap <= 0.05)
    assert region.stop_reason == ("tol" if gap <= 0.05 else "max_iter")


def test_the_ball_path_is_chosen_by_where_the_ball_binds():
    """Feet on the ground (the ball caps top and bottom): Algorithm 1 on P
    (no ball cut); the grasp (the ball binds all round): the cut."""
    paper = examples.paper_stance()
    region = robust_polyhedron(paper, acc.lozenge(0.55, paper.gravity))
    assert "ball" not in region.timings
    grasp = examples.grasp_stance()
    region = robust_polyhedron(grasp, acc.lozenge(0.55, grasp.gravity))
    assert "ball" in region.timings and region.iterations < 50
