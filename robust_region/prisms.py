"""Robust polyhedron as an intersection of oblique prisms (section V-B).

For one acceleration :math:`g_k`, the CoM set in equilibrium is invariant
by translation along :math:`g_k` (only :math:`g_k \\times c` enters eq. 2):
it is an infinite prism of axis :math:`\\rho_k = g_k / g_{kz}` (eq. 30)
over a base polygon in the plane :math:`c_z = 0` (eq. 28), computed by
the 2D recursive projection. With the oblique projection
:math:`\\psi_k(c) = (c_x - \\rho_{kx} c_z,\\; c_y - \\rho_{ky} c_z)` (eq. 34),
a base :math:`a^T c_2 \\le b` becomes the 3D half-space

.. math::

    [a_x,\\; a_y,\\; -a^T \\rho_{k,xy}]\\, c \\le b,

and P is the intersection of the K prisms.

Safeguards (section II-B):

* the **force limit** applies to each force set separately, so it is part
  of each base problem and the intersection is exact;
* the **CoM ball** is not a prism. Each base is computed for the ball's
  part of its prism (the oblique projection of
  :math:`\\{c \\in \\text{ball}: \\text{equilibrium under } g_k\\}`), which
  keeps the base bounded for bilateral stances and does not change
  :math:`\\text{prism}_k \\cap \\text{ball}`; the intersection is then cut
  by a polytope inscribed in the ball for the inner approximation and by
  one circumscribing it for the outer approximation.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.spatial

from .accelerations import AccelerationSet, sphere_points
from .exceptions import UnboundedRegionError
from .polyhedron import polyhedron_from_halfspaces
from .projection2d import RecursiveProjection2D
from .socp import build_support_problem
from .solver import SupportOracle, fast_solver_options
from .stance import Stance

#: Points of the polytopes inscribed in / circumscribing the CoM ball.
BALL_POINTS = 162


def _ball_halfspaces(
    center: np.ndarray, radius: float, *, outer: bool, points: int
) -> tuple[np.ndarray, np.ndarray]:
    """H-rep of a polytope inscribed in (or circumscribing) a ball."""
    d = sphere_points(points)
    if outer:  # tangent planes at the points: contains the ball
        return d, d @ center + radius
    hull = scipy.spatial.ConvexHull(center + radius * d)
    normals = hull.equations[:, :3]
    return normals, -hull.equations[:, 3]


def prism_halfspaces(
    A: np.ndarray, b: np.ndarray, axis: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """3D half-spaces of the prism of axis ``axis`` over ``A c2 <= b``.

    Args:
        A: Base normals, shape (m, 2).
        b: Base offsets, shape (m,) [m].
        axis: :math:`\\rho = (\\rho_x, \\rho_y, 1)`.

    Returns:
        ``(A3, b)`` with ``A3 = [A, -A rho_xy]``.
    """
    return np.column_stack([A, -A @ axis[:2]]), b


def prism_intersection(
    stance: Stance,
    accelerations: AccelerationSet,
    *,
    tol: float,
    max_iter: int,
    solver_options: Mapping[str, Any],
    ball_points: int = BALL_POINTS,
) -> dict[str, Any]:
    """Inner/outer polyhedra of P by intersecting the K prisms.

    Args:
        stance: Contacts, mass and safeguards.
        accelerations: The set G (every :math:`g_{kz} \\ne 0`).
        tol: Relative area gap of each base polygon [-].
        max_iter: Iterations per base polygon.
        solver_options: Clarabel settings.
        ball_points: Vertices of the ball polytopes.

    Returns:
        A dict with ``inner``, ``outer`` (Polyhedra), ``bases`` (list of
        ``(inner, outer)`` polygons), ``axes``, ``iterations``,
        ``solver_calls`` and ``timings``.

    Raises:
        InvalidInputError: A horizontal :math:`g_k`.
        UnboundedRegionError: No CoM ball and all prism axes parallel.
    """
    axes = accelerations.prism_axes()
    spread = np.linalg.matrix_rank(axes[:, :2] - axes[0, :2], tol=1e-9)
    if stance.com_ball is None and spread == 0:
        raise UnboundedRegionError(None)
    inner_rows, outer_rows = [], []
    bases = []
    iterations = calls = 0
    socp_time = 0.0
    start = time.perf_counter()
    for g, axis in zip(accelerations.accelerations, axes):
        problem = build_support_problem(stance, g[None, :], prism_axis=axis)
        oracle = SupportOracle(problem, **fast_solver_options(solver_options))
        engine = RecursiveProjection2D(oracle)
        engine.run(tol=tol, max_iter=max_iter)
        inner, outer = engine.inner(), engine.outer()
        bases.append((inner, outer))
        inner_rows.append(prism_halfspaces(inner.A, inner.b, axis))
        outer_rows.append(prism_halfspaces(outer.A, outer.b, axis))
        iterations += engine.iterations
        calls += oracle.calls
        socp_time += oracle.time
    geometry_start = time.perf_counter()
    if stance.com_ball is not None:
        ball = stance.com_ball
        inner_rows.append(
            _ball_halfspaces(
                ball.center, ball.radius, outer=False, points=ball_points
            )
        )
        outer_rows.append(
            _ball_halfspaces(
                ball.center, ball.radius, outer=True, points=ball_points
            )
        )
    result: dict[str, Any] = {}
    stacked = {
        name: (
            np.vstack([r[0] for r in rows]),
            np.concatenate([r[1] for r in rows]),
        )
        for name, rows in (("inner", inner_rows), ("outer", outer_rows))
    }
    result["inner"] = polyhedron_from_halfspaces(*stacked["inner"])
    # The inner polytope's centroid is strictly inside the outer one (which
    # contains it): no second Chebyshev LP.
    result["outer"] = polyhedron_from_halfspaces(
        *stacked["outer"], interior_point=result["inner"].centroid
    )
    end = time.perf_counter()
    result.update(
        bases=bases,
        axes=axes,
        iterations=iterations,
        solver_calls=calls,
        timings={
            "socp": socp_time,
            "polygons": geometry_start - start - socp_time,
            "intersection": end - geometry_start,
        },
    )
    return result
