r"""Reference-posture and force-regularisation costs.

.. math::

    w_p \|p_b - p_b^{ref}\|^2 + w_o \|\mathbf{q}_b - \mathbf{q}_b^{ref}\|^2
    + \sum_j w_j (q_j - q_j^{ref})^2, \qquad
    \frac{w_f}{n_p} \sum_k \|\phi_k\|^2

with the base position :math:`p_b` [m], its quaternion
:math:`\mathbf{q}_b` [-], the joints :math:`q_j` [rad or m], the scaled
forces :math:`\phi` (about 1 when the weight is shared equally). The
reference configuration is an NLP parameter.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import casadi as ca
import numpy as np

from ..blocks import BuildContext, Cost
from ..exceptions import InvalidInputError, UnknownFrameError


def _check_weight(key: str, value: float) -> None:
    """Raise unless a weight is finite and >= 0."""
    if not (math.isfinite(value) and value >= 0):
        raise InvalidInputError(key, value, "expected a finite weight >= 0")


@dataclass(frozen=True)
class PostureCost(Cost):
    """Stay close to the reference posture.

    The base orientation weighs about 30 times a joint by default: a
    posture generator is expected to keep the torso upright and move the
    limbs (talos with a foot on a 20 cm step: torso 0.06-0.10 rad from
    upright with these weights, 0.39 rad with equal weights).

    Attributes:
        base_position: :math:`w_p` [1/m^2].
        base_orientation: :math:`w_o` [-].
        joints: :math:`w_j` of every joint not in ``joint_weights``
            [1/rad^2].
        joint_weights: Per-joint weights by joint name (Pinocchio joint
            names, e.g. ``{"torso_1_joint": 5.0}``).
        name: Name.
    """

    base_position: float = 0.1
    base_orientation: float = 10.0
    joints: float = 0.3
    joint_weights: Mapping[str, float] = field(
        default_factory=lambda: MappingProxyType({})
    )
    name: str = "posture"

    def __post_init__(self) -> None:
        _check_weight("base_position", self.base_position)
        _check_weight("base_orientation", self.base_orientation)
        _check_weight("joints", self.joints)
        for joint, weight in self.joint_weights.items():
            _check_weight(f"joint_weights[{joint}]", weight)
        object.__setattr__(
            self, "joint_weights", MappingProxyType(dict(self.joint_weights))
        )

    def weights(self, ctx: BuildContext) -> np.ndarray:
        """Weight of each configuration entry (nq,).

        Raises:
            UnknownFrameError: If a ``joint_weights`` name is not a joint.
        """
        model = ctx.robot.model
        weights = np.full(model.nq, float(self.joints))
        weights[:3] = self.base_position
        weights[3:7] = self.base_orientation
        for joint, weight in self.joint_weights.items():
            if not model.existJointName(joint):
                raise UnknownFrameError(joint, list(model.names)[1:])
            joint_model = model.joints[model.getJointId(joint)]
            start = joint_model.idx_q
            weights[start : start + joint_model.nq] = weight
        return weights

    def expression(self, ctx: BuildContext) -> ca.SX:  # noqa: D102
        error = ctx.q - ctx.reference()
        return ca.dot(ca.DM(self.weights(ctx)), error**2)


@dataclass(frozen=True)
class ForceRegularization(Cost):
    """Small, evenly shared contact forces (every force set).

    Attributes:
        weight: :math:`w_f` on the mean squared scaled force [-].
        name: Name.
    """

    weight: float = 1e-3
    name: str = "forces"

    def __post_init__(self) -> None:
        _check_weight("forces", self.weight)

    def expression(self, ctx: BuildContext) -> ca.SX:  # noqa: D102
        forces = ca.vertcat(*ctx.forces)
        return self.weight / max(ctx.n_points, 1) * ca.sumsqr(forces)
