"""3D robust polyhedron: certificates, method agreement, monotonicity."""

import json
import logging
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robust_region import accelerations as acc
from robust_region import examples
from robust_region.exceptions import (
    EmptyRegionError,
    InvalidInputError,
    NoEquilibriumError,
    UnboundedRegionError,
)
from robust_region.feasibility import is_in_equilibrium
from robust_region.io import stance_from_dict
from robust_region.polyhedron import symmetric_difference
from robust_region.region import (
    bounds_polyhedron,
    robust_polygon,
    robust_polyhedron,
    static_polygon,
)
from robust_region.stance import Stance


@pytest.fixture(scope="module")
def paper_P(paper):
    return robust_polyhedron(paper, acc.lozenge(0.55, paper.gravity), tol=5e-3)


def certify(stance, region, G, rng, n_vertices=12, beyond=1.01):
    """Inner vertices robust (one SOCP per g_k); points beyond outer not."""
    V = region.inner.vertices
    pick = rng.choice(len(V), size=min(n_vertices, len(V)), replace=False)
    for v in V[pick]:
        for g in G.accelerations:
            assert is_in_equilibrium(stance, v, g[None, :])
    centre = region.inner.vertices.mean(axis=0)
    W = region.outer.vertices
    pick = rng.choice(len(W), size=min(n_vertices, len(W)), replace=False)
    for w in W[pick]:
        assert not is_in_equilibrium(stance, centre + beyond * (w - centre), G)


def test_paper_volume(paper_P):
    """Independent computation: 0.4535 m^3 at a 0.14 % gap."""
    assert paper_P.relative_gap <= 5e-3
    assert paper_P.measure_inner <= 0.4535 * 1.0014
    assert paper_P.measure_outer >= 0.4535 * (1 - 0.0014)


def test_paper_certificates(paper, paper_P, rng):
    certify(paper, paper_P, acc.lozenge(0.55, paper.gravity), rng)


def test_inner_inside_outer(paper_P):
    assert np.all(paper_P.outer.contains(paper_P.inner.vertices, tol=1e-7))


def test_prisms_agree_with_recursive(paper, paper_P):
    prisms = robust_polyhedron(
        paper, acc.lozenge(0.55, paper.gravity), method="prisms", tol=1e-2
    )
    assert prisms.converged and prisms.relative_gap <= 1e-2
    assert symmetric_difference(prisms.inner, paper_P.inner) <= 0.02
    assert np.all(paper_P.outer.contains(prisms.inner.vertices, tol=1e-6))
    assert np.all(prisms.outer.contains(paper_P.inner.vertices, tol=1e-6))


def test_static_G_gives_prism_of_static_polygon(paper):
    static = static_polygon(paper, tol=1e-4)
    region = robust_polyhedron(paper, acc.static(paper.gravity), tol=1e-2)
    # Every horizontal slice of P lies in the static polygon (cut by ball).
    V = region.inner.vertices
    assert np.all(static.outer.contains(V[:, :2], tol=1e-6))
    slice0 = robust_polygon(paper, acc.static(paper.gravity), 0.0, tol=1e-4)
    assert slice0.measure_inner == pytest.approx(
        static.measure_inner, rel=2e-3
    )


def test_shrinks_with_margin(paper):
    volumes = [
        robust_polyhedron(paper, acc.lozenge(gm, paper.gravity), tol=2e-2)
        for gm in (0.3, 1.05, 1.55)
    ]
    for small, big in zip(volumes[1:], volumes[:-1]):
        assert small.measure_outer < big.measure_inner
        assert np.all(big.outer.contains(small.inner.vertices, tol=1e-6))


def test_bounds_inside_discretized(paper):
    r = 0.3
    bounds = bounds_polyhedron(paper, r, tol=3e-2)
    ball = robust_polyhedron(paper, acc.ball(r, 8, paper.gravity), tol=2e-2)
    assert np.all(ball.outer.contains(bounds.inner.vertices, tol=1e-7))
    assert bounds.measure_inner < ball.measure_inner


def test_gap_decreases_with_iterations(paper):
    G = acc.lozenge(0.55, paper.gravity)
    gaps = [
        robust_polyhedron(paper, G, tol=0.0, max_iter=k).relative_gap
        for k in (5, 20, 60)
    ]
    assert gaps[0] > gaps[1] > gaps[2]


def test_horizontal_g_rejected_by_prisms(paper):
    G = acc.explicit([[0, 0, -9.81], [9.81, 0, 0]])
    with pytest.raises(InvalidInputError, match="non-zero vertical"):
        robust_polyhedron(paper, G, method="prisms")


def test_empty_region_raises(paper):
    with pytest.raises(NoEquilibriumError, match="no robust equilibrium"):
        robust_polyhedron(paper, acc.lozenge(30.0, paper.gravity))
    with pytest.raises(NoEquilibriumError):
        robust_polyhedron(
            paper, acc.lozenge(30.0, paper.gravity), method="prisms"
        )


def test_collinear_contacts_raise():
    stance = Stance.from_arrays(
        10,
        (0, 0, -9.81),
        [(0, 0, 0), (1, 0, 0), (2, 0, 0)],
        [(0, 0, 1)] * 3,
        0.5,
        com_ball=((0, 0, 0), 1.0),
    )
    with pytest.raises(EmptyRegionError, match="collinear"):
        robust_polyhedron(stance, acc.lozenge(0.5))


def test_unbounded_prisms_without_ball(flat_feet):
    with pytest.raises(UnboundedRegionError):
        robust_polyhedron(
            flat_feet, acc.static(flat_feet.gravity), method="prisms"
        )


@pytest.mark.parametrize(
    "make",
    [examples.stairs_stance, examples.wall_stance, examples.quadruped_stance],
)
def test_unseen_style_stances(make, rng):
    stance = make()
    G = acc.lozenge(1.0, stance.gravity)
    region = robust_polyhedron(stance, G, tol=1e-2)
    assert region.relative_gap <= 1e-2
    certify(stance, region, G, rng, n_vertices=6)
    prisms = robust_polyhedron(stance, G, method="prisms", tol=1e-2)
    assert symmetric_difference(prisms.inner, region.inner) <= 0.02


def _random_stance(data):
    n = data.draw(st.integers(3, 5))
    positions, normals = [], []
    for _ in range(n):
        positions.append(
            [data.draw(st.floats(-0.4, 0.4)) for _ in range(2)]
            + [data.draw(st.floats(0.0, 0.3))]
        )
        tilt = [data.draw(st.floats(-0.4, 0.4)) for _ in range(2)]
        normals.append(tilt + [1.0])
    mu = data.draw(st.floats(0.4, 1.0))
    return Stance.from_arrays(
        50.0,
        (0, 0, -9.81),
        positions,
        normals,
        mu,
        com_ball=((0, 0, 0.5), 1.0),
        force_limit=50 * 9.81,
    )


@settings(
    max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
@given(st.data())
def test_property_random_stances(data):
    stance = _random_stance(data)
    G = acc.lozenge(0.5, stance.gravity)
    try:
        region = robust_polyhedron(stance, G, tol=3e-2, max_iter=200)
    except (NoEquilibriumError, EmptyRegionError):
        return  # a legitimate outcome for a random stance
    assert np.all(region.outer.contains(region.inner.vertices, tol=1e-7))
    rng = np.random.default_rng(1)
    certify(stance, region, G, rng, n_vertices=4, beyond=1.05)


def test_robust2d_slice_matches_3d(paper, paper_P):
    G = acc.lozenge(0.55, paper.gravity)
    poly = robust_polygon(paper, G, 0.1, tol=1e-3)
    for v in poly.inner.vertices:
        assert paper_P.outer.contains(np.array([[v[0], v[1], 0.1]]), tol=1e-6)[
            0
        ]
    assert is_in_equilibrium(paper, [*poly.inner.vertices[0], 0.1], G)


def test_force_limit_applies_to_each_force_set(paper, rng):
    """A tight per-set limit: recursive and prisms agree and certify.

    Applying the limit to the sum of the K force sets (a known bug of the
    authors' code) would shrink the recursive region but not the prisms.
    """
    tight = paper.replace(force_limit=0.45 * paper.weight)
    G = acc.lozenge(0.55, tight.gravity)
    region = robust_polyhedron(tight, G, tol=1e-2)
    loose = robust_polyhedron(paper, G, tol=1e-2)
    assert region.measure_outer < 0.95 * loose.measure_inner  # it binds
    prisms = robust_polyhedron(tight, G, method="prisms", tol=1e-2)
    assert symmetric_difference(prisms.inner, region.inner) <= 0.02
    certify(tight, region, G, rng, n_vertices=6)


def test_bounds_region_respects_the_com_ball(paper):
    stance = paper.replace(com_ball=paper.com_ball.__class__((0, 0, 0.2), 0.5))
    region = bounds_polyhedron(stance, 0.05, tol=3e-2)
    distances = np.linalg.norm(region.inner.vertices - [0, 0, 0.2], axis=1)
    assert np.all(distances <= 0.5 + 1e-7)


HARD = json.loads(
    (Path(__file__).parent / "data" / "hard_stances.json").read_text()
)


@pytest.mark.parametrize("case", HARD, ids=[c["name"] for c in HARD])
def test_hard_stances_regression(case, rng):
    """Stances that once broke the geometry (thin regions, near-empty P).

    Each must give a certified region or a named "no equilibrium" error,
    with both methods agreeing: never a GeometryError or a stalled solver.
    """
    stance = stance_from_dict(case["stance"])
    G = acc.explicit(case["accelerations"])
    try:
        region = robust_polyhedron(stance, G, tol=case["tol"], max_iter=400)
    except NoEquilibriumError:
        with pytest.raises(NoEquilibriumError):
            robust_polyhedron(stance, G, method="prisms")
        return
    assert np.all(region.outer.contains(region.inner.vertices, tol=1e-7))
    certify(stance, region, G, rng, n_vertices=4, beyond=1.05)
    prisms = robust_polyhedron(stance, G, method="prisms", tol=1e-2)
    assert symmetric_difference(prisms.inner, region.inner) <= 0.05


# -- results say whether they met the request ---------------------------------

LOGGER_NAME = "robust_region.region"


def _warnings(caplog):
    return [
        r
        for r in caplog.records
        if r.name == LOGGER_NAME and r.levelno >= logging.WARNING
    ]


def test_converged_region_says_so(paper, paper_P, caplog):
    assert paper_P.converged
    assert paper_P.stop_reason == "tol"
    assert paper_P.tol == 5e-3
    assert paper_P.abs_tol == 0.0
    with caplog.at_level(logging.WARNING, logger=LOGGER_NAME):
        region = bounds_polyhedron(paper, 0.1, tol=5e-2)
    assert region.converged and region.relative_gap <= 5e-2
    assert not _warnings(caplog)


@pytest.mark.parametrize("method", ["recursive", "prisms", "bounds"])
def test_tiny_max_iter_is_not_converged_and_warns_once(paper, method, caplog):
    G = acc.lozenge(0.55, paper.gravity)
    with caplog.at_level(logging.WARNING, logger=LOGGER_NAME):
        if method == "bounds":
            region = bounds_polyhedron(paper, 0.1, tol=1e-3, max_iter=3)
        else:
            region = robust_polyhedron(
                paper, G, method=method, tol=1e-3, max_iter=3
            )
    assert not region.converged
    assert region.stop_reason == "max_iter"
    assert region.relative_gap > 1e-3
    assert region.iterations <= 3
    (record,) = _warnings(caplog)
    message = record.getMessage()
    assert "\n" not in message
    assert "not converged" in message
    assert f"{100 * region.relative_gap:.3g} %" in message
    assert "tol 0.1 %" in message
    assert "max_iter = 3" in message
    assert np.all(region.outer.contains(region.inner.vertices, tol=1e-7))


def test_abs_tol_counts_as_converged(paper):
    G = acc.lozenge(0.55, paper.gravity)
    region = robust_polyhedron(paper, G, tol=0.0, abs_tol=0.05)
    assert region.converged and region.stop_reason == "abs_tol"
    assert region.measure_outer - region.measure_inner <= 0.05


@pytest.mark.parametrize("method", ["recursive", "prisms"])
def test_time_limit_stops_cleanly_with_certificates(
    paper, method, rng, caplog
):
    G = acc.lozenge(0.55, paper.gravity)
    limit = 0.3
    with caplog.at_level(logging.WARNING, logger=LOGGER_NAME):
        region = robust_polyhedron(
            paper, G, method=method, tol=0.0, max_iter=10**6, time_limit=limit
        )
    assert region.stop_reason == "time_limit"
    assert not region.converged
    # One step (recursive) or one intersection (prisms) past the limit at
    # most; generous for a loaded machine.
    assert region.time_s < limit + 0.5
    (record,) = _warnings(caplog)
    assert "time_limit = 0.3 s" in record.getMessage()
    assert np.all(region.outer.contains(region.inner.vertices, tol=1e-7))
    assert region.measure_inner <= region.measure_outer
    certify(paper, region, G, rng, n_vertices=4, beyond=1.02)


@pytest.mark.parametrize(
    "value", [0, -1.0, float("nan"), "1", True, [1.0]], ids=repr
)
def test_bad_time_limit_raises(paper, value):
    with pytest.raises(InvalidInputError, match="time_limit") as info:
        robust_polyhedron(paper, acc.static(paper.gravity), time_limit=value)
    assert info.value.field == "time_limit"


def test_progress_bar_on_stderr(paper, capsys):
    G = acc.lozenge(0.55, paper.gravity)
    robust_polyhedron(paper, G, tol=1e-1, progress=True)
    assert "robust_polyhedron" in capsys.readouterr().err
    robust_polyhedron(paper, G, tol=1e-1)
    assert capsys.readouterr().err == ""


def test_prisms_tol_is_the_3d_gap(paper):
    """The per-base tolerance used to leave a 2.8 % 3D gap at tol 1 %."""
    G = acc.lozenge(0.55, paper.gravity)
    region = robust_polyhedron(paper, G, method="prisms", tol=1e-2)
    assert region.converged and region.stop_reason == "tol"
    assert region.relative_gap <= 1e-2
    assert region.tol == 1e-2


@settings(
    max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
@given(st.data())
def test_property_prisms_meet_the_3d_tol(data):
    stance = _random_stance(data)
    G = acc.lozenge(0.5, stance.gravity)
    try:
        region = robust_polyhedron(stance, G, method="prisms", tol=2e-2)
    except (NoEquilibriumError, EmptyRegionError):
        return  # a legitimate outcome for a random stance
    assert region.converged
    assert region.relative_gap <= 2e-2
    assert np.all(region.outer.contains(region.inner.vertices, tol=1e-7))
    rng = np.random.default_rng(2)
    certify(stance, region, G, rng, n_vertices=4, beyond=1.05)


# -- start directions (a region for a nearby stance) -------------------------


def sandwiched(a, b, slack=1e-6):
    """Each pair's inner lies in the other's outer (they bound one set)."""
    for x, y in ((a, b), (b, a)):
        values = x.inner.vertices @ y.outer.A.T
        assert np.all(values <= y.outer.b + slack)


@pytest.mark.parametrize("seed", [3, 8, 13, 21])
def test_start_directions_give_a_certified_region_of_a_moved_stance(seed):
    """Random stance, random contact moved 1-5 cm: same set within tol."""
    rng = np.random.default_rng(seed)
    stance = examples.random_stance(rng, contacts=(3, 5))
    G = acc.lozenge(0.3, stance.gravity)
    before = robust_polyhedron(stance, G, tol=2e-2)
    assert before.directions is not None
    np.testing.assert_allclose(np.linalg.norm(before.directions, axis=1), 1.0)
    index = int(rng.integers(len(stance.contacts)))
    u = rng.normal(size=3)
    moved = stance.with_contact_moved(
        index, rng.uniform(0.01, 0.05) * u / np.linalg.norm(u)
    )
    try:
        scratch = robust_polyhedron(moved, G, tol=2e-2)
    except NoEquilibriumError:
        with pytest.raises(NoEquilibriumError):
            robust_polyhedron(moved, G, tol=2e-2, directions=before.directions)
        return
    warm = robust_polyhedron(moved, G, tol=2e-2, directions=before.directions)
    assert warm.converged and warm.relative_gap <= 2e-2
    sandwiched(warm, scratch)
    ratio = warm.measure_inner / scratch.measure_inner
    assert abs(ratio - 1.0) <= max(warm.relative_gap, scratch.relative_gap)
    certify(moved, warm, G, rng, n_vertices=5)


def test_start_directions_skip_most_of_the_refinement(paper):
    G = acc.lozenge(0.55, paper.gravity)
    before = robust_polyhedron(paper, G, tol=1e-2)
    moved = paper.with_contact_moved(0, [0.01, 0.0, 0.0])
    scratch = robust_polyhedron(moved, G, tol=1e-2)
    warm = robust_polyhedron(moved, G, tol=1e-2, directions=before.directions)
    sandwiched(warm, scratch)
    # Nearly all the work is in the start: few refinement steps remain.
    assert warm.iterations < scratch.iterations / 4
    assert warm.solver_calls >= len(before.directions)


def test_start_directions_of_a_ball_bounded_region(rng):
    """The curved path (Algorithm 1 on the relaxation, cut by the ball)."""
    stance = examples.grasp_stance()
    G = acc.lozenge(0.55, stance.gravity)
    before = robust_polyhedron(stance, G, tol=3e-2)
    moved = stance.with_contact_moved(1, [0.0, 0.01, 0.005])
    scratch = robust_polyhedron(moved, G, tol=3e-2)
    warm = robust_polyhedron(moved, G, tol=3e-2, directions=before.directions)
    assert "ball" in warm.timings and warm.converged
    sandwiched(warm, scratch)
    certify(moved, warm, G, rng, n_vertices=4)


def test_start_directions_that_do_not_bound_get_the_axes(paper):
    G = acc.lozenge(0.55, paper.gravity)
    up = robust_polyhedron(paper, G, tol=2e-2, directions=[[0.0, 0.0, 1.0]])
    half = robust_polyhedron(
        paper, G, tol=2e-2, directions=[[1, 0, 0.2], [0, 1, 0.2], [-1, -1, 0]]
    )
    scratch = robust_polyhedron(paper, G, tol=2e-2)
    for region in (up, half):
        assert region.converged
        sandwiched(region, scratch)


@pytest.mark.parametrize(
    "directions",
    [
        [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
        [[np.nan, 0.0, 1.0]],
        [[1.0, 0.0]],
        np.zeros((0, 3)),
    ],
)
def test_bad_start_directions_raise(paper, directions):
    G = acc.lozenge(0.55, paper.gravity)
    with pytest.raises(InvalidInputError, match="directions"):
        robust_polyhedron(paper, G, directions=directions)


def test_start_directions_are_for_the_recursive_method(paper):
    G = acc.lozenge(0.55, paper.gravity)
    with pytest.raises(InvalidInputError, match="recursive"):
        robust_polyhedron(paper, G, method="prisms", directions=np.eye(3))
    assert robust_polyhedron(paper, G, method="prisms").directions is None
    assert static_polygon(paper).directions is None


def test_bounds_polyhedron_takes_start_directions(paper):
    before = bounds_polyhedron(paper, 0.3, tol=2e-2)
    moved = paper.with_contact_moved(2, [0.0, -0.01, 0.0])
    scratch = bounds_polyhedron(moved, 0.3, tol=2e-2)
    warm = bounds_polyhedron(
        moved, 0.3, tol=2e-2, directions=before.directions
    )
    sandwiched(warm, scratch)


@settings(
    max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
@given(st.data())
def test_property_any_start_directions_give_the_same_set(data):
    """Random stance, random (possibly one-sided, duplicated) directions."""
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    for _ in range(20):  # the first random stance with a robust region
        stance = examples.random_stance(rng, contacts=(3, 5))
        G = acc.lozenge(0.3, stance.gravity)
        try:
            scratch = robust_polyhedron(stance, G, tol=3e-2, max_iter=200)
            break
        except (NoEquilibriumError, EmptyRegionError):
            continue
    else:
        raise AssertionError("no robust region in 20 random stances")
    m = data.draw(st.integers(1, 12))
    rows = [
        [data.draw(st.floats(-1.0, 1.0)) for _ in range(3)] for _ in range(m)
    ]
    rows = [r for r in rows if np.linalg.norm(r) > 1e-3] or [[0, 0, 1]]
    if data.draw(st.booleans()):  # all in one half-space: not bounding
        rows = [[x, y, abs(z) + 0.1] for x, y, z in rows]
    rows += rows[:1]  # a duplicate
    started = robust_polyhedron(
        stance, G, tol=3e-2, max_iter=200, directions=rows
    )
    assert started.converged == scratch.converged
    sandwiched(started, scratch)
