"""2D static polygon: analytic cases, cddlib cross-check, certificates."""

import logging

import cdd
import numpy as np
import pytest

from robust_region import accelerations as acc
from robust_region.contacts import Contact
from robust_region.equilibrium import (
    contact_matrix,
    gravity_matrix,
    gravity_wrench,
)
from robust_region.exceptions import (
    EmptyRegionError,
    InvalidInputError,
    NoEquilibriumError,
    UnboundedRegionError,
)
from robust_region.feasibility import equilibrium_slack, is_in_equilibrium
from robust_region.polygon import Polygon
from robust_region.region import robust_polygon, static_polygon
from robust_region.stance import Stance


def pyramid_polygon(stance, mu_scale, limit):
    """Exact CoM polygon of a stance with 4-sided friction pyramids (cddlib).

    Variables x = [cx, cy, f (3n)]; pyramid |t_j.f| <= mu_scale * mu n.f.
    """
    n = len(stance.contacts)
    A1 = contact_matrix(stance)
    scale = stance.weight  # forces in units of the weight
    A2 = gravity_matrix(stance.mass, stance.gravity)[:, :2] / scale
    T = gravity_wrench(stance.mass, stance.gravity) / scale
    limit = limit / scale
    eq = np.hstack([A2, A1])  # eq x = T
    rows_ineq = []  # G x <= h
    for i, c in enumerate(stance.contacts):
        t = c.tangent_basis()
        for tj in t.T:
            for s in (1, -1):
                row = np.zeros(2 + 3 * n)
                row[2 + 3 * i : 5 + 3 * i] = (
                    s * tj - mu_scale * c.friction * c.normal
                )
                rows_ineq.append((row, 0.0))
    for j in range(3 * n):
        for s in (1, -1):
            row = np.zeros(2 + 3 * n)
            row[2 + j] = s
            rows_ineq.append((row, limit))
    G = np.array([r for r, _ in rows_ineq])
    h = np.array([v for _, v in rows_ineq])
    # cdd rows [b | -A] for A x <= b; equalities as linearity rows.
    mat = np.vstack(
        [np.hstack([T[:, None], -eq]), np.hstack([h[:, None], -G])]
    )
    m = cdd.matrix_from_array(mat, rep_type=cdd.RepType.INEQUALITY)
    m.lin_set = frozenset(range(6))
    poly = cdd.polyhedron_from_matrix(m, row_order=cdd.RowOrderType.MIN_INDEX)
    gens = np.array(cdd.copy_generators(poly).array)
    assert np.all(gens[:, 0] == 1), "unbounded pyramid projection"
    return Polygon.from_vertices(gens[:, 1:3])


def test_flat_contacts_give_convex_hull(rng):
    pts = np.column_stack([rng.uniform(-0.3, 0.3, (7, 2)), np.zeros(7)])
    stance = Stance.from_arrays(50, (0, 0, -9.81), pts, [(0, 0, 1)] * 7, 1.0)
    region = static_polygon(stance, tol=1e-6)
    hull = Polygon.from_vertices(pts[:, :2])
    assert region.measure_inner == pytest.approx(hull.area, rel=1e-6)
    assert region.measure_outer == pytest.approx(hull.area, rel=1e-5)
    # Every hull vertex is found (up to solver accuracy).
    for v in hull.vertices:
        d = np.min(np.linalg.norm(region.inner.vertices - v, axis=1))
        assert d < 1e-6


def test_cone_between_inscribed_and_circumscribed_pyramids(paper):
    region = static_polygon(paper, tol=1e-4)
    limit = paper.force_limit
    inscribed = pyramid_polygon(paper, 1 / np.sqrt(2), limit)
    circumscribed = pyramid_polygon(paper, 1.0, limit)
    assert np.all(region.outer.contains(inscribed.vertices, tol=1e-6))
    assert np.all(circumscribed.contains(region.inner.vertices, tol=1e-6))
    assert inscribed.area < region.measure_inner < circumscribed.area


def test_paper_area(paper):
    """The authors' code gives 0.29078 m^2 for the same precision."""
    region = static_polygon(paper, tol=1e-3)
    assert region.relative_gap <= 1e-3
    assert region.measure_inner <= 0.29078 * (1 + 1e-3)
    assert region.measure_outer >= 0.29078 * (1 - 1e-3)


def test_inner_vertices_certified_and_outside_rejected(paper):
    region = static_polygon(paper, tol=1e-3)
    h = region.height
    for v in region.inner.vertices:
        assert is_in_equilibrium(paper, [v[0], v[1], h])
    centre = region.inner.centroid
    for v in region.outer.vertices:
        beyond = centre + 1.005 * (v - centre)
        assert not is_in_equilibrium(paper, [beyond[0], beyond[1], h])


def test_gap_shrinks_with_iterations(paper):
    gaps = [
        static_polygon(paper, tol=0.0, max_iter=k).relative_gap
        for k in (5, 10, 20, 40)
    ]
    assert all(a > b for a, b in zip(gaps, gaps[1:]))


def test_bilateral_without_safeguards_raises():
    # Two pairs of opposite walls: squeezing gives unbounded friction.
    contacts = []
    for x in (0.2, -0.2):
        contacts.append(Contact((x, 0.3, 1.0), (0, -1, 0), 0.8))
        contacts.append(Contact((x, -0.3, 1.0), (0, 1, 0), 0.8))
    stance = Stance(40.0, (0, 0, -9.81), contacts)
    with pytest.raises(UnboundedRegionError) as info:
        static_polygon(stance)
    assert "com_ball" in str(info.value) and "force_limit" in str(info.value)
    # With a safeguard it is bounded.
    region = static_polygon(stance.replace(force_limit=400.0))
    assert region.measure_inner > 0


def test_collinear_contacts_raise():
    stance = Stance.from_arrays(
        10,
        (0, 0, -9.81),
        [(0, 0, 0), (1, 0, 0), (2, 0, 0)],
        [(0, 0, 1)] * 3,
        0.5,
    )
    with pytest.raises(EmptyRegionError, match="rank 5"):
        static_polygon(stance)


def test_no_equilibrium_raises():
    # A single ceiling-like contact set pushing down: no static equilibrium.
    stance = Stance.from_arrays(
        10,
        (0, 0, -9.81),
        [(0, 0, 0), (1, 0, 0), (0, 1, 0)],
        [(0, 0, -1)] * 3,
        0.3,
    )
    with pytest.raises(NoEquilibriumError, match="no static equilibrium"):
        static_polygon(stance)


def test_slack_sign(paper):
    assert equilibrium_slack(paper, [0.0, 0.0, 0.0]) > 0
    assert equilibrium_slack(paper, [2.0, 0.0, 0.0]) < 0


# -- results say whether they met the request ---------------------------------

LOGGER_NAME = "robust_region.region"


def _warnings(caplog):
    return [
        r
        for r in caplog.records
        if r.name == LOGGER_NAME and r.levelno >= logging.WARNING
    ]


def test_converged_polygon_says_so(paper, caplog):
    with caplog.at_level(logging.WARNING, logger=LOGGER_NAME):
        region = static_polygon(paper, tol=1e-3, max_iter=None)  # default
    assert region.converged and region.stop_reason == "tol"
    assert region.tol == 1e-3 and region.relative_gap <= 1e-3
    assert not _warnings(caplog)


@pytest.mark.parametrize("robust", [False, True])
def test_tiny_max_iter_is_not_converged_and_warns_once(paper, robust, caplog):
    with caplog.at_level(logging.WARNING, logger=LOGGER_NAME):
        if robust:
            G = acc.lozenge(0.55, paper.gravity)
            region = robust_polygon(paper, G, 0.1, tol=1e-4, max_iter=4)
            name = "robust_polygon"
        else:
            region = static_polygon(paper, tol=1e-4, max_iter=4)
            name = "static_polygon"
    assert not region.converged and region.stop_reason == "max_iter"
    assert region.iterations == 4
    (record,) = _warnings(caplog)
    message = record.getMessage()
    assert message.startswith(f"{name}: not converged")
    assert f"{100 * region.relative_gap:.3g} %" in message
    assert "tol 0.01 %" in message and "max_iter = 4" in message
    assert np.all(region.outer.contains(region.inner.vertices, tol=1e-9))


def test_time_limit_stops_cleanly_with_certificates(paper):
    limit = 0.2
    region = static_polygon(paper, tol=0.0, max_iter=10**9, time_limit=limit)
    assert region.stop_reason == "time_limit" and not region.converged
    assert region.time_s < limit + 0.5
    assert np.all(region.outer.contains(region.inner.vertices, tol=1e-9))
    h = region.height
    for v in region.inner.vertices[:: max(1, len(region.inner.vertices) // 5)]:
        assert is_in_equilibrium(paper, [v[0], v[1], h])


def test_bad_time_limit_raises(paper):
    with pytest.raises(InvalidInputError, match="time_limit"):
        static_polygon(paper, time_limit=-1.0)
