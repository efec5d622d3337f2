"""Solve a :class:`~posegen.problem.PostureProblem` with IPOPT.

The solver (``casadi.nlpsol`` with exact Hessians, MUMPS) is created once
per problem and option set and cached, so repeated solves of one problem
only pay for IPOPT.

A result is judged by its verified residuals, not by IPOPT's status
string alone: IPOPT sometimes ends with ``Solved_To_Acceptable_Level``,
``Error_In_Step_Computation`` or ``Restoration_Failed`` at a point whose
constraint violations are about 1e-12. Every returned point is checked
(constraint rows, then every capsule pair numerically, then the real
meshes, see :func:`solve_posture`); a posture is accepted when all hold,
and :attr:`PostureSolution.accepted_by` says whether by the status or by
the residuals. A failure raises
:class:`~posegen.exceptions.PostureSolveError` naming every violated
group, its largest violation and where, and (``diagnose=True``) the
groups an elastic re-solve had to relax.
"""

from __future__ import annotations

import ctypes
import logging
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import numpy.typing as npt

from .exceptions import InvalidInputError, PostureSolveError
from .problem import PostureProblem

logger = logging.getLogger(__name__)

#: Statuses that mean IPOPT found a local optimum.
ACCEPTED_STATUSES: frozenset[str] = frozenset({"Solve_Succeeded"})

#: Statuses whose returned point is accepted when its residuals verify
#: (IPOPT ended at a feasible point without certifying optimality).
RESIDUAL_STATUSES: frozenset[str] = frozenset(
    {
        "Solved_To_Acceptable_Level",
        "Error_In_Step_Computation",
        "Restoration_Failed",
        "Maximum_Iterations_Exceeded",
        "Search_Direction_Becomes_Too_Small",
        "Feasible_Point_Found",
    }
)

#: IPOPT options of the elastic problem, which starts far from
#: feasibility: IPOPT's own initial point and barrier.
FAR_START_OPTIONS: Mapping[str, Any] = {
    "warm_start_init_point": "no",
    "mu_init": 0.1,
    "mu_strategy": "monotone",
}

#: Largest constraint violation of a round's start (scaled NLP units)
#: beyond which the round uses :data:`FAR_START_OPTIONS`: a posture that
#: ended with a finger 0.3 inside a hip link (romeo_foot_hand_033 of the
#: witness suite, its pair added by the active set) took 455 iterations
#: (10.7 s) with the small warm barrier, 63 (1.6 s, solver creation
#: included) with IPOPT's own start.
FAR_START_VIOLATION: float = 0.05

#: Contact error of the start posture [m] beyond which a phase-one solve
#: (no collision or environment rows) provides the start.
DEFAULT_PHASE_ONE_THRESHOLD: float = 0.05

#: Weight [-] of :math:`\|q - q^{ref}\|^2` in the orienting start
#: (:func:`orienting_start`): small, so that the contacts come first.
ORIENTING_REGULARIZATION: float = 1e-3

#: IPOPT options of the orienting start: a small kinematic problem
#: started far from its optimum (IPOPT's own barrier and pushes).
ORIENTING_OPTIONS: Mapping[str, Any] = {
    "print_level": 0,
    "sb": "yes",
    "tol": 1e-8,
    "max_iter": 300,
    "linear_solver": "mumps",
}

#: Largest mesh (convex hull) penetration accepted [m], self and
#: environment.
DEFAULT_PENETRATION_TOL: float = 0.005

#: Largest constraint violation accepted at the returned point (scaled
#: NLP units: [m], [-] or fractions of the weight / effort).
DEFAULT_FEASIBILITY_TOL: float = 1e-7

#: IPOPT defaults used here (overridable per call). The start point is
#: taken as given (``warm_start_init_point``, bound pushes of 1e-6) with
#: a small initial barrier and IPOPT's adaptive barrier update: the
#: reference posture or a previous posture is close to the solution, and
#: one solver then serves cold and warm (primal-dual) starts. Measured on
#: the four talos examples (static and robust, 2 cores): 7-45 iterations
#: (14-42 with the monotone barrier, 28-75 with IPOPT's defaults:
#: mu_init 0.1, pushes 1e-2); warm re-solves after a 5 cm hand move, 6-12
#: iterations (15-19 monotone). MUMPS orders the KKT matrix by AMD
#: (``mumps_pivot_order`` 0; its default, 7, chooses by itself): the same
#: iterates, about 25 % less IPOPT time per iteration on these NLPs
#: (witness suite, same run: IPOPT time summed 14.9 -> 11.6 s static and
#: 14.0 -> 10.6 s robust, iterations equal in 104 of 105 scenarios; warm
#: talos re-solves 94 -> 69 ms; METIS, PORD and QAMD were no faster).
#: Iterative refinement of the linear solves only when the residual
#: test asks for it (``min_refinement_steps`` 0; IPOPT's default is one
#: step always): another 12-14 % (suite, same run: 10.2 -> 9.0 s static,
#: 9.9 -> 8.5 s robust, 1373 -> 1380 and 1234 -> 1236 iterations, all
#: verified).
DEFAULT_IPOPT_OPTIONS: Mapping[str, Any] = {
    "print_level": 0,
    "sb": "yes",
    "tol": 1e-8,
    "constr_viol_tol": 1e-9,
    "max_iter": 500,
    "linear_solver": "mumps",
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-6,
    "warm_start_mult_bound_push": 1e-6,
    "mu_init": 1e-4,
    "mu_strategy": "adaptive",
    "mumps_pivot_order": 0,
    "min_refinement_steps": 0,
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
        violations: Largest violation of each constraint group (the
            residual of each block, NLP units).
        accepted_by: ``"status"`` (IPOPT reported success) or
            ``"residuals"`` (IPOPT ended with another status at a point
            whose residuals all verify: feasible, optimality not
            certified).
        lam_g: Constraint multipliers (for a dual warm start).
        lam_x: Bound multipliers.
        build_time_s: Wall time of composing the problem [s] (solver
            creation, when it happened in this call, is in
            ``setup_time_s``).
        setup_time_s: Wall time of creating IPOPT solvers in this call
            [s] (0 when they were cached).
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
    accepted_by: str = "status"
    lam_g: np.ndarray | None = None
    lam_x: np.ndarray | None = None
    build_time_s: float = 0.0
    setup_time_s: float = 0.0

    @property
    def cost_terms(self) -> dict[str, float]:
        """Value of each cost block at the solution."""
        return self.problem.cost_breakdown(self.x)

    def active_constraints(self, tol: float = 1e-6) -> list[tuple[str, str]]:
        """``(group, label)`` of the rows and bounds active here."""
        return self.problem.active_constraints(self.x, tol)


#: Time spent creating IPOPT solvers [s], summed (see
#: :attr:`PostureSolution.setup_time_s`).
_SETUP_CLOCK: list[float] = [0.0]

#: Threads of the OpenBLAS that CasADi's IPOPT plugin (its MUMPS) uses.
#: Its default, one per core, spins threads on the small dense fronts of
#: these NLPs. A warm talos step (``with_parameters`` and a warm solve,
#: the hand moved by up to 5 cm; 2 cores, one process, alternating the
#: setting): with 2 threads 301 ms wall and 527 ms CPU, with 1 thread
#: 303 ms and 317 ms; with the other core busy, 422 ms against 298 ms.
#: Applied when IPOPT is first loaded, unless ``OPENBLAS_NUM_THREADS`` or
#: ``OMP_NUM_THREADS`` is set, which is then left to OpenBLAS; None
#: leaves the default.
IPOPT_BLAS_THREADS: int | None = 1

#: Library files of CasADi's bundled OpenBLAS, by platform.
_CASADI_OPENBLAS = (
    "libcasadi-tp-openblas.so.0",
    "libcasadi-tp-openblas.0.dylib",
    "libcasadi-tp-openblas.dll",
)

_BLAS_LIMITED: list[bool] = [False]


def _limit_ipopt_blas_threads() -> None:
    """Apply :data:`IPOPT_BLAS_THREADS` to CasADi's OpenBLAS, once.

    Called after an ``nlpsol`` is created, so that the IPOPT plugin, and
    the OpenBLAS it links, are loaded. A missing library or symbol (a
    CasADi built otherwise) is logged and skipped.
    """
    if _BLAS_LIMITED[0]:
        return
    _BLAS_LIMITED[0] = True
    threads = IPOPT_BLAS_THREADS
    if threads is None or any(
        os.environ.get(name)
        for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
    ):
        return
    directory = Path(ca.__file__).parent
    for name in _CASADI_OPENBLAS:
        path = directory / name
        if not path.exists():
            continue
        try:
            library = ctypes.CDLL(str(path))
            library.openblas_set_num_threads(int(threads))
        except (OSError, AttributeError) as exn:
            logger.debug("CasADi's OpenBLAS threads not set: %s", exn)
            return
        logger.debug("CasADi's OpenBLAS (%s): %d thread(s)", name, threads)
        return
    logger.debug("CasADi's OpenBLAS not found in %s", directory)


def _derivatives(
    nlp: dict[str, ca.SX], blocks: Sequence[tuple[int, int]]
) -> dict[str, ca.Function]:
    r"""The constraint Jacobian and Lagrangian Hessian functions of an NLP.

    The Jacobian is assembled from the Jacobians of row blocks (each
    block's own small expression graph): for talos's robust problem,
    0.2 s instead of 0.45 s for CasADi's Jacobian of all the rows at
    once, which colours and sweeps the whole graph. The Hessian
    :math:`\nabla^2_x (\sigma f + \lambda^T g)` (upper triangle) is
    CasADi's. Given to ``nlpsol`` as its ``jac_g`` and ``hess_lag``, they
    replace the ones it would generate; the NLP and the iterates are the
    same (tested).

    Args:
        nlp: ``x``, ``p``, ``f``, ``g`` (SX).
        blocks: ``(start, stop)`` row slices covering ``g`` in order.

    Returns:
        The ``nlpsol`` options ``jac_g`` and ``hess_lag``.
    """
    x, p, f, g = nlp["x"], nlp["p"], nlp["f"], nlp["g"]
    jacobian = ca.vertcat(
        *(ca.jacobian(g[a:b], x) for a, b in blocks if b > a)
    )
    sigma = ca.SX.sym("lam_f")
    lam = ca.SX.sym("lam_g", g.numel())
    hessian = ca.triu(ca.hessian(sigma * f + ca.dot(lam, g), x)[0])
    return {
        "jac_g": ca.Function(
            "nlp_jac_g", [x, p], [g, jacobian], ["x", "p"], ["g", "jac_g_x"]
        ),
        "hess_lag": ca.Function(
            "nlp_hess_l",
            [x, p, sigma, lam],
            [hessian],
            ["x", "p", "lam_f", "lam_g"],
            ["hess_gamma_x_x"],
        ),
    }


def _contiguous(blocks: Sequence[tuple[int, int]], rows: int) -> bool:
    """Whether row slices cover ``range(rows)`` in order, without gaps."""
    stop = 0
    for a, b in blocks:
        if a != stop or b < a:
            return False
        stop = b
    return stop == rows


def _ipopt(
    name: str,
    nlp: dict[str, ca.SX],
    options: Mapping[str, Any],
    blocks: Sequence[tuple[int, int]] | None = None,
) -> ca.Function:
    """An IPOPT ``nlpsol`` (exact Hessian) that reports, never raises.

    With row ``blocks`` covering the constraints (the problem's groups),
    the derivatives are built by :func:`_derivatives` (faster).
    """
    start = time.perf_counter()
    derivatives: dict[str, ca.Function] = {}
    if blocks is not None and _contiguous(blocks, int(nlp["g"].numel())):
        derivatives = _derivatives(nlp, blocks)
    solver = ca.nlpsol(
        name,
        "ipopt",
        nlp,
        {
            "ipopt": dict(options),
            "print_time": False,
            "error_on_fail": False,
            **derivatives,
        },
    )
    _limit_ipopt_blas_threads()
    _SETUP_CLOCK[0] += time.perf_counter() - start
    return solver


def _nlp(problem: PostureProblem) -> dict[str, ca.SX]:
    """The problem's NLP dictionary for ``nlpsol``."""
    return {
        "x": problem.x,
        "p": problem.p,
        "f": problem.cost,
        "g": problem.constraints,
    }


def _solver(problem: PostureProblem, options: dict[str, Any]) -> ca.Function:
    """Create (or reuse) the ``nlpsol`` of a problem."""
    key = "solver" + repr(sorted(options.items()))
    solver = problem._functions.get(key)
    if solver is None:
        solver = _ipopt(
            "posture",
            _nlp(problem),
            options,
            [(start, stop) for _, start, stop in problem.groups],
        )
        problem._functions[key] = solver
    return solver


def solve_posture(
    problem: PostureProblem,
    q0: npt.ArrayLike | None = None,
    *,
    feasibility_tol: float = DEFAULT_FEASIBILITY_TOL,
    max_collision_rounds: int = 4,
    mesh_check: bool = True,
    penetration_tol: float = DEFAULT_PENETRATION_TOL,
    diagnose: bool = True,
    phase_one_threshold: float = DEFAULT_PHASE_ONE_THRESHOLD,
    warm_start: PostureSolution | None = None,
    **ipopt_options: Any,
) -> PostureSolution:
    """Solve the posture NLP.

    Args:
        problem: From :func:`~posegen.problem.build_posture_problem`.
        q0: Warm-start configuration (nq,); default the problem's
            (shifted) reference posture.
        warm_start: A previous solution (e.g. of the same problem with
            other parameter values, :meth:`~posegen.problem.
            PostureProblem.with_parameters`): its configuration, forces
            and separating planes start the solve, and, when the NLP
            structure is the same, its multipliers too (IPOPT's
            ``warm_start_init_point``). Overrides ``q0``.
        feasibility_tol: Largest accepted constraint violation at the
            returned point, in the NLP's scaled units.
        max_collision_rounds: Rounds of the active set: after a solve,
            candidate capsule pairs (robot-robot and robot-obstacle)
            closer than the margin plus a band at the solution, measured
            numerically, are added to the NLP, which is solved again from
            the solution.
        mesh_check: Check the returned posture on the real geometry
            (convex hulls of the collision meshes, with coal): self and
            environment penetration at most ``penetration_tol``.
        penetration_tol: See ``mesh_check`` [m].
        diagnose: On failure, run an elastic re-solve (one penalised
            slack per constraint group) and report the groups that must
            be relaxed (:attr:`PostureSolveError.relaxation`).
        phase_one_threshold: Without ``q0``, when a contact of the
            reference posture is farther than this from its target [m]
            (e.g. a foot on a step), first solve the problem without its
            collision and environment rows (links start inside the step
            there), and start the full problem from that posture. Without
            ``q0`` otherwise, a failed solve from the reference posture is
            retried once from that phase-one posture. When a surface of
            the reference posture faces more than 90 degrees away from its
            target (a ``"contact"`` sign row is violated, e.g. a palm
            facing the thigh for a wall beside the robot), the phase one
            starts from :func:`orienting_start` instead: the rows cannot
            turn it round from there.
        **ipopt_options: IPOPT options (e.g. ``max_iter=100``), over
            :data:`DEFAULT_IPOPT_OPTIONS`.

    Returns:
        The posture.

    Raises:
        PostureSolveError: If the returned point violates a constraint
            group by more than ``feasibility_tol`` (whatever IPOPT's
            status), a capsule pair is still violated after the active
            set rounds, or a mesh penetrates by more than
            ``penetration_tol``.
    """
    options = {**DEFAULT_IPOPT_OPTIONS, **ipopt_options}
    setup_before = _SETUP_CLOCK[0]
    extended = problem._functions.get("extended")
    problem_start = problem if extended is None else extended.adopt(problem)
    if warm_start is not None:
        return _solve_warm(
            problem,
            problem_start,
            warm_start,
            options,
            feasibility_tol,
            max_collision_rounds,
            mesh_check,
            penetration_tol,
            setup_before,
        )
    # Starts, in order: the given q0; else the reference posture, then the
    # phase-one posture (no collision or environment rows) as a retry, or
    # the phase-one posture alone when the reference misses the contacts.
    starts: list[str] = []
    if q0 is not None:
        starts.append("given")
    elif contact_error(problem_start) <= phase_one_threshold:
        starts += ["reference", "phase one"]
    else:
        starts.append("phase one")
    solution: PostureSolution | None = None
    error: PostureSolveError | None = None
    current = problem_start
    for start in starts:
        x_start: np.ndarray | None = None
        q_start = None if q0 is None else np.asarray(q0, dtype=float)
        if start == "phase one":
            x_start = _phase_one(
                problem_start, options, _turned_start(problem_start)
            )
            q_start = x_start[: problem_start.nq]
        try:
            solution, current = _solve_active_set(
                problem_start,
                q_start,
                x_start,
                options,
                feasibility_tol,
                max_collision_rounds,
            )
            break
        except PostureSolveError as exn:
            error = exn
            logger.info("posture solve from the %s failed: %s", start, exn)
    if solution is None:
        assert error is not None
        if diagnose:
            error = _with_relaxation(
                error, error.problem or problem_start, options
            )
        raise error
    return _finish(
        problem,
        problem_start,
        current,
        solution,
        penetration_tol if mesh_check else None,
        setup_before,
    )


def _finish(
    problem: PostureProblem,
    start: PostureProblem,
    current: PostureProblem,
    solution: PostureSolution,
    penetration_tol: float | None,
    setup_before: float,
) -> PostureSolution:
    """Keep the grown active set, check the meshes, stamp the timings."""
    if current is not start:
        # Keep the enlarged problem for later solves of the same scenario.
        problem._functions["extended"] = current
    if penetration_tol is not None:
        _check_meshes(current, solution, solution.iterations, penetration_tol)
    return replace(
        solution,
        build_time_s=problem.build_time_s,
        setup_time_s=_SETUP_CLOCK[0] - setup_before,
    )


def _solve_warm(
    problem: PostureProblem,
    start: PostureProblem,
    warm: PostureSolution,
    options: dict[str, Any],
    feasibility_tol: float,
    max_collision_rounds: int,
    mesh_check: bool,
    penetration_tol: float,
    setup_before: float,
) -> PostureSolution:
    """Solve from a previous solution (see :func:`solve_posture`)."""
    same = warm.problem.structure == start.structure
    x0 = start.initial_guess(warm.q, warm.x, previous=warm.problem)
    multipliers = None
    if same and warm.lam_g is not None and warm.lam_x is not None:
        multipliers = (warm.lam_g, warm.lam_x)
    solution, current = _solve_active_set(
        start,
        warm.q,
        x0,
        options,
        feasibility_tol,
        max_collision_rounds,
        multipliers=multipliers,
    )
    return _finish(
        problem,
        start,
        current,
        solution,
        penetration_tol if mesh_check else None,
        setup_before,
    )


def _solve_active_set(
    problem: PostureProblem,
    q0: np.ndarray | None,
    x_previous: np.ndarray | None,
    options: dict[str, Any],
    feasibility_tol: float,
    max_collision_rounds: int,
    *,
    multipliers: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[PostureSolution, PostureProblem]:
    """Solve, add the close pairs, solve again (see :func:`solve_posture`).

    ``x_previous`` is a decision vector of ``problem`` (or of a problem
    whose variables are a prefix of its); ``multipliers`` (``lam_g``,
    ``lam_x`` of ``problem``) warm-start the first round's duals.

    Returns:
        The solution (iterations and time summed over the rounds) and the
        problem with its final active set.

    Raises:
        PostureSolveError: With ``problem`` set to the problem of the
            failed round.
    """
    elapsed = 0.0
    iterations = 0
    current = problem
    previous: PostureProblem | None = None
    for _ in range(max_collision_rounds):
        try:
            solution = _solve_once(
                current,
                q0,
                x_previous,
                options,
                feasibility_tol,
                previous=previous,
                multipliers=multipliers,
            )
        except PostureSolveError as exn:
            exn.problem = current
            raise
        multipliers = None
        elapsed += solution.time_s
        iterations += solution.iterations
        q0 = solution.q
        x_previous = solution.x
        previous = current
        close_self, close_env, worst = _close_pairs(
            current, solution.q, feasibility_tol
        )
        extended = current.with_active_pairs(close_self, close_env)
        if worst is None:
            return (
                replace(
                    solution,
                    problem=current,
                    time_s=elapsed,
                    iterations=iterations,
                ),
                current,
            )
        if extended is current:
            error = PostureSolveError(
                solution.status,
                iterations,
                worst[0],
                dict(solution.violations),
                [worst],
            )
            error.problem = current
            error.x = solution.x
            raise error
        logger.debug(
            "active set: %d collision and %d environment pairs added",
            len(extended.collision_pairs) - len(current.collision_pairs),
            len(extended.environment_pairs) - len(current.environment_pairs),
        )
        current = extended
    violations = dict(solution.violations)
    assert worst is not None
    violations[worst[0]] = worst[1]
    error = PostureSolveError(
        "Collision_Active_Set_Not_Converged",
        iterations,
        worst[0],
        violations,
        [worst],
    )
    error.problem = current
    error.x = solution.x
    raise error


def contact_error(
    problem: PostureProblem, q: npt.ArrayLike | None = None
) -> float:
    """Largest violation of the contact rows at configuration ``q``.

    Args:
        problem: The problem.
        q: Configuration (nq,); default the problem's reference posture.

    Returns:
        The largest ``contact`` row violation ([m] for positions, [-] for
        orientations); 0 without contact rows.
    """
    excess = problem.excess(problem.initial_guess(q))
    return max(
        (
            float(excess[start:stop].max())
            for name, start, stop in problem.groups
            if name == "contact" and stop > start
        ),
        default=0.0,
    )


def flipped_contacts(
    problem: PostureProblem, q: npt.ArrayLike | None = None
) -> list[str]:
    """Contacts whose surface faces more than 90 degrees from its target.

    These violate a ``"contact"`` inequality row (the orientation sign of
    a ``"fixed"`` or ``"normal"`` contact, see
    :mod:`posegen.constraints.contact`) at ``q``.

    Args:
        problem: The problem.
        q: Configuration (nq,); default the problem's reference posture.

    Returns:
        The labels of the violated sign rows (empty when none is).
    """
    x = problem.initial_guess(q)
    values = problem.constraint_values(x)
    flipped = []
    for name, start, stop in problem.groups:
        if name != "contact":
            continue
        for i in range(start, stop):
            if problem.lbg[i] < problem.ubg[i] and (
                values[i] < problem.lbg[i] or values[i] > problem.ubg[i]
            ):
                flipped.append(problem.labels[i])
    return flipped


def orienting_start(
    problem: PostureProblem,
    q0: npt.ArrayLike | None = None,
    *,
    regularization: float = ORIENTING_REGULARIZATION,
) -> np.ndarray | None:
    r"""A configuration whose contact surfaces face their targets.

    Minimises the smooth contact error of
    :meth:`posegen.constraints.ContactPlacement.orienting_cost` plus
    :math:`w \|q - q^{ref}\|^2` subject to the configuration rows (unit
    quaternion) and the joint limits only: no equilibrium, torque,
    collision or environment row. Its only orientation stationary points
    are the targets and the exact half-turns, so it turns a palm round
    where the contact rows of the full problem cannot (their
    infeasibility is locally minimal at a half-turn).

    The small NLP is created once per problem (and shared by
    :meth:`~posegen.problem.PostureProblem.with_parameters`).

    Args:
        problem: The problem (its targets and reference posture).
        q0: Start configuration (nq,); default the reference posture.
        regularization: :math:`w` [-], finite and >= 0.

    Returns:
        The configuration (nq,), or None when the problem has no
        :class:`~posegen.constraints.ContactPlacement` block or IPOPT
        fails (the failure is logged).

    Raises:
        InvalidInputError: If ``q0`` does not have ``nq`` entries or
            ``regularization`` is negative or not finite.
    """
    from .blocks import BuildContext, parameter_value
    from .constraints import ContactPlacement

    if not (math.isfinite(regularization) and regularization >= 0.0):
        raise InvalidInputError(
            "regularization", regularization, "expected a finite value >= 0"
        )
    start = problem.reference if q0 is None else np.asarray(q0, float)
    if start.shape != (problem.nq,):
        raise InvalidInputError("q0", q0, f"expected {problem.nq} entries")
    block = problem._find(ContactPlacement)
    if block is None:
        return None
    cached = problem._functions.get(f"orienting {regularization!r}")
    if cached is None:
        ctx = BuildContext(problem.data, 0)
        cost = block.orienting_cost(ctx) + regularization * ca.sumsqr(
            ctx.q - ctx.reference()
        )
        keys = tuple(ctx._parameters)
        nlp = {
            "x": ctx.q,
            "p": ca.vertcat(*ctx._parameters.values()),
            "f": cost,
            "g": ctx.kin.configuration_constraints(),
        }
        cached = (_ipopt("orienting", nlp, ORIENTING_OPTIONS), keys)
        problem._functions[f"orienting {regularization!r}"] = cached
    solver, keys = cached
    p_value = np.concatenate(
        [parameter_value(key, problem.data).reshape(-1) for key in keys]
    )
    result = solver(
        x0=start,
        p=p_value,
        lbx=problem.lbx[: problem.nq],
        ubx=problem.ubx[: problem.nq],
        lbg=0.0,
        ubg=0.0,
    )
    stats = solver.stats()
    if not stats.get("success", False):
        logger.info("orienting start: %s", stats.get("return_status"))
        return None
    return np.asarray(result["x"], dtype=float).reshape(-1)


def _turned_start(problem: PostureProblem) -> np.ndarray | None:
    """The orienting start if the reference posture has flipped contacts."""
    flipped = flipped_contacts(problem)
    if not flipped:
        return None
    logger.info(
        "reference posture faces away from the targets (%s): orienting start",
        ", ".join(flipped),
    )
    return orienting_start(problem)


def _phase_one(
    problem: PostureProblem,
    options: dict[str, Any],
    q0: np.ndarray | None = None,
) -> np.ndarray:
    r"""Solve without the collision and environment rows.

    The problem's own solver is used, with the bounds of those rows
    opened to :math:`(-\infty, \infty)` and the separating planes held
    (no second solver to create).

    Args:
        problem: The problem.
        options: IPOPT options.
        q0: Start configuration (nq,); default the reference posture.

    Returns:
        The decision vector reached (the start itself if IPOPT fails: the
        full solve then reports the failure).
    """
    solver = _solver(problem, options)
    lbg = np.array(problem.lbg)
    ubg = np.array(problem.ubg)
    for name, start, stop in problem.groups:
        if name in ("collision", "environment"):
            lbg[start:stop] = -np.inf
            ubg[start:stop] = np.inf
    x0 = problem.initial_guess(q0)
    lbx = np.array(problem.lbx)
    ubx = np.array(problem.ubx)
    # Separating planes appear in no bounded row: hold them.
    for key, start, stop in problem.variable_keys:
        if key[0] == "plane":
            lbx[start:stop] = ubx[start:stop] = x0[start:stop]
    result = solver(
        x0=x0, p=problem.p_value, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg
    )
    x = np.asarray(result["x"], dtype=float).reshape(-1)
    if not solver.stats().get("success", False):
        logger.info("phase one: %s", solver.stats().get("return_status"))
        return x0
    # Planes re-initialised at the phase-one posture.
    return problem.initial_guess(
        x[: problem.nq], x[: problem.n_base_variables]
    )


def _close_pairs(
    problem: PostureProblem, q: np.ndarray, tol: float
) -> tuple[
    list[tuple[int, int]],
    list[tuple[int, int]],
    tuple[str, float, str] | None,
]:
    """Candidate pairs close at ``q``, and the worst violated one.

    Returns:
        Self pairs closer than twice the margin plus 1 mm, environment
        pairs closer than the margin plus 2 cm, and ``(group, violation
        [m], where)`` of the worst pair closer than its margin (None if
        none).
    """
    bodies = problem.bodies
    worst: tuple[str, float, str] | None = None
    margin = problem.collision_margin
    band = 2.0 * margin + 1e-3
    # Pairs known to be farther than the band are not measured exactly.
    distances = problem.candidate_distances(q, below=band)
    close_self = [
        pair
        for pair, d in zip(problem.collision_candidates, distances)
        if d < band
    ]
    if len(distances) and distances.min() < margin - tol:
        k = int(np.argmin(distances))
        a, b = problem.collision_candidates[k]
        worst = (
            "collision",
            float(margin - distances[k]),
            bodies.pair_label(a, b),
        )
    env_margin = problem.environment_margin
    env_band = env_margin + 0.02
    env = problem.environment_distances(q, below=env_band)
    close_env = [
        pair
        for pair, d in zip(problem.environment_candidates, env)
        if d < env_band
    ]
    if len(env) and env.min() < env_margin - tol:
        k = int(np.argmin(env))
        if worst is None or env_margin - env[k] > worst[1]:
            capsule, obstacle = problem.environment_candidates[k]
            worst = (
                "environment",
                float(env_margin - env[k]),
                f"{bodies.label(capsule)} / "
                f"{problem.environment.obstacles[obstacle].name}",
            )
    return close_self, close_env, worst


def _check_meshes(
    problem: PostureProblem,
    solution: PostureSolution,
    iterations: int,
    tol: float,
) -> None:
    """Raise if the real geometry penetrates by more than ``tol`` [m]."""
    from .meshes import environment_penetration, self_penetration

    for group, (depth, where) in (
        ("self penetration", self_penetration(problem.robot, solution.q)),
        (
            "environment penetration",
            environment_penetration(
                problem.robot, problem.environment, solution.q
            ),
        ),
    ):
        if depth > tol:
            violations = dict(solution.violations)
            violations[group] = depth
            error = PostureSolveError(
                "Mesh_Penetration",
                iterations,
                group,
                violations,
                [(group, depth, where)],
            )
            error.problem = problem
            error.x = solution.x
            raise error


def _with_relaxation(
    error: PostureSolveError,
    problem: PostureProblem,
    options: dict[str, Any],
) -> PostureSolveError:
    """The error, with the relaxation of an elastic re-solve attached.

    The elastic problem starts from the reference posture, or from the
    orienting start when a surface faces away from its target there (at
    the reference, the contact rows would be blamed for a half-turn that
    only the start needs).
    """
    try:
        relaxation = relax_groups(
            problem, _turned_start(problem), options=options
        )
    except Exception as exn:  # diagnosis must never hide the real error
        logger.warning("elastic re-solve failed: %s", exn)
        return error
    diagnosed = PostureSolveError(
        error.status,
        error.iterations,
        error.worst_group,
        error.violations,
        error.details,
        relaxation,
    )
    diagnosed.problem = error.problem
    diagnosed.x = error.x
    return diagnosed


def relax_groups(
    problem: PostureProblem,
    q0: npt.ArrayLike | None = None,
    x_previous: npt.ArrayLike | None = None,
    options: Mapping[str, Any] | None = None,
    *,
    penalty: float = 1e3,
) -> dict[str, float]:
    r"""Elastic re-solve: which constraint groups keep the NLP infeasible.

    Solves

    .. math::

        \min_{x, s \ge 0} \; \rho \sum_g s_g + f(x) \quad
        \text{s.t.} \quad l_i - s_{g(i)} \le c_i(x) \le u_i + s_{g(i)}

    with one slack :math:`s_g` per constraint group (the configuration
    group, a unit quaternion, stays hard; joint limits stay bounds).

    Args:
        problem: The problem.
        q0: Start configuration.
        x_previous: Start decision vector (e.g. the failed solve's).
        options: IPOPT options.
        penalty: :math:`\rho`.

    Returns:
        Each group's slack at the elastic optimum (NLP units); a group
        with a positive slack (above 1e-6) had to be relaxed.

    Raises:
        PostureSolveError: If the elastic problem itself fails.
    """
    names = sorted({name for name, _, _ in problem.groups} - {"configuration"})
    slack = ca.SX.sym("slack", len(names))
    index = {name: k for k, name in enumerate(names)}
    g = problem.constraints
    lower_rows = []
    upper_rows = []
    for name, start, stop in problem.groups:
        for i in range(start, stop):
            s_i = slack[index[name]] if name in index else 0
            if np.isfinite(problem.lbg[i]):
                lower_rows.append(g[i] - problem.lbg[i] + s_i)
            if np.isfinite(problem.ubg[i]):
                upper_rows.append(problem.ubg[i] - g[i] + s_i)
    rows = ca.vertcat(*lower_rows, *upper_rows)
    nlp = {
        "x": ca.vertcat(problem.x, slack),
        "p": problem.p,
        "f": problem.cost + penalty * ca.sum1(slack),
        "g": rows,
    }
    solver = _ipopt(
        "elastic",
        nlp,
        {**DEFAULT_IPOPT_OPTIONS, **(options or {}), **FAR_START_OPTIONS},
    )
    x0 = problem.initial_guess(q0, x_previous)
    excess = problem.excess(x0)
    s0 = np.zeros(len(names))
    for name, start, stop in problem.groups:
        if name in index and stop > start:
            s0[index[name]] = max(s0[index[name]], excess[start:stop].max())
    result = solver(
        x0=np.concatenate([x0, s0 + 1e-3]),
        p=problem.p_value,
        lbx=np.concatenate([problem.lbx, np.zeros(len(names))]),
        ubx=np.concatenate([problem.ubx, np.full(len(names), np.inf)]),
        lbg=0.0,
        ubg=np.inf,
    )
    stats = solver.stats()
    values = np.asarray(result["x"], dtype=float).reshape(-1)
    slacks = values[problem.nx :]
    residual = np.asarray(result["g"], dtype=float).reshape(-1)
    if not stats.get("success", False) and residual.min(initial=0) < -1e-6:
        raise PostureSolveError(
            str(stats.get("return_status", "unknown")),
            int(stats.get("iter_count", -1)),
            None,
            {},
        )
    return {
        name: float(value) if value > 1e-6 else 0.0
        for name, value in zip(names, slacks)
    }


def _far_start(
    problem: PostureProblem, x0: np.ndarray, options: dict[str, Any]
) -> dict[str, Any]:
    """The options of a round, IPOPT's own start when ``x0`` is far off.

    Beyond :data:`FAR_START_VIOLATION`, the keys of
    :data:`FAR_START_OPTIONS` that ``options`` leaves at their defaults
    (:data:`DEFAULT_IPOPT_OPTIONS`) take their far-start values; a
    user's own setting is kept.
    """
    worst = max(problem.violations(x0).values(), default=0.0)
    if not worst > FAR_START_VIOLATION:
        return options
    changed = {
        key: value
        for key, value in FAR_START_OPTIONS.items()
        if options.get(key) == DEFAULT_IPOPT_OPTIONS.get(key)
    }
    if not changed:
        return options
    logger.info(
        "start %.3g off (beyond %g): IPOPT's own start and barrier",
        worst,
        FAR_START_VIOLATION,
    )
    return {**options, **changed}


def _solve_once(
    problem: PostureProblem,
    q0: npt.ArrayLike | None,
    x_previous: np.ndarray | None,
    options: dict[str, Any],
    feasibility_tol: float,
    *,
    previous: PostureProblem | None = None,
    multipliers: tuple[np.ndarray, np.ndarray] | None = None,
) -> PostureSolution:
    """One IPOPT solve, checked (see :func:`solve_posture`).

    ``multipliers`` start the duals (IPOPT's ``warm_start_init_point``
    is on by default, see :data:`DEFAULT_IPOPT_OPTIONS`; without them the
    duals start at 0).
    """
    arguments: dict[str, Any] = {}
    x0 = problem.initial_guess(q0, x_previous, previous)
    if multipliers is not None:
        arguments = {"lam_g0": multipliers[0], "lam_x0": multipliers[1]}
    else:
        options = _far_start(problem, x0, options)
    solver = _solver(problem, options)
    start = time.perf_counter()
    result = solver(
        x0=x0,
        p=problem.p_value,
        lbx=problem.lbx,
        ubx=problem.ubx,
        lbg=problem.lbg,
        ubg=problem.ubg,
        **arguments,
    )
    elapsed = time.perf_counter() - start
    stats = solver.stats()
    status = str(stats.get("return_status", "unknown"))
    iterations = int(stats.get("iter_count", -1))
    x = np.asarray(result["x"], dtype=float).reshape(-1)
    violations = problem.violations(x)
    details = problem.violation_details(x, feasibility_tol)
    succeeded = bool(stats.get("success", False)) and (
        status in ACCEPTED_STATUSES
    )
    if details or not (succeeded or status in RESIDUAL_STATUSES):
        logger.info(
            "posture solve failed: %s after %d iterations", status, iterations
        )
        error = PostureSolveError(
            status,
            iterations,
            details[0][0] if details else None,
            violations,
            details,
        )
        error.problem = problem
        error.x = x
        raise error
    accepted_by = "status" if succeeded else "residuals"
    if not succeeded:
        logger.info(
            "IPOPT ended with %s; accepted by its residuals (largest "
            "violation %.2g <= %.2g)",
            status,
            max(violations.values()),
            feasibility_tol,
        )
    q, forces, force_sets = problem.unpack(x)
    lam_g = np.asarray(result["lam_g"], dtype=float).reshape(-1)
    lam_x = np.asarray(result["lam_x"], dtype=float).reshape(-1)
    for array in (x, q, forces, force_sets, lam_g, lam_x):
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
        accepted_by=accepted_by,
        lam_g=lam_g,
        lam_x=lam_x,
    )
