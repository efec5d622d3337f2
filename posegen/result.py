"""``posegen/posture-v1`` JSON documents of postures."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from robust_region.files import write_text
from robust_region.io import region_to_dict

from .environment import obstacle_to_dict
from .metrics import contact_points, joint_torques, real_stance
from .regions import robustness_margin
from .solve import PostureSolution

if TYPE_CHECKING:
    from .scenario import Scenario

#: Format tag of posture documents.
POSTURE_FORMAT: str = "posegen/posture-v1"


def scenario_document(
    scenario: Scenario, solution: PostureSolution
) -> tuple[float | None, dict[str, Any]]:
    """The margin and posture-v1 document of a scenario's solved posture.

    Args:
        scenario: The scenario the posture was solved for.
        solution: The posture.

    Returns:
        The robustness margin [m/s^2] against the scenario's G, measured
        at the real contacts (None when the scenario has no G; ``-inf``
        when the posture is not even in static equilibrium there), and
        :func:`posture_to_dict` with that margin.
    """
    G = scenario.accelerations()
    margin = (
        None
        if G is None
        else robustness_margin(real_stance(solution), solution.com, G)
    )
    return margin, posture_to_dict(solution, margin=margin)


def posture_to_dict(
    solution: PostureSolution, *, margin: float | None = None
) -> dict[str, Any]:
    """The ``posegen/posture-v1`` document of a posture.

    Args:
        solution: The posture.
        margin: Robustness margin [m/s^2] to record (None: not computed,
            written as ``null``).

    Returns:
        A JSON-ready dictionary: ``q`` in Pinocchio order, forces in [N]
        in the world frame applied by the environment on the robot, the
        ``robust_region/region-v1`` object of the CoM constraint (``null``
        in the direct formulation), and the obstacles of the environment
        (:func:`posegen.environment.obstacle_to_dict`); ``time_s`` is
        IPOPT's wall time [s], ``build_time_s`` the problem's composition
        and ``setup_time_s`` the solver creation in the solving call [s];
        ``residuals`` the largest violation of each constraint group (NLP
        units) and ``cost_terms`` each cost block's value.
    """
    problem = solution.problem
    robot = problem.robot
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, solution.q)
    states = contact_points(solution)
    contacts = []
    index = 0
    for target in problem.targets:
        surface = target.surface
        frame_id = model.getFrameId(surface.frame)
        placement = data.oMf[frame_id] * surface.offset
        points = []
        for local_surface in surface.points:
            state = states[index]
            points.append(
                {
                    "local": state.local.tolist(),
                    "surface": np.asarray(local_surface).tolist(),
                    "world": state.world.tolist(),
                    "normal": state.normal.tolist(),
                    "friction": state.friction,
                    "force": state.force.tolist(),
                }
            )
            index += 1
        contacts.append(
            {
                "surface": surface.name,
                "frame": surface.frame,
                "placement": {
                    "position": placement.translation.tolist(),
                    "rotation": placement.rotation.tolist(),
                },
                "points": points,
            }
        )
    tau = joint_torques(solution)
    effort = np.asarray(robot.effort_limits, dtype=float)
    mask = np.asarray(robot.actuated) & np.isfinite(effort) & (effort > 0)
    region = problem.com_region
    return {
        "format": POSTURE_FORMAT,
        "robot": robot.name,
        "model": {"urdf": robot.urdf_relpath, "root": "freeflyer"},
        "mode": "robust" if problem.robust else "static",
        "formulation": problem.formulation,
        "status": solution.status,
        "q": solution.q.tolist(),
        "com": solution.com.tolist(),
        "mass": problem.mass,
        "contacts": contacts,
        "environment": [obstacle_to_dict(o) for o in problem.environment],
        "accepted_by": solution.accepted_by,
        "region": None if region is None else region_to_dict(region.region),
        "accelerations": (
            None
            if problem.accelerations is None
            else np.asarray(problem.accelerations.accelerations).tolist()
        ),
        "margin": None if margin is None else float(margin),
        "max_torque_ratio": float(np.max(np.abs(tau[mask]) / effort[mask])),
        "iterations": solution.iterations,
        "time_s": solution.time_s,
        "build_time_s": solution.build_time_s,
        "setup_time_s": solution.setup_time_s,
        "residuals": {k: float(v) for k, v in solution.violations.items()},
        "cost_terms": solution.cost_terms,
    }


def _finite(value: Any) -> Any:
    """Replace non-finite floats by None, recursively (strict JSON)."""
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


def json_text(document: Any) -> str:
    """Strict JSON text of a document (non-finite numbers as ``null``)."""
    return json.dumps(_finite(document), indent=1, allow_nan=False) + "\n"


def save_json(document: Any, path: str | Path) -> Path:
    """Write a JSON document atomically (non-finite numbers as ``null``).

    The text goes to a temporary file of the same directory, which then
    replaces ``path`` (:func:`robust_region.files.write_text`): an
    interrupted or failed write leaves an existing file as it was.

    Args:
        document: JSON-ready object.
        path: Output file; its directory must exist.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        robust_region.exceptions.InvalidInputError: The directory does not
            exist, ``path`` is a directory, or the file cannot be written.
    """
    return write_text(path, json_text(document))
