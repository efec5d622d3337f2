r"""Frame targets and gaze: a hand reaching a point, a head looking at one.

With the frame's world placement :math:`(R(q), p(q))` and the targets
(NLP parameters, changeable without a new solver):

* :class:`FramePositionCost`: :math:`w \|p(q) + R(q) l - p_t\|^2`
  [1/m^2], ``l`` a point in the frame;
* :class:`FrameOrientationCost`: :math:`w \|R_t^T R(q) - I\|_F^2` [-]
  (:math:`= 4 w (1 - \cos\theta)` for a rotation error of angle
  :math:`\theta`);
* :class:`GazeCost`: :math:`w (1 - a(q)^T d / \|d\|)` [-] with the
  frame's axis :math:`a(q) = R(q) a_l` and :math:`d = p_t - p(q)`: zero
  when the axis points at the target;
* :class:`ComCost`: :math:`w \|S (c(q) - c_t)\|^2` [1/m^2] on the
  selected axes :math:`S`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np
import numpy.typing as npt

from ..blocks import BuildContext, Cost, finite_vector
from ..exceptions import InvalidInputError
from .posture import _check_weight


@dataclass(frozen=True, eq=False)
class FramePositionCost(Cost):
    """A point of a frame pulled towards a world target.

    Attributes:
        frame: Pinocchio frame name.
        target: World target :math:`p_t` (3,) [m].
        weight: :math:`w` [1/m^2].
        point: The point :math:`l` (3,) in the frame [m].
        name: Name; also names the target parameter
            (``"<name> target"``).
    """

    frame: str
    target: npt.ArrayLike
    weight: float = 1.0
    point: npt.ArrayLike = (0.0, 0.0, 0.0)
    name: str = "frame position"

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "target", finite_vector(self.target, "target")
        )
        object.__setattr__(self, "point", finite_vector(self.point, "point"))
        _check_weight("weight", self.weight)

    def parameters(self) -> Mapping[str, np.ndarray]:  # noqa: D102
        return {f"{self.name} target": np.asarray(self.target)}

    def expression(self, ctx: BuildContext) -> ca.SX:  # noqa: D102
        R, p = ctx.kin.frame_placement(self.frame)
        world = p + R @ ca.DM(np.asarray(self.point))
        target = ctx.parameter(f"{self.name} target")
        return self.weight * ca.sumsqr(world - target)


@dataclass(frozen=True, eq=False)
class FrameOrientationCost(Cost):
    """A frame's orientation pulled towards a world rotation.

    Attributes:
        frame: Pinocchio frame name.
        rotation: Target rotation :math:`R_t` (3, 3).
        weight: :math:`w` [-].
        name: Name (and of the parameter ``"<name> rotation"``).
    """

    frame: str
    rotation: npt.ArrayLike
    weight: float = 1.0
    name: str = "frame orientation"

    def __post_init__(self) -> None:
        R = np.asarray(self.rotation, dtype=float)
        if (
            R.shape != (3, 3)
            or not np.all(np.isfinite(R))
            or not np.allclose(R.T @ R, np.eye(3), atol=1e-6)
            or np.linalg.det(R) < 0
        ):
            raise InvalidInputError(
                "rotation", self.rotation, "expected a rotation matrix"
            )
        R.setflags(write=False)
        object.__setattr__(self, "rotation", R)
        _check_weight("weight", self.weight)

    def parameters(self) -> Mapping[str, np.ndarray]:  # noqa: D102
        return {f"{self.name} rotation": np.asarray(self.rotation)}

    def expression(self, ctx: BuildContext) -> ca.SX:  # noqa: D102
        R, _ = ctx.kin.frame_placement(self.frame)
        R_t = ctx.parameter(f"{self.name} rotation")
        return self.weight * ca.sumsqr(R_t.T @ R - ca.DM.eye(3))


@dataclass(frozen=True, eq=False)
class GazeCost(Cost):
    """A frame's axis pointed at a world point (look-at).

    Attributes:
        frame: Pinocchio frame name (e.g. a head or camera link).
        target: World point looked at (3,) [m].
        axis: Viewing axis :math:`a_l` in the frame (3,), unit.
        weight: :math:`w` [-].
        name: Name (and of the parameter ``"<name> target"``).
    """

    frame: str
    target: npt.ArrayLike
    axis: npt.ArrayLike = (1.0, 0.0, 0.0)
    weight: float = 1.0
    name: str = "gaze"

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "target", finite_vector(self.target, "target")
        )
        axis = finite_vector(self.axis, "axis")
        norm = float(np.linalg.norm(axis))
        if norm < 1e-9:
            raise InvalidInputError(
                "axis", self.axis, "expected a non-zero axis"
            )
        unit = axis / norm
        unit.setflags(write=False)
        object.__setattr__(self, "axis", unit)
        _check_weight("weight", self.weight)

    def parameters(self) -> Mapping[str, np.ndarray]:  # noqa: D102
        return {f"{self.name} target": np.asarray(self.target)}

    def expression(self, ctx: BuildContext) -> ca.SX:  # noqa: D102
        R, p = ctx.kin.frame_placement(self.frame)
        axis = R @ ca.DM(np.asarray(self.axis))
        d = ctx.parameter(f"{self.name} target") - p
        # 1e-12 m^2 keeps the cost smooth if the target is at the frame.
        return self.weight * (
            1.0 - ca.dot(axis, d) / ca.sqrt(ca.dot(d, d) + 1e-12)
        )


@dataclass(frozen=True, eq=False)
class ComCost(Cost):
    """The CoM pulled towards a target on some axes.

    Attributes:
        target: CoM target (3,) [m].
        weight: :math:`w` [1/m^2].
        axes: Which of x, y, z are pulled.
        name: Name (and of the parameter ``"<name> target"``).
    """

    target: npt.ArrayLike
    weight: float = 1.0
    axes: tuple[bool, bool, bool] = (True, True, False)
    name: str = "com"

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "target", finite_vector(self.target, "target")
        )
        _check_weight("weight", self.weight)
        if len(self.axes) != 3 or not any(self.axes):
            raise InvalidInputError("axes", self.axes, "select 1 to 3 axes")

    def parameters(self) -> Mapping[str, np.ndarray]:  # noqa: D102
        return {f"{self.name} target": np.asarray(self.target)}

    def expression(self, ctx: BuildContext) -> ca.SX:  # noqa: D102
        error = ctx.kin.com() - ctx.parameter(f"{self.name} target")
        mask = ca.DM([1.0 if a else 0.0 for a in self.axes])
        return self.weight * ca.sumsqr(mask * error)
