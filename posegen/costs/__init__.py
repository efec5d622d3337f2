"""Cost blocks of a posture problem (see :mod:`posegen.blocks`).

Each block is a frozen dataclass with :meth:`~posegen.blocks.Cost.
expression`; the problem's cost is their sum. Targets are NLP
parameters, changed without a new solver by
:meth:`posegen.problem.PostureProblem.with_parameters`.
"""

from ..blocks import Cost, ExpressionCost
from .frame import ComCost, FrameOrientationCost, FramePositionCost, GazeCost
from .posture import ForceRegularization, PostureCost

__all__ = [
    "ComCost",
    "Cost",
    "ExpressionCost",
    "ForceRegularization",
    "FrameOrientationCost",
    "FramePositionCost",
    "GazeCost",
    "PostureCost",
]
