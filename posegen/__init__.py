"""Robust multi-contact posture generation (paper section IX).

A whole-body static posture NLP (CasADi + IPOPT over Pinocchio models of
the :mod:`robots` catalog) whose CoM is kept in a region computed by
:mod:`robust_region`: the static polygon (static posture) or the robust
polyhedron P (robust posture), or, in the direct mode of eq. (38), one
force set per acceleration of G.

Typical use::

    from posegen import load_scenario, solve_posture
    scenario = load_scenario("talos_feet_hand")  # a shipped scenario
    problem = scenario.build(robust=True)
    solution = solve_posture(problem)

Problems are composed of blocks (:mod:`posegen.constraints`,
:mod:`posegen.costs`): ``problem.with_costs(GazeCost(...))`` gives a new
problem; ``problem.with_parameters(targets=...)`` moves the contacts
without rebuilding the NLP (same compiled solver), and
``solve_posture(moved, warm_start=solution)`` starts from a previous
posture and its multipliers. :func:`solve_sequence` chains stances.

The viewer lives in :mod:`posegen.visualization` (imports meshcat), which
this package does not import.
"""

from robust_region import __version__

try:  # the [posegen] extra; say so instead of a bare ModuleNotFoundError
    import casadi  # noqa: F401
    import coal  # noqa: F401
    import pinocchio  # noqa: F401
except ImportError as _missing:
    raise ImportError(
        f"posegen needs the [posegen] extra ({_missing.name} is missing): "
        "pip install 'robust-posegen[posegen]'"
    ) from _missing

from .batch import BatchRecord, solve_batch
from .blocks import BuildContext, ProblemData, Rows
from .compare import Comparison, compare_scenario, comparison_markdown
from .exceptions import (
    InvalidInputError,
    PosegenError,
    PostureSolveError,
    ScenarioError,
    UnknownFrameError,
    UnsupportedJointError,
)
from .kinematics import SymbolicKinematics, symbolic_kinematics
from .problem import (
    ContactTarget,
    CostWeights,
    PostureProblem,
    StructureMismatchError,
    build_posture_problem,
    compose_problem,
)
from .result import posture_to_dict
from .scenario import Scenario, load_scenario, parse_scenario
from .sequence import SequenceResult, SequenceStep, solve_sequence
from .solve import PostureSolution, solve_posture

__all__ = [
    "BatchRecord",
    "BuildContext",
    "Comparison",
    "ContactTarget",
    "CostWeights",
    "InvalidInputError",
    "PosegenError",
    "PostureProblem",
    "PostureSolution",
    "PostureSolveError",
    "ProblemData",
    "Rows",
    "Scenario",
    "ScenarioError",
    "SequenceResult",
    "SequenceStep",
    "StructureMismatchError",
    "SymbolicKinematics",
    "UnknownFrameError",
    "UnsupportedJointError",
    "__version__",
    "build_posture_problem",
    "compare_scenario",
    "comparison_markdown",
    "compose_problem",
    "load_scenario",
    "parse_scenario",
    "posture_to_dict",
    "solve_batch",
    "solve_posture",
    "solve_sequence",
    "symbolic_kinematics",
]
