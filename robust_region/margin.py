"""Robustness margin of a CoM position (beyond the paper).

For a set of accelerations written :math:`G(s) = \\{g + s\\, d_k\\}` (a
nominal gravity :math:`g`, directions :math:`d_k`, a scale :math:`s \\ge
0` [m/s^2]), the margin of a CoM :math:`c` is the largest :math:`s` for
which :math:`c` is robust to :math:`G(s)`. Both :math:`A_2(g)` and
:math:`T(g)` are linear in :math:`g`, so at fixed :math:`c` the constraints

.. math::

    A_1 f_k + s\\,(A_2(d_k) c - T(d_k)) = T(g) - A_2(g) c,\\quad
    \\|B_i f_{k,i}\\| \\le u_i^T f_{k,i},\\quad |f_{k,ij}| \\le F_{max}

are linear in :math:`(f_1, \\dots, f_K, s)`: the margin is **one** SOCP
(maximize :math:`s`), not a bisection.

Conventions: the margin is :math:`s^* \\ge 0` when :math:`c` is in static
equilibrium (0 on the boundary of the static region), and ``-inf`` when
it is not (outside the static region, or outside the stance's CoM ball):
the problem is then infeasible for every :math:`s \\ge 0`. It is ``inf``
when :math:`s` reaches ``max_scale`` (the CoM is robust to any tested
scale).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from ._validation import as_matrix, as_positive, as_vector
from .accelerations import AccelerationSet, sphere_points
from .equilibrium import (
    gravity_matrix,
    gravity_wrench,
    normalized_contact_matrix,
    stance_units,
)
from .exceptions import InfeasibleError, InvalidInputError
from .socp import (
    MAX_ACCELERATION_RATIO,
    NONNEG,
    ZERO,
    ConicProblem,
    _Rows,
    check_com,
    check_size,
)
from .solver import ConicSolver
from .stance import Stance

#: Default cap of the scale [m/s^2] (in units of :math:`|g|`: 100 g).
MAX_SCALE_G = 100.0


def margin_directions(accelerations: Any, k: int = 18) -> np.ndarray:
    """Unit-scale directions :math:`d_k` of a set of accelerations.

    Args:
        accelerations: An :class:`AccelerationSet` with a centre (its
            ``directions``), or the string ``"ball"`` for ``k`` points on
            the unit sphere, or an explicit (K, 3) array of directions.
        k: Number of points for ``"ball"``.

    Returns:
        Directions, shape (K, 3) [-].
    """
    if isinstance(accelerations, AccelerationSet):
        return accelerations.directions
    if isinstance(accelerations, str):
        if accelerations != "ball":
            raise InvalidInputError(
                "accelerations", accelerations, "expected 'ball'"
            )
        return sphere_points(k)
    return as_matrix("directions", accelerations, 3)


#: Largest supported ``max_scale``, in units of the nominal :math:`\\|g\\|`
#: [-]: scales beyond are not accelerations of a robot.
MAX_SCALE_RANGE = 1e6


def _scale_cap(
    stance: Stance, gravity: np.ndarray, max_scale: float | None
) -> float:
    """The cap :math:`s_{max}` [m/s^2], validated.

    Raises:
        InvalidInputError: ``max_scale`` not finite, not positive, or
            above ``MAX_SCALE_RANGE`` times :math:`\\|g\\|`.
    """
    g_norm = float(np.linalg.norm(gravity))
    if max_scale is None:
        return MAX_SCALE_G * g_norm
    cap = as_positive("max_scale", max_scale)
    if cap > MAX_SCALE_RANGE * g_norm:
        raise InvalidInputError(
            "max_scale",
            max_scale,
            f"must be at most {MAX_SCALE_RANGE:g} |g| = "
            f"{MAX_SCALE_RANGE * g_norm:g} m/s^2 (the supported range)",
        )
    return cap


def build_margin_problem(
    stance: Stance,
    com: npt.ArrayLike,
    directions: npt.ArrayLike,
    *,
    gravity: npt.ArrayLike | None = None,
    max_scale: float | None = None,
) -> ConicProblem:
    """Conic data of the margin SOCP (variables ``[phi_1..phi_K, sigma]``).

    Solved in the units of the stance (:mod:`robust_region.equilibrium`):
    forces :math:`\\varphi = f / (m\\|g_s\\|)`, the CoM
    :math:`\\zeta = (c - p)/\\ell` and the scale
    :math:`\\sigma = s / \\|g_s\\|` (:math:`g_s` the stance's gravity),
    so that the rows read

    .. math::

        \\hat A_1 \\varphi_k + \\sigma \\begin{bmatrix} d_k \\\\
        \\zeta \\times d_k \\end{bmatrix}
        = \\hat T(\\hat g) - \\hat A_2(\\hat g) \\zeta,
        \\qquad 0 \\le \\sigma \\le s_{max} / \\|g_s\\|.

    Args:
        stance: Contacts, mass, force limit (and gravity by default).
        com: CoM position [m].
        directions: :math:`d_k`, shape (K, 3).
        gravity: Nominal :math:`g` [m/s^2]; defaults to the stance's.
        max_scale: Upper bound on :math:`s` [m/s^2]; defaults to
            :math:`100 |g|`.

    Returns:
        The conic problem (cost :math:`-\\sigma`): the margin is
        :math:`s^* = \\|g_s\\| \\sigma^*`.

    Raises:
        InvalidInputError: Malformed or out-of-range CoM, directions,
            gravity or ``max_scale``.
        ProblemTooLargeError: Too many force variables.
    """
    c = check_com(com)
    d = as_matrix("directions", directions, 3)
    g = stance.gravity if gravity is None else as_vector("gravity", gravity, 3)
    units = stance_units(stance)
    cap = _scale_cap(stance, g, max_scale) / units.acceleration
    if not float(np.max(np.abs(d))) <= MAX_ACCELERATION_RATIO:
        raise InvalidInputError(
            "directions",
            d,
            f"entries must be at most {MAX_ACCELERATION_RATIO:g} in "
            "magnitude (the supported range)",
        )
    with np.errstate(over="ignore"):
        ratio = float(np.linalg.norm(g)) / units.acceleration
    if not ratio <= MAX_ACCELERATION_RATIO:
        raise InvalidInputError(
            "gravity",
            g,
            f"|g| must be at most {MAX_ACCELERATION_RATIO:g} times the "
            "stance's gravity (the supported range)",
        )
    n = len(stance.contacts)
    K = d.shape[0]
    check_size(stance, K)
    n_vars = 3 * n * K + 1
    s = n_vars - 1
    rows = _Rows(n_vars)
    A1 = normalized_contact_matrix(stance, units)
    zeta = units.to_length(c)
    g_hat = g / units.acceleration
    rhs = gravity_wrench(1.0, g_hat) - gravity_matrix(1.0, g_hat) @ zeta
    for k, dk in enumerate(d):
        # [d; zeta x d]: the change of the scaled wrench per unit sigma.
        column = gravity_matrix(1.0, dk) @ zeta - gravity_wrench(1.0, dk)
        rows.add(ZERO, [(3 * n * k, A1), (s, column[:, None])], rhs)
    rows.add(NONNEG, [(s, -np.ones((1, 1)))], np.zeros(1))  # s >= 0
    rows.add(NONNEG, [(s, np.ones((1, 1)))], np.array([cap]))  # s <= cap
    if stance.force_limit is not None:
        rows.add_force_limits(stance, 0, K)
    rows.add_friction_cones(stance, 0, K)
    q = np.zeros(n_vars)
    q[s] = -1.0
    return rows.build(q)


def robustness_margin(
    stance: Stance,
    com: npt.ArrayLike,
    accelerations: Any = "ball",
    *,
    k: int = 18,
    gravity: npt.ArrayLike | None = None,
    max_scale: float | None = None,
    **solver_options: Any,
) -> float:
    """Largest scale :math:`s` of :math:`G(s)` for which ``com`` is robust.

    Args:
        stance: Contacts, mass, gravity and safeguards.
        com: CoM position [m].
        accelerations: The shape of G: an :class:`AccelerationSet` built
            around a gravity (lozenge, square, ball: its directions are
            used, so the margin is in the same unit as its ``gm`` or
            ``r``), ``"ball"`` for a ``k``-vertex polytope inscribed in the
            unit ball, or explicit directions (K, 3).
        k: Vertices for ``"ball"``.
        gravity: Nominal gravity [m/s^2]; defaults to the set's centre,
            else the stance's gravity.
        max_scale: Cap on :math:`s` [m/s^2] (default :math:`100 |g|`).
        **solver_options: Clarabel settings.

    Returns:
        :math:`s^*` [m/s^2]; ``-inf`` outside the static region (or the
        CoM ball), ``inf`` at the cap.

    Raises:
        InvalidInputError: Malformed or out-of-range inputs (a CoM beyond
            :data:`~robust_region.contacts.MAX_COORDINATE`, a
            ``max_scale`` above ``MAX_SCALE_RANGE`` :math:`\\|g\\|`).
        SolverError: The solver fails.
    """
    c = check_com(com)
    ball = stance.com_ball
    if ball is not None and np.linalg.norm(c - ball.center) > ball.radius:
        return -math.inf
    directions = margin_directions(accelerations, k)
    if gravity is None and isinstance(accelerations, AccelerationSet):
        gravity = accelerations.center
    problem = build_margin_problem(
        stance, c, directions, gravity=gravity, max_scale=max_scale
    )
    solver = ConicSolver(problem, **solver_options)
    try:
        solution = solver.solve()
    except InfeasibleError:
        return -math.inf
    g_unit = float(np.linalg.norm(stance.gravity))
    value = -solution.objective * g_unit  # s = |g_s| sigma [m/s^2]
    nominal = stance.gravity if gravity is None else np.asarray(gravity)
    limit = _scale_cap(stance, nominal, max_scale)
    if value >= limit * (1 - 1e-7):
        return math.inf
    return max(value, 0.0)


def signed_distance(convex: Any, point: npt.ArrayLike) -> float:
    """Signed distance [m] from ``point`` to the boundary of ``A x <= b``.

    Positive inside (exact: :math:`\\min_i (b_i - a_i^T x)` with unit rows),
    negative outside (then a lower bound of the true distance in absolute
    value). For a 2D set and a 3D point, the point's (x, y) are used (the
    set is a vertical prism).

    Args:
        convex: An object with unit-row ``A`` and ``b`` (a Polygon or a
            Polyhedron).
        point: Point [m].
    """
    A = np.asarray(convex.A)
    p = np.asarray(point, dtype=float)[: A.shape[1]]
    return float(np.min(np.asarray(convex.b) - A @ p))


def static_margin(
    stance: Stance, com: npt.ArrayLike, *, tol: float = 1e-4
) -> float:
    """Signed distance [m] from the CoM to the static polygon's boundary.

    The classical static stability margin: positive when the CoM's ground
    projection is inside the static polygon (distance to the boundary of
    its inner approximation computed to a relative area gap ``tol``).

    Args:
        stance: The stance.
        com: CoM position [m].
        tol: Relative area gap of the polygon [-].
    """
    from .region import static_polygon

    c = as_vector("com", com, 3)
    region = static_polygon(stance, tol=tol)
    return signed_distance(region.inner, c)
