"""Postures along a contact sequence, each warm-started from the last.

A contact sequence (stand, put a hand on a rail, lift a foot, step up,
release the hand) is a list of :class:`SequenceStep`. :func:`solve_sequence`
solves a (robust) posture per step:

* the problem of a contact structure (which surfaces, of which kinds) is
  composed once; a later step with the same structure reuses it through
  :meth:`~posegen.problem.PostureProblem.with_parameters` (same compiled
  solver, new contact placements, region and environment);
* each solve starts from the previous posture (with its multipliers when
  the structure is the same) when that posture already nearly realises
  the step's contacts (within 5 cm, e.g. a contact released); otherwise,
  or if that fails, from the step's reference posture, as a cold solve
  would;
* each posture's robustness margin is measured independently, at the
  real contact points with the true friction (:mod:`posegen.metrics`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from robots import RobotModel
from robust_region.accelerations import AccelerationSet

from .contacts import ContactTarget
from .environment import Environment
from .exceptions import InvalidInputError, PostureSolveError
from .metrics import real_stance
from .problem import (
    PostureProblem,
    StructureMismatchError,
    build_posture_problem,
)
from .regions import robustness_margin
from .solve import (
    DEFAULT_PHASE_ONE_THRESHOLD,
    PostureSolution,
    contact_error,
    solve_posture,
)

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class SequenceStep:
    """One stance of a contact sequence.

    Attributes:
        name: Step name (e.g. ``"step up"``).
        targets: The contacts of the stance.
        accelerations: The set G of a robust posture (None: the
            sequence's default, see :func:`solve_sequence`).
        environment: The obstacles (None: the sequence's default).
    """

    name: str
    targets: tuple[ContactTarget, ...]
    accelerations: AccelerationSet | None = None
    environment: Environment | None = None

    def __post_init__(self) -> None:
        if not self.targets:
            raise InvalidInputError(
                "targets", self.name, "a step needs at least one contact"
            )
        object.__setattr__(self, "targets", tuple(self.targets))


@dataclass(frozen=True)
class SequenceResult:
    """The posture of one step.

    Attributes:
        step: The step.
        solution: Its posture.
        margin: Robustness margin [m/s^2] of the posture at its real
            contacts (:func:`posegen.regions.robustness_margin`; None for
            a static posture).
        reused: Whether the step reused an earlier step's solver.
        started_from: ``"previous"`` (warm start) or ``"reference"``.
        wall_time_s: Wall time of the step [s] (problem, solve, checks).
    """

    step: SequenceStep
    solution: PostureSolution
    margin: float | None
    reused: bool
    started_from: str
    wall_time_s: float


def _structure(step: SequenceStep) -> tuple[Any, ...]:
    """What must match for a step to reuse another step's problem."""
    return (
        tuple((t.surface.name, t.kind) for t in step.targets),
        step.environment is None,
    )


def solve_sequence(
    robot: RobotModel,
    steps: Sequence[SequenceStep],
    *,
    accelerations: AccelerationSet | None = None,
    environment: Environment | None = None,
    solve_options: Mapping[str, Any] | None = None,
    **build_options: Any,
) -> list[SequenceResult]:
    """Solve a posture for every step, each from the previous one.

    Args:
        robot: The robot.
        steps: The stances, in order.
        accelerations: Default set G of the steps (robust postures); None
            for static postures (unless a step gives its own).
        environment: Default obstacles of the steps (None: each step's
            default environment, a floor and support patches).
        solve_options: Options of :func:`posegen.solve.solve_posture`.
        **build_options: Options of
            :func:`posegen.problem.build_posture_problem` (e.g.
            ``collisions=True``).

    Returns:
        One result per step.

    Raises:
        PostureSolveError: If a step has no posture (from the previous
            posture nor from the reference); ``step_name`` in its
            ``details`` says which (the message names it).
        InvalidInputError: On malformed steps.
    """
    if not steps:
        raise InvalidInputError("steps", steps, "at least one step")
    options = dict(solve_options or {})
    problems: dict[tuple[Any, ...], PostureProblem] = {}
    results: list[SequenceResult] = []
    previous: PostureSolution | None = None
    for step in steps:
        start = time.perf_counter()
        G = (
            step.accelerations
            if step.accelerations is not None
            else accelerations
        )
        env = step.environment if step.environment is not None else environment
        key = (*_structure(step), G is not None)
        problem = None
        reused = False
        if key in problems and step.environment is None:
            try:
                problem = problems[key].with_parameters(
                    targets=step.targets, accelerations=G
                )
                reused = True
            except StructureMismatchError as exn:
                logger.info("step %s: new problem (%s)", step.name, exn)
        if problem is None:
            problem = build_posture_problem(
                robot,
                step.targets,
                accelerations=G,
                environment=env,
                **build_options,
            )
            problems[key] = problem
        solution, started = _solve_step(problem, previous, options, step)
        margin = None
        if G is not None:
            margin = robustness_margin(real_stance(solution), solution.com, G)
        results.append(
            SequenceResult(
                step=step,
                solution=solution,
                margin=margin,
                reused=reused,
                started_from=started,
                wall_time_s=time.perf_counter() - start,
            )
        )
        logger.info(
            "step %s: %d iterations, margin %s, %.2f s",
            step.name,
            solution.iterations,
            "n/a" if margin is None else f"{margin:.3f} m/s^2",
            results[-1].wall_time_s,
        )
        previous = solution
    return results


def _solve_step(
    problem: PostureProblem,
    previous: PostureSolution | None,
    options: Mapping[str, Any],
    step: SequenceStep,
    far: float = DEFAULT_PHASE_ONE_THRESHOLD,
) -> tuple[PostureSolution, str]:
    """Solve from the previous posture, else from the reference.

    The previous posture is used when it is within ``far`` [m] of the
    new contacts (e.g. a contact released, or moved a little); a contact
    placed farther (a foot on a step) is better reached from the
    reference posture, through the phase-one solve of
    :func:`posegen.solve.solve_posture`.
    """
    error = 0.0 if previous is None else contact_error(problem, previous.q)
    if error > far:
        logger.info(
            "step %s: the previous posture is %.3f m from the new contacts; "
            "starting from the reference posture",
            step.name,
            error,
        )
        previous = None
    if previous is not None:
        try:
            solution = solve_posture(
                problem, warm_start=previous, diagnose=False, **options
            )
            return solution, "previous"
        except PostureSolveError as exn:
            logger.info(
                "step %s from the previous posture failed (%s); "
                "retrying from the reference posture",
                step.name,
                exn,
            )
    try:
        return solve_posture(problem, **options), "reference"
    except PostureSolveError as exn:
        exn.args = (f"step {step.name!r}: {exn}",)
        raise
