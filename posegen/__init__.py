"""Robust multi-contact posture generation (paper section IX).

A whole-body static posture NLP (CasADi + IPOPT over Pinocchio models of
the :mod:`robots` catalog) whose CoM is kept in a region computed by
:mod:`robust_region`: the static polygon (static posture) or the robust
polyhedron P (robust posture), or, in the direct mode of eq. (38), one
force set per acceleration of G.

Typical use::

    from posegen import load_scenario, compare_scenario
    scenario = load_scenario("examples/talos_feet_hand.json")
    problem = scenario.build(robust=True)
    solution = solve_posture(problem)

The viewer lives in :mod:`posegen.visualization` (imports meshcat), which
this package does not import.
"""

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
    build_posture_problem,
)
from .result import posture_to_dict
from .scenario import Scenario, load_scenario, parse_scenario
from .solve import PostureSolution, solve_posture

__all__ = [
    "Comparison",
    "ContactTarget",
    "CostWeights",
    "InvalidInputError",
    "PosegenError",
    "PostureProblem",
    "PostureSolution",
    "PostureSolveError",
    "Scenario",
    "ScenarioError",
    "SymbolicKinematics",
    "UnknownFrameError",
    "UnsupportedJointError",
    "build_posture_problem",
    "compare_scenario",
    "comparison_markdown",
    "load_scenario",
    "parse_scenario",
    "posture_to_dict",
    "solve_posture",
    "symbolic_kinematics",
]
