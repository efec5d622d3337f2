"""Clarabel backend: solves the conic problems of :mod:`robust_region.socp`.

This is the only module that imports clarabel. Statuses are mapped to our
exceptions: ``Solved`` is accepted; ``AlmostSolved`` only when our own
primal residual check passes within ``almost_tol``;
``(Almost)PrimalInfeasible`` raises
:class:`~robust_region.exceptions.InfeasibleError`,
``(Almost)DualInfeasible`` (unbounded objective) raises
:class:`~robust_region.exceptions.UnboundedRegionError` (its subclass
:class:`~robust_region.exceptions.ForceLimitTooLooseError` when only a
force limit out of the supported range would bound it), and every other
status (``MaxIterations``, ``MaxTime``, ``NumericalError``,
``InsufficientProgress``, ``CallbackTerminated``, ``Unsolved``) raises
:class:`~robust_region.exceptions.SolverError`. An accepted solution must
also be finite and meet the problem's deferred rows
(:class:`~robust_region.socp.DeferredRows`).

Clarabel raises plain ``Exception`` (e.g. "Data updates are not allowed
when presolver is active") or a Rust ``PanicException`` (a
``BaseException``); every call into it is wrapped so that these surface
as :class:`~robust_region.exceptions.SolverError` with the message. Its
presolver is disabled by default: it only removes rows with bounds above
1e20, which our problems never have (:mod:`robust_region.socp` defers
huge force limits), and a presolved problem refuses the cost and
right-hand-side updates this module relies on.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import clarabel
import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from .exceptions import (
    ForceLimitTooLooseError,
    InfeasibleError,
    SolverError,
    UnboundedRegionError,
)
from .socp import (
    FORCE_LIMIT_RANGE,
    NONNEG,
    SOC,
    ZERO,
    ConicProblem,
    SupportProblem,
)

#: Primal residual (scaled units) accepted for ``AlmostSolved`` [-].
ALMOST_SOLVED_TOL = 1e-6

_STATUS = clarabel.SolverStatus

#: Statuses after which a solve is retried with more regularization.
_STALLED = (
    _STATUS.NumericalError,
    _STATUS.InsufficientProgress,
    _STATUS.MaxIterations,
)

#: Static regularization of that retry (clarabel's default is 1e-8) [-].
STALL_REGULARIZATION = 1e-6

logger = logging.getLogger(__name__)


def _cones(problem: ConicProblem) -> list[Any]:
    kinds = {
        ZERO: clarabel.ZeroConeT,
        NONNEG: clarabel.NonnegativeConeT,
        SOC: clarabel.SecondOrderConeT,
    }
    return [kinds[kind](dim) for kind, dim in problem.cones]


def make_settings(**options: Any) -> Any:
    """Clarabel settings for one solver, quiet and without presolve.

    Args:
        **options: Attributes of ``clarabel.DefaultSettings`` to override,
            e.g. ``tol_gap_rel=1e-9`` or ``max_iter=100``.

    Returns:
        A fresh ``clarabel.DefaultSettings``.

    Raises:
        SolverError: Status ``"InvalidSettings"`` for an unknown option or
            a value clarabel refuses.
    """
    try:
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.presolve_enable = False
    except BaseException as exn:  # pragma: no cover - clarabel panic
        raise SolverError("InvalidSettings", None, str(exn)) from exn
    for key, value in options.items():
        if not hasattr(settings, key):
            raise SolverError("InvalidSettings", None, f"unknown option {key}")
        try:
            setattr(settings, key, value)
        except BaseException as exn:  # TypeError or a clarabel panic
            raise SolverError(
                "InvalidSettings", None, f"option {key}={value!r}: {exn}"
            ) from exn
    return settings


def _guard_interrupt(exn: BaseException) -> None:
    """Let Ctrl-C and interpreter exits through; wrap everything else."""
    if isinstance(exn, (KeyboardInterrupt, SystemExit, GeneratorExit)):
        raise exn


def primal_violation(problem: ConicProblem, x: np.ndarray) -> float:
    """Largest violation of :math:`b - A x \\in K` at ``x`` (scaled units).

    Args:
        problem: Conic data.
        x: Candidate solution.

    Returns:
        The maximum over cones of the equality residual, the negative part
        of non-negative slacks, and :math:`\\|v\\| - t` for cones
        :math:`(t, v)`; zero when ``x`` is feasible.
    """
    s = problem.b - problem.A @ x
    worst = 0.0
    row = 0
    for kind, dim in problem.cones:
        block = s[row : row + dim]
        if kind == ZERO:
            worst = max(worst, float(np.max(np.abs(block))))
        elif kind == NONNEG:
            worst = max(worst, float(-np.min(block)))
        else:
            worst = max(worst, float(np.linalg.norm(block[1:]) - block[0]))
        row += dim
    return worst


@dataclass(frozen=True)
class ConicSolution:
    """A solution accepted by :meth:`ConicSolver.solve`.

    Attributes:
        x: Primal solution.
        objective: :math:`q^T x`.
        status: Clarabel status name.
        iterations: Interior-point iterations.
        solve_time: Solver time [s].
    """

    x: np.ndarray
    objective: float
    status: str
    iterations: int
    solve_time: float


class ConicSolver:
    """A clarabel solver whose cost vector can be changed between solves.

    Building the solver (symbolic factorization) happens once; each
    :meth:`solve` with a new ``q`` only updates the cost, which is what a
    recursive projection needs.

    Clarabel's defaults are kept. Disabling its iterative refinement
    (``iterative_refinement_enable=False``) makes our solves 30-40 %
    faster but leaves support points about 1e-8 m less accurate; the
    recursive projections use it (:func:`fast_solver_options`), the
    certificates (fixed-CoM feasibility, margins) keep the defaults. With
    it disabled, any status other than ``Solved`` is retried once with
    refinement before it is reported.

    Args:
        problem: The conic data.
        almost_tol: Primal residual accepted for ``AlmostSolved`` [-].
        **options: Clarabel settings (see :func:`make_settings`).
    """

    def __init__(
        self,
        problem: ConicProblem,
        *,
        almost_tol: float = ALMOST_SOLVED_TOL,
        **options: Any,
    ) -> None:
        self.problem = problem
        self.almost_tol = almost_tol
        self.calls = 0
        self.time = 0.0
        self._options = dict(options)
        self._q = np.asarray(problem.q, dtype=float)
        self._solver = self._build()

    def _build(self) -> Any:
        """A new clarabel solver of the problem (symbolic factorization).

        Raises:
            SolverError: ``"InvalidSettings"`` (see :func:`make_settings`)
                or ``"SetupFailed"`` with clarabel's message.
        """
        problem = self.problem
        settings = make_settings(**self._options)
        P = sp.csc_matrix((problem.n_vars, problem.n_vars))
        try:
            return clarabel.DefaultSolver(
                P,
                self._q,
                problem.A,
                np.asarray(problem.b, dtype=float),
                _cones(problem),
                settings,
            )
        except BaseException as exn:  # clarabel raises PanicException
            _guard_interrupt(exn)
            raise SolverError("SetupFailed", None, str(exn)) from exn

    def _update(self, **data: np.ndarray) -> None:
        """``solver.update(**data)``, wrapped into :class:`SolverError`."""
        try:
            self._solver.update(**data)
        except BaseException as exn:  # e.g. "Data updates are not allowed"
            _guard_interrupt(exn)
            raise SolverError("UpdateFailed", None, str(exn)) from exn

    def update_rhs(self, b: npt.ArrayLike) -> None:
        """Replace the right-hand side ``b`` (same sparsity, same cones).

        Clarabel keeps its symbolic factorization, so a family of problems
        that differ only in ``b`` (e.g. feasibility at many CoMs) is solved
        without rebuilding.

        Args:
            b: New right-hand side, shape (m,).
        """
        b_ = np.asarray(b, dtype=float)
        if b_.shape != self.problem.b.shape:
            raise SolverError(
                "InvalidUpdate",
                None,
                f"b must have shape {self.problem.b.shape}",
            )
        self._update(b=b_)
        self.problem = dataclasses.replace(self.problem, b=b_)

    def _run(self, direction: np.ndarray | None) -> Any:
        try:
            solution = self._solver.solve()
        except BaseException as exn:  # a clarabel panic
            _guard_interrupt(exn)
            raise SolverError("Panic", direction, str(exn)) from exn
        self.calls += 1
        return solution

    def solve(
        self,
        q: npt.ArrayLike | None = None,
        *,
        direction: np.ndarray | None = None,
    ) -> ConicSolution:
        """Solve with cost ``q`` (or the current one) and check the status.

        Args:
            q: New cost vector.
            direction: Search direction reported in errors.

        Returns:
            The accepted solution.

        Raises:
            InfeasibleError: ``PrimalInfeasible``.
            UnboundedRegionError: ``DualInfeasible``
                (:class:`~robust_region.exceptions.ForceLimitTooLooseError`
                when the problem has deferred force limits).
            SolverError: Any other status that is not accepted, a
                non-finite solution, a deferred row that the solution
                violates, or a failure inside clarabel.
        """
        start = time.perf_counter()
        if q is not None:
            self._q = np.asarray(q, dtype=float)
            self._update(q=self._q)
        solution = self._run(direction)
        if solution.status != _STATUS.Solved and not self._options.get(
            "iterative_refinement_enable", True
        ):
            # Fast settings only ever decide a Solved outcome: anything
            # else is retried with clarabel's iterative refinement.
            self._options["iterative_refinement_enable"] = True
            self._solver = self._build()
            solution = self._run(direction)
        if (
            solution.status in _STALLED
            and "static_regularization_constant" not in (self._options)
        ):
            # Nearly infeasible problems (an almost empty region) can stall
            # the interior-point method; a stronger static regularization
            # usually reaches a certificate. One retry, then report.
            logger.info(
                "clarabel %s in direction %s: retrying with "
                "static_regularization_constant=%g",
                solution.status,
                direction,
                STALL_REGULARIZATION,
            )
            saved = dict(self._options)
            self._options["static_regularization_constant"] = (
                STALL_REGULARIZATION
            )
            self._solver = self._build()
            solution = self._run(direction)
            self._options = saved
            self._solver = self._build()
        self.time += time.perf_counter() - start
        status = solution.status
        x = np.asarray(solution.x, dtype=float)
        name = str(status)
        objective = float(solution.obj_val)
        # Clarabel's termination tests fail on NaN residuals, so a solved
        # status has a finite x; the objective is checked as a free guard.
        if not math.isfinite(objective) and status in (
            _STATUS.Solved,
            _STATUS.AlmostSolved,
        ):
            raise SolverError(name, direction, "non-finite solution")
        if status == _STATUS.Solved:
            pass
        elif status == _STATUS.AlmostSolved:
            violation = primal_violation(self.problem, x)
            if violation > self.almost_tol:
                raise SolverError(
                    name,
                    direction,
                    f"primal violation {violation:.3g} > {self.almost_tol}",
                )
        elif status in (
            _STATUS.PrimalInfeasible,
            _STATUS.AlmostPrimalInfeasible,
        ):
            raise InfeasibleError(
                "no force distribution satisfies the constraints", direction
            )
        elif status in (_STATUS.DualInfeasible, _STATUS.AlmostDualInfeasible):
            deferred = self.problem.deferred
            if deferred is not None:
                raise ForceLimitTooLooseError(
                    direction,
                    deferred.force_limit,
                    deferred.weight,
                    FORCE_LIMIT_RANGE,
                )
            raise UnboundedRegionError(direction)
        else:
            raise SolverError(name, direction)
        if self.problem.deferred is not None:
            self._check_deferred(x, name, direction)
        return ConicSolution(
            x=x,
            objective=objective,
            status=name,
            iterations=int(solution.iterations),
            solve_time=float(solution.solve_time),
        )

    def _check_deferred(
        self, x: np.ndarray, name: str, direction: np.ndarray | None
    ) -> None:
        """Check a solution against the rows left out of the SOCP.

        The deferred rows are force limits above ``FORCE_LIMIT_RANGE``
        times the weight: a solution that meets them solves the limited
        problem exactly (see :mod:`robust_region.socp`).

        Raises:
            SolverError: Status ``"ForceLimitOutOfRange"`` when ``x``
                needs forces beyond the limit.
        """
        deferred = self.problem.deferred
        assert deferred is not None
        excess = deferred.violation(x)
        if excess > 0.0:
            raise SolverError(
                "ForceLimitOutOfRange",
                direction,
                f"the solution ({name}) needs contact forces above the "
                f"force limit {deferred.force_limit:g} N, which is more "
                f"than {FORCE_LIMIT_RANGE:g} times the weight "
                f"{deferred.weight:g} N and outside the supported range; "
                "give a smaller force limit",
            )


def fast_solver_options(options: Mapping[str, Any]) -> dict[str, Any]:
    """Clarabel settings for the support queries of recursive projections.

    Clarabel's iterative refinement is disabled unless the caller sets it:
    on our small, scaled problems it moves support points by less than
    1e-8 m (measured on the paper's case over 200 directions) and costs
    30-40 % of the solve time. Any status other than ``Solved`` is
    retried with refinement (:class:`ConicSolver`), so these settings
    only ever decide a ``Solved`` outcome. The geometry tolerates the
    1e-8 m error: random-stance stress runs (hundreds of stances, both
    3D methods and the point testers) pass with certificates.

    Args:
        options: The caller's settings.

    Returns:
        The settings to use.
    """
    out = dict(options)
    out.setdefault("iterative_refinement_enable", False)
    return out


@dataclass(frozen=True)
class SupportPoint:
    """Result of one support query.

    Attributes:
        direction: The query direction (unit) in CoM coordinates.
        com: The extremal CoM :math:`c^*` [m], shape (3,).
        point: Its free coordinates :math:`z^*` (2 or 3 values) [m].
        forces: Contact forces [N], shape (K, n, 3).
    """

    direction: np.ndarray
    com: np.ndarray
    point: np.ndarray
    forces: np.ndarray


class SupportOracle:
    """Support function of a CoM region: ``d -> argmax d^T z``.

    Args:
        problem: A support problem from
            :func:`~robust_region.socp.build_support_problem`.
        **options: Clarabel settings.
    """

    def __init__(self, problem: SupportProblem, **options: Any) -> None:
        self.problem = problem
        self.solver = ConicSolver(problem.conic, **options)
        self._q = np.zeros(problem.conic.n_vars)
        self._dim = problem.dimension
        self._offset = problem.point_offset[: self._dim].copy()
        self._length = float(problem.length_scale)
        # SI units already (p = 0, l = 1 m): the fast paths skip the
        # conversion z = z0 + l zhat.
        self._identity = self._length == 1.0 and not problem.point_offset.any()

    @property
    def calls(self) -> int:
        """Number of SOCPs solved so far."""
        return self.solver.calls

    @property
    def time(self) -> float:
        """Time spent in clarabel so far [s]."""
        return self.solver.time

    def query(self, direction: npt.ArrayLike) -> SupportPoint:
        """Solve the support SOCP in ``direction``.

        Raises:
            InfeasibleError: No CoM admits (robust) equilibrium.
            UnboundedRegionError: The region is unbounded along
                ``direction`` (missing safeguard).
            SolverError: Other solver failures.
        """
        d = np.asarray(direction, dtype=float)
        problem = self.problem
        solution = self.solver.solve(problem.cost(d), direction=d)
        x = solution.x
        if self._identity:  # SI units already: skip the conversions
            nz = problem.n_com_vars
            com = problem.com_offset + problem.com_basis @ x[:nz]
            point = x[: self._dim].copy()
        else:
            com, point = problem.com(x), problem.point(x)
        return SupportPoint(
            direction=d, com=com, point=point, forces=problem.forces(x)
        )

    def __call__(self, direction: npt.ArrayLike) -> np.ndarray:
        """Free coordinates of the extremal point in ``direction`` [m].

        The fast path of recursive projections: only the cost vector is
        updated and only the CoM coordinates are extracted (and converted
        from the solver's units, :math:`z = z_0 + \\ell \\hat z`).
        """
        d = np.asarray(direction, dtype=float)
        dim = self._dim
        self._q[:dim] = -d
        x = self.solver.solve(self._q, direction=d).x
        if self._identity:
            return x[:dim]
        return self._offset + self._length * x[:dim]
