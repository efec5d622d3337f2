"""Numerics of the equilibrium SOCPs: units, huge and tiny numbers, limits.

The SOCPs are solved in units of the stance (forces over the weight m|g|,
lengths about the contacts' centre in units of their size), so regions
must not depend on the mass, the force limit's magnitude beyond what it
bounds, or where the stance is. Each property is checked against an
independent route: an exact scaling relation, the unlimited problem, or
a polygon known in closed form (four coplanar contacts on flat ground:
the static polygon is their convex hull, whatever the friction).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.spatial
from hypothesis import given, settings
from hypothesis import strategies as st

import robust_region.solver as solver_module
from robust_region import accelerations as acc
from robust_region.contacts import MAX_COORDINATE, MAX_FRICTION, Contact
from robust_region.equilibrium import contact_rank, stance_units
from robust_region.examples import grasp_stance, paper_stance
from robust_region.exceptions import (
    ForceLimitTooLooseError,
    InfeasibleError,
    InvalidInputError,
    NoEquilibriumError,
    ProblemTooLargeError,
    SolverError,
    UnboundedRegionError,
)
from robust_region.feasibility import equilibrium_slack, is_in_equilibrium
from robust_region.margin import MAX_SCALE_RANGE, robustness_margin
from robust_region.region import robust_polyhedron, static_polygon
from robust_region.socp import (
    FORCE_LIMIT_RANGE,
    MAX_FORCE_VARIABLES,
    build_feasibility_problem,
    build_support_problem,
)
from robust_region.solver import ConicSolver, SupportOracle, make_settings
from robust_region.stance import MAX_CONTACTS, ComBall, Stance

GRAVITY = np.array([0.0, 0.0, -9.81])

#: Corners of the reference quadrilateral (unit size) [-].
QUAD = np.array([[1.0, 0.6], [-0.8, 0.9], [-1.0, -0.7], [0.7, -1.0]])


def flat_quad(
    center: tuple[float, float] = (0.0, 0.0),
    size: float = 0.3,
    mass: float = 60.0,
    force_limit: float | None = None,
    friction: float = 0.5,
    height: float = 0.0,
) -> tuple[Stance, np.ndarray]:
    """Four coplanar contacts on flat ground and their corners (x, y)."""
    corners = QUAD * size + np.asarray(center, dtype=float)
    positions = np.column_stack([corners, np.full(4, height)])
    stance = Stance.from_arrays(
        mass,
        GRAVITY,
        positions,
        np.tile([0.0, 0.0, 1.0], (4, 1)),
        friction,
        force_limit=force_limit,
    )
    return stance, corners


def assert_is_hull(region, corners: np.ndarray, size: float) -> None:
    """The polygon region is the convex hull of ``corners``.

    Checked on vertices and planes, not areas: the inner vertices lie in
    the hull, the hull's corners lie in the outer polygon and are inner
    vertices (to 1e-6 of the stance's size).
    """
    hull = scipy.spatial.ConvexHull(corners)
    inner = np.asarray(region.inner.vertices)
    excess = inner @ hull.equations[:, :2].T + hull.equations[:, 2]
    assert excess.max() <= 1e-6 * size
    assert np.all(region.outer.contains(corners, tol=1e-6 * size))
    gaps = np.linalg.norm(corners[:, None, :] - inner[None], axis=2)
    assert gaps.min(axis=1).max() <= 1e-6 * size


def same_polygon(a, b, scale: float = 1.0, tol: float = 1e-6) -> None:
    """The inner polygons of two regions coincide to ``tol * scale`` [m]."""
    va, vb = np.asarray(a.inner.vertices), np.asarray(b.inner.vertices)
    assert np.all(b.outer.contains(va, tol=tol * scale))
    assert np.all(a.outer.contains(vb, tol=tol * scale))
    assert a.measure_inner == pytest.approx(b.measure_inner, rel=1e-3)


# -- force limits and masses --------------------------------------------------


@pytest.mark.parametrize(
    "force_limit",
    [None, 1.0, 10.0, 1e6, 1e14, 1e20, 1e30, 1e300],
    ids=lambda v: f"limit={v}",
)
@pytest.mark.parametrize("mass", [1e-3, 1.0, 60.0, 1e6])
def test_flat_quad_is_hull_for_every_mass_and_limit(mass, force_limit):
    """Four coplanar contacts: the static polygon is their convex hull.

    A vertex of the hull needs one contact carrying the whole weight, so
    every limit >= m|g| (in N: 1e14 N ... 1e300 N are all far above)
    gives the hull; small numbers are limits in units of the weight.
    """
    weight = mass * 9.81
    limit = None
    if force_limit is not None:
        limit = force_limit * weight if force_limit <= 1e6 else force_limit
    stance, corners = flat_quad(mass=mass, force_limit=limit)
    region = static_polygon(stance, tol=1e-4)
    assert_is_hull(region, corners, 0.3)


def test_small_force_limit_has_no_equilibrium():
    """|f_ij| <= 1e-3 m|g| cannot carry the weight: no region, no CoM."""
    paper = paper_stance()
    tiny = paper.replace(force_limit=1e-3 * paper.weight)
    with pytest.raises(NoEquilibriumError, match="no static equilibrium"):
        static_polygon(tiny)
    assert equilibrium_slack(tiny, [0.0, 0.0, 0.0]) == -math.inf
    assert not is_in_equilibrium(tiny, [0.0, 0.0, 0.0])


@pytest.mark.parametrize("force_limit", [1e14, 1e20, 1e30, 1e300])
def test_huge_force_limit_is_no_limit(force_limit):
    """The issue's reproducers: 1e14 N raised SolverError, 1e20 N and more
    escaped clarabel's "Data updates are not allowed when presolver is
    active". They now give the unlimited region (the same SOCPs)."""
    paper = paper_stance()
    unlimited = static_polygon(paper.replace(force_limit=None))
    region = static_polygon(paper.replace(force_limit=force_limit))
    same_polygon(region, unlimited)
    assert region.measure_inner == pytest.approx(unlimited.measure_inner)


def test_huge_force_limit_robust_polyhedron_is_no_limit():
    """Same for the robust polyhedron of the paper's stance (eq. 19)."""
    paper = paper_stance()
    G = acc.lozenge(0.55, paper.gravity)
    unlimited = robust_polyhedron(paper.replace(force_limit=None), G)
    region = robust_polyhedron(paper.replace(force_limit=1e30), G)
    assert region.measure_inner == pytest.approx(unlimited.measure_inner)
    assert region.measure_outer == pytest.approx(unlimited.measure_outer)


@pytest.mark.parametrize("mass", [1e-20, 1e-3, 1.0, 1e6, 1e20])
def test_mass_and_limit_scaled_together_leave_the_region(mass):
    """Equilibrium is homogeneous in (m, f): scaling the mass and the force
    limit by the same factor leaves the region unchanged (exactly)."""
    paper = paper_stance()
    ratio = paper.force_limit / paper.weight
    scaled = paper.replace(mass=mass, force_limit=ratio * mass * 9.81)
    G = acc.lozenge(0.55, paper.gravity)
    same_polygon(static_polygon(scaled), static_polygon(paper))
    a = robust_polyhedron(scaled, G, tol=0.05)
    b = robust_polyhedron(paper, G, tol=0.05)
    assert a.measure_inner == pytest.approx(b.measure_inner, rel=1e-6)


def test_binding_limit_scales_with_the_mass():
    """A limit of 0.4 m|g| shrinks the paper's polygon; the same ratio at
    other masses gives the same smaller polygon, and the fixed-CoM test
    (an independent SOCP) agrees on its vertices."""
    paper = paper_stance()
    reference = static_polygon(paper.replace(force_limit=0.4 * paper.weight))
    assert reference.measure_inner < 0.5 * static_polygon(paper).measure_inner
    for mass in (1e-3, 1e6):
        stance = paper.replace(mass=mass, force_limit=0.4 * mass * 9.81)
        region = static_polygon(stance)
        same_polygon(region, reference)
        inside = 0.999 * np.asarray(region.inner.vertices)
        centroid = np.asarray(region.inner.vertices).mean(axis=0)
        for v in inside + 0.001 * centroid:
            assert is_in_equilibrium(stance, [v[0], v[1], 0.0])


@settings(max_examples=25, derandomize=True, deadline=None)
@given(
    log_mass=st.floats(-3.0, 6.0),
    log_size=st.floats(-2.0, 2.0),
    cx=st.floats(-1e3, 1e3),
    cy=st.floats(-1e3, 1e3),
    friction=st.floats(0.05, 2.0),
    limit=st.one_of(
        st.none(),
        st.floats(1.0, 1e6).map(lambda r: ("ratio", r)),
        st.floats(14.0, 300.0).map(lambda e: ("newtons", 10.0**e)),
    ),
)
def test_flat_quad_hull_property(log_mass, log_size, cx, cy, friction, limit):
    """Random masses 1e-3...1e6 kg, sizes 1 cm...100 m, positions up to
    1 km, frictions and force limits (1 ... 1e6 m|g|, 1e14 ... 1e300 N):
    the static polygon is the hull of the four contacts."""
    mass, size = 10.0**log_mass, 10.0**log_size
    force_limit = None
    if limit is not None:
        kind, value = limit
        force_limit = value * mass * 9.81 if kind == "ratio" else value
    stance, corners = flat_quad(
        (cx, cy), size, mass, force_limit, friction, height=0.1 * size
    )
    assert_is_hull(static_polygon(stance, tol=1e-4), corners, size)


# -- deferred force limits ----------------------------------------------------


def test_deferred_limit_gives_the_constrained_region(monkeypatch):
    """A non-binding limit checked after the solve (instead of imposed)
    gives the region of the imposed limit: the deferral is exact."""
    paper = paper_stance().replace(force_limit=2.0 * paper_stance().weight)
    imposed = static_polygon(paper)
    monkeypatch.setattr("robust_region.socp.FORCE_LIMIT_RANGE", 1.0)
    problem = build_support_problem(paper, height=0.0)
    assert problem.conic.deferred is not None
    deferred = static_polygon(paper)
    same_polygon(deferred, imposed)


def test_deferred_limit_violation_is_reported(monkeypatch):
    """A binding limit that is only checked raises instead of giving the
    (larger) unlimited region."""
    paper = paper_stance()
    monkeypatch.setattr("robust_region.socp.FORCE_LIMIT_RANGE", 0.1)
    with pytest.raises(SolverError, match="ForceLimitOutOfRange") as info:
        static_polygon(paper.replace(force_limit=0.4 * paper.weight))
    assert info.value.status == "ForceLimitOutOfRange"
    assert "smaller force limit" in str(info.value)


def test_huge_limit_on_a_bilateral_stance_says_so():
    """Without a CoM ball a squeeze grasp is bounded only by its force
    limit: a limit out of range is reported as such, not as a missing
    safeguard, and a limit in range still bounds the region."""
    grasp = grasp_stance().replace(com_ball=None)
    with pytest.raises(UnboundedRegionError, match="add a CoM bounding"):
        static_polygon(grasp.replace(force_limit=None), height=0.8)
    huge = grasp.replace(force_limit=1e30)
    with pytest.raises(ForceLimitTooLooseError) as info:
        static_polygon(huge, height=0.8)
    assert info.value.force_limit == 1e30
    assert "bounded only by the force limit 1e+30 N" in str(info.value)
    assert f"{FORCE_LIMIT_RANGE:g} times the weight" in str(info.value)
    bounded = static_polygon(grasp.replace(force_limit=10 * grasp.weight))
    assert np.isfinite(bounded.measure_inner) and bounded.measure_inner > 0


# -- positions and sizes ------------------------------------------------------


@pytest.mark.parametrize("shift", [1e3, 1e5, 9e5])
def test_far_stance_is_translated_region(shift):
    """A stance 1e5 m away used to be "collinear" (rank 4); moments about
    the contacts' centre make the region translation invariant."""
    paper = paper_stance()
    offset = np.array([shift, -shift, shift])
    far = Stance(
        paper.mass,
        paper.gravity,
        [
            Contact(c.position + offset, c.normal, c.friction)
            for c in paper.contacts
        ],
        ComBall(paper.com_ball.center + offset, paper.com_ball.radius),
        paper.force_limit,
    )
    assert contact_rank(far) == 6
    G = acc.lozenge(0.55, paper.gravity)
    a = robust_polyhedron(far, G, tol=0.05)
    b = robust_polyhedron(paper, G, tol=0.05)
    assert a.measure_inner == pytest.approx(b.measure_inner, rel=1e-4)
    va = np.asarray(a.inner.vertices) - offset
    assert np.all(b.outer.contains(va, tol=1e-6))


@pytest.mark.parametrize("size", [1e-3, 1e3])
def test_scaled_stance_is_scaled_region(size):
    """Lengths in units of the stance's size: a 1 mm or 1 km copy of the
    paper's stance gives the scaled polyhedron."""
    paper = paper_stance()
    scaled = Stance(
        paper.mass,
        paper.gravity,
        [
            Contact(size * c.position, c.normal, c.friction)
            for c in paper.contacts
        ],
        ComBall(size * paper.com_ball.center, size * paper.com_ball.radius),
        paper.force_limit,
    )
    G = acc.lozenge(0.55, paper.gravity)
    a = robust_polyhedron(scaled, G, tol=0.05)
    b = robust_polyhedron(paper, G, tol=0.05)
    assert a.measure_inner == pytest.approx(size**3 * b.measure_inner, 1e-6)


def test_units_of_ordinary_stances_are_si():
    """A stance of metres near the origin is solved in SI lengths (p = 0,
    l = 1 m): its SOCPs, iterations and results are those of eq. (19)."""
    units = stance_units(paper_stance())
    assert units.length == 1.0 and not units.origin.any()
    assert units.weight == paper_stance().weight


# -- clarabel failures --------------------------------------------------------


class _FakeSolution:
    def __init__(self, status, x, obj_val=0.0):
        self.status = status
        self.x = x
        self.obj_val = obj_val
        self.iterations = 3
        self.solve_time = 1e-4


def _fake_solver(monkeypatch, *, init=None, update=None, solve=None):
    """Replace clarabel.DefaultSolver in the solver module."""
    real = solver_module.clarabel.DefaultSolver

    class Fake:
        def __init__(self, P, q, A, b, cones, settings):
            if init is not None:
                raise init
            self.inner = real(P, q, A, b, cones, settings)
            self.n = A.shape[1]

        def update(self, **data):
            if update is not None:
                raise update
            self.inner.update(**data)

        def solve(self):
            if callable(solve):
                return solve(self.n)
            if solve is not None:
                raise solve
            return self.inner.solve()

    monkeypatch.setattr(solver_module.clarabel, "DefaultSolver", Fake)


@pytest.mark.parametrize(
    "where, error, status",
    [
        ("init", Exception("bad cone"), "SetupFailed"),
        (
            "update",
            Exception("Data updates are not allowed when presolver is active"),
            "UpdateFailed",
        ),
        ("solve", Exception("panicked at index out of bounds"), "Panic"),
        ("solve", BaseException("PanicException"), "Panic"),
    ],
)
def test_clarabel_exceptions_are_wrapped(monkeypatch, where, error, status):
    """Every call into clarabel that raises surfaces as our SolverError,
    through the public API, with clarabel's message."""
    _fake_solver(monkeypatch, **{where: error})
    with pytest.raises(SolverError) as info:
        static_polygon(paper_stance())
    assert info.value.status == status
    assert str(error) in str(info.value)
    assert info.value.__cause__ is error


def test_keyboard_interrupt_is_not_wrapped(monkeypatch):
    """Ctrl-C inside a solve stays a KeyboardInterrupt."""
    _fake_solver(monkeypatch, solve=KeyboardInterrupt())
    with pytest.raises(KeyboardInterrupt):
        static_polygon(paper_stance())


_S = solver_module.clarabel.SolverStatus


@pytest.mark.parametrize(
    "status, error, text",
    [
        (_S.MaxIterations, SolverError, "MaxIterations"),
        (_S.MaxTime, SolverError, "MaxTime"),
        (_S.NumericalError, SolverError, "NumericalError"),
        (_S.InsufficientProgress, SolverError, "InsufficientProgress"),
        (_S.CallbackTerminated, SolverError, "CallbackTerminated"),
        (_S.Unsolved, SolverError, "Unsolved"),
        (_S.PrimalInfeasible, InfeasibleError, "PrimalInfeasible"),
        (_S.AlmostPrimalInfeasible, InfeasibleError, "PrimalInfeasible"),
        (_S.DualInfeasible, UnboundedRegionError, "unbounded"),
        (_S.AlmostDualInfeasible, UnboundedRegionError, "unbounded"),
        (_S.AlmostSolved, SolverError, "primal violation"),
    ],
)
def test_every_status_is_checked(monkeypatch, status, error, text):
    """Each clarabel status maps to one of our errors (AlmostSolved only
    passes our residual check, which a zero vector fails here)."""
    _fake_solver(monkeypatch, solve=lambda n: _FakeSolution(status, [0.0] * n))
    problem = build_feasibility_problem(paper_stance(), [0.0, 0.0, 0.0])
    with pytest.raises(error, match=text):
        ConicSolver(problem.conic).solve()


def test_non_finite_solution_is_rejected(monkeypatch):
    """A Solved status with a NaN objective is not accepted."""
    _fake_solver(
        monkeypatch,
        solve=lambda n: _FakeSolution(_S.Solved, [math.nan] * n, math.nan),
    )
    problem = build_support_problem(paper_stance(), height=0.0)
    with pytest.raises(SolverError, match="non-finite solution"):
        SupportOracle(problem)(np.array([1.0, 0.0]))


def test_bad_settings_are_solver_errors():
    """Unknown options and values clarabel refuses name the option."""
    with pytest.raises(SolverError, match="unknown option nope"):
        make_settings(nope=1)
    with pytest.raises(SolverError, match="max_iter='many'") as info:
        make_settings(max_iter="many")
    assert info.value.status == "InvalidSettings"
    assert make_settings().presolve_enable is False
    problem = build_feasibility_problem(paper_stance(), [0.0, 0.0, 0.0])
    with pytest.raises(SolverError, match="max_iter=-1") as info:
        ConicSolver(problem.conic, max_iter=-1)
    assert info.value.status == "InvalidSettings"


# -- input bounds -------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, field, reason",
    [
        (dict(mass=math.nan), "mass", "finite"),
        (dict(mass=math.inf), "mass", "finite"),
        (dict(mass=0.0), "mass", "must be > 0"),
        (dict(mass=1e308, gravity=(0, 0, -100.0)), "mass", "range of dou"),
        (dict(mass=5e-324), "mass", "outside the range of doubles"),
        (dict(gravity=(1e300, 1e300, -1e300)), "gravity", "range of dou"),
        (dict(force_limit=math.inf), "force_limit", "omit it (None)"),
        (dict(force_limit=math.nan), "force_limit", "finite"),
        (dict(force_limit=-1.0), "force_limit", "must be > 0"),
    ],
)
def test_absurd_stance_numbers_are_named(kwargs, field, reason):
    """Masses, gravities and limits outside the doubles' range are named
    input errors before any solve."""
    base = dict(
        mass=60.0,
        gravity=GRAVITY,
        contacts=[Contact((0, 0, 0), (0, 0, 1), 0.5)],
    )
    base.update(kwargs)
    with pytest.raises(InvalidInputError) as info:
        Stance(**base)
    assert info.value.field == field
    assert reason in str(info.value)


def test_huge_coordinates_are_out_of_range_not_collinear():
    """Coordinates of 1e300 are reported as out of the supported range
    (they were reported as "all contacts collinear")."""
    positions = np.array([[0, 0, 0], [1e300, 0, 0], [0, 1e300, 0.0]])
    with pytest.raises(InvalidInputError) as info:
        Stance.from_arrays(
            60.0, GRAVITY, positions, np.tile([0, 0, 1.0], (3, 1)), 0.5
        )
    assert info.value.field == "contacts[1].position"
    assert "out of the supported range |x| <= 1e+06 m" in str(info.value)
    Contact((MAX_COORDINATE, 0, 0), (0, 0, 1), 0.5)  # the bound itself


@pytest.mark.parametrize(
    "make, field, reason",
    [
        (lambda: ComBall((0, 0, 2e6), 1.0), "com_ball.center", "supported"),
        (lambda: ComBall((0, 0, 0), 1e30), "com_ball.radius", "omit the"),
        (
            lambda: Contact((0, 0, 0), (0, 0, 1), 10 * MAX_FRICTION),
            "contact.friction",
            "at most 1e+06",
        ),
    ],
)
def test_out_of_range_geometry_is_named(make, field, reason):
    """Balls and frictions beyond the supported range are named."""
    with pytest.raises(InvalidInputError) as info:
        make()
    assert info.value.field == field
    assert reason in str(info.value)


def test_huge_normal_is_normalized():
    """A normal of 1e300 components is a direction, not an overflow."""
    c = Contact((0, 0, 0), (1e300, 1e300, 0.0), 0.5)
    np.testing.assert_allclose(c.normal, [2**-0.5, 2**-0.5, 0.0])


def test_out_of_range_queries_are_named():
    """CoMs, heights, accelerations and scales out of range are named."""
    paper = paper_stance().replace(com_ball=None)
    with pytest.raises(InvalidInputError, match="com: coordinates are out"):
        equilibrium_slack(paper, [1e300, 0.0, 0.0])
    with pytest.raises(InvalidInputError, match="com: coordinates are out"):
        robustness_margin(paper, [0.0, 0.0, 1e7])
    with pytest.raises(InvalidInputError, match="height: must be finite"):
        build_support_problem(paper, height=1e300)
    with pytest.raises(InvalidInputError, match="times the stance's gravity"):
        build_support_problem(paper, [[0.0, 0.0, -1e300]])
    limit = MAX_SCALE_RANGE * 9.81
    with pytest.raises(InvalidInputError, match="max_scale: must be at most"):
        robustness_margin(paper, [0.0, 0.0, 0.0], max_scale=10 * limit)
    with pytest.raises(InvalidInputError, match="max_scale: must be finite"):
        robustness_margin(paper, [0.0, 0.0, 0.0], max_scale=math.inf)


def test_margin_is_independent_of_the_mass():
    """The margin [m/s^2] is solved as a ratio of |g|: it does not change
    with the mass when the limit scales with it."""
    paper = paper_stance()
    G = acc.lozenge(1.0, paper.gravity)
    com = [0.02, -0.01, 0.1]
    reference = robustness_margin(paper, com, G)
    for mass in (1e-3, 1e6):
        stance = paper.replace(mass=mass, force_limit=mass * 9.81)
        assert robustness_margin(stance, com, G) == pytest.approx(
            reference, rel=1e-6
        )


# -- bounded work -------------------------------------------------------------


def test_too_many_ball_vertices():
    """ball(r, 5000) is refused before any work, saying how to proceed."""
    with pytest.raises(ProblemTooLargeError) as info:
        acc.ball(0.5, 5000)
    assert isinstance(info.value, InvalidInputError)  # CLI exit code 2
    assert info.value.field == "k" and info.value.limit == 1000
    assert "fewer vertices" in str(info.value)
    assert len(acc.ball(0.5, acc.MAX_ACCELERATIONS)) == acc.MAX_ACCELERATIONS


def test_too_many_explicit_accelerations():
    """An explicit G is bounded the same way."""
    vectors = np.tile(GRAVITY, (acc.MAX_ACCELERATIONS + 1, 1))
    with pytest.raises(ProblemTooLargeError, match="1001 accelerations"):
        acc.explicit(vectors)


def test_too_many_contacts():
    """More than MAX_CONTACTS contacts are refused when the stance is
    built, with the advice to keep the corners of contact surfaces."""
    n = MAX_CONTACTS + 1
    positions = np.column_stack([np.arange(n) * 1e-3, np.zeros((n, 2))])
    with pytest.raises(ProblemTooLargeError) as info:
        Stance.from_arrays(
            60.0, GRAVITY, positions, np.tile([0, 0, 1.0], (n, 1)), 0.5
        )
    assert info.value.field == "contacts" and info.value.value == n
    assert "keep only the corners" in str(info.value)


def test_too_many_force_variables():
    """Contacts x accelerations is bounded per SOCP (MAX_FORCE_VARIABLES):
    2,000 contacts are fine for the static polygon, not with 4 vertices."""
    n = 2000
    rng = np.random.default_rng(3)
    positions = np.column_stack([rng.uniform(-0.2, 0.2, (n, 2)), np.zeros(n)])
    stance = Stance.from_arrays(
        60.0, GRAVITY, positions, np.tile([0, 0, 1.0], (n, 1)), 0.5
    )
    assert 3 * n <= MAX_FORCE_VARIABLES < 4 * 3 * n
    build_support_problem(stance, height=0.0)
    G = acc.lozenge(0.5, GRAVITY)
    with pytest.raises(ProblemTooLargeError) as info:
        build_support_problem(stance, G.accelerations)
    assert "2000 contacts x 4 accelerations" in str(info.value)
    assert info.value.limit == MAX_FORCE_VARIABLES


def test_polygon_area_far_from_the_origin():
    """A 1 cm square 1e5 m away keeps its area and centroid exactly."""
    from robust_region.polygon import Polygon

    square = np.array([[0, 0], [0.01, 0], [0.01, 0.01], [0, 0.01]])
    far = Polygon.from_vertices(square + 1e5)
    assert far.area == pytest.approx(1e-4, rel=1e-9)
    np.testing.assert_allclose(far.centroid, 1e5 + 0.005, rtol=0, atol=1e-9)
