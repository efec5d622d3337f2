"""Equilibrium tests at a fixed CoM (eq. 33, stacked over G).

These are the independent certificates of the regions: a support point
of a recursive projection is checked by a separate problem with the CoM
fixed, and the naive point test of section VII solves one such problem per
point.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from ._validation import as_vector
from .exceptions import InfeasibleError
from .socp import build_feasibility_problem
from .solver import ConicSolver
from .stance import Stance

#: Default acceptance threshold on the friction slack [-] (units of the
#: weight m|g|): solutions of interior-point solvers on the boundary reach
#: about -1e-9.
SLACK_TOL = 1e-7

#: Default tolerance on the CoM ball [m].
BALL_TOL = 1e-7


def _accelerations(accelerations: Any) -> np.ndarray | None:
    if accelerations is None:
        return None
    return np.asarray(
        getattr(accelerations, "accelerations", accelerations), dtype=float
    )


def equilibrium_slack(
    stance: Stance,
    com: npt.ArrayLike,
    accelerations: Any = None,
    **solver_options: Any,
) -> float:
    """Largest friction slack :math:`t^*` of the robust equilibrium at ``com``.

    .. math::

        t^* = \\max t \\;\\text{s.t.}\\; \\forall k\\; \\exists f_k:\\;
        A_1 f_k + A_2(g_k) c = T(g_k),\\;
        \\|B_i f_{k,i}\\| + m\\|g\\| t \\le u_i^T f_{k,i},\\;
        |f_{k,ij}| \\le F_{max},\\; t \\le 1.

    Args:
        stance: The stance (its CoM ball is ignored here).
        com: CoM position [m].
        accelerations: (K, 3) vectors :math:`g_k` [m/s^2] or an
            :class:`~robust_region.accelerations.AccelerationSet`; defaults
            to the stance's gravity.
        **solver_options: Clarabel settings.

    Returns:
        :math:`t^*` in units of the weight (>= 0 iff in equilibrium), or
        ``-inf`` when the equalities and force limits are incompatible.

    Raises:
        InvalidInputError: A CoM or accelerations out of the supported
            range (:func:`~robust_region.socp.build_feasibility_problem`).
        SolverError: The solver fails (any status but ``Solved``, an
            accepted ``AlmostSolved`` or an infeasibility certificate).
    """
    problem = build_feasibility_problem(
        stance, com, _accelerations(accelerations)
    )
    solver = ConicSolver(problem.conic, **solver_options)
    try:
        solution = solver.solve()
    except InfeasibleError:
        return -np.inf
    return -solution.objective


def is_in_equilibrium(
    stance: Stance,
    com: npt.ArrayLike,
    accelerations: Any = None,
    *,
    tol: float = SLACK_TOL,
    ball_tol: float = BALL_TOL,
    **solver_options: Any,
) -> bool:
    """Whether ``com`` is in (robust) static equilibrium.

    The CoM ball of the stance is part of the test: a CoM outside it is
    rejected whatever the forces.

    Args:
        stance: The stance.
        com: CoM position [m].
        accelerations: Vectors :math:`g_k` [m/s^2] (default: gravity).
        tol: Accept slacks :math:`t^* \\ge -tol` [-].
        ball_tol: Accept CoMs this far outside the CoM ball [m] (the
            accuracy of interior-point solutions on the ball's boundary).
        **solver_options: Clarabel settings.

    Raises:
        InvalidInputError: Malformed or out-of-range inputs (a CoM
            outside the ball is simply rejected).
        SolverError: The solver fails.
    """
    c = as_vector("com", com, 3)
    if not stance.in_com_ball(c, ball_tol)[0]:
        return False
    slack = equilibrium_slack(stance, c, accelerations, **solver_options)
    return bool(slack >= -tol)
