r"""Comparison numbers of a posture, computed independently of the NLP.

Everything here is numeric Pinocchio and :mod:`robust_region`, not the
CasADi expressions of the NLP: contact points from
``pin.framesForwardKinematics``, torques
:math:`\tau = g(q) - \sum_i J_i^T f_i` from
``pin.computeGeneralizedGravity`` and ``pin.computeFrameJacobian``, and
the regions / margins recomputed at the **real** contact points with the
**true** (circular) friction coefficients.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from robust_region.accelerations import AccelerationSet
from robust_region.contacts import Contact
from robust_region.stance import Stance

from .regions import (
    ComRegion,
    robust_com_region,
    robustness_margin,
    static_com_region,
)
from .solve import PostureSolution


@dataclass(frozen=True)
class PointState:
    """A contact point at the returned posture.

    Attributes:
        surface: Surface name.
        frame: Pinocchio frame.
        local: Point in the Pinocchio frame (3,) [m].
        world: Point in the world at ``q`` (3,) [m].
        target: Target world point (3,) [m].
        normal: World normal (3,) [-].
        friction: Coefficient [-].
        force: Force on the robot (3,) [N], world frame.
    """

    surface: str
    frame: str
    local: np.ndarray
    world: np.ndarray
    target: np.ndarray
    normal: np.ndarray
    friction: float
    force: np.ndarray


def contact_points(solution: PostureSolution) -> list[PointState]:
    """Contact points of a posture, by Pinocchio forward kinematics."""
    problem = solution.problem
    model = problem.robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, solution.q)
    states = []
    index = 0
    for target in problem.targets:
        frame_id = model.getFrameId(target.surface.frame)
        placement = data.oMf[frame_id]
        for local, world_target, normal in zip(
            target.local_points, target.world_points, target.point_normals
        ):
            states.append(
                PointState(
                    surface=target.surface.name,
                    frame=target.surface.frame,
                    local=np.array(local),
                    world=placement.act(np.array(local)),
                    target=np.array(world_target),
                    normal=np.array(normal),
                    friction=target.friction,
                    force=np.array(solution.forces[index]),
                )
            )
            index += 1
    return states


def joint_torques(solution: PostureSolution) -> np.ndarray:
    """:math:`\\tau = g(q) - \\sum_i J_i^T f_i` (nv,) by Pinocchio.

    :math:`J_i` is the ``LOCAL_WORLD_ALIGNED`` linear Jacobian of the point
    (frame Jacobian shifted by the point's offset from the frame origin).
    """
    problem = solution.problem
    model = problem.robot.model
    data = model.createData()
    q = solution.q
    tau = pin.computeGeneralizedGravity(model, data, q).copy()
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    for state in contact_points(solution):
        frame_id = model.getFrameId(state.frame)
        J = pin.getFrameJacobian(
            model, data, frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        lever = state.world - data.oMf[frame_id].translation
        J_point = J[:3] - pin.skew(lever) @ J[3:]
        tau -= J_point.T @ state.force
    return tau


def real_stance(solution: PostureSolution) -> Stance:
    """Stance at the posture's real contact points and true friction."""
    problem = solution.problem
    contacts = [
        Contact(s.world, s.normal, s.friction, name=s.surface)
        for s in contact_points(solution)
    ]
    safeguards = problem.stance
    return Stance(
        problem.mass,
        problem.gravity,
        contacts,
        safeguards.com_ball,
        safeguards.force_limit,
    )


@dataclass(frozen=True)
class ReferenceRegions:
    """Regions a posture is measured against (true friction).

    Attributes:
        stance: Stance of the (target) contact points.
        static: Static polygon prism.
        robust: Robust polyhedron of ``accelerations`` (or None).
        accelerations: The set G (or None).
    """

    stance: Stance
    static: ComRegion
    robust: ComRegion | None
    accelerations: AccelerationSet | None


def reference_regions(
    solution: PostureSolution, accelerations: AccelerationSet | None
) -> ReferenceRegions:
    """Static polygon and robust polyhedron at the real contacts."""
    stance = real_stance(solution)
    return ReferenceRegions(
        stance=stance,
        static=static_com_region(stance),
        robust=(
            None
            if accelerations is None
            else robust_com_region(stance, accelerations)
        ),
        accelerations=accelerations,
    )


@dataclass(frozen=True)
class PostureMetrics:
    """Comparison numbers of one posture.

    Attributes:
        com: CoM (3,) [m].
        com_height: CoM height above the lowest contact point [m].
        static_distance: Signed distance CoM to the static polygon's
            boundary (inside > 0) [m].
        robust_distance: Signed distance to the robust polyhedron P [m]
            (None without G).
        margin: Robustness margin for G's shape [m/s^2] (None without G).
        force_ratio: min / max normal force over the points [-].
        force_spread: Std / mean of the normal forces [-].
        normal_forces: Per-point normal forces [N].
        friction_usage: max :math:`\\|f_t\\| / (\\mu f_n)` [-].
        torque_usage: max :math:`|\\tau_j| / \\tau_j^{max}` [-].
        contact_error: Largest distance of a point to its target [m].
        base_residual: Largest free-flyer row of :math:`\\tau` over
            :math:`m\\|g\\|` [-].
        iterations: IPOPT iterations.
        time_s: IPOPT wall time [s].
    """

    com: tuple[float, float, float]
    com_height: float
    static_distance: float
    robust_distance: float | None
    margin: float | None
    force_ratio: float
    force_spread: float
    normal_forces: tuple[float, ...]
    friction_usage: float
    torque_usage: float
    contact_error: float
    base_residual: float
    iterations: int
    time_s: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        out = asdict(self)
        out["com"] = list(self.com)
        out["normal_forces"] = list(self.normal_forces)
        return out


def posture_metrics(
    solution: PostureSolution, regions: ReferenceRegions
) -> PostureMetrics:
    """Compute the comparison numbers of a posture.

    Args:
        solution: The posture.
        regions: From :func:`reference_regions` (shared by the static and
            robust postures of a scenario).

    Returns:
        The numbers.
    """
    problem = solution.problem
    states = contact_points(solution)
    normals = np.array([s.normal @ s.force for s in states])
    tangential = np.array(
        [
            np.linalg.norm(s.force - (s.normal @ s.force) * s.normal)
            for s in states
        ]
    )
    mu = np.array([s.friction for s in states])
    usage = tangential / np.maximum(mu * normals, 1e-12)
    tau = joint_torques(solution)
    effort = np.asarray(problem.robot.effort_limits, dtype=float)
    mask = np.asarray(problem.robot.actuated) & np.isfinite(effort)
    mask &= effort > 0
    com = solution.com
    margin = None
    robust_distance = None
    if regions.accelerations is not None and regions.robust is not None:
        margin = robustness_margin(regions.stance, com, regions.accelerations)
        robust_distance = regions.robust.signed_distance(com)
    lowest = min(float(s.world[2]) for s in states)
    return PostureMetrics(
        com=(float(com[0]), float(com[1]), float(com[2])),
        com_height=float(com[2] - lowest),
        static_distance=regions.static.signed_distance(com),
        robust_distance=robust_distance,
        margin=margin,
        force_ratio=float(normals.min() / normals.max()),
        force_spread=float(normals.std() / normals.mean()),
        normal_forces=tuple(float(v) for v in normals),
        friction_usage=float(usage.max()),
        torque_usage=float(np.max(np.abs(tau[mask]) / effort[mask])),
        contact_error=float(
            max(np.linalg.norm(s.world - s.target) for s in states)
        ),
        base_residual=float(
            np.max(np.abs(tau[:6]))
            / (problem.mass * np.linalg.norm(problem.gravity))
        ),
        iterations=solution.iterations,
        time_s=solution.time_s,
    )
