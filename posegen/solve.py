"""Solve a :class:`~posegen.problem.PostureProblem` with IPOPT.

The solver (``casadi.nlpsol`` with exact Hessians, MUMPS) is created once
per problem and option set and cached, so repeated solves of one problem
only pay for IPOPT. Every solve checks ``stats()["success"]`` and
``return_status`` and the constraint violations at the returned point; a
failure raises :class:`~posegen.exceptions.PostureSolveError`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import casadi as ca
import numpy as np
import numpy.typing as npt

from .exceptions import PostureSolveError
from .problem import PostureProblem

logger = logging.getLogger(__name__)

#: Statuses accepted as a solution.
ACCEPTED_STATUSES: frozenset[str] = frozenset({"Solve_Succeeded"})

#: Largest constraint violation accepted at the returned point (scaled
#: NLP units: [m], [-] or fractions of the weight / effort).
DEFAULT_FEASIBILITY_TOL: float = 1e-7

#: IPOPT defaults used here (overridable per call).
DEFAULT_IPOPT_OPTIONS: Mapping[str, Any] = {
    "print_level": 0,
    "sb": "yes",
    "tol": 1e-8,
    "constr_viol_tol": 1e-9,
    "max_iter": 500,
    "linear_solver": "mumps",
}


@dataclass(frozen=True)
class PostureSolution:
    """A posture returned by IPOPT.

    Attributes:
        problem: The problem solved.
        x: Decision vector (nx,), read-only.
        q: Configuration (nq,), Pinocchio order, read-only.
        forces: Nominal contact forces (n_points, 3) [N], world frame,
            applied by the environment on the robot, read-only.
        force_sets: Direct-mode force sets (K, n_points, 3) [N].
        com: CoM (3,) [m].
        cost: Final cost.
        status: IPOPT ``return_status``.
        iterations: IPOPT iterations.
        time_s: Wall time of the solve [s] (solver creation excluded).
        violations: Largest violation of each constraint group.
    """

    problem: PostureProblem
    x: np.ndarray
    q: np.ndarray
    forces: np.ndarray
    force_sets: np.ndarray
    com: np.ndarray
    cost: float
    status: str
    iterations: int
    time_s: float
    violations: Mapping[str, float]


def _solver(problem: PostureProblem, options: dict[str, Any]) -> ca.Function:
    """Create (or reuse) the ``nlpsol`` of a problem."""
    key = "solver" + repr(sorted(options.items()))
    solver = problem._functions.get(key)
    if solver is None:
        nlp = {"x": problem.x, "f": problem.cost, "g": problem.constraints}
        solver = ca.nlpsol(
            "posture",
            "ipopt",
            nlp,
            {"ipopt": options, "print_time": False, "error_on_fail": False},
        )
        problem._functions[key] = solver
    return solver


def worst_group(violations: Mapping[str, float], tol: float) -> str | None:
    """Group with the largest violation above ``tol`` (None if none)."""
    name, value = max(violations.items(), key=lambda item: item[1])
    return name if value > tol else None


def solve_posture(
    problem: PostureProblem,
    q0: npt.ArrayLike | None = None,
    *,
    feasibility_tol: float = DEFAULT_FEASIBILITY_TOL,
    max_collision_rounds: int = 4,
    **ipopt_options: Any,
) -> PostureSolution:
    """Solve the posture NLP.

    Args:
        problem: From :func:`~posegen.problem.build_posture_problem`.
        q0: Warm-start configuration (nq,); default the problem's
            (shifted) reference posture.
        feasibility_tol: Largest accepted constraint violation at the
            returned point, in the NLP's scaled units.
        max_collision_rounds: Rounds of the collision active set: after a
            solve, candidate capsule pairs closer than the margin (or
            than twice the margin) at the solution are added to the NLP,
            which is solved again from the solution.
        **ipopt_options: IPOPT options (e.g. ``max_iter=100``), over
            :data:`DEFAULT_IPOPT_OPTIONS`.

    Returns:
        The posture.

    Raises:
        PostureSolveError: If IPOPT does not report success, or the
            returned point violates a constraint group by more than
            ``feasibility_tol``.
    """
    options = {**DEFAULT_IPOPT_OPTIONS, **ipopt_options}
    elapsed = 0.0
    iterations = 0
    current = problem._functions.get("extended", problem)
    for _ in range(max_collision_rounds):
        solution = _solve_once(current, q0, options, feasibility_tol)
        elapsed += solution.time_s
        iterations += solution.iterations
        q0 = solution.q
        distances = current.candidate_distances(solution.q)
        close = [
            pair
            for pair, d in zip(current.collision_candidates, distances)
            if d < 2.0 * current.collision_margin + 1e-3
        ]
        violated = distances < current.collision_margin - feasibility_tol
        extended = current.with_collision_pairs(close)
        if not violated.any():
            break
        if extended is current:
            raise PostureSolveError(
                solution.status,
                iterations,
                "collision",
                dict(solution.violations),
            )
        logger.debug("collision active set: %d pairs added", len(close))
        current = extended
    else:
        violations = dict(solution.violations)
        violations["collision"] = float(
            np.max(current.collision_margin - distances, initial=0.0)
        )
        raise PostureSolveError(
            "Collision_Active_Set_Not_Converged",
            iterations,
            "collision",
            violations,
        )
    if current is not problem:
        # Keep the enlarged problem for later solves of the same scenario.
        problem._functions["extended"] = current
    return replace(
        solution, problem=current, time_s=elapsed, iterations=iterations
    )


def _solve_once(
    problem: PostureProblem,
    q0: npt.ArrayLike | None,
    options: dict[str, Any],
    feasibility_tol: float,
) -> PostureSolution:
    """One IPOPT solve, checked (see :func:`solve_posture`)."""
    solver = _solver(problem, options)
    x0 = problem.initial_guess(q0)
    start = time.perf_counter()
    result = solver(
        x0=x0,
        lbx=problem.lbx,
        ubx=problem.ubx,
        lbg=problem.lbg,
        ubg=problem.ubg,
    )
    elapsed = time.perf_counter() - start
    stats = solver.stats()
    status = str(stats.get("return_status", "unknown"))
    iterations = int(stats.get("iter_count", -1))
    x = np.asarray(result["x"], dtype=float).reshape(-1)
    violations = problem.violations(x)
    worst = worst_group(violations, feasibility_tol)
    if not stats.get("success", False) or status not in ACCEPTED_STATUSES:
        logger.warning(
            "posture solve failed: %s after %d iterations", status, iterations
        )
        raise PostureSolveError(
            status, iterations, worst_group(violations, 0.0), violations
        )
    if worst is not None:
        raise PostureSolveError(status, iterations, worst, violations)
    q, forces, force_sets = problem.unpack(x)
    for array in (x, q, forces, force_sets):
        array.setflags(write=False)
    logger.debug(
        "posture solved: %d iterations, %.1f ms", iterations, 1e3 * elapsed
    )
    return PostureSolution(
        problem=problem,
        x=x,
        q=q,
        forces=forces,
        force_sets=force_sets,
        com=problem.com(q),
        cost=float(result["f"]),
        status=status,
        iterations=iterations,
        time_s=elapsed,
        violations=violations,
    )
