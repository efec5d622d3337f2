"""Constraint blocks of a posture problem (see :mod:`posegen.blocks`).

One module per constraint; each block is a frozen dataclass whose
:meth:`~posegen.blocks.Constraint.rows` returns ``lower <= expr <=
upper`` rows under its group name. :func:`posegen.problem.
build_posture_problem` composes the default list; any list can be
composed with :func:`posegen.problem.compose_problem`.
"""

from ..blocks import Constraint, ExpressionConstraint
from .com_region import ComInRegion
from .configuration import UnitQuaternion
from .contact import ContactPlacement
from .environment_collision import EnvironmentCollision, environment_collision
from .equilibrium import StaticEquilibrium, TorqueLimits
from .frame import FramePosition
from .friction import FrictionCones
from .joint_limits import JointLimits
from .robust import RobustEquilibrium
from .self_collision import SelfCollision, self_collision

__all__ = [
    "ComInRegion",
    "Constraint",
    "ContactPlacement",
    "EnvironmentCollision",
    "ExpressionConstraint",
    "FramePosition",
    "FrictionCones",
    "JointLimits",
    "RobustEquilibrium",
    "SelfCollision",
    "StaticEquilibrium",
    "TorqueLimits",
    "UnitQuaternion",
    "environment_collision",
    "self_collision",
]
