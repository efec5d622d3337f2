"""Property test of the ``robust-region`` command line (issue 11, item 5).

Random stances of 3 to 8 contacts are written as stance JSON files and
run through ``static``, ``robust``, ``test --points`` and ``margin``
in-process (:func:`robust_region.cli.main`). Every output (the region-v1
files, the ``.npy`` mask, the ``--json`` line) is read back and checked
by an independent route that never calls the engine: the equilibrium
SOCP below, written here with clarabel from the Newton-Euler equations,
and convex hulls from scipy. Runs that fail must exit 1 with one line on
stderr and a reason the independent route confirms.

**The independent SOCP.** For a CoM :math:`c` [m] and a gravito-inertial
acceleration :math:`g_k` [m/s^2], forces :math:`\\varphi_i = f_i / W`
in units of the weight :math:`W = m \\|g\\|` (:math:`g` the stance's
gravity) and lengths relative to the contacts' mean :math:`p`, the
*violation* of equilibrium is

.. math::

    v(c, g_k) = \\min_{\\varphi, t \\ge -1} t \\quad \\text{s.t.}\\quad
    \\sum_i \\varphi_i = -\\hat g_k,\\quad
    \\sum_i (r_i - p) \\times \\varphi_i + (c - p) \\times \\hat g_k = 0,

    \\|\\varphi_i - (n_i^T \\varphi_i) n_i\\| \\le \\mu_i n_i^T \\varphi_i
    + t,\\qquad |\\varphi_{ij}| \\le F_{max} / W + t,

with :math:`\\hat g_k = g_k / \\|g\\|`: :math:`c` is in equilibrium under
:math:`g_k` iff :math:`v \\le 0` (:math:`v < 0` strictly inside), and it
is robust to :math:`G` iff :math:`\\max_k v(c, g_k) \\le 0` and :math:`c`
is in the stance's CoM ball. The same SOCP with :math:`c` a variable
(restricted to the CoM ball) decides whether any CoM is in equilibrium.

**Tolerances** (named below): inner vertices must have a violation of at
most ``INSIDE_TOL`` (1e-6 W) and lie in the CoM ball to ``BALL_TOL``
(1e-6 of its radius); points ``BEYOND`` (1e-4 of the region's diameter)
past a facet of the outer ``A x <= b`` must have a violation above
``OUTSIDE_TOL`` (1e-9 W) or lie outside the ball; classified points whose
violation is within ``BAND`` (1e-6 W, about a micrometre for these
metre-sized stances) of 0, or within ``BAND`` m of the ball's sphere, may
go either way, and every other point must agree with the SOCP.
"""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path
from typing import Any

import clarabel
import numpy as np
import pytest
import scipy.sparse
import scipy.spatial
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st
from scipy.spatial.distance import pdist

from robust_region.cli import main

#: Largest violation [W] of a vertex of an inner approximation.
INSIDE_TOL = 1e-6
#: Smallest violation [W] of a point beyond the outer approximation.
OUTSIDE_TOL = 1e-9
#: Slack of the CoM-ball test of inner vertices, relative to the radius.
BALL_TOL = 1e-6
#: How far past an outer facet the probe points are, relative to the
#: diameter of the inner approximation [-].
BEYOND = 1e-4
#: Points this close to the boundary (violation in W, ball distance in m)
#: may be classified either way.
BAND = 1e-6
#: Relative step around a margin: robust below, not robust above [-].
MARGIN_STEP = 1e-4
#: Inner vertices and outer facets checked per region (a seeded sample).
CHECKED = 24

#: Exit code of a failed computation (the CLI's module docstring); a
#: valid stance file never gives the bad-input code 2.
EXIT_FAILURE = 1

#: The engine's errors that a valid stance can legitimately produce.
LEGITIMATE_FAILURES = (
    "NoEquilibriumError",
    "EmptyRegionError",
    "UnboundedRegionError",
    "ForceLimitTooLooseError",
)

#: Unit offsets of the G options (the CLI's help: g + GM d_k).
SHAPES = {
    "--lozenge": np.array(
        [[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0, -1.0, 0]]
    ),
    "--square": np.array(
        [[1.0, 1, 0], [-1.0, 1, 0], [-1.0, -1, 0], [1.0, -1, 0]]
    ),
}


def _settings(max_examples: int) -> settings:
    """Derandomized settings (reproducible in CI) of ``max_examples``.

    The examples share the function-scoped ``tmp_path`` and ``capsys``:
    each works in its own folder and resets the captured output first.
    """
    return settings(
        derandomize=True,
        deadline=None,
        max_examples=max_examples,
        suppress_health_check=[
            HealthCheck.function_scoped_fixture,
            HealthCheck.too_slow,
        ],
    )


# -- the independent equilibrium SOCP -----------------------------------------


def _skew(v: np.ndarray) -> np.ndarray:
    """:math:`[v]_\\times`, so that ``_skew(a) @ b == np.cross(a, b)``."""
    return np.array(
        [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]
    )


class Checker:
    """Equilibrium of a stance document, decided without the engine.

    Args:
        doc: A stance document (the JSON the CLI reads).
    """

    def __init__(self, doc: dict[str, Any]) -> None:
        contacts = doc["contacts"]
        self.r = np.array([c["position"] for c in contacts], dtype=float)
        normals = np.array([c["normal"] for c in contacts], dtype=float)
        self.n = normals / np.linalg.norm(normals, axis=1)[:, None]
        self.mu = np.array([c["friction"] for c in contacts], dtype=float)
        self.gravity = np.array(doc["gravity"], dtype=float)
        self.g_norm = float(np.linalg.norm(self.gravity))
        weight = doc["mass"] * self.g_norm
        limit = doc.get("force_limit")
        self.limit = None if limit is None else limit / weight
        ball = doc.get("com_ball")
        self.center: np.ndarray | None = None
        self.radius = 1.0  # [m], only used with a centre
        if ball is not None:
            self.center = np.array(ball["center"], dtype=float)
            self.radius = float(ball["radius"])
        self.p = self.r.mean(axis=0)

    def ball_excess(self, com: np.ndarray) -> float:
        """Distance [m] of ``com`` outside the CoM ball (< 0 inside)."""
        if self.center is None:
            return -math.inf
        return float(np.linalg.norm(com - self.center)) - self.radius

    def violation(
        self, com: np.ndarray | None, accelerations: np.ndarray
    ) -> float:
        """:math:`\\max_k v(c, g_k)` [W]; ``com=None`` minimizes over c.

        The force sets of the :math:`g_k` are independent, so the
        smallest common :math:`t` is the largest of the :math:`K`
        violations.

        Args:
            com: CoM [m], or None for a CoM variable in the CoM ball.
            accelerations: The :math:`g_k` [m/s^2], shape (K, 3).

        Returns:
            The smallest common violation :math:`t`; ``inf`` when even
            the equality rows cannot be met.
        """
        return self._solve(com, accelerations)[0]

    def deepest(self, accelerations: np.ndarray) -> np.ndarray | None:
        """The CoM [m] of least violation (None if there is none)."""
        t, x = self._solve(None, accelerations)
        return None if x is None or not t < 0 else x[:3]

    def _solve(
        self, com: np.ndarray | None, accelerations: np.ndarray
    ) -> tuple[float, np.ndarray | None]:
        """The violation and the solution (None when infeasible)."""
        n, K = len(self.r), len(accelerations)
        free = com is None
        n_c = 3 if free else 0
        n_vars = n_c + 3 * n * K + 1
        t = n_vars - 1

        def force(k: int, i: int) -> int:
            return n_c + 3 * (n * k + i)

        zero_A, zero_b = [], []
        for k, g in enumerate(accelerations):
            g_hat = g / self.g_norm
            rows = np.zeros((6, n_vars))
            for i in range(n):
                rows[:3, force(k, i) : force(k, i) + 3] = np.eye(3)
                rows[3:, force(k, i) : force(k, i) + 3] = _skew(
                    self.r[i] - self.p
                )
            rhs = np.concatenate([-g_hat, np.zeros(3)])
            if free:  # (c - p) x g = -[g] c + [g] p
                rows[3:, :3] = -_skew(g_hat)
                rhs[3:] = -_skew(g_hat) @ self.p
            else:
                rhs[3:] = -np.cross(com - self.p, g_hat)
            zero_A.append(rows)
            zero_b.append(rhs)
        nonneg_A, nonneg_b = [], []
        lower = np.zeros((1, n_vars))
        lower[0, t] = -1.0  # t >= -1
        nonneg_A.append(lower)
        nonneg_b.append(np.ones(1))
        if self.limit is not None:
            size = 3 * n * K
            for sign in (1.0, -1.0):
                rows = np.zeros((size, n_vars))
                rows[:, n_c : n_c + size] = sign * np.eye(size)
                rows[:, t] = -1.0
                nonneg_A.append(rows)
                nonneg_b.append(np.full(size, self.limit))
        soc_A, soc_b, cones = [], [], []
        if free and self.center is not None:
            rows = np.zeros((4, n_vars))
            rows[1:, :3] = -np.eye(3)
            soc_A.append(rows)
            soc_b.append(np.concatenate([[self.radius], -self.center]))
            cones.append(clarabel.SecondOrderConeT(4))
        for k in range(K):
            for i in range(n):
                rows = np.zeros((4, n_vars))
                j = force(k, i)
                rows[0, j : j + 3] = -self.mu[i] * self.n[i]
                rows[0, t] = -1.0
                rows[1:, j : j + 3] = -(
                    np.eye(3) - np.outer(self.n[i], self.n[i])
                )
                soc_A.append(rows)
                soc_b.append(np.zeros(4))
                cones.append(clarabel.SecondOrderConeT(4))
        A = np.vstack(zero_A + nonneg_A + soc_A)
        b = np.concatenate(zero_b + nonneg_b + soc_b)
        cones = [
            clarabel.ZeroConeT(6 * K),
            clarabel.NonnegativeConeT(sum(len(v) for v in nonneg_b)),
            *cones,
        ]
        q = np.zeros(n_vars)
        q[t] = 1.0
        options = clarabel.DefaultSettings()
        options.verbose = False
        solution = clarabel.DefaultSolver(
            scipy.sparse.csc_matrix((n_vars, n_vars)),
            q,
            scipy.sparse.csc_matrix(A),
            b,
            cones,
            options,
        ).solve()
        status = solution.status
        if status in (
            clarabel.SolverStatus.PrimalInfeasible,
            clarabel.SolverStatus.AlmostPrimalInfeasible,
        ):
            return math.inf, None
        assert status in (
            clarabel.SolverStatus.Solved,
            clarabel.SolverStatus.AlmostSolved,
        ), f"independent SOCP: {status}"
        x = np.array(solution.x)
        return float(x[t]), x

    def contact_rank(self) -> int:
        """Rank of :math:`[I \\cdots I; [r_1]_\\times \\cdots]` (6 unless
        the contacts are collinear)."""
        A1 = np.vstack(
            [
                np.hstack([np.eye(3)] * len(self.r)),
                np.hstack([_skew(r - self.p) for r in self.r]),
            ]
        )
        return int(np.linalg.matrix_rank(A1))


# -- random stances -----------------------------------------------------------


def _unit(theta: float, phi: float) -> list[float]:
    """Unit vector at polar angle ``theta`` from +z, azimuth ``phi``."""
    return [
        math.sin(theta) * math.cos(phi),
        math.sin(theta) * math.sin(phi),
        math.cos(theta),
    ]


@st.composite
def stances(draw: Any, hopeless: bool = False) -> dict[str, Any]:
    """A stance document of 3 to 8 contacts.

    Feet in a 1 m x 1 m x 0.4 m box with normals up to 0.5 rad from the
    vertical, and for the ``"hands"`` class some contacts on walls up to
    1.2 m high (normals up to 1.9 rad: bilateral grasps); frictions in
    [0.2, 1.2]; masses 1 to 200 kg; gravity 1.6 to 25 m/s^2 downwards;
    a CoM ball (most of the time) and a force limit of 0.3 to 5 weights
    per component (half of the time).

    With ``hopeless``, the stance has no equilibrium by construction:
    either every normal points more than ``pi/2 + atan(mu)`` from +z (no
    force of its cone has an upward component) or the force limit is at
    most ``0.1 W / n`` (the n contacts carry at most 0.1 W upwards).
    """
    n = draw(st.integers(3, 8))
    kind = draw(st.sampled_from(["feet", "feet", "hands"]))
    mass = draw(st.floats(1.0, 200.0))
    gravity = [0.0, 0.0, -draw(st.floats(1.6, 25.0))]
    weight = mass * -gravity[2]
    contacts = []
    for i in range(n):
        hand = kind == "hands" and i >= 2 and draw(st.booleans())
        x, y = draw(st.floats(-0.5, 0.5)), draw(st.floats(-0.5, 0.5))
        z = draw(st.floats(0.5, 1.2) if hand else st.floats(0.0, 0.4))
        theta = draw(st.floats(0.0, 1.9 if hand else 0.5))
        phi = draw(st.floats(0.0, 2 * math.pi))
        contacts.append(
            {
                "position": [x, y, z],
                "normal": _unit(theta, phi),
                "friction": draw(st.floats(0.2, 1.2)),
            }
        )
    doc: dict[str, Any] = {
        "mass": mass,
        "gravity": gravity,
        "contacts": contacts,
    }
    if draw(st.integers(0, 5)) > 0:
        centre = np.mean([c["position"] for c in contacts], axis=0)
        doc["com_ball"] = {
            "center": [
                float(centre[0]),
                float(centre[1]),
                float(centre[2]) + draw(st.floats(0.3, 0.9)),
            ],
            "radius": draw(st.floats(0.3, 1.2)),
        }
    if draw(st.booleans()):
        doc["force_limit"] = draw(st.floats(0.3, 5.0)) * weight
    if hopeless:
        # Contacts spread on a circle (never collinear), so that the
        # failure is the missing equilibrium, not a degenerate stance.
        spread = draw(st.floats(0.2, 0.5))
        for i, c in enumerate(contacts):
            angle = 2 * math.pi * i / n
            c["position"][:2] = [
                spread * math.cos(angle),
                spread * math.sin(angle),
            ]
        if draw(st.booleans()):
            for c in contacts:
                c["friction"] = min(c["friction"], 1.0)
                down = draw(st.floats(2.4, math.pi))
                c["normal"] = _unit(down, draw(st.floats(0.0, 2 * math.pi)))
        else:
            doc["force_limit"] = draw(st.floats(0.01, 0.3)) / (3 * n) * weight
    return doc


# -- reading outputs back -----------------------------------------------------


def _strict_json(text: str) -> Any:
    """Decode JSON, refusing NaN and infinities (not JSON)."""

    def refuse(name: str) -> None:
        raise ValueError(f"{name} is not JSON")

    return json.loads(text, parse_constant=refuse)


def _run(capsys: Any, argv: list[str]) -> tuple[int, str, str]:
    """``main(argv)`` with its stdout and stderr."""
    capsys.readouterr()
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _workdir(tmp_path: Path, doc: dict[str, Any]) -> tuple[Path, Path]:
    """A fresh folder of ``tmp_path`` with ``doc`` as ``stance.json``."""
    folder = Path(tempfile.mkdtemp(dir=tmp_path))
    stance = folder / "stance.json"
    stance.write_text(json.dumps(doc, indent=1))
    note(f"stance.json: {json.dumps(doc)}")
    return folder, stance


def _check_failure(
    code: int, err: str, checker: Checker, accelerations: np.ndarray
) -> None:
    """A failed run: exit 1, one error line, and a claim that holds.

    A "degenerate stance" must have a contact matrix of rank < 6; a
    ``NoEquilibriumError`` or a flat region (``EmptyRegionError``) is
    checked by the SOCP with a free CoM: no CoM of the ball is strictly
    inside the region (violation >= -BAND); an unbounded region needs a
    stance without a CoM ball.
    """
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("robust-region: error: "), lines[0]
    assert "Traceback" not in err
    assert code == EXIT_FAILURE, (code, err)
    kind = lines[0].split(": ")[2]
    assert kind in LEGITIMATE_FAILURES, lines[0]
    if "degenerate stance" in lines[0]:
        assert checker.contact_rank() < 6, lines[0]
    elif kind in ("NoEquilibriumError", "EmptyRegionError"):
        # No CoM strictly inside: by continuity of v, a region with an
        # interior has CoMs with v < 0.
        assert checker.violation(None, accelerations) >= -BAND, lines[0]
    if kind in ("UnboundedRegionError", "ForceLimitTooLooseError"):
        assert checker.center is None, lines[0]


def _unit_rows(convex: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """``A x <= b`` of a region-v1 set, with unit rows ``A`` [-], ``b`` [m].

    Raises:
        AssertionError: A zero row.
    """
    A = np.array(convex["A"], dtype=float)
    b = np.array(convex["b"], dtype=float)
    norms = np.linalg.norm(A, axis=1)
    assert np.all(norms > 0), convex["A"]
    return A / norms[:, None], b / norms


def _hull_measure(points: np.ndarray) -> float:
    """Area [m^2] or volume [m^3] of the convex hull of ``points``."""
    return float(scipy.spatial.ConvexHull(points).volume)


def _check_region_file(
    path: Path,
    out: str,
    dimension: int,
    tol: float,
    checker: Checker,
    accelerations: np.ndarray,
    height: float,
) -> dict[str, Any]:
    """Re-check a region-v1 file against the independent SOCP.

    Args:
        path: The file written.
        out: The command's stdout (its summary line).
        dimension: 2 (static polygon) or 3 (polyhedron).
        tol: The ``--tol`` requested [-].
        checker: The stance's independent checker.
        accelerations: The :math:`g_k` of the region [m/s^2].
        height: CoM height [m] at which a polygon's points are tested.

    Returns:
        The decoded document.
    """
    doc = _strict_json(path.read_text())
    assert doc["format"] == "robust_region/region-v1"
    assert doc["dimension"] == dimension
    assert str(path) in out
    # Convergence keys: converged iff the gap (recomputed from the
    # vertices) met tol, abs_tol, or nothing was left to refine.
    inner_v = np.array(doc["inner"]["vertices"], dtype=float)
    outer_v = np.array(doc["outer"]["vertices"], dtype=float)
    m_in, m_out = _hull_measure(inner_v), _hull_measure(outer_v)
    assert doc["measure_inner"] == pytest.approx(m_in, rel=1e-6)
    assert doc["measure_outer"] == pytest.approx(m_out, rel=1e-6)
    assert doc["gap"] == pytest.approx((m_out - m_in) / m_in, abs=1e-6)
    assert doc["tol"] == tol
    assert isinstance(doc["converged"], bool)
    met = doc["gap"] <= tol or m_out - m_in <= doc["abs_tol"]
    if doc["converged"]:
        assert doc["stop_reason"] in ("tol", "abs_tol", "exact"), doc
        assert met or doc["stop_reason"] == "exact", doc
        assert "NOT converged" not in out
    else:
        assert doc["stop_reason"] in ("max_iter", "time_limit"), doc
        assert not met, doc
        assert "NOT converged" in out
    # H- and V-representations agree (1e-7 of the region's size); the
    # inner approximation lies in the outer one.
    diameter = float(pdist(inner_v).max())
    inner_A, inner_b = _unit_rows(doc["inner"])
    outer_A, outer_b = _unit_rows(doc["outer"])
    assert np.all(inner_v @ inner_A.T - inner_b <= 1e-7 * diameter)
    assert np.all(outer_v @ outer_A.T - outer_b <= 1e-7 * diameter)
    assert np.all(inner_v @ outer_A.T - outer_b <= 1e-7 * diameter)

    def com_of(x: np.ndarray) -> np.ndarray:
        return x if dimension == 3 else np.array([x[0], x[1], height])

    # Inner vertices are in (robust) equilibrium.
    rng = np.random.default_rng(0)
    count = min(CHECKED, len(inner_v))
    for v in inner_v[rng.choice(len(inner_v), size=count, replace=False)]:
        com = com_of(v)
        assert checker.ball_excess(com) <= BALL_TOL * checker.radius, v
        assert checker.violation(com, accelerations) <= INSIDE_TOL, v
    # Points just beyond an outer facet are not: the inner vertex
    # furthest along the facet's normal, pushed to BEYOND * diameter past
    # the facet's plane.
    pick = rng.choice(
        len(outer_b), size=min(CHECKED, len(outer_b)), replace=False
    )
    for a, offset in zip(outer_A[pick], outer_b[pick]):
        v = inner_v[np.argmax(inner_v @ a)]
        probe = com_of(v + (offset - a @ v + BEYOND * diameter) * a)
        assert (
            checker.ball_excess(probe) > 0
            or checker.violation(probe, accelerations) > OUTSIDE_TOL
        ), (probe, a, offset)
    return doc


def _lateral(doc: dict[str, Any], ratio: float) -> float:
    """The amplitude :math:`g_m = ` ``ratio`` :math:`\\|g\\|` [m/s^2]."""
    return ratio * float(np.linalg.norm(doc["gravity"]))


def _g_set(gravity: list[float], option: str, gm: float) -> np.ndarray:
    """The vertices :math:`g + g_m d_k` of a G option [m/s^2]."""
    return np.asarray(gravity) + gm * SHAPES[option]


# -- the properties ----------------------------------------------------------


@_settings(40)
@given(doc=stances(), max_iter=st.sampled_from([4, 500]))
def test_static_region_file(tmp_path, capsys, doc, max_iter):
    """``static``: the polygon file re-checked by the independent SOCP.

    A budget of 4 iterations leaves most polygons above ``tol``: the
    file must then say ``converged: false`` (and the summary "NOT
    converged"), with approximations as certified as converged ones.
    """
    folder, stance = _workdir(tmp_path, doc)
    out = folder / "static.json"
    code, stdout, err = _run(
        capsys,
        [
            "static",
            str(stance),
            "--tol",
            "1e-3",
            "--max-iter",
            str(max_iter),
            "--out",
            str(out),
        ],
    )
    checker = Checker(doc)
    g = np.array([doc["gravity"]])
    if code != 0:
        _check_failure(code, err, checker, g)
        assert not out.exists()
        return
    height = doc["com_ball"]["center"][2] if "com_ball" in doc else 0.0
    _check_region_file(out, stdout, 2, 1e-3, checker, g, height)


@_settings(40)
@given(
    doc=stances(),
    option=st.sampled_from(sorted(SHAPES)),
    ratio=st.floats(0.01, 0.15),
    max_iter=st.sampled_from([8, 150]),
)
def test_robust_region_file(tmp_path, capsys, doc, option, ratio, max_iter):
    """``robust``: the polyhedron file re-checked by the independent SOCP.

    G is the lozenge or the square of amplitude ``ratio`` |g|; a budget
    of 8 iterations leaves most polyhedra above ``tol`` (see the static
    case).
    """
    gm = _lateral(doc, ratio)
    folder, stance = _workdir(tmp_path, doc)
    out = folder / "robust.json"
    code, stdout, err = _run(
        capsys,
        [
            "robust",
            str(stance),
            option,
            repr(gm),
            "--tol",
            "0.05",
            "--max-iter",
            str(max_iter),
            "--out",
            str(out),
        ],
    )
    checker = Checker(doc)
    G = _g_set(doc["gravity"], option, gm)
    if code != 0:
        _check_failure(code, err, checker, G)
        assert not out.exists()
        return
    region = _check_region_file(out, stdout, 3, 0.05, checker, G, 0.0)
    assert region["method"] == "recursive"
    written = np.array(region["accelerations"])
    assert written.shape == G.shape
    assert np.allclose(np.sort(written, axis=0), np.sort(G, axis=0))


def _random_points(
    doc: dict[str, Any], seed: int, count: int, near: np.ndarray | None
) -> np.ndarray:
    """``count`` CoMs [m]: half in a cube of 0.6 m around ``near``, half
    in the CoM ball's bounding cube (enlarged by 10 %) or around the
    contacts when there is no ball."""
    rng = np.random.default_rng(seed)
    if "com_ball" in doc:
        centre = np.array(doc["com_ball"]["center"])
        half = 1.1 * doc["com_ball"]["radius"]
    else:
        centre = np.mean([c["position"] for c in doc["contacts"]], axis=0)
        centre = centre + [0.0, 0.0, 0.6]
        half = 0.8
    wide = centre + rng.uniform(-half, half, size=(count, 3))
    if near is not None:
        wide[: count // 2] = near + rng.uniform(-0.3, 0.3, (count // 2, 3))
    return wide


@_settings(30)
@given(
    doc=stances(),
    option=st.sampled_from(sorted(SHAPES)),
    ratio=st.floats(0.01, 0.15),
    seed=st.integers(0, 2**32 - 1),
)
def test_test_mask_file(tmp_path, capsys, doc, option, ratio, seed):
    """``test --points``: each point of the mask agrees with the SOCP."""
    gm = _lateral(doc, ratio)
    folder, stance = _workdir(tmp_path, doc)
    checker = Checker(doc)
    G = _g_set(doc["gravity"], option, gm)
    points = _random_points(doc, seed, 40, checker.deepest(G))
    np.save(folder / "points.npy", points)
    out = folder / "mask"  # written at exactly this path, no ".npy"
    code, stdout, err = _run(
        capsys,
        [
            "test",
            str(stance),
            option,
            repr(gm),
            "--points",
            str(folder / "points.npy"),
            "--out",
            str(out),
        ],
    )
    if code != 0:
        _check_failure(code, err, checker, G)
        assert not out.exists()
        return
    assert str(out) in stdout
    assert not out.with_name("mask.npy").exists()
    mask = np.load(out, allow_pickle=False)
    assert mask.dtype == bool and mask.shape == (len(points),)
    undecided = 0
    for point, robust in zip(points, mask):
        excess = checker.ball_excess(point)
        if excess > BAND:
            assert not robust, point
            continue
        violation = checker.violation(point, G)
        if abs(violation) <= BAND or abs(excess) <= BAND:
            undecided += 1
            continue
        assert robust == (violation < 0 and excess < 0), (point, violation)
    assert undecided <= 2  # a band of 1e-6 is hit by chance, not often


def _com_near(doc: dict[str, Any], offset: list[float]) -> np.ndarray:
    """A CoM [m] near the CoM ball's centre (or above the contacts)."""
    if "com_ball" in doc:
        base = np.array(doc["com_ball"]["center"])
    else:
        base = np.mean([c["position"] for c in doc["contacts"]], axis=0)
        base = base + [0.0, 0.0, 0.5]
    return base + np.asarray(offset)


@_settings(40)
@given(
    doc=stances(),
    option=st.sampled_from(sorted(SHAPES)),
    ratio=st.floats(0.01, 0.15),
    offset=st.lists(st.floats(-0.4, 0.4), min_size=3, max_size=3),
)
def test_margin_json(tmp_path, capsys, doc, option, ratio, offset):
    """``margin --json``: robust just below the margin, not just above.

    The margin :math:`s^*` of a CoM is the largest scale of
    :math:`G(s) = \\{g + s\\, d_k\\}` (the option's shape) for which the
    CoM is robust (:mod:`robust_region.margin`); it is null with a
    status when the CoM is outside the CoM ball or the static region, or
    robust up to the largest scale tested.
    """
    gm = _lateral(doc, ratio)
    _, stance = _workdir(tmp_path, doc)
    com = _com_near(doc, offset)
    code, stdout, err = _run(
        capsys,
        [
            "margin",
            str(stance),
            option,
            repr(gm),
            "--com",
            # Positional notation: argparse takes "-1e-05" for an option
            # (its negative-number pattern has no exponent), see the
            # report of this test.
            *[np.format_float_positional(x) for x in com],
            "--json",
        ],
    )
    checker = Checker(doc)
    nominal = np.array([doc["gravity"]])
    if code != 0:
        _check_failure(code, err, checker, nominal)
        return
    lines = stdout.splitlines()
    assert len(lines) == 1, stdout
    result = _strict_json(lines[0])
    assert result["com"] == com.tolist()
    assert result["max_scale"] == pytest.approx(100.0 * checker.g_norm)
    status, margin = result["status"], result["margin"]
    assert (margin is None) == (status != "ok"), result

    def G(scale: float) -> np.ndarray:
        return _g_set(doc["gravity"], option, scale)

    if status == "outside_com_ball":
        assert checker.ball_excess(com) > 0, result
    elif status == "outside_static_region":  # no equilibrium under g
        assert checker.ball_excess(com) <= BAND, result
        assert checker.violation(com, nominal) >= -BAND, result
    elif status == "above_max_scale":
        below = (1 - MARGIN_STEP) * result["max_scale"]
        assert checker.violation(com, G(below)) <= INSIDE_TOL, result
    else:
        assert status == "ok" and margin >= 0, result
        assert checker.ball_excess(com) <= BAND, result
        below = (1 - MARGIN_STEP) * margin
        above = (1 + MARGIN_STEP) * margin + BAND
        assert checker.violation(com, G(below)) <= INSIDE_TOL, result
        assert checker.violation(com, G(above)) > OUTSIDE_TOL, result
    # The static margin: signed distance [m] to the static polygon (its
    # inner approximation, so only a positive value is a certificate).
    static = result["static_margin"]
    assert static is not None and math.isfinite(static), result
    height = doc["com_ball"]["center"][2] if "com_ball" in doc else 0.0
    projected = np.array([com[0], com[1], height])
    if static > BAND:
        assert checker.ball_excess(projected) <= BAND, result
        assert checker.violation(projected, nominal) <= INSIDE_TOL, result


@_settings(15)
@given(doc=stances(hopeless=True), ratio=st.floats(0.01, 0.15))
def test_no_equilibrium_fails_in_one_line(tmp_path, capsys, doc, ratio):
    """A stance without equilibrium (by construction): ``static``,
    ``robust`` and ``margin`` exit 1 with one line on stderr and write
    nothing, never a traceback; ``test`` may instead classify every point
    as not robust (exit 0)."""
    gm = _lateral(doc, ratio)
    folder, stance = _workdir(tmp_path, doc)
    checker = Checker(doc)
    assert checker.violation(None, np.array([doc["gravity"]])) > OUTSIDE_TOL
    np.save(folder / "points.npy", _random_points(doc, 0, 10, None))
    g_option = ["--lozenge", repr(gm)]
    runs = {
        "static": ["--out", str(folder / "static.json")],
        "robust": [*g_option, "--out", str(folder / "robust.json")],
        "test": [
            *g_option,
            "--points",
            str(folder / "points.npy"),
            "--out",
            str(folder / "mask.npy"),
        ],
        "margin": [*g_option, "--com", "0", "0", "0.5", "--json"],
    }
    for command, extra in runs.items():
        code, stdout, err = _run(capsys, [command, str(stance), *extra])
        if command == "test" and code == 0:
            # Classifying points is not a failure: none is robust.
            mask = np.load(folder / "mask.npy", allow_pickle=False)
            assert mask.dtype == bool and mask.shape == (10,)
            assert not mask.any()
            continue
        G = _g_set(doc["gravity"], "--lozenge", gm)
        _check_failure(code, err, checker, G)
        assert stdout == "", (command, stdout)
    written = {p.name for p in folder.iterdir()}
    assert written - {"mask.npy"} == {"points.npy", "stance.json"}
