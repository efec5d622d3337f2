"""Timings of posegen.kinematics on talos against the design targets.

Targets: building the symbolic kinematics (forward pass and CoM) takes at
most 100 ms; evaluating the CoM and its Jacobian through a ``ca.Function``
from Python takes at most 100 us per call. Each number is the median of
several runs. Run with ``.venv/bin/python benchmarks/bench_kinematics.py``.
"""

from __future__ import annotations

import importlib.metadata
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from posegen.kinematics import SymbolicKinematics

BUILD_TARGET = 100e-3  # [s]
EVAL_TARGET = 100e-6  # [s]


def load_talos() -> pin.Model:
    """Talos with a free-flyer, from `robots` if ready, else from the URDF."""
    try:
        from robots import load_robot  # type: ignore[attr-defined]

        return load_robot("talos").model
    except Exception:  # the robots package may not be ready yet
        pass
    distribution = importlib.metadata.distribution("example-robot-data")
    for entry in distribution.files or []:
        if str(entry).endswith("share/example-robot-data/package.xml"):
            share = Path(str(distribution.locate_file(entry))).parent
            path = share / "robots/talos_data/robots/talos_reduced.urdf"
            return pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    raise FileNotFoundError("example-robot-data not found")


def median_time(
    function: Callable[[], object], runs: int, inner: int
) -> float:
    """Median over ``runs`` of the mean time of ``inner`` calls, in [s]."""
    samples = []
    for _ in range(runs):
        start = time.perf_counter()
        for _ in range(inner):
            function()
        samples.append((time.perf_counter() - start) / inner)
    return statistics.median(samples)


def report(label: str, seconds: float, target: float | None = None) -> None:
    """Print one timing, with its target if any."""
    unit, scale = ("ms", 1e3) if seconds >= 1e-3 else ("us", 1e6)
    line = f"{label:<48} {seconds * scale:9.2f} {unit}"
    if target is not None:
        verdict = "OK" if seconds <= target else "OVER TARGET"
        line += f"   (target <= {target * scale:.0f} {unit}: {verdict})"
    print(line)


def main() -> None:
    """Run the benchmark and print the numbers."""
    model = load_talos()
    print(f"talos: nq={model.nq} nv={model.nv} njoints={model.njoints}")

    def build() -> SymbolicKinematics:
        kin = SymbolicKinematics(model)
        kin.com()
        return kin

    report("build forward pass + CoM", median_time(build, 7, 1), BUILD_TARGET)
    kin = build()
    report(
        "build g(q) expression",
        median_time(kin.generalized_gravity, 7, 1),
    )
    report(
        "build ca.Function(com, dcom/dq)", median_time(kin.com_function, 7, 1)
    )

    com_function = kin.com_function()
    q = pin.neutral(model)
    q[:3] = [0.1, -0.2, 1.0]
    report(
        "eval com + dcom/dq (numpy q)",
        median_time(lambda: com_function(q), 7, 2000),
        EVAL_TARGET,
    )
    q_dm = ca.DM(q)
    report(
        "eval com + dcom/dq (DM q)",
        median_time(lambda: com_function(q_dm), 7, 2000),
        EVAL_TARGET,
    )

    forces = ca.SX.sym("f", 6)
    points = [
        ("left_sole_link", np.zeros(3)),
        ("right_sole_link", np.zeros(3)),
    ]
    tau = kin.static_torques(points, forces)
    torque_function = kin.function(
        "tau",
        [tau, ca.jacobian(tau, ca.vertcat(kin.q, forces))],
        ["tau", "J"],
        [forces],
        ["f"],
    )
    f_value = np.tile([0.0, 0.0, 450.0], 2)
    report(
        "eval static torques + Jacobian (2 point forces)",
        median_time(lambda: torque_function(q, f_value), 7, 2000),
    )
    print(
        f"SX nodes: com+dcom/dq {com_function.n_nodes()}, "
        f"tau+J {torque_function.n_nodes()}"
    )
    data = model.createData()
    report(
        "reference: pin.centerOfMass + jacobianCenterOfMass",
        median_time(
            lambda: (
                pin.centerOfMass(model, data, q),
                pin.jacobianCenterOfMass(model, data, q),
            ),
            7,
            2000,
        ),
    )


if __name__ == "__main__":
    main()
